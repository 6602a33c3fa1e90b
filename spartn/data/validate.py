"""The one place that knows DESIGN.md §3's rules. ``validate(path)`` raises :class:`DatasetError` (one line
naming file, demo and field) at the first broken rule, or returns a summary of a good file."""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from spartn.data.schema import (
    AUGMENT_KEYS,
    DEPTH_KEY,
    EEF_POS_KEY,
    EEF_QUAT_KEY,
    GRIPPER_MASK_PATH,
    GRIPPER_QPOS_KEY,
    IMAGE_KEY,
    CameraInfo,
    DatasetError,
    demo_index,
)

QUAT_TOLERANCE = 1e-3
ACTION_TOLERANCE = 1e-5  # float32 rounding of values clipped to exactly ±1


def _dataset(path, group: h5py.Group, key: str, demo: str | None, fieldname: str) -> h5py.Dataset:
    if key not in group or not isinstance(group[key], h5py.Dataset):
        raise DatasetError(path, demo, fieldname, "missing")
    return group[key]


def _check_array(path, demo, fieldname, ds, shape, kinds: str, finite: bool = True) -> np.ndarray:
    """Check ``ds`` has ``shape`` (None = any) and a dtype kind in ``kinds``; returns its values."""
    if ds.dtype.kind not in kinds:
        raise DatasetError(path, demo, fieldname, f"dtype {ds.dtype} (expected kind {'/'.join(kinds)})")
    if len(ds.shape) != len(shape) or any(s is not None and s != d for s, d in zip(shape, ds.shape, strict=True)):
        want = "(" + ", ".join("?" if s is None else str(s) for s in shape) + ")"
        raise DatasetError(path, demo, fieldname, f"shape {ds.shape}, expected {want}")
    values = ds[()]
    if finite and ds.dtype.kind == "f" and not np.all(np.isfinite(values)):
        raise DatasetError(path, demo, fieldname, "non-finite values (NaN or inf)")
    return values


def _check_unit_quats(path, demo, fieldname, quat: np.ndarray, row: str) -> None:
    """Every quaternion of ``quat`` (N, 4) has unit norm (within :data:`QUAT_TOLERANCE`); ``row`` names a row."""
    norms = np.linalg.norm(quat, axis=1)
    if np.any(np.abs(norms - 1.0) > QUAT_TOLERANCE):
        bad = int(np.argmax(np.abs(norms - 1.0)))
        raise DatasetError(path, demo, fieldname, f"not unit norm at {row} {bad} (|q|={norms[bad]:.4f})")


