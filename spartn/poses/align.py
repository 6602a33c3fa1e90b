"""Calibration poses and the COLMAP ↔ world alignment (Alg. 1 lines 4–5, paper Eq. 3–4, App. C.2 Eq. 8–10).

The solve itself is :func:`spartn.geometry.solve_scale_and_frame`; this module wraps it with the checks
that decide whether a COLMAP model may be trusted (residual of Eq. 8, consistency of the per-frame
``T_nerf_world_k``) and with the error measures of the verification (camera centres and rotations of the
aligned COLMAP poses against a reference).

Convention chosen for the field (documented in docs/poses.md): the NeRF is trained on the *metric*
COLMAP poses ``T_nerf_cam_k = (R[H_nerf_cam_k], Trans[H_nerf_cam_k] / β)`` (Eq. 9), so the field's units
are metres; a perturbed world pose then enters the field as ``T_nerf_world_k @ T_world_camtilde``
(``world_to_nerf_camera(..., beta=1.0)``), with the per-frame ``T_nerf_world_k`` of Eq. 10.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.geometry import invert, make_pose, rotation_angle, solve_scale_and_frame


@dataclass
class Alignment:
    """Result of the Eq. 8–10 solve over the K registered frames.

    beta: COLMAP units per metre (Eq. 4). T_nerf_world: (K, 4, 4) per-frame metric transforms (Eq. 10).
    T_nerf_world_mean: (4, 4) one rigid frame fitted to all K (rotation mean of the per-frame rotations,
    translation matching the camera-centre centroids) — used for frames COLMAP did not register and for
    the error measures below.
    residual_mm: RMS over pairs of ``|β x − y| / β`` in Eq. 8 (millimetres); relative_residual: the same
    divided by the RMS relative translation (scale-free).
    frame_spread_deg: mean angle between each ``T_nerf_world_k`` rotation and the mean (consistency).
    center_error_mm_mean / rotation_error_deg_mean: aligned COLMAP camera poses vs the reference poses
    (the calibration used for the fit, or the true poses when given to :func:`align`).
    """

    beta: float
    T_nerf_world: np.ndarray
    T_nerf_world_mean: np.ndarray
    residual_mm: float
    relative_residual: float
    frame_spread_deg: float
    center_error_mm_mean: float
    rotation_error_deg_mean: float
    center_error_mm_max: float


def calibration_poses(demo, camera) -> np.ndarray:
    """(N, 4, 4) calibrated camera poses ``T_world_cam_k = T_world_ee_k @ T_ee_cam`` (Alg. 1 line 4).

    Exact in simulation; on a real robot they carry kinematic and hand-eye calibration error.
    """
    return demo.T_world_cam(camera)


def corrupt_poses(T_world_cam: np.ndarray, noise_mm: float, noise_deg: float, seed: int = 0) -> np.ndarray:
    """Simulate calibration error: each pose moved by exactly ``noise_mm`` and turned by ``noise_deg``.

    Args:
        T_world_cam: (N, 4, 4) exact poses.
        noise_mm / noise_deg: per-frame error magnitudes (random direction / random axis, in the camera frame).
        seed: the generator's seed.
    Returns:
        (N, 4, 4) ``T_world_cam_k @ δ_k``, ``|Trans δ_k| = noise_mm``, ``angle(Rot δ_k) = noise_deg``.
    """
    T_world_cam = np.asarray(T_world_cam, np.float64)
    rng = np.random.default_rng(seed)
    n = len(T_world_cam)
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    R = Rotation.from_rotvec(axis * np.deg2rad(noise_deg)).as_matrix()
    return T_world_cam @ make_pose(R, direction * noise_mm * 1e-3)


def _eq8_residual(T_world_cam: np.ndarray, H_nerf_cam: np.ndarray, beta: float) -> tuple[float, float]:
    """RMS residual of Eq. 8 in metres-equivalent and relative to the RMS relative translation."""
    rel_world = invert(T_world_cam)[:, None] @ T_world_cam[None, :]
    rel_nerf = invert(H_nerf_cam)[:, None] @ H_nerf_cam[None, :]
    off = ~np.eye(len(T_world_cam), dtype=bool)
    x, y = rel_world[off][:, :3, 3], rel_nerf[off][:, :3, 3]
    rms = float(np.sqrt(np.mean(np.sum((beta * x - y) ** 2, axis=1)))) / beta
    scale = float(np.sqrt(np.mean(np.sum(x**2, axis=1))))
    return 1e3 * rms, rms / max(scale, 1e-12)


def mean_frame(T_nerf_cam: np.ndarray, T_world_cam: np.ndarray, T_nerf_world: np.ndarray) -> np.ndarray:
    """One rigid (4, 4) ``T_nerf_world`` from K pose pairs: chordal mean of the per-frame rotations (Eq. 10),
    translation mapping the world camera-centre centroid onto the COLMAP one (calibration rotation noise
    then acts through the trajectory's extent, not through its distance from the world origin)."""
    R = Rotation.from_matrix(T_nerf_world[:, :3, :3]).mean().as_matrix()
    t = T_nerf_cam[:, :3, 3].mean(axis=0) - R @ T_world_cam[:, :3, 3].mean(axis=0)
    return make_pose(R, t)


def pose_errors(T_world_cam_est: np.ndarray, T_world_cam_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame camera-centre distance (mm) and rotation angle (degrees) between (K, 4, 4) pose stacks."""
    centre = 1e3 * np.linalg.norm(T_world_cam_est[:, :3, 3] - T_world_cam_ref[:, :3, 3], axis=1)
    angle = np.rad2deg(rotation_angle(np.swapaxes(T_world_cam_est[:, :3, :3], 1, 2) @ T_world_cam_ref[:, :3, :3]))
    return centre, angle


def align(T_world_cam: np.ndarray, colmap_result, T_world_cam_true: np.ndarray | None = None) -> Alignment:
    """Solve β and ``T_nerf_world_k`` from the registered (calibration, COLMAP) pairs (Eq. 8–10).

    Args:
        T_world_cam: (N, 4, 4) calibration poses of the same N frames given to COLMAP.
        colmap_result: a :class:`spartn.poses.colmap.ColmapResult` (or anything with ``registered`` (N,)
            and ``H_nerf_cam`` (N, 4, 4)); only registered frames enter the solve.
        T_world_cam_true: (N, 4, 4) optional true poses to measure the errors against (sim verification).
    Returns:
        :class:`Alignment`, ``T_nerf_world`` for the K registered frames in order. Raises ``ValueError``
        with fewer than 2 registered frames or a degenerate solve.
    """
    reg = np.asarray(colmap_result.registered, bool)
    T_world_cam = np.asarray(T_world_cam, np.float64)
    if len(reg) != len(T_world_cam):
        raise ValueError(f"{len(T_world_cam)} calibration poses for {len(reg)} COLMAP frames")
    T_w = T_world_cam[reg]
    H = np.asarray(colmap_result.H_nerf_cam, np.float64)[reg]
    beta, T_nerf_world = solve_scale_and_frame(T_w, H)
    residual_mm, relative = _eq8_residual(T_w, H, beta)
    T_nerf_cam = H.copy()
    T_nerf_cam[:, :3, 3] /= beta  # Eq. 9
    mean = mean_frame(T_nerf_cam, T_w, T_nerf_world)
    spread = np.rad2deg(rotation_angle(np.swapaxes(T_nerf_world[:, :3, :3], 1, 2) @ mean[:3, :3]))
    ref = T_w if T_world_cam_true is None else np.asarray(T_world_cam_true, np.float64)[reg]
    centre, angle = pose_errors(invert(mean) @ T_nerf_cam, ref)
    return Alignment(
        beta=beta,
        T_nerf_world=T_nerf_world,
        T_nerf_world_mean=mean,
        residual_mm=residual_mm,
        relative_residual=relative,
        frame_spread_deg=float(np.mean(spread)),
        center_error_mm_mean=float(np.mean(centre)),
        rotation_error_deg_mean=float(np.mean(angle)),
        center_error_mm_max=float(np.max(centre)),
    )
