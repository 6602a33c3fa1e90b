"""Fidelity audit and benchmark of demo fields (Algorithm 1 line 17: how good is ``Ĩ_k``?).

Two numbers per field, gripper region excluded (mask M):
  (a) *held-out*: frames of the static window the field was not trained on (``FieldConfig.holdout_every``),
      against the recorded images;
  (b) *perturbed*: SPARTN perturbations ε (Eq. 7: Euler angles ~ U(±α), translation ~ U(±β), α = 0.2 rad,
      β = 3 mm in sim) of the training poses, ``T_world_camtilde = T_world_ee @ ε @ T_ee_cam``, against the
      simulator's oracle render of the same static scene at the same pose (robot hidden).
Fields whose perturbed (else held-out) PSNR is below a floor are flagged so augmentation can skip or warn.

A perturbed view also shows surfaces that no training view saw (rotated in past the image border, or hidden by
the gripper in every training view). No field can know them, so the audit splits the score: with the oracle's
depth, :func:`observed_pixels` finds the pixels whose surface point some training view saw, unmasked and
unoccluded, and ``psnr_perturbed_observed`` scores only those (``unobserved_fraction`` is the rest).
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from spartn.geometry import invert, sample_noise
from spartn.nerf.demo import field_path, fit_demo
from spartn.nerf.field import Field, FieldConfig
from spartn.nerf.metrics import psnr, ssim
from spartn.nerf.rays import pixel_directions
from spartn.nerf.render import render

PSNR_FLOOR = 25.0


def perturbed_cameras(demo, camera, steps, rng: np.random.Generator, per_step: int, alpha: float,
                      beta: float) -> np.ndarray:
    """(len(steps) · per_step, 4, 4) perturbed camera poses ``T_world_ee @ ε @ T_ee_cam`` (DESIGN §2)."""
    steps = np.repeat(np.asarray(steps, int), per_step)
    eps = sample_noise(rng, len(steps), alpha, beta)
    return demo.T_world_ee[steps] @ eps @ camera.T_ee_cam


def oracle_renderer(demo, camera):
    """A function T_world_cam (B, 4, 4) → (rgb (B, H, W, 3), depth (B, H, W)) rendering the demo's static
    scene with the robot hidden, or None when
    ``spartn.sim`` or the demo's ``scene`` attribute is unavailable. Returns (render_fn, close_fn)."""
    scene_attrs = demo.attrs.get("scene")
    if not scene_attrs:
        return None, lambda: None
    try:
        from spartn.sim.scene import GraspScene, SceneConfig
    except ImportError:
        return None, lambda: None
    attrs = json.loads(scene_attrs) if isinstance(scene_attrs, str) else scene_attrs
    cfg = SceneConfig.from_dict(attrs.get("config"))
    cfg = SceneConfig.from_dict({**cfg.to_dict(), "height": camera.height, "width": camera.width})
    scene = GraspScene.from_scene_attrs(attrs, cfg)
    return scene.render_wrist, scene.close


