"""Helpers the runner and the report share: a checkpoint's identity and where a policy folder's marker puts it.

Their own module, so that the runner (which calls the report) and the report (which reads the runner's
markers) do not import each other.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path


def marked_checkpoint(unit: Path) -> str:
    """The checkpoint a policy folder's ``done.json`` names, as a path: markers store it relative to the folder
    (older runs stored an absolute path, which ``unit / path`` leaves as it is)."""
    return str(Path(unit) / json.loads((Path(unit) / "done.json").read_text())["checkpoint"])


def file_digest(path) -> str:
    """sha256 of a file's bytes (a checkpoint's identity in cache keys, whatever its path or mtime)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
