"""Writing the augmented set (DESIGN §3): one shard per source demo, then one atomic merge.

Each demo's samples go to ``<out>.parts/demo_<i>.hdf5`` (atomic, tagged with a hash of the parameters), so a
killed run resumes by skipping finished shards; the final file is assembled by copying the shards' groups
into a temp file that is renamed over ``<out>``. The input dataset is only ever opened read-only.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import h5py

from spartn.data import DatasetMeta, DatasetWriter, Demo
from spartn.data.schema import demo_index


def params_hash(source: Path, attrs: dict) -> str:
    """Identity of a shard: the source file (path, size, mtime) and every augmentation parameter."""
    st = Path(source).stat()
    key = json.dumps(
        {"source": str(Path(source).resolve()), "size": st.st_size, "mtime": st.st_mtime_ns, **attrs},
        sort_keys=True,
        default=str,
    )
    return hashlib.sha256(key.encode()).hexdigest()[:16]


def shard_dir(out: Path) -> Path:
    return Path(out).with_name(Path(out).name + ".parts")


def shard_path(out: Path, demo_name: str) -> Path:
    return shard_dir(out) / f"{demo_name}.hdf5"


def shard_is_done(path: Path, digest: str, field_hash: str | None = None) -> bool:
    """A finished shard made with ``digest``; with ``field_hash`` (the input hash of the field now cached for
    its demo), also one rendered from that field and not from one since refitted on other inputs or settings."""
    if not path.exists():
        return False
    try:
        with h5py.File(path, "r") as f:
            attrs = f["data"].attrs
            if attrs.get("spartn_params_hash") != digest:
                return False
            used = json.loads(attrs.get("shard_stats", "{}")).get("field_hash")
    except (OSError, KeyError, ValueError):
        return False
    return field_hash is None or used is None or used == field_hash


def write_shard(path: Path, demo: Demo, meta: DatasetMeta, digest: str, stats: dict) -> None:
    shard_meta = DatasetMeta(
        camera=meta.camera,
        gripper_mask=meta.gripper_mask,
        action_scale=meta.action_scale,
        env_args=meta.env_args,
        attrs={"spartn_params_hash": digest, "shard_stats": json.dumps(stats)},
    )
    with DatasetWriter(path, shard_meta, valid_fraction=0.0) as w:
        if len(demo):
            w.write_demo(demo)


def read_shard_stats(path: Path) -> dict:
    with h5py.File(path, "r") as f:
        return json.loads(f["data"].attrs["shard_stats"])


def merge_shards(out: Path, shards: list[Path], meta: DatasetMeta, attrs: dict, valid: list[str]) -> Path:
    """Copy every shard's ``data/demo_<i>`` into a new file at ``out`` (atomic) with the set's attributes;
    the source's validation demos stay validation demos."""
    names = []
    for shard in shards:
        with h5py.File(shard, "r") as s:
            names.extend(s["data"].keys())
    merged = DatasetMeta(
        camera=meta.camera, gripper_mask=meta.gripper_mask, action_scale=meta.action_scale,
        env_args=meta.env_args, attrs=attrs, valid=[n for n in names if n in set(valid)],
    )
    with DatasetWriter(out, merged, valid_fraction=0.0) as w:
        for shard in sorted(shards, key=lambda p: demo_index(p.stem)):
            with h5py.File(shard, "r") as s:
                for name in sorted(s["data"].keys(), key=demo_index):
                    w.copy_demo(s["data"][name])
    return Path(out)