def observed_pixels(T_world_target, depth_target, T_world_src, depth_src, K, mask=None,
                    rel_tol: float = 0.02, abs_tol: float = 0.005) -> np.ndarray:
    """(B, H, W) bool: target pixels whose surface point some source view saw.

    Each target pixel is back-projected at its true depth (``depth_target``, camera z-depth, e.g. the
    simulator's depth buffer) and projected into every source view; it counts as observed if it lands inside
    a source image, outside ``mask`` (H, W) there (the gripper, never trained on), and the source's true depth
    at that pixel agrees with the point's (within ``rel_tol`` · z + ``abs_tol``: not occluded there).

    Args:
        T_world_target: (B, 4, 4) target camera poses; depth_target: (B, H, W).
        T_world_src: (J, 4, 4) source (training) camera poses; depth_src: (J, H, W).
        K: (3, 3) intrinsics shared by all views.
    """
    T_t = np.asarray(T_world_target, dtype=np.float64).reshape(-1, 4, 4)
    T_s = np.asarray(T_world_src, dtype=np.float64).reshape(-1, 4, 4)
    depth_target = np.asarray(depth_target, dtype=np.float64).reshape(len(T_t), *np.shape(depth_target)[-2:])
    depth_src = np.asarray(depth_src, dtype=np.float64).reshape(len(T_s), *np.shape(depth_src)[-2:])
    H, W = depth_target.shape[1:]
    K = np.asarray(K, dtype=np.float64)
    blocked = np.zeros((H, W), bool) if mask is None else np.asarray(mask, bool)
    x_cam = pixel_directions(K, H, W)[None] * depth_target[..., None]  # (B, H, W, 3)
    x_world = np.einsum("bij,bhwj->bhwi", T_t[:, :3, :3], x_cam) + T_t[:, None, None, :3, 3]
    seen = np.zeros((len(T_t), H, W), bool)
    for T_src_world, d_src in zip(invert(T_s), depth_src, strict=True):  # the ~10-20 training views
        p = x_world @ T_src_world[:3, :3].T + T_src_world[:3, 3]
        z = p[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = K[0, 0] * p[..., 0] / z + K[0, 2]
            v = K[1, 1] * p[..., 1] / z + K[1, 2]
        inside = (z > 1e-6) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        ui = np.clip(np.nan_to_num(u), 0, W - 1).astype(int)
        vi = np.clip(np.nan_to_num(v), 0, H - 1).astype(int)
        seen |= inside & ~blocked[vi, ui] & (np.abs(d_src[vi, ui] - z) <= rel_tol * z + abs_tol)
    return seen


def _oracle_far(demo) -> float:
    """The simulator camera's far plane (metres) the demo was rendered with (10 m now; 2 m before, and for a
    scene config that does not say)."""
    attrs = demo.attrs.get("scene")
    attrs = json.loads(attrs) if isinstance(attrs, str) else (attrs or {})
    return float((attrs.get("config") or {}).get("far", 2.0))


def audit_field(field: Field, demo, camera, gripper_mask, alpha: float = 0.2, beta: float = 0.003,
                per_step: int = 2, seed: int = 0, oracle=None, baked=None) -> dict:
    """PSNR/SSIM of one field on its held-out frames and at SPARTN perturbations (oracle permitting).

    With ``baked`` (:func:`spartn.nerf.splat.bake`), the perturbed views are also rendered by the point
    renderer the augmentation uses (``psnr_perturbed_splat``, ``ssim_perturbed_splat``, ``splat_hole_fraction``).
    """
    H, W = camera.height, camera.width
    out: dict = {"demo": demo.name}
    held = field.info.get("heldout_steps", [])
    if held:
        r, _ = render(field, demo.T_world_cam(camera)[held], camera.K, H, W)
        out["psnr_heldout"] = psnr(r, demo.images[held], gripper_mask)
        out["ssim_heldout"] = ssim(r, demo.images[held], gripper_mask)
    if oracle is not None:
        train = field.info.get("train_steps") or demo.static_window().tolist()
        rng = np.random.default_rng(np.random.SeedSequence([seed, int(demo.name.rsplit("_", 1)[1])]))
        T = perturbed_cameras(demo, camera, train, rng, per_step, alpha, beta)
        r, _ = render(field, T, camera.K, H, W)
        o, o_depth = oracle(T)
        out["psnr_perturbed"] = psnr(r, o, gripper_mask)
        out["ssim_perturbed"] = ssim(r, o, gripper_mask)
        M = np.asarray(gripper_mask, bool)
        T_train = demo.T_world_cam(camera)[train]
        seen = observed_pixels(T, o_depth, T_train, oracle(T_train)[1], camera.K, M)
        unseen = M[None] | ~seen
        out["psnr_perturbed_observed"] = psnr(r, o, unseen) if not unseen.all() else None
        out["unobserved_fraction"] = float(np.mean(~seen[:, ~M]))
        # Pixels at the far plane: past the floor, or (datasets collected with the old 2 m far plane) floor
        # clipped by camera z-depth, which changes when the camera rotates, so that floor every training view
        # clipped (white) can appear in a perturbed view. Also reported without them.
        clipped = o_depth >= 0.9 * _oracle_far(demo)
        far_px = M[None] | clipped
        out["psnr_perturbed_near"] = psnr(r, o, far_px)
        out["far_pixel_fraction"] = float(np.mean(clipped))
        if baked is not None:
            from spartn.nerf.splat import render_splat

            s, holes = render_splat(field, baked, T, camera.K, H, W)
            out["psnr_perturbed_splat"] = psnr(s, o, gripper_mask)
            out["ssim_perturbed_splat"] = ssim(s, o, gripper_mask)
            out["splat_hole_fraction"] = float(holes[:, ~M].mean())
    return out


def _mean(rows, key):
    vals = [r[key] for r in rows if r.get(key) is not None]
    return float(np.mean(vals)) if vals else None


def audit_fields(dataset_path, nerfs_dir, demos: list[int] | None = None, alpha: float = 0.2, beta: float = 0.003,
                 per_step: int = 2, psnr_floor: float = PSNR_FLOOR, seed: int = 0, device=None,
                 write: bool = True) -> dict:
    """Audit every ``nerfs_dir/demo_<i>.field`` of a dataset; writes ``nerfs_dir/audit.json`` (atomic).

    Returns ``{"fields": [per-demo rows], "flagged": [names], "psnr_heldout_mean", "ssim_heldout_mean",
    "psnr_perturbed_mean", "ssim_perturbed_mean", "psnr_floor", "alpha", "beta"}``.
    """
    from spartn.data import demo_key, demo_names, load_demos

    nerfs_dir = Path(nerfs_dir)
    names = demo_names(dataset_path) if demos is None else [demo_key(i) for i in demos]
    names = [n for n in names if field_path(nerfs_dir, n).exists()]
    if not names:
        from spartn.cli import SpartnInputError

        raise SpartnInputError(f"no demo_<i>.field files for {dataset_path} in {nerfs_dir}")
    rows = []
    for name in names:
        demos_, meta = load_demos(dataset_path, [name], check=False)
        demo = demos_[0]
        field = Field.load(field_path(nerfs_dir, name), device=device)
        oracle, close = oracle_renderer(demo, meta.camera)
        try:
            row = audit_field(field, demo, meta.camera, meta.gripper_mask, alpha, beta, per_step, seed, oracle)
        finally:
            close()
        score = row.get("psnr_perturbed", row.get("psnr_heldout"))
        row["flagged"] = bool(score is not None and score < psnr_floor)
        rows.append(row)
    report = {
        "fields": rows,
        "flagged": [r["demo"] for r in rows if r["flagged"]],
        "psnr_heldout_mean": _mean(rows, "psnr_heldout"),
        "ssim_heldout_mean": _mean(rows, "ssim_heldout"),
        "psnr_perturbed_mean": _mean(rows, "psnr_perturbed"),
        "ssim_perturbed_mean": _mean(rows, "ssim_perturbed"),
        "psnr_perturbed_near_mean": _mean(rows, "psnr_perturbed_near"),
        "psnr_perturbed_observed_mean": _mean(rows, "psnr_perturbed_observed"),
        "unobserved_fraction_mean": _mean(rows, "unobserved_fraction"),
        "psnr_floor": psnr_floor,
        "alpha": alpha,
        "beta": beta,
    }
    if write:
        tmp = nerfs_dir / f"audit.json.tmp-{os.getpid()}"
        tmp.write_text(json.dumps(report, indent=2))
        os.replace(tmp, nerfs_dir / "audit.json")
    return report


def bench_nerf(n_demos: int = 10, data=None, config: FieldConfig | None = None, device=None, threads=None,
               seed: int = 0, workdir=None, quiet: bool = True) -> dict:
    """``spartn bench nerf``: fit ``n_demos`` benchmark demos (held-out frames left out), audit them,
    time batched rendering (64 perturbed 96×96 views per field). Demos come from ``data`` or are collected
    with ``spartn.sim.collect``. ``quiet=False`` prints one JSON line per demo to stderr as it finishes.
    """
    import tempfile

    import torch

    from spartn.data import demo_names, load_demos

    if threads is not None:
        torch.set_num_threads(int(threads))
    config = config or FieldConfig(holdout_every=4)
    tmpdir = tempfile.TemporaryDirectory(prefix="spartn-bench-nerf-") if workdir is None else None
    work = Path(workdir or tmpdir.name)
    try:
        if data is None:
            from spartn.sim.collect import collect

            data = collect("train", episodes=n_demos, seed=seed, out=work / "demos.hdf5", quiet=True)
        names = demo_names(data)[:n_demos]
        from spartn.nerf.splat import bake, render_splat

        fit_seconds, steps_done, rows, fps, fps_splat, bake_seconds = [], [], [], [], [], []
        for name in names:
            demos_, meta = load_demos(data, [name], check=False)
            demo, cam = demos_[0], meta.camera
            t0 = time.perf_counter()
            field = fit_demo(demo, cam, meta.gripper_mask, config, device=device, quiet=quiet)
            fit_seconds.append(time.perf_counter() - t0)
            steps_done.append(field.info["steps"])
            field.save(field_path(work, name))
            baked = bake(field, demo.T_world_cam(cam)[field.info["train_steps"]], cam.K, cam.height, cam.width,
                         meta.gripper_mask)
            bake_seconds.append(baked.seconds)
            oracle, close = oracle_renderer(demo, cam)
            try:
                rows.append(audit_field(field, demo, cam, meta.gripper_mask, seed=seed, oracle=oracle, baked=baked))
            finally:
                close()
            if not quiet:
                import sys

                print(json.dumps({**rows[-1], "fit_seconds": fit_seconds[-1]}), file=sys.stderr, flush=True)
            T = perturbed_cameras(demo, cam, demo.static_window(), np.random.default_rng(seed), 4, 0.2, 0.003)
            T = np.resize(T, (64, 4, 4))
            render(field, T[:2], cam.K, cam.height, cam.width)  # warm-up
            t0 = time.perf_counter()
            render(field, T, cam.K, cam.height, cam.width)
            fps.append(len(T) / (time.perf_counter() - t0))
            render_splat(field, baked, T[:2], cam.K, cam.height, cam.width)  # warm-up
            t0 = time.perf_counter()
            render_splat(field, baked, T, cam.K, cam.height, cam.width)
            fps_splat.append(len(T) / (time.perf_counter() - t0))
        dev = str(field.device)
        return {
            "demos": len(names),
            "fit_seconds_median": statistics.median(fit_seconds),
            "fit_seconds": fit_seconds,
            "steps": config.steps,
            "psnr_heldout_mean": _mean(rows, "psnr_heldout"),
            "ssim_heldout_mean": _mean(rows, "ssim_heldout"),
            "psnr_perturbed_mean": _mean(rows, "psnr_perturbed"),
            "ssim_perturbed_mean": _mean(rows, "ssim_perturbed"),
            "psnr_perturbed_near_mean": _mean(rows, "psnr_perturbed_near"),
            "far_pixel_fraction_mean": _mean(rows, "far_pixel_fraction"),
            "psnr_perturbed_observed_mean": _mean(rows, "psnr_perturbed_observed"),
            "unobserved_fraction_mean": _mean(rows, "unobserved_fraction"),
            "psnr_perturbed_splat_mean": _mean(rows, "psnr_perturbed_splat"),
            "ssim_perturbed_splat_mean": _mean(rows, "ssim_perturbed_splat"),
            "splat_hole_fraction_mean": _mean(rows, "splat_hole_fraction"),
            "per_demo": rows,
            # The augmentation's renderer (spartn.nerf.splat; bake time separate), and volume rendering.
            "render_fps": statistics.median(fps_splat),
            "render_fps_volume": statistics.median(fps),
            "bake_seconds_median": statistics.median(bake_seconds),
            "device": dev if dev != "cuda" else f"cuda ({torch.cuda.get_device_name()})",
            "threads": torch.get_num_threads(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "config": config.to_dict(),
        }
    finally:
        if tmpdir is not None:
            tmpdir.cleanup()
