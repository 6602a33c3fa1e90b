"""Fields of demonstrations: Algorithm 1 lines 3–4 (for each τ ∈ D, train ``F_Θ^τ`` on its static window).

:func:`fit_demo` fits one :class:`spartn.data.Demo`; :func:`fit_many` farms a dataset's demos out through
:func:`spartn.distributed.map_jobs` (process pool or Ray) and caches ``out_dir/demo_<i>.field``: a file whose
stored input hash matches the demo's inputs and the config is skipped, so a killed run resumes.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from spartn.data import CameraInfo, Demo
from spartn.nerf.field import Field, FieldConfig, read_input_hash
from spartn.nerf.train import fit, input_hash


def split_window(window: np.ndarray, holdout_every: int) -> tuple[np.ndarray, np.ndarray]:
    """(train steps, held-out steps) of a static window: every ``holdout_every``-th step from the third
    (never the first/last, so held-out views lie *between* training views) is held out; 0 holds none out.

    >>> [a.tolist() for a in split_window(np.arange(10), 4)]
    [[0, 1, 3, 4, 5, 7, 8, 9], [2, 6]]
    """
    window = np.asarray(window)
    if holdout_every <= 0 or len(window) < 4:
        return window, window[:0]
    pos = np.arange(len(window))
    held = (pos % holdout_every == 2 % holdout_every) & (pos > 0) & (pos < len(window) - 1)
    return window[~held], window[held]


def demo_training_views(demo: Demo, camera: CameraInfo, config: FieldConfig, steps=None, poses=None):
    """The training inputs of a demo's field: (images (n, H, W, 3), T_nerf_cam (n, 4, 4), train steps,
    held-out steps). ``steps`` defaults to ``demo.static_window()`` (paper §3.3); ``poses`` (N, 4, 4)
    overrides ``T_world_cam`` for every step of the demo (e.g. COLMAP poses in the field frame)."""
    window = demo.static_window() if steps is None else np.asarray(steps, dtype=int)
    if len(window) < 2:
        window = np.arange(len(demo))  # the gripper closes at once: the whole demo is all we have
    train, held = split_window(window, config.holdout_every)
    T_all = demo.T_world_cam(camera) if poses is None else np.asarray(poses, dtype=np.float64)
    return demo.images[train], T_all[train], train, held


def fit_demo(demo: Demo, camera: CameraInfo, gripper_mask, config: FieldConfig | None = None, steps=None,
             poses=None, device=None, quiet: bool = True) -> Field:
    """Fit the field of one demonstration (Alg. 1 line 4) on its static window, gripper pixels masked.

    Args:
        demo: a :class:`spartn.data.Demo` with images. camera: its :class:`CameraInfo`.
        gripper_mask: (H, W) bool, 1 = gripper (excluded from training).
        steps: step indices to train on (default ``demo.static_window()``).
        poses: optional (N, 4, 4) ``T_nerf_cam`` per step (default ``T_world_ee @ T_ee_cam``).
    Returns:
        the :class:`Field`; ``field.info`` records ``train_steps`` and ``heldout_steps``.
    """
    config = config or FieldConfig()
    images, T_nerf_cam, train, held = demo_training_views(demo, camera, config, steps, poses)
    field = fit(images, T_nerf_cam, camera.K, gripper_mask, config, device=device, quiet=quiet,
                progress_desc=demo.name)
    field.info.update({"demo": demo.name, "train_steps": train.tolist(), "heldout_steps": held.tolist()})
    return field


def field_path(out_dir, name: str) -> Path:
    return Path(out_dir) / f"{name}.field"


def _fit_job(job: dict) -> str:
    """One demo's field (a :func:`spartn.distributed.map_jobs` job): load, check the cache, fit, save."""
    import torch

    from spartn.data import load_demos

    torch.set_num_threads(job["threads"])
    demos, meta = load_demos(job["dataset"], [job["name"]], check=False)
    demo = demos[0]
    config = FieldConfig.from_dict(job["config"])
    images, T_nerf_cam, _, _ = demo_training_views(demo, meta.camera, config, job["steps"])
    out = Path(job["out"])
    digest = input_hash(images, T_nerf_cam, meta.camera.K, meta.gripper_mask, config)
    if out.exists() and read_input_hash(out) == digest:
        return str(out)
    field = fit_demo(demo, meta.camera, meta.gripper_mask, config, steps=job["steps"], device=job["device"],
                     quiet=job["quiet"])
    field.save(out)
    return str(out)


def fit_many(dataset_path, demos: list[int] | None, out_dir, config: FieldConfig | None = None, workers: int = 1,
             ray_address: str | None = None, quiet: bool = False, device=None, steps=None,
             threads: int | None = None) -> dict[str, Path]:
    """Fit (or reuse) a field per demo of a DESIGN §3 file (Alg. 1 lines 3–4), farmed out by ``map_jobs``.

    Args:
        dataset_path: the demonstrations. demos: demo indices (None = all).
        out_dir: gets ``demo_<i>.field``; an existing file with a matching input hash is kept (resume).
        config: :class:`FieldConfig`. workers: processes (or Ray concurrency); each fit uses
            ``cpu_count // workers`` torch threads, so results do not depend on the backend.
        ray_address: None (local pool), ``"local"`` or a Ray cluster address.
        steps: explicit step indices for every demo instead of each static window.
        threads: torch threads per fit (default ``cpu_count // workers``; 1 is faster on a busy machine).
    Returns:
        ``{"demo_<i>": path}`` in demo order.
    """
    from spartn.data import demo_key, demo_names, validate
    from spartn.distributed import map_jobs

    validate(dataset_path)
    config = config or FieldConfig()
    names = demo_names(dataset_path)
    if demos is not None:
        missing = [i for i in demos if demo_key(i) not in set(names)]
        if missing:
            from spartn.data import DatasetError

            raise DatasetError(dataset_path, demo_key(missing[0]), None, "no such demo in the file")
        names = [demo_key(i) for i in demos]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    threads = threads or max(1, (os.cpu_count() or 1) // max(1, workers))
    dev = None if device is None else str(device)
    jobs = [{"dataset": str(dataset_path), "name": n, "out": str(field_path(out_dir, n)), "config": config.to_dict(),
             "threads": threads, "device": dev, "steps": None if steps is None else list(map(int, steps)),
             "quiet": quiet or workers > 1 or ray_address is not None} for n in names]
    paths = map_jobs(_fit_job, jobs, workers=workers, ray_address=ray_address, desc="fitting fields", quiet=quiet)
    return {n: Path(p) for n, p in zip(names, paths, strict=True)}
