"""The errors that describe bad input: the library raises them, the CLI prints each as one line (exit 2).

A neutral module below every stage, so the data, pose, NeRF, augmentation and policy code can raise them without
knowing that a command line exists. The classes are also importable where they were first defined
(``spartn.data.DatasetError``, ``spartn.policy.CheckpointError``, ``spartn.cli.SpartnInputError``).
"""

from __future__ import annotations


class SpartnInputError(ValueError):
    """Bad user input outside a dataset file (a flag, a path, a range): reported as one line, exit 2."""


class DatasetError(ValueError):
    """A dataset breaks DESIGN §3. ``str()`` is one line: ``FILE: demo_3: obs/robot0_eef_quat: reason``."""

    def __init__(self, path, demo: str | None, fieldname: str | None, reason: str):
        self.path, self.demo, self.field, self.reason = str(path), demo, fieldname, reason
        parts = [self.path, demo, fieldname, reason]
        super().__init__(": ".join(p for p in parts if p))

    def __reduce__(self):  # re-raised intact when it comes back from a pool worker or a Ray task
        return (type(self), (self.path, self.demo, self.field, self.reason))


class StaleArtefactError(ValueError):
    """A cached artefact (a field, an augmented shard, a cache entry) that was made from other inputs than the
    ones at hand, so reusing it would silently give a wrong result. ``str()`` is one line naming the file and
    what differs; the CLI adds which flag redoes it."""


class CheckpointError(ValueError):
    """A file that is not a readable spartn policy checkpoint. ``str()`` is one line naming the file."""


#: What the CLI turns into one line on stderr and exit code 2.
INPUT_ERRORS = (SpartnInputError, DatasetError, CheckpointError, StaleArtefactError)
