"""Accuracy of the real-robot pose path on one demo (App. C.2; issue 7 "Done when").

``pose_report`` — COLMAP on the static window (+ scan), alignment to calibration poses that were corrupted by
``noise_mm`` / ``noise_deg``, camera-centre and rotation errors of the aligned COLMAP poses against the exact
poses the file records. The same over several demos, with NeRFs scored against the simulator's oracle, is
:func:`spartn.bench.poses.bench_poses`.
"""

from __future__ import annotations

import time

from spartn.poses.align import align, calibration_poses, corrupt_poses
from spartn.poses.solution import camera_poses


def pose_report(demo, camera, gripper_mask, noise_mm: float = 0.0, noise_deg: float = 0.0, seed: int = 0,
                matcher: str = "sequential", upsample: int = 2, path=None, solution=None) -> dict:
    """COLMAP registration and alignment accuracy for one demo (the ``spartn poses`` numbers).

    Returns a JSON-able dict: ``registered`` (count), ``frames``, ``registered_fraction``, ``beta``
    (COLMAP units per metre), ``center_error_mm_mean`` / ``_max`` and ``rotation_error_deg_mean`` of the
    aligned COLMAP poses vs the exact poses in the file, ``residual_mm`` (Eq. 8), ``num_points3D``,
    ``attempts``, ``seconds``. Raises :class:`spartn.poses.PoseError` when COLMAP fails.
    """
    start = time.perf_counter()
    T_true = calibration_poses(demo, camera)
    T_cal = corrupt_poses(T_true, noise_mm, noise_deg, seed=seed + 1) if (noise_mm or noise_deg) else T_true
    sol = solution or camera_poses(demo, camera, gripper_mask, method="colmap", T_world_cam=T_cal,
                                   matcher=matcher, seed=seed, upsample=upsample, path=path)
    frames = sol.frames
    a = align(T_cal[frames], sol.colmap, T_world_cam_true=T_true[frames])
    n_scan = 0 if sol.colmap.scan_registered is None else len(sol.colmap.scan_registered)
    return {
        "demo": demo.name,
        "frames": int(len(frames)),
        "registered": int(sol.registered.sum()),
        "registered_fraction": float(sol.registered.mean()),
        "scan_views": n_scan,
        "scan_registered": 0 if not n_scan else int(sol.colmap.scan_registered.sum()),
        "beta": float(a.beta),
        "center_error_mm_mean": a.center_error_mm_mean,
        "center_error_mm_max": a.center_error_mm_max,
        "rotation_error_deg_mean": a.rotation_error_deg_mean,
        "residual_mm": a.residual_mm,
        "noise_mm": float(noise_mm),
        "noise_deg": float(noise_deg),
        "num_points3D": int(sol.colmap.num_points3D),
        "attempts": int(sol.attempts),
        "colmap_mode": sol.colmap_mode,
        "seconds": time.perf_counter() - start,
    }
