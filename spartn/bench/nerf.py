"""The simulator's oracle audit of demo fields and ``spartn bench nerf`` (Algorithm 1 line 17: how good is ``Ĩ_k``?).

:func:`spartn.nerf.audit.audit_field` scores one field given an oracle; here the oracle is the benchmark's
PyBullet scene (:func:`oracle_renderer`: the demo's static scene, robot hidden, at any camera pose), and
:func:`audit_fields` (``spartn audit-nerf``) and :func:`bench_nerf` (``spartn bench nerf``) run it over a
dataset. Demos without a recorded simulator scene get the held-out scores only.
"""

from __future__ import annotations

import json
import os
import statistics
import time
from pathlib import Path

import numpy as np

from spartn.atomic import write_text
from spartn.errors import SpartnInputError
from spartn.nerf.audit import PSNR_FLOOR, audit_field, perturbed_cameras
from spartn.nerf.demo import field_path, fit_demo
from spartn.nerf.field import Field, FieldConfig
from spartn.nerf.render import render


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


def oracle_far(demo) -> float:
    """The simulator camera's far plane (metres) the demo was rendered with (10 m now; 2 m before, and for a
    scene config that does not say)."""
    attrs = demo.attrs.get("scene")
    attrs = json.loads(attrs) if isinstance(attrs, str) else (attrs or {})
    return float((attrs.get("config") or {}).get("far", 2.0))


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
        raise SpartnInputError(f"no demo_<i>.field files for {dataset_path} in {nerfs_dir}")
    rows = []
    for name in names:
        demos_, meta = load_demos(dataset_path, [name], check=False)
        demo = demos_[0]
        field = Field.load(field_path(nerfs_dir, name), device=device)
        oracle, close = oracle_renderer(demo, meta.camera)
        try:
            row = audit_field(field, demo, meta.camera, meta.gripper_mask, alpha, beta, per_step, seed, oracle,
                              far=oracle_far(demo))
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
        write_text(nerfs_dir / "audit.json", json.dumps(report, indent=2))
    return report


def _audit_means(rows: list[dict]) -> dict:
    return {f"{k}_mean": _mean(rows, k) for k in (
        "psnr_heldout", "ssim_heldout", "psnr_perturbed", "ssim_perturbed", "psnr_perturbed_near", "far_pixel_fraction",
        "psnr_perturbed_observed", "unobserved_fraction", "psnr_perturbed_splat", "ssim_perturbed_splat",
        "splat_hole_fraction", "scan_views")}


def bench_nerf(n_demos: int = 10, data=None, config: FieldConfig | None = None, device=None, threads=None,
               seed: int = 0, workdir=None, quiet: bool = True, scan: int = 0) -> dict:
    """``spartn bench nerf``: fit ``n_demos`` benchmark demos (held-out frames left out), audit them,
    time batched rendering (64 perturbed 96×96 views per field). Demos come from ``data`` or are collected
    with ``spartn.sim.collect`` (``scan`` pre-demo scan views each, paper §5.1). ``quiet=False`` prints one JSON
    line per demo to stderr as it finishes.

    Demos with a scan are fitted twice: with it (the top-level numbers, fit time included) and without it
    (``"without_scan"``: the same audit means and fit times), so the scan's effect is measured on the same demos.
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

            data = collect("train", episodes=n_demos, seed=seed, out=work / "demos.hdf5", quiet=True, scan=scan)
        names = demo_names(data)[:n_demos]
        from spartn.nerf.splat import bake, render_splat

        def audited(field, demo, cam, mask):
            """(the audit row of a fitted field, its point bake)."""
            baked = bake(field, demo.T_world_cam(cam)[field.info["train_steps"]], cam.K, cam.height, cam.width, mask)
            oracle, close = oracle_renderer(demo, cam)
            try:
                return audit_field(field, demo, cam, mask, seed=seed, oracle=oracle, baked=baked,
                                   far=oracle_far(demo)), baked
            finally:
                close()

        fit_seconds, steps_done, rows, fps, fps_splat, bake_seconds = [], [], [], [], [], []
        plain_rows, plain_seconds = [], []
        for name in names:
            demos_, meta = load_demos(data, [name], check=False)
            demo, cam = demos_[0], meta.camera
            t0 = time.perf_counter()
            field = fit_demo(demo, cam, meta.gripper_mask, config, device=device, quiet=quiet)
            fit_seconds.append(time.perf_counter() - t0)
            steps_done.append(field.info["steps"])
            field.save(field_path(work, name))
            row, baked = audited(field, demo, cam, meta.gripper_mask)
            rows.append(row)
            bake_seconds.append(baked.seconds)
            if field.info.get("scan_views"):
                t0 = time.perf_counter()
                plain = fit_demo(demo, cam, meta.gripper_mask, config, device=device, quiet=quiet, scan=False)
                plain_seconds.append(time.perf_counter() - t0)
                plain_rows.append(audited(plain, demo, cam, meta.gripper_mask)[0])
            if not quiet:
                import sys

                line = {**rows[-1], "fit_seconds": fit_seconds[-1]}
                if field.info.get("scan_views"):
                    line["without_scan"] = {**plain_rows[-1], "fit_seconds": plain_seconds[-1]}
                print(json.dumps(line), file=sys.stderr, flush=True)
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
            **_audit_means(rows),
            "per_demo": rows,
            **({"without_scan": {"demos": len(plain_rows), "fit_seconds_median": statistics.median(plain_seconds),
                                 **_audit_means(plain_rows), "per_demo": plain_rows}} if plain_rows else {}),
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
