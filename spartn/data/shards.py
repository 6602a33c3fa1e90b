"""Resumable dataset writing: one shard per unit of work (a collected episode, an augmented demo), then one merge.

Each unit's demo goes to ``<out>.parts/demo_<i>.hdf5``, written atomically and tagged with a digest of everything
that determines it, so a killed run resumes by skipping the shards that are finished and made with the same
digest. When every unit is done, :func:`merge_shards` copies the shards' groups into one file renamed over
``<out>`` (the same bytes whatever order or run the shards came from), and :func:`remove_shards` deletes the
folder, unless the caller keeps it (``--keep-shards``).

Used by :func:`spartn.sim.collect.collect` (unit: an episode) and :func:`spartn.augment.augment` (unit: a demo).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import h5py

from spartn.atomic import sweep_stale
from spartn.data.hdf5 import DatasetWriter
from spartn.data.schema import DatasetMeta, Demo, demo_index


def shard_dir(out) -> Path:
    """``<out>.parts``: the shard folder beside the output file."""
    return Path(out).with_name(Path(out).name + ".parts")


def shard_path(out, demo_name: str) -> Path:
    return shard_dir(out) / f"{demo_name}.hdf5"


def digest(key: dict) -> str:
    """A short sha256 of a JSON-able key (sorted keys; anything else as ``str``): a shard's identity."""
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:16]


def file_digest(path) -> str:
    """sha256 (hex) of a file's bytes: an artefact's identity in cache keys, whatever its path or mtime."""
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def prepare_shards(out) -> bool:
    """Before a run: sweep the temp files of killed writers (of ``out`` and in its shard folder) and create the
    folder. Returns True when the folder did not exist (the caller may remove it again on a bad input)."""
    sweep_stale(target=out)
    folder = shard_dir(out)
    created = not folder.exists()
    if not created:
        sweep_stale(folder=folder)
    folder.mkdir(parents=True, exist_ok=True)
    return created


def done_shard_stats(path, key_digest: str) -> dict | None:
    """The stats of a finished shard made with ``key_digest``; None when it is missing, unreadable (a torn file
    cannot exist, as shards are renamed into place, but a disk can fail) or made with other inputs."""
    path = Path(path)
    if not path.exists():
        return None
    try:
        with h5py.File(path, "r") as f:
            attrs = f["data"].attrs
            if attrs.get("spartn_params_hash") != key_digest:
                return None
            return json.loads(attrs.get("shard_stats", "{}"))
    except (OSError, KeyError, ValueError):
        return None


def write_shard(path, demo: Demo, meta: DatasetMeta, key_digest: str, stats: dict) -> None:
    """One unit's demo (none if it is empty) as a shard tagged with ``key_digest`` and its ``stats`` (atomic)."""
    shard_meta = DatasetMeta(
        camera=meta.camera,
        gripper_mask=meta.gripper_mask,
        action_scale=meta.action_scale,
        env_args=meta.env_args,
        attrs={"spartn_params_hash": key_digest, "shard_stats": json.dumps(stats)},
    )
    with DatasetWriter(path, shard_meta, valid_fraction=0.0) as w:
        if len(demo):
            w.write_demo(demo)


def read_shard_stats(path) -> dict:
    with h5py.File(path, "r") as f:
        return json.loads(f["data"].attrs["shard_stats"])


def shard_demo_names(shards) -> list[str]:
    """The ``demo_<i>`` groups the shards hold (an empty unit writes none)."""
    names = []
    for shard in shards:
        with h5py.File(shard, "r") as s:
            names.extend(s["data"].keys())
    return names


def merge_shards(out, shards, meta: DatasetMeta, valid_fraction: float = 0.0) -> Path:
    """Copy every shard's ``data/demo_<i>`` into a new file at ``out`` (atomic) with ``meta``'s attributes and
    split (``meta.valid``, or every ⌈1/valid_fraction⌉-th demo when it names none), in demo-index order."""
    with DatasetWriter(out, meta, valid_fraction=valid_fraction) as w:
        for shard in sorted(shards, key=lambda p: demo_index(Path(p).stem)):
            with h5py.File(shard, "r") as s:
                for name in sorted(s["data"].keys(), key=demo_index):
                    w.copy_demo(s["data"][name])
    return Path(out)


def remove_shards(out) -> None:
    """Delete ``<out>.parts`` after a successful merge: it is a second full copy of the output."""
    shutil.rmtree(shard_dir(out), ignore_errors=True)