def _validate_demo(path, name: str, g: h5py.Group, mask_shape) -> dict:
    if "num_samples" not in g.attrs:
        raise DatasetError(path, name, "attrs/num_samples", "missing")
    if "camera_info" not in g.attrs:
        raise DatasetError(path, name, "attrs/camera_info", "missing")
    try:
        camera = CameraInfo.from_json(g.attrs["camera_info"])
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise DatasetError(path, name, "attrs/camera_info", f"bad JSON content ({err})") from None
    n = int(g.attrs["num_samples"])
    if n <= 0:
        raise DatasetError(path, name, "attrs/num_samples", f"empty demo (num_samples={n})")
    actions = _check_array(path, name, "actions", _dataset(path, g, "actions", name, "actions"), (n, 7), "f")
    if np.abs(actions).max() > 1.0 + ACTION_TOLERANCE:
        bad = int(np.argmax(np.abs(actions).max(axis=1)))
        raise DatasetError(
            path, name, "actions", f"outside [-1, 1] at step {bad} (max |a|={np.abs(actions).max():.3g})"
        )
    for key in ("rewards", "dones"):
        _check_array(path, name, key, _dataset(path, g, key, name, key), (n,), "fiub")
    if "obs" not in g:
        raise DatasetError(path, name, "obs", "missing")
    obs = g["obs"]
    H, W = camera.height, camera.width
    img = _dataset(path, obs, IMAGE_KEY, name, f"obs/{IMAGE_KEY}")
    if img.dtype != np.uint8:
        raise DatasetError(path, name, f"obs/{IMAGE_KEY}", f"dtype {img.dtype} (expected uint8)")
    if img.shape != (n, H, W, 3):
        raise DatasetError(
            path, name, f"obs/{IMAGE_KEY}", f"shape {img.shape}, expected ({n}, {H}, {W}, 3) from camera_info"
        )
    if tuple(mask_shape) != (H, W):
        raise DatasetError(path, name, GRIPPER_MASK_PATH, f"shape {tuple(mask_shape)} differs from images ({H}, {W})")
    _check_array(
        path, name, f"obs/{EEF_POS_KEY}", _dataset(path, obs, EEF_POS_KEY, name, f"obs/{EEF_POS_KEY}"), (n, 3), "f"
    )
    quat = _check_array(
        path, name, f"obs/{EEF_QUAT_KEY}", _dataset(path, obs, EEF_QUAT_KEY, name, f"obs/{EEF_QUAT_KEY}"), (n, 4), "f"
    )
    _check_unit_quats(path, name, f"obs/{EEF_QUAT_KEY}", quat, "step")
    _check_array(
        path,
        name,
        f"obs/{GRIPPER_QPOS_KEY}",
        _dataset(path, obs, GRIPPER_QPOS_KEY, name, f"obs/{GRIPPER_QPOS_KEY}"),
        (n, 2),
        "f",
    )
    if DEPTH_KEY in obs:
        _check_array(path, name, f"obs/{DEPTH_KEY}", obs[DEPTH_KEY], (n, H, W), "f", finite=False)
    if "source_step" in g or "perturbation" in g:
        for key in AUGMENT_KEYS:
            if key not in g:
                raise DatasetError(path, name, key, "missing (augmented files need source_step and perturbation)")
        steps = _check_array(path, name, "source_step", g["source_step"], (n,), "iu")
        if steps.min() < 0:
            raise DatasetError(path, name, "source_step", "negative step index")
        _check_array(path, name, "perturbation", g["perturbation"], (n, 6), "f")
    if "rollout_step" in g:  # a DAgger aggregate's relabelled states (spartn.eval.dagger)
        steps = _check_array(path, name, "rollout_step", g["rollout_step"], (n,), "iu")
        if n and steps.min() < 0:
            raise DatasetError(path, name, "rollout_step", "negative step index")
    scan_views = 0
    if "scan" in g:  # the pre-demo scan (paper §5.1): views with poses, no actions
        scan = g["scan"]
        if not isinstance(scan, h5py.Group):
            raise DatasetError(path, name, "scan", "must be a group (images, eef_pos, eef_quat)")
        images = _dataset(path, scan, "images", name, "scan/images")
        scan_views = len(_check_array(path, name, "scan/images", images, (None, H, W, 3), "u"))
        _check_array(path, name, "scan/eef_pos", _dataset(path, scan, "eef_pos", name, "scan/eef_pos"),
                     (scan_views, 3), "f")
        q = _check_array(path, name, "scan/eef_quat", _dataset(path, scan, "eef_quat", name, "scan/eef_quat"),
                         (scan_views, 4), "f")
        _check_unit_quats(path, name, "scan/eef_quat", q, "view")
    return {
        "scan_views": scan_views,
        "steps": n,
        "height": H,
        "width": W,
        "success": bool(g.attrs["success"]) if "success" in g.attrs else None,
        "object": g.attrs.get("object"),
        "augmented": "source_step" in g,
    }


#: What ``validate(path, kind=...)`` accepts: original demonstrations or an augmented set (DESIGN §3).
KINDS = ("demonstrations", "augmented")


