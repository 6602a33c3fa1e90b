"""Rays, the scene box and the contracted parametrisation of the unbounded wrist-camera scene.

Part of Algorithm 1 line 4 (train ``F_Θ`` from the posed views ``{(I_k, T_k)}``) and line 17 (render from
``T_nerf_camtilde``). Cameras are OpenCV (+x right, +y down, +z forward); ``t`` along a ray is the camera
z-depth, so a rendered depth is directly comparable with a simulator's depth buffer.

The wrist camera sees the object and table up close and the floor up to ~2 m away. A dense box over all of
that wastes voxels, so space is normalised by an *inner box* (the cameras and what they see up to
``inner_depth``) and everything outside is contracted (mip-NeRF 360, with the L∞ norm so the contracted
space is the cube [-E, E]³, E = 1 + OUTER, that a dense grid fills exactly)::

    x' = (x − centre) / half_extent,     contract(x') = x'                                   if ‖x'‖∞ ≤ 1
                                                      = (1 + OUTER (1 − 1/‖x'‖∞)) · x'/‖x'‖∞  otherwise

OUTER = 0.5 (mip-NeRF 360 uses 1) gives the inner box 2/3 of the grid's nodes per axis instead of 1/2: the
far floor barely moves under SPARTN's 3 mm perturbations, the object and table need the detail.
"""

from __future__ import annotations

import numpy as np
import torch


def pixel_directions(K: np.ndarray, H: int, W: int) -> np.ndarray:
    """Camera-frame ray directions through pixel centres, scaled so z = 1: (H, W, 3) = K⁻¹ [u+½, v+½, 1]."""
    v, u = np.meshgrid(np.arange(H) + 0.5, np.arange(W) + 0.5, indexing="ij")
    uv1 = np.stack([u, v, np.ones_like(u)], axis=-1)
    return uv1 @ np.linalg.inv(np.asarray(K, dtype=np.float64)).T


def camera_rays(T_nerf_cam: np.ndarray, K: np.ndarray, H: int, W: int) -> tuple[np.ndarray, np.ndarray]:
    """World-frame rays of every pixel of every camera.

    Args:
        T_nerf_cam: (B, 4, 4) OpenCV camera-to-field poses.
        K: (3, 3) intrinsics.
    Returns:
        origins (B, H, W, 3) and directions (B, H, W, 3) with camera-z component 1 (t = depth).
    """
    T = np.asarray(T_nerf_cam, dtype=np.float64).reshape(-1, 4, 4)
    d_cam = pixel_directions(K, H, W)
    dirs = np.einsum("bij,hwj->bhwi", T[:, :3, :3], d_cam)
    origins = np.broadcast_to(T[:, None, None, :3, 3], dirs.shape).copy()
    return origins, dirs


def inner_box(T_nerf_cam: np.ndarray, K: np.ndarray, H: int, W: int,
              inner_depth: float, frusta=None) -> tuple[np.ndarray, np.ndarray]:
    """Centre (3,) and half-extent (3,) of the box holding the training cameras and their frusta to ``inner_depth``.

    The frustum corners and centre ray at depth ``inner_depth`` (plus the camera centres) are enclosed; the
    half-extent is floored at 5 cm so a degenerate trajectory still gets a box. ``frusta`` (N,) bool picks the
    cameras whose frusta count (default all); the others add only their centres (rays must start inside the box).
    """
    T = np.asarray(T_nerf_cam, dtype=np.float64).reshape(-1, 4, 4)
    corners = np.array([[0, 0], [W, 0], [0, H], [W, H], [W / 2, H / 2]], dtype=np.float64)
    d_cam = np.column_stack([corners, np.ones(len(corners))]) @ np.linalg.inv(K).T  # (5, 3), z = 1
    F = T if frusta is None else T[np.asarray(frusta, bool)]
    pts = F[:, None, :3, 3] + inner_depth * np.einsum("bij,pj->bpi", F[:, :3, :3], d_cam)
    pts = np.concatenate([pts.reshape(-1, 3), T[:, :3, 3]], axis=0)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, np.maximum((hi - lo) / 2, 0.05)


OUTER = 0.5
#: Half-side of the contracted cube: every point of space maps into [-EXTENT, EXTENT]³.
EXTENT = 1.0 + OUTER


def contract(x: torch.Tensor) -> torch.Tensor:
    """L∞ scene contraction (see module docstring): (..., 3) normalised points → (..., 3) in [-E, E]."""
    norm = x.abs().amax(dim=-1, keepdim=True).clamp_min(1e-9)
    outside = (1.0 + OUTER * (1.0 - 1.0 / norm)) * (x / norm)
    return torch.where(norm <= 1.0, x, outside)


def uncontract(y: torch.Tensor) -> torch.Tensor:
    """Inverse of :func:`contract` for (..., 3) points with ‖y‖∞ < E."""
    norm = y.abs().amax(dim=-1, keepdim=True).clamp(1e-9, EXTENT - 1e-6)
    outside = y / norm / (1.0 - (norm - 1.0) / OUTER)
    return torch.where(norm <= 1.0, y, outside)


def sample_depths(
    origins: torch.Tensor, dirs: torch.Tensor, near: float, far: float, n_inner: int, n_outer: int,
    jitter: torch.Tensor | None = None,
) -> torch.Tensor:
    """Interval edges along each ray: linear in depth inside the inner box, linear in disparity beyond it.

    Args:
        origins, dirs: (R, 3) rays in *normalised* coordinates (inner box = [-1, 1]³), dirs with the
            scale that makes ``t`` the camera depth.
        near, far: depth range (metres, as ``t``).
        n_inner, n_outer: intervals inside / outside the inner box.
        jitter: optional (R, 1) uniform [0, 1) offsets shifting the edges by a fraction of an interval
            (stratified sampling while training).
    Returns:
        (R, n_inner + n_outer + 1) increasing depths from ``near`` to ``far``.
    """
    # Slab exit of the inner box [-1, 1]³ (cameras sit inside it by construction).
    safe = torch.where(dirs.abs() < 1e-9, torch.full_like(dirs, 1e-9), dirs)
    t_exit = ((torch.sign(safe) - origins) / safe).amin(dim=-1, keepdim=True)
    t_mid = t_exit.clamp(near + 1e-4, far - 1e-4)
    u_in = torch.linspace(0.0, 1.0, n_inner + 1, device=origins.device)
    u_out = torch.linspace(0.0, 1.0, n_outer + 1, device=origins.device)[1:]
    if jitter is not None:
        u_in = (u_in + jitter / n_inner).clamp(max=1.0)
        u_in[:, 0] = 0.0
        u_out = (u_out + (jitter - 1.0) / n_outer).clamp(min=0.0)
        u_out[:, -1] = 1.0
    t_in = near + (t_mid - near) * u_in
    t_out = 1.0 / (1.0 / t_mid + (1.0 / far - 1.0 / t_mid) * u_out)
    return torch.cat([t_in, t_out.expand(origins.shape[0], -1)], dim=-1)
