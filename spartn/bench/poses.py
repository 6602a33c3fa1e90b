"""``spartn bench poses``: the real-robot pose path against simulator ground truth (App. C.2; issue 7 "Done when").

:func:`spartn.poses.report.pose_report` over several demos, plus the field comparison:
NeRFs trained on exact, COLMAP and noisy poses render SPARTN perturbations (Eq. 7, Alg. 1 lines 12–17),
scored by PSNR against the simulator's oracle render of the true perturbed camera.
"""

from __future__ import annotations

import time

import numpy as np

from spartn.geometry import invert, sample_noise
from spartn.poses.align import calibration_poses, corrupt_poses
from spartn.poses.report import pose_report
from spartn.poses.solution import camera_poses


def masked_psnr(a: np.ndarray, b: np.ndarray, keep: np.ndarray | None = None) -> float:
    """PSNR (dB) of uint8 images (…, H, W, 3) over pixels where ``keep`` (H, W) is True."""
    a, b = np.asarray(a, np.float64) / 255.0, np.asarray(b, np.float64) / 255.0
    err = (a - b) ** 2
    if keep is not None:
        err = err[..., np.asarray(keep, bool), :]
    mse = float(np.mean(err))
    return float("inf") if mse == 0 else -10.0 * np.log10(mse)


def _nerf_api():
    try:
        from spartn.nerf import fit, render
    except ImportError:  # the nerf package without its public __init__ yet
        from spartn.nerf.render import render
        from spartn.nerf.train import fit
    from spartn.nerf.field import FieldConfig

    return fit, render, FieldConfig


def _sources(path, demos, n_synthetic: int, n_frames: int, n_scan: int):
    """Yield (demo, camera, gripper_mask, oracle(T_world_cam) -> rgb, close) for each benchmark demo."""
    if path is not None:
        from spartn.data import load_demos
        from spartn.data.hdf5 import demo_names
        from spartn.data.schema import demo_key
        from spartn.sim.scene import GraspScene

        names = demo_names(path) if demos is None else [demo_key(i) for i in demos]
        loaded, meta = load_demos(path, names)
        for demo in loaded:
            scene = GraspScene.from_scene_attrs(demo.attrs["scene"])
            yield demo, meta.camera, meta.gripper_mask, (lambda T, s=scene: s.render_wrist(T)[0]), scene.close
        return
    from spartn.bench.scenes import SyntheticRenderer, render_scene, synthetic_demo

    for i in range(n_synthetic):
        scene = render_scene(n_frames, 96, seed=i, n_scan=n_scan)
        demo, camera = synthetic_demo(scene, name=f"demo_{i}")
        renderer = SyntheticRenderer(96, seed=i)
        yield demo, camera, scene.gripper_mask, renderer.render, renderer.close


def bench_poses(path=None, demos=None, n_synthetic: int = 2, n_frames: int = 14, n_scan: int = 0,
                noise_mm: float = 5.0, noise_deg: float = 1.0, nerf_steps: int | None = 500, n_perturb: int = 16,
                alpha: float = 0.2, beta: float = 0.003, seed: int = 0, matcher: str = "sequential",
                upsample: int = 2, device=None, quiet: bool = True) -> dict:
    """The issue-7 verification: registration, alignment errors and NeRF fidelity on exact/COLMAP/noisy poses.

    Args:
        path: a benchmark dataset (needs ``Demo.attrs["scene"]`` for the oracle); None → synthetic scenes.
        demos: demo indices of ``path`` (default all). n_synthetic / n_frames / n_scan: the synthetic set.
        noise_mm / noise_deg: calibration corruption. nerf_steps: field training steps (None/0 → skip fields).
        n_perturb: SPARTN perturbations rendered per demo, ε ~ NoiseDist(α, β) (Eq. 7) at static-window steps.
    Returns:
        ``{"demos": [per-demo dict], "mean": {...}}`` with the :func:`pose_report` keys plus, when fields are
        trained, ``psnr_exact``, ``psnr_colmap``, ``psnr_noisy`` (dB vs the oracle, gripper pixels excluded).
    """
    rows = []
    for demo, camera, mask, oracle, close in _sources(path, demos, n_synthetic, n_frames, n_scan):
        try:
            rows.append(_bench_demo(demo, camera, mask, oracle, noise_mm, noise_deg, nerf_steps, n_perturb,
                                    alpha, beta, seed, matcher, upsample, device, quiet, path))
        finally:
            close()
    keys = [k for k, v in rows[0].items() if isinstance(v, int | float) and not isinstance(v, bool)] if rows else []
    mean = {k: float(np.mean([r[k] for r in rows])) for k in keys}
    if rows:
        mean["registered_fraction"] = float(sum(r["registered"] for r in rows) / sum(r["frames"] for r in rows))
    return {"demos": rows, "mean": mean, "noise_mm": noise_mm, "noise_deg": noise_deg,
            "source": str(path) if path else "synthetic"}


def _bench_demo(demo, camera, mask, oracle, noise_mm, noise_deg, nerf_steps, n_perturb, alpha, beta, seed,
                matcher, upsample, device, quiet, path) -> dict:
    T_true = calibration_poses(demo, camera)
    T_cal = corrupt_poses(T_true, noise_mm, noise_deg, seed=seed + 1) if (noise_mm or noise_deg) else T_true
    start = time.perf_counter()
    sol = camera_poses(demo, camera, mask, method="colmap", T_world_cam=T_cal, matcher=matcher, seed=seed,
                       upsample=upsample, path=path)
    row = pose_report(demo, camera, mask, noise_mm, noise_deg, seed=seed, solution=sol)
    row["seconds"] = time.perf_counter() - start  # COLMAP (all attempts) + alignment
    if not nerf_steps:
        return row
    fit, render, FieldConfig = _nerf_api()
    frames = sol.frames
    images = demo.images[frames]
    config = FieldConfig(steps=int(nerf_steps), seed=seed)
    t0 = time.perf_counter()
    fields = {
        "exact": fit(images, T_true[frames], camera.K, mask, config=config, device=device, quiet=quiet),
        "colmap": fit(images, sol.T_nerf_cam, camera.K, mask, config=config, device=device, quiet=quiet),
        "noisy": fit(images, T_cal[frames], camera.K, mask, config=config, device=device, quiet=quiet),
    }
    row["nerf_fit_seconds"] = time.perf_counter() - t0
    # SPARTN perturbations (Eq. 7) of the end effector at static-window steps, as the augmenter makes them:
    # the camera moves by δ = T_cam_ee ε T_ee_cam from wherever calibration says it is.
    rng = np.random.default_rng(seed)
    steps = rng.choice(frames, size=n_perturb, replace=True)
    eps = sample_noise(rng, n_perturb, alpha, beta)
    delta = invert(camera.T_ee_cam) @ eps @ camera.T_ee_cam
    truth = oracle(T_true[steps] @ delta)
    H, W = camera.height, camera.width
    keep = ~np.asarray(mask, bool)
    renders = {
        "exact": render(fields["exact"], T_true[steps] @ delta, camera.K, H, W)[0],
        "colmap": render(fields["colmap"],
                         np.stack([sol.to_nerf(T_cal[k] @ d, step=int(k)) for k, d in zip(steps, delta, strict=True)]),
                         camera.K, H, W)[0],
        "noisy": render(fields["noisy"], T_cal[steps] @ delta, camera.K, H, W)[0],
    }
    for name, rgb in renders.items():
        row[f"psnr_{name}"] = masked_psnr(rgb, truth, keep)
    return row
