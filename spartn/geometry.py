"""SE(3) core of SPARTN: frames, the 7-D action encoding, NoiseDist and the corrective label.

This module is Algorithm 1 lines 12–16 (perturb the end-effector pose, compute the corrective relative
action, move the camera with it) and Appendix C.2 (Eq. 8–10, the COLMAP scale/frame solve).

Conventions (DESIGN.md §1–2):
  * ``T_a_b`` is a 4×4 homogeneous transform, the pose of frame b in frame a; ``T_a_c = T_a_b @ T_b_c``.
  * Euler angles are extrinsic xyz (``Rotation.from_euler("xyz", ...)``); quaternions are xyzw.
  * A stored action is ``[dx, dy, dz, rx, ry, rz, g]`` of ``T_ee_eedes`` divided by ``action_scale``.

Every function takes a leading batch axis ``(...)`` and uses scipy for rotation conversions.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: GA-DDPG's action bounds: 6 cm per axis, π/6 rad per Euler angle, gripper in [-1, 1].
DEFAULT_ACTION_SCALE = np.array([0.06, 0.06, 0.06, np.pi / 6, np.pi / 6, np.pi / 6, 1.0])

GRIPPER_OPEN = -1.0
GRIPPER_CLOSE = 1.0


def _rotations(R: np.ndarray) -> Rotation:
    return Rotation.from_matrix(np.reshape(R, (-1, 3, 3)))


def make_pose(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Assemble homogeneous transforms.

    Args:
        R: (..., 3, 3) rotation matrices.
        t: (..., 3) translations.
    Returns:
        (..., 4, 4) ``[[R, t], [0, 1]]``.
    """
    R = np.asarray(R, dtype=np.float64)
    t = np.asarray(t, dtype=np.float64)
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros((*batch, 4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Closed-form SE(3) inverse: ``T_b_a = invert(T_a_b)`` = ``[[Rᵀ, -Rᵀt], [0, 1]]``, shape (..., 4, 4)."""
    T = np.asarray(T, dtype=np.float64)
    R_inv = np.swapaxes(T[..., :3, :3], -1, -2)
    return make_pose(R_inv, -np.einsum("...ij,...j->...i", R_inv, T[..., :3, 3]))


def pose_from_pos_quat(pos: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """(..., 3) position + (..., 4) xyzw quaternion → (..., 4, 4) transform (the dataset's eef fields)."""
    pos = np.asarray(pos, dtype=np.float64)
    quat = np.asarray(quat_xyzw, dtype=np.float64)
    R = Rotation.from_quat(quat.reshape(-1, 4)).as_matrix().reshape(*quat.shape[:-1], 3, 3)
    return make_pose(R, pos)


def pos_quat_from_pose(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(..., 4, 4) transform → ((..., 3) position, (..., 4) xyzw quaternion with w ≥ 0)."""
    T = np.asarray(T, dtype=np.float64)
    quat = _rotations(T[..., :3, :3]).as_quat(canonical=True).reshape(*T.shape[:-2], 4)
    return T[..., :3, 3].copy(), quat


def pose_to_vector(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) → (..., 6) ``[tx, ty, tz, rx, ry, rz]`` with extrinsic-xyz Euler angles."""
    T = np.asarray(T, dtype=np.float64)
    euler = _rotations(T[..., :3, :3]).as_euler("xyz").reshape(*T.shape[:-2], 3)
    return np.concatenate([T[..., :3, 3], euler], axis=-1)


def pose_from_vector(v: np.ndarray) -> np.ndarray:
    """(..., 6) ``[tx, ty, tz, rx, ry, rz]`` (extrinsic xyz) → (..., 4, 4). Inverse of :func:`pose_to_vector`."""
    v = np.asarray(v, dtype=np.float64)
    R = Rotation.from_euler("xyz", v.reshape(-1, 6)[:, 3:]).as_matrix().reshape(*v.shape[:-1], 3, 3)
    return make_pose(R, v[..., :3])


def _scale(action_scale) -> np.ndarray:
    scale = np.asarray(DEFAULT_ACTION_SCALE if action_scale is None else action_scale, dtype=np.float64)
    if scale.shape != (7,) or not np.all(scale > 0):
        raise ValueError(f"action_scale must be 7 positive numbers, got {scale.tolist()}")
    return scale


def encode_action(T_ee_eedes: np.ndarray, gripper: np.ndarray, action_scale=None) -> np.ndarray:
    """Relative SE(3) action + gripper → normalised 7-D action (DESIGN §2), *not* clipped.

    Args:
        T_ee_eedes: (..., 4, 4) desired end-effector pose in the current end-effector frame (Eq. 5).
        gripper: (...) gripper command, −1 open / +1 close.
        action_scale: (7,) divisors, default :data:`DEFAULT_ACTION_SCALE`.
    Returns:
        (..., 7) ``[dx, dy, dz, rx, ry, rz, g] / action_scale``. Use :func:`clip_action` before storing.

    Example:
        >>> a = encode_action(np.eye(4), -1.0)
        >>> a.tolist()
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]
    """
    vec = pose_to_vector(T_ee_eedes)
    g = np.broadcast_to(np.asarray(gripper, dtype=np.float64), vec.shape[:-1])[..., None]
    return np.concatenate([vec, g], axis=-1) / _scale(action_scale)


def decode_action(action: np.ndarray, action_scale=None) -> tuple[np.ndarray, np.ndarray]:
    """Normalised 7-D action → ((..., 4, 4) ``T_ee_eedes``, (...) gripper). Inverse of :func:`encode_action`."""
    raw = np.asarray(action, dtype=np.float64) * _scale(action_scale)
    return pose_from_vector(raw[..., :6]), raw[..., 6].copy()


def clip_action(action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Clip normalised actions to [−1, 1]. Returns (clipped (..., 7), was_clipped (...) bool)."""
    action = np.asarray(action, dtype=np.float64)
    clipped = np.clip(action, -1.0, 1.0)
    return clipped, np.any(clipped != action, axis=-1)


def sample_noise(rng: np.random.Generator, n: int, alpha: float, beta: float) -> np.ndarray:
    """NoiseDist(SE(3)) of Eq. 7: Euler angles ~ U(−α, α) (extrinsic xyz), translation ~ U(−β, β).

    Args:
        rng: the seeded generator (the only source of randomness).
        n: number of perturbations.
        alpha: rotation bound in radians (sim 0.2, real 0.05).
        beta: translation bound in metres (sim 0.003, real 0.0004).
    Returns:
        (n, 4, 4) perturbations ε = ``T_ee_eetilde``.
    """
    if alpha < 0 or beta < 0:
        raise ValueError(f"alpha and beta must be non-negative, got alpha={alpha}, beta={beta}")
    t = rng.uniform(-beta, beta, size=(n, 3))
    euler = rng.uniform(-alpha, alpha, size=(n, 3))
    return pose_from_vector(np.concatenate([t, euler], axis=-1))


def perturb(T_world_ee: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Perturbed pose ``T_world_eetilde = T_world_ee @ ε`` (Alg. 1 line 13), shapes broadcast (..., 4, 4)."""
    return np.asarray(T_world_ee, dtype=np.float64) @ np.asarray(eps, dtype=np.float64)


def corrective_action(eps: np.ndarray, T_ee_eedes: np.ndarray) -> np.ndarray:
    """Corrective relative action ``T_eetilde_eedes = ε⁻¹ @ T_ee_eedes`` (Eq. 6, Alg. 1 line 14).

    By construction ``perturb(T_world_ee, ε) @ corrective_action(ε, a) == T_world_ee @ a``: from the
    perturbed pose the label reaches the same desired pose as the expert's action.
    """
    return invert(eps) @ np.asarray(T_ee_eedes, dtype=np.float64)


def solve_scale_and_frame(T_world_cam: np.ndarray, H_nerf_cam: np.ndarray) -> tuple[float, np.ndarray]:
    """COLMAP ↔ world alignment of Appendix C.2 (Eq. 8–10).

    Eq. 8: for every pair j ≠ k, ``β · Trans[T_cam_world_j @ T_world_cam_k] = Trans[H_cam_nerf_j @ H_nerf_cam_k]``;
    β is the least-squares solution ``Σ⟨x, y⟩ / Σ⟨x, x⟩`` over all pairs (x world-frame, y COLMAP-frame
    relative translations). Eq. 9 rescales COLMAP's translations by 1/β; Eq. 10 gives one
    ``T_nerf_world_k = T_nerf_cam_k @ T_cam_world_k`` per frame (kept separate, as the paper does).

    Args:
        T_world_cam: (K, 4, 4) calibrated camera poses (metres).
        H_nerf_cam: (K, 4, 4) COLMAP camera poses (arbitrary scale and frame).
    Returns:
        beta: scalar, COLMAP units per metre (so ``H = (R, β t)``, Eq. 4).
        T_nerf_world: (K, 4, 4) metric world → COLMAP-frame transforms. To render a world-frame camera
        pose in the field: ``T_nerf_cam = T_nerf_world @ T_world_cam`` then scale its translation by β.
    """
    T_world_cam = np.asarray(T_world_cam, dtype=np.float64)
    H_nerf_cam = np.asarray(H_nerf_cam, dtype=np.float64)
    if T_world_cam.shape != H_nerf_cam.shape or T_world_cam.ndim != 3 or T_world_cam.shape[0] < 2:
        raise ValueError(f"need matching (K>=2, 4, 4) pose stacks, got {T_world_cam.shape} and {H_nerf_cam.shape}")
    # Relative transforms between every ordered pair (j, k): (K, K, 4, 4).
    rel_world = invert(T_world_cam)[:, None] @ T_world_cam[None, :]
    rel_nerf = invert(H_nerf_cam)[:, None] @ H_nerf_cam[None, :]
    off_diag = ~np.eye(len(T_world_cam), dtype=bool)
    x = rel_world[off_diag][:, :3, 3]
    y = rel_nerf[off_diag][:, :3, 3]
    denom = float(np.sum(x * x))
    if denom <= 0:
        raise ValueError("camera centres do not move: beta is unobservable")
    beta = float(np.sum(x * y) / denom)
    if beta <= 0:
        raise ValueError(f"solved a non-positive scale beta={beta}: COLMAP poses do not match calibration")
    T_nerf_cam = H_nerf_cam.copy()
    T_nerf_cam[:, :3, 3] /= beta
    return beta, T_nerf_cam @ invert(T_world_cam)


def world_to_nerf_camera(T_world_cam: np.ndarray, T_nerf_world: np.ndarray, beta: float = 1.0) -> np.ndarray:
    """Camera poses into the field's frame with COLMAP scale (Eq. 3–4, Alg. 1 line 16).

    ``H_nerf_cam = (Rot[T_nerf_world @ T_world_cam], β · Trans[T_nerf_world @ T_world_cam])``, shapes
    broadcast over (..., 4, 4). In simulation ``T_nerf_world = I`` and ``β = 1``.
    """
    T = np.asarray(T_nerf_world, dtype=np.float64) @ np.asarray(T_world_cam, dtype=np.float64)
    T[..., :3, 3] *= beta
    return T


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) of (..., 3, 3) rotations, shape (...)."""
    R = np.asarray(R, dtype=np.float64)
    return _rotations(R).magnitude().reshape(R.shape[:-2])


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(translation distance m, geodesic rotation angle rad) between two (4, 4) poses."""
    T_a, T_b = np.asarray(T_a, dtype=np.float64), np.asarray(T_b, dtype=np.float64)
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])), float(rotation_angle(T_a[:3, :3].T @ T_b[:3, :3]))