def validate(path, kind: str | None = None) -> dict:
    """Check every rule of DESIGN §3 on ``path``; with ``kind``, also that the file is that kind of set.

    An augmented set is one whose demos all carry ``source_step`` and ``perturbation``; demonstrations carry
    neither, and a file that mixes both is broken. ``kind="augmented"`` refuses demonstrations (e.g. a
    dataset passed as ``train --aug``) and ``kind="demonstrations"`` refuses an augmented set (e.g. one passed
    to ``augment`` or ``fit-nerf``), each as one line naming the file.

    Returns:
        ``{"path", "demos", "steps", "height", "width", "success_rate" (None if unknown), "objects",
        "augmented", "scan_views" (pre-demo scan views over all demos), "attrs"}``.
    Raises:
        DatasetError: the first broken rule, as ``FILE: demo_i: field: reason``.
    """
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind {kind!r}: expected one of {', '.join(KINDS)}")
    path = Path(path)
    if not path.exists():
        raise DatasetError(path, None, None, "no such file")
    if not h5py.is_hdf5(path):
        raise DatasetError(path, None, None, "not an HDF5 file")
    try:
        f = h5py.File(path, "r")
    except OSError as err:
        raise DatasetError(path, None, None, f"cannot be opened as HDF5 (truncated or corrupt: {err})") from None
    try:
        summary = _validate_file(path, f)
    except (OSError, KeyError, RuntimeError) as err:  # h5py raises these on truncated chunks
        raise DatasetError(path, None, None, f"unreadable HDF5 content ({type(err).__name__}: {err})") from None
    finally:
        f.close()
    if kind == "augmented" and not summary["augmented"]:
        raise DatasetError(path, None, None, "not an augmented set: its demos have no source_step/perturbation "
                                             "(original demonstrations; make an augmented set with spartn augment)")
    if kind == "demonstrations" and summary["augmented"]:
        raise DatasetError(path, None, None, "an augmented set (its demos have source_step/perturbation), "
                                             "not original demonstrations")
    return summary


def _validate_file(path: Path, f: h5py.File) -> dict:
    if "data" not in f or not isinstance(f["data"], h5py.Group):
        raise DatasetError(path, None, "data", "missing group")
    data = f["data"]
    if "action_scale" not in data.attrs:
        raise DatasetError(path, None, "data/attrs/action_scale", "missing")
    scale = np.asarray(data.attrs["action_scale"])
    if scale.shape != (7,) or scale.dtype.kind not in "fi" or not np.all(scale > 0):
        raise DatasetError(
            path, None, "data/attrs/action_scale", f"must be 7 positive numbers, got shape {scale.shape}"
        )
    try:
        json.loads(data.attrs.get("env_args", "{}"))
    except (json.JSONDecodeError, TypeError) as err:
        raise DatasetError(path, None, "data/attrs/env_args", f"bad JSON ({err})") from None
    if GRIPPER_MASK_PATH not in f:
        raise DatasetError(path, None, GRIPPER_MASK_PATH, "missing")
    mask = f[GRIPPER_MASK_PATH]
    if mask.ndim != 2 or mask.dtype.kind not in "bu":
        raise DatasetError(
            path, None, GRIPPER_MASK_PATH, f"must be an (H, W) bool array, got {mask.shape} {mask.dtype}"
        )
    names = list(data.keys())
    bad_names = [n for n in names if not n.startswith("demo_") or not n[5:].isdigit()]
    if bad_names:
        raise DatasetError(path, bad_names[0], None, "group name is not demo_<i>")
    if not names:
        raise DatasetError(path, None, "data", "no demos")
    names.sort(key=demo_index)
    summaries = [_validate_demo(path, n, data[n], mask.shape) for n in names]
    augmented = [s["augmented"] for s in summaries]
    if any(augmented) and not all(augmented):
        odd = names[augmented.index(not augmented[0])]
        raise DatasetError(path, odd, None, f"{'has' if not augmented[0] else 'lacks'} source_step/perturbation "
                                            f"unlike {names[0]}: a file is either demonstrations or an augmented set")
    for split in ("train", "valid"):
        key = f"mask/{split}"
        if key in f:
            listed = [x.decode() if isinstance(x, bytes) else str(x) for x in f[key][()]]
            unknown = [x for x in listed if x not in data]
            if unknown:
                raise DatasetError(path, unknown[0], key, "listed in the filter key but not in /data")
    total = sum(s["steps"] for s in summaries)
    if "total" in data.attrs and int(data.attrs["total"]) != total:
        raise DatasetError(path, None, "data/attrs/total", f"{int(data.attrs['total'])} != {total} samples in demos")
    flags = [s["success"] for s in summaries if s["success"] is not None]
    objects = sorted({str(s["object"]) for s in summaries if s["object"] is not None})
    return {
        "path": str(path),
        "demos": len(names),
        "steps": total,
        "height": summaries[0]["height"],
        "width": summaries[0]["width"],
        "success_rate": (sum(flags) / len(flags)) if flags else None,
        "objects": objects,
        "augmented": augmented[0],
        "scan_views": sum(s["scan_views"] for s in summaries),
        "attrs": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in data.attrs.items()},
    }
