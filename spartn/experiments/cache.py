"""Helpers the runner and the report share: a checkpoint's identity and where a policy folder's marker puts it.

Their own module, so that the runner (which calls the report) and the report (which reads the runner's
markers) do not import each other.
"""

from __future__ import annotations

import json
from pathlib import Path

from spartn.data.shards import file_digest  # noqa: F401  (re-exported: the runner's and report's checkpoint identity)


def marked_checkpoint(unit: Path) -> str:
    """The checkpoint a policy folder's ``done.json`` names, as a path: markers store it relative to the folder
    (older runs stored an absolute path, which ``unit / path`` leaves as it is)."""
    return str(Path(unit) / json.loads((Path(unit) / "done.json").read_text())["checkpoint"])



