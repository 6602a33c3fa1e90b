"""Fields of demonstrations: Algorithm 1 lines 3–4 (for each τ ∈ D, train ``F_Θ^τ`` on its static window).

:func:`fit_demo` fits one :class:`spartn.data.Demo`; :func:`fit_many` farms a dataset's demos out through
:func:`spartn.distributed.map_jobs` (process pool or Ray) and caches ``out_dir/demo_<i>.field``: a file whose
stored input hash matches the demo's inputs and the config is skipped, so a killed run resumes.

A field file already on disk is reused only when :func:`field_match` finds it is *this* demo's field: the hash
of the training views it records (its steps' images and poses, K, gripper mask, its config) recomputed from the
demo at hand equals the stored one. A field of another scene is refused (:class:`StaleArtefactError`) unless
the caller asks to refit, and then the refit is saved over it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spartn.data import CameraInfo, Demo, StaleArtefactError
from spartn.nerf.field import Field, FieldConfig, read_field_header
from spartn.nerf.train import device_kind, fit, input_hash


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


def scan_training_views(demo: Demo, camera: CameraInfo, scan: bool = True, poses=None, scan_poses=None):
    """(images (S, H, W, 3), T_nerf_cam (S, 4, 4), scan view indices (S,)) of a demo's pre-demo scan (§5.1) that a
    field trains on: none without ``scan``, without a scan group, or when ``poses`` overrides the step poses but
    ``scan_poses`` gives none for the scan (its world poses are not in that frame). ``scan_poses`` (S, 4, 4): the
    scan views' ``T_nerf_cam`` (e.g. COLMAP's), NaN rows (unregistered views) left out."""
    h, w = camera.height, camera.width
    none = np.zeros((0, h, w, 3), np.uint8), np.zeros((0, 4, 4)), np.zeros(0, int)
    if not scan or demo.scan is None or not len(demo.scan["images"]):
        return none
    if scan_poses is not None:
        T = np.asarray(scan_poses, dtype=np.float64)
    elif poses is None:
        T = np.asarray(demo.scan["T_world_ee"], dtype=np.float64) @ camera.T_ee_cam
    else:
        return none
    keep = np.flatnonzero(np.isfinite(T).all(axis=(1, 2)))
    return np.asarray(demo.scan["images"])[keep], T[keep], keep


def demo_training_views(demo: Demo, camera: CameraInfo, config: FieldConfig, steps=None, poses=None,
                        scan: bool = True, scan_poses=None):
    """The training inputs of a demo's field: (images (n, H, W, 3), T_nerf_cam (n, 4, 4), train steps,
    held-out steps, scan views). ``steps`` defaults to ``demo.static_window()`` (paper §3.3); ``poses`` (N, 4, 4)
    overrides ``T_world_cam`` for every step of the demo (e.g. COLMAP poses in the field frame). The demo's scan
    views (:func:`scan_training_views`; ``scan=False`` leaves them out) come first, and are never held out."""
    window = demo.static_window() if steps is None else np.asarray(steps, dtype=int)
    if len(window) < 2:
        window = np.arange(len(demo))  # the gripper closes at once: the whole demo is all we have
    train, held = split_window(window, config.holdout_every)
    T_all = demo.T_world_cam(camera) if poses is None else np.asarray(poses, dtype=np.float64)
    s_img, s_T, s_idx = scan_training_views(demo, camera, scan, poses, scan_poses)
    return (np.concatenate([s_img, demo.images[train]]), np.concatenate([s_T, T_all[train]]), train, held,
            s_idx)


def fit_demo(demo: Demo, camera: CameraInfo, gripper_mask, config: FieldConfig | None = None, steps=None,
             poses=None, device=None, quiet: bool = True, scan: bool = True, scan_poses=None) -> Field:
    """Fit the field of one demonstration (Alg. 1 line 4) on its static window, gripper pixels masked.

    Args:
        demo: a :class:`spartn.data.Demo` with images. camera: its :class:`CameraInfo`.
        gripper_mask: (H, W) bool, 1 = gripper (excluded from training).
        steps: step indices to train on (default ``demo.static_window()``).
        poses: optional (N, 4, 4) ``T_nerf_cam`` per step (default ``T_world_ee @ T_ee_cam``).
        scan: also train on the demo's pre-demo scan views, when it has them (paper §5.1).
        scan_poses: with ``poses``, the scan views' (S, 4, 4) ``T_nerf_cam`` (NaN rows: left out).
    Returns:
        the :class:`Field`; ``field.info`` records ``train_steps``, ``heldout_steps`` and ``scan_views`` (the scan
        view indices it trained on).
    """
    config = config or FieldConfig()
    images, T_nerf_cam, train, held, scan_idx = demo_training_views(demo, camera, config, steps, poses, scan,
                                                                    scan_poses)
    field = fit(images, T_nerf_cam, camera.K, gripper_mask, config, device=device, quiet=quiet,
                progress_desc=demo.name, box_frusta=np.arange(len(images)) >= len(scan_idx))
    field.info.update({"demo": demo.name, "train_steps": train.tolist(), "heldout_steps": held.tolist(),
                       "scan_views": scan_idx.tolist()})
    return field


def field_path(out_dir, name: str) -> Path:
    return Path(out_dir) / f"{name}.field"


def _config_key(config: dict) -> dict:
    return {k: v for k, v in config.items() if k != "max_seconds"}  # as input_hash: a time budget is no input


def field_match(header: dict, demo: Demo, camera: CameraInfo, gripper_mask, config: FieldConfig | None = None,
                steps=None, poses=None, source=None, device=None, scan: bool | None = None,
                scan_poses=None) -> tuple[str, str]:
    """Is the stored field with this :func:`read_field_header` the field of ``demo``?

    The training views the field records (its ``train_steps``, else the static window its own config picks) are
    rebuilt from ``demo`` and hashed with :func:`spartn.nerf.train.input_hash` under the field's own config.

    Args:
        header: ``{"config", "input_hash", "info"}`` of the field file.
        demo, camera, gripper_mask: the inputs at hand. poses: optional (N, 4, 4) ``T_nerf_cam`` per step.
        config, steps: what the caller would fit with (None: accept whatever the field was fitted with).
        source: the dataset's name, for the detail.
        device: where the caller would fit ("auto": CUDA if this process sees one, else the CPU; None: accept the
            device the field was fitted on). Only its kind counts (:func:`spartn.nerf.train.device_kind`); a field
            fitted on another kind is ``"settings"``.
        scan: whether the caller would train on the demo's scan views (None: accept what the field did). The scan
            views the field records (``info["scan_views"]``; none before scans existed) are part of its hash.
        scan_poses: the scan views' ``T_nerf_cam`` when ``poses`` is given (:func:`fit_demo`).
    Returns:
        ``(status, detail)``: ``"same"``; ``"settings"`` (this demo's field, fitted with another config or
        other steps than asked; detail names them); ``"other"`` (fitted on other inputs — another scene, other
        images, poses, camera or mask; detail says what differs).
    """
    own = FieldConfig.from_dict(header["config"])
    train = header["info"].get("train_steps")
    if train is None:
        train = demo_training_views(demo, camera, own)[2].tolist()
    fitted_on = header["info"].get("demo")
    which = f"{fitted_on}" + (f" of {header['info']['dataset']}" if header["info"].get("dataset") else "")
    here = demo.name + (f" of {Path(source).name}" if source else "")
    if len(train) == 0 or max(train) >= len(demo):
        return "other", (f"it was fitted on {len(train)} views of {which or 'another demo'} up to step "
                         f"{max(train, default=-1)}, but {here} has {len(demo)} steps")
    T_all = demo.T_world_cam(camera) if poses is None else np.asarray(poses, dtype=np.float64)
    fitted_kind = device_kind(header["info"].get("device", "cpu"))  # fields from before devices were keyed: cpu
    s_img, s_T, s_idx = scan_training_views(demo, camera, True, poses, scan_poses)
    used = list(header["info"].get("scan_views") or [])
    if not set(used) <= set(s_idx.tolist()):
        return "other", (f"it was fitted on scan views {used} of {which or 'another demo'}, but {here} has "
                         f"{len(s_idx)}")
    pick = np.searchsorted(s_idx, used).astype(int)
    digest = input_hash(np.concatenate([s_img[pick], demo.images[train]]), np.concatenate([s_T[pick], T_all[train]]),
                        camera.K, gripper_mask, own, fitted_kind)
    if digest != header["input_hash"]:
        return "other", (f"its {len(train)} training views" + (f" of {which}" if which else "") + " hash "
                         f"{header['input_hash'][:12]}, the same steps of {here} hash {digest[:12]}")
    if device is not None and (asked_kind := device_kind(device)) != fitted_kind:
        return "settings", f"fitted on {fitted_kind} (asked {asked_kind})"
    if config is not None:
        want, have = _config_key(config.to_dict()), _config_key(header["config"])
        changed = sorted(k for k in want.keys() | have.keys() if want.get(k) != have.get(k))
        if changed:
            return "settings", "fitted with other settings: " + ", ".join(
                f"{k} {have.get(k)!r} (asked {want.get(k)!r})" for k in changed)
        asked = demo_training_views(demo, camera, config, steps, poses)[2].tolist()
        if asked != list(train):
            return "settings", f"fitted on steps {list(train)}, asked {asked}"
    if scan is not None and (asked_scan := (s_idx.tolist() if scan else [])) != used:
        return "settings", f"fitted on scan views {used}, asked {asked_scan}"
    return "same", ""


def stale_field_error(path, detail: str) -> StaleArtefactError:
    return StaleArtefactError(f"field {path} was fitted on other inputs ({detail})")


def check_fields(dataset_path, names, out_dir, config: FieldConfig | None = None, steps=None,
                 refit: bool = False, device=None, scan: bool | None = None) -> dict[str, str]:
    """What a fit or an augmentation will do with each demo's cached field in ``out_dir``, decided *before*
    any work starts: ``{"demo_<i>": "reuse" | "fit" | "refit"}``.

    ``"fit"``: no (readable) field file yet. ``"refit"``: the field is the demo's but was fitted with other
    settings than ``config``/``steps``/``scan`` (always redone), or it was fitted on other inputs and ``refit`` is True.
    Raises:
        StaleArtefactError: a field fitted on other inputs (another scene or dataset) and ``refit`` is False.
    """
    from spartn.data import load_demos, read_meta

    meta = read_meta(dataset_path)
    plan = {}
    for name in names:
        path = field_path(out_dir, name)
        header = read_field_header(path) if path.exists() else None
        if header is None:
            if path.exists() and not refit:  # never overwrite a file we cannot read without being asked
                raise StaleArtefactError(f"field {path} exists but is not a readable spartn field (corrupt or "
                                         "partly written)")
            plan[name] = "refit" if path.exists() else "fit"
            continue
        (demo,), _ = load_demos(dataset_path, [name], check=False)
        status, detail = field_match(header, demo, meta.camera, meta.gripper_mask, config, steps,
                                     source=dataset_path, device=device, scan=scan)
        if status == "other" and not refit:
            raise stale_field_error(path, detail)
        plan[name] = "reuse" if status == "same" else "refit"
    return plan


class FieldPaths(dict):
    """``{"demo_<i>": path}`` from :func:`fit_many`, with ``actions``: ``{"demo_<i>": "fitted" | "reused" |
    "refitted"}``."""

    actions: dict[str, str]


def _fit_job(job: dict) -> tuple[str, str]:
    """One demo's field (a :func:`spartn.distributed.map_jobs` job): load, check the cache, fit, save.
    Returns (path, "reused" | "fitted" | "refitted")."""
    import torch

    from spartn.data import load_demos
    from spartn.distributed import usable_threads

    torch.set_num_threads(usable_threads(job["threads"]))
    demos, meta = load_demos(job["dataset"], [job["name"]], check=False)
    demo = demos[0]
    config = FieldConfig.from_dict(job["config"])
    out = Path(job["out"])
    header = read_field_header(out) if out.exists() else None
    if header is not None:
        status, detail = field_match(header, demo, meta.camera, meta.gripper_mask, config, job["steps"],
                                     source=job["dataset"], device=job["device"] or "auto", scan=job["scan"])
        if status == "same":
            return str(out), "reused"
        if status == "other" and not job.get("refit"):
            raise stale_field_error(out, detail)
    field = fit_demo(demo, meta.camera, meta.gripper_mask, config, steps=job["steps"], device=job["device"],
                     quiet=job["quiet"], scan=job["scan"])
    field.info["dataset"] = Path(job["dataset"]).name
    field.save(out)
    return str(out), "fitted" if header is None else "refitted"


def fit_many(dataset_path, demos: list[int] | None, out_dir, config: FieldConfig | None = None, workers: int = 1,
             ray_address: str | None = None, quiet: bool = False, device=None, steps=None,
             threads: int | None = None, refit: bool = False, resources=None, scan: bool = True) -> FieldPaths:
    """Fit (or reuse) a field per demo of a DESIGN §3 file (Alg. 1 lines 3–4), farmed out by ``map_jobs``.

    Args:
        dataset_path: the demonstrations. demos: demo indices (None = all).
        out_dir: gets ``demo_<i>.field``; an existing file with a matching input hash is kept (resume).
        config: :class:`FieldConfig`. workers: processes (or Ray concurrency).
        ray_address: None (local pool), ``"local"`` or a Ray cluster address.
        device: ``cpu``, ``cuda``, ``cuda:1`` … (None: CUDA where the job sees one). Plain ``cuda`` on a local
            pool is dealt round-robin over the visible GPUs (:func:`spartn.distributed.spread_devices`).
        steps: explicit step indices for every demo instead of each static window.
        threads: torch threads per fit (default :func:`spartn.distributed.task_threads`: ``cpu_count // workers``
            on a pool, the task's CPUs on Ray; 1 is faster on a busy machine). A fit depends on its thread count.
        resources: each Ray task's request (:class:`spartn.distributed.Resources`).
        refit: replace fields in ``out_dir`` that were fitted on other inputs (default: refuse them, see
            :func:`check_fields`; fields fitted with other settings are always refitted).
        scan: train on each demo's pre-demo scan views too, where it has them (paper §5.1; False: left out).
    Returns:
        ``{"demo_<i>": path}`` in demo order (a :class:`FieldPaths`; ``.actions`` says what was done).
    Raises:
        StaleArtefactError: before any fit, when ``out_dir`` holds a field of other inputs and not ``refit``.
    """
    from spartn.data import demo_key, demo_names, validate
    from spartn.distributed import check_shared_folder, map_jobs, spread_devices, task_threads

    validate(dataset_path, kind="demonstrations")
    config = config or FieldConfig()
    names = demo_names(dataset_path)
    if demos is not None:
        missing = [i for i in demos if demo_key(i) not in set(names)]
        if missing:
            from spartn.data import DatasetError

            raise DatasetError(dataset_path, demo_key(missing[0]), None, "no such demo in the file")
        names = [demo_key(i) for i in demos]
    out_dir = Path(out_dir)
    check_shared_folder(out_dir, ray_address)  # the tasks read the demos and write the fields there
    step_list = None if steps is None else list(map(int, steps))
    # Refuse before fitting any. (A field fitted on another device kind than asked is refitted, like one fitted
    # with other settings: CPU and CUDA fields differ in their last bits.)
    check_fields(dataset_path, names, out_dir, config, step_list, refit=refit, device=device or "auto", scan=scan)
    out_dir.mkdir(parents=True, exist_ok=True)
    threads = threads or task_threads(workers, ray_address, resources)
    devices = spread_devices(device, len(names), ray_address)
    jobs = [{"dataset": str(dataset_path), "name": n, "out": str(field_path(out_dir, n)), "config": config.to_dict(),
             "threads": threads, "device": dev, "steps": step_list, "refit": refit, "scan": bool(scan),
             "quiet": quiet or workers > 1 or ray_address is not None} for n, dev in zip(names, devices, strict=True)]
    done = map_jobs(_fit_job, jobs, workers=workers, ray_address=ray_address, desc="fitting fields", quiet=quiet,
                    resources=resources, device=device)
    out = FieldPaths({n: Path(p) for n, (p, _) in zip(names, done, strict=True)})
    out.actions = {n: action for n, (_, action) in zip(names, done, strict=True)}
    return out
