"""A fast renderer for small perturbations: the field baked into RGB-D points, splatted, holes ray-marched.

SPARTN renders views a few centimetres and degrees away from the views the field was trained on (Eq. 7).
Volume rendering pays for ~64 samples per pixel; most of those pixels show a surface the field has already
rendered from a training view. So, once per field (:func:`bake`):

    for each source view j (the training poses, at ``scale``× resolution, gripper pixels dropped):
        colour c and *median* depth z of every ray (the depth where the ray's accumulated weight reaches
        half its opacity; the expected depth is pulled forward by thin haze and back by the far plane)
        → world points X = T_world_cam_j · z K⁻¹ [u+½, v+½, 1]

and per target view (:func:`render_splat`): project the points of the ``views`` source views nearest the
target, keep per pixel the nearest points (z-buffer, ties within ``rel`` averaged, the nearest source view
preferred among ties), and volume-render only the pixels no point reached (out of every chosen source's
view, or disoccluded). Rays whose opacity is below one half bake no point, so sky and unseen space fall back
to volume rendering too.

Agreement with :func:`spartn.nerf.render` and speed are measured by ``spartn bench nerf`` (``render_fps``,
``psnr_perturbed_mean`` for both renderers); ``docs/nerf.md`` has the numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from spartn.nerf.field import Field, RayBundle
from spartn.nerf.rays import pixel_directions


@dataclass
class PointBake:
    """Per source view: world points (N_j, 3) float32 and colours (N_j, 3) float32 in 0–255."""

    points: list[torch.Tensor]
    colors: list[torch.Tensor]
    T_world_src: np.ndarray  # (J, 4, 4) source camera poses
    seconds: float = 0.0

    @property
    def num_points(self) -> int:
        return int(sum(len(p) for p in self.points))


@torch.inference_mode()
def _march(field: Field, T_world_cam: np.ndarray, d_cam: torch.Tensor, pix: torch.Tensor | None = None,
           chunk: int = 4096) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Volume-render the pixels ``pix`` (flat indices into ``d_cam``; all when None) of one camera.
    Returns rgb (P, 3) in [0, 1], median depth (P,) and opacity (P,)."""
    dev = field.device
    Tt = torch.as_tensor(T_world_cam, dtype=torch.float32, device=dev)
    d = d_cam if pix is None else d_cam.index_select(0, pix)
    dirs = d @ Tt[:3, :3].T
    rays = field.normalise_rays(Tt[:3, 3].expand_as(dirs), dirs)
    out = [], [], []
    for lo in range(0, len(dirs), chunk):
        sl = slice(lo, lo + chunk)
        c, z, o = field.render_rays_packed(RayBundle(rays.origins[sl], rays.dirs[sl], rays.viewdirs[sl]),
                                           depth="median")
        for acc, x in zip(out, (c, z, o), strict=True):
            acc.append(x)
    return tuple(torch.cat(x) if x else torch.zeros(0, device=dev) for x in out)


def bake(field: Field, T_world_src, K, H: int, W: int, mask=None, scale: float = 1.5,
         margin: float = 0.2) -> PointBake:
    """Bake ``field`` into points from the source views ``T_world_src`` (J, 4, 4).

    Each source view is rendered at ``scale``× the H×W resolution (so magnifications up to ``scale`` leave no
    cracks) and widened by ``margin`` × its size on every side (so a rotated target still finds points near
    its border). ``mask`` (H, W) True pixels (the gripper, never trained) bake nothing.
    """
    import time

    t0 = time.perf_counter()
    T_world_src = np.asarray(T_world_src, dtype=np.float64).reshape(-1, 4, 4)
    Hs, Ws = round(H * scale * (1 + 2 * margin)), round(W * scale * (1 + 2 * margin))
    Ks = np.asarray(K, dtype=np.float64).copy()
    Ks[:2] *= scale
    Ks[0, 2] += W * scale * margin
    Ks[1, 2] += H * scale * margin
    d_cam = torch.as_tensor(pixel_directions(Ks, Hs, Ws), dtype=torch.float32, device=field.device).reshape(-1, 3)
    keep = np.ones((Hs, Ws), bool)
    if mask is not None:
        # The source pixel centre in original pixel units; inside the original frame, drop masked pixels.
        vv, uu = np.meshgrid((np.arange(Hs) + 0.5) / scale - H * margin, (np.arange(Ws) + 0.5) / scale - W * margin,
                             indexing="ij")
        inside = (vv >= 0) & (vv < H) & (uu >= 0) & (uu < W)
        m = np.asarray(mask, bool)
        keep[inside] = ~m[vv[inside].astype(int), uu[inside].astype(int)]
    pix = torch.as_tensor(np.flatnonzero(keep), device=field.device)
    points, colors = [], []
    for T in T_world_src:
        rgb, z, opacity = _march(field, T, d_cam, pix)
        solid = opacity >= 0.5
        X = d_cam.index_select(0, pix[solid]) * z[solid, None]
        Tt = torch.as_tensor(T, dtype=torch.float32, device=field.device)
        points.append((X @ Tt[:3, :3].T + Tt[:3, 3]).cpu())
        colors.append((rgb[solid].clamp(0, 1) * 255).cpu())
    return PointBake(points, colors, T_world_src, time.perf_counter() - t0)


def nearest_sources(T_world_src: np.ndarray, T_world_cam: np.ndarray, views: int) -> np.ndarray:
    """Indices of the ``views`` source cameras nearest a target: centre distance (m) + 0.05 · (1 − cos angle
    between the optical axes), nearest first."""
    dist = np.linalg.norm(T_world_src[:, :3, 3] - T_world_cam[:3, 3], axis=1)
    cos = T_world_src[:, :3, 2] @ T_world_cam[:3, 2]
    return np.argsort(dist + 0.05 * (1.0 - cos), kind="stable")[:views]


@torch.inference_mode()
def render_splat(field: Field, baked: PointBake, T_world_cam, K, H: int, W: int, views: int = 2,
                 rel: float = 0.03, near: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Render (B, 4, 4) or (4, 4) poses from ``baked`` points, volume-rendering the pixels no point covers.

    Returns rgb (B, H, W, 3) uint8 (or (H, W, 3)) and the hole mask (B, H, W) bool (True: ray-marched).
    """
    T = np.asarray(T_world_cam, dtype=np.float64)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    K = np.asarray(K, dtype=np.float64)
    near = field.config.near if near is None else near
    fx, fy, cx, cy = (float(v) for v in (K[0, 0], K[1, 1], K[0, 2], K[1, 2]))
    n_pix = H * W
    d_cam = None
    images = np.empty((len(T), H, W, 3), np.uint8)
    holes = np.empty((len(T), H, W), bool)
    for b, Tb in enumerate(T):
        sel = nearest_sources(baked.T_world_src, Tb, views)
        pts = torch.cat([baked.points[j] for j in sel])
        col = torch.cat([baked.colors[j] for j in sel])
        rank = torch.cat([torch.full((len(baked.points[j]),), r, dtype=torch.int64) for r, j in enumerate(sel)])
        T_cam_world = torch.as_tensor(np.linalg.inv(Tb), dtype=torch.float32)
        Xc = torch.addmm(T_cam_world[:3, 3], pts, T_cam_world[:3, :3].T)
        z = Xc[:, 2]
        u = (Xc[:, 0] / z * fx + cx).floor_()
        v = (Xc[:, 1] / z * fy + cy).floor_()
        ok = (z > near) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
        pix = (v[ok] * W + u[ok]).long()
        z, col, rank = z[ok], col[ok], rank[ok]
        zmin = torch.full((n_pix,), float("inf")).scatter_reduce_(0, pix, z, "amin")
        win = z <= zmin.index_select(0, pix) * (1.0 + rel)
        pix, col, rank = pix[win], col[win], rank[win]
        # Among the front points, the nearest source view's (the sharpest, least reprojected) win.
        best = torch.full((n_pix,), views, dtype=torch.int64).scatter_reduce_(0, pix, rank, "amin")
        win = rank == best.index_select(0, pix)
        pix, col = pix[win], col[win]
        acc = torch.zeros(n_pix, 3).index_add_(0, pix, col)
        cnt = torch.zeros(n_pix).index_add_(0, pix, torch.ones(len(pix)))
        img = acc / cnt.clamp_min(1.0)[:, None]
        hole = cnt == 0
        if hole.any():
            if d_cam is None:
                d_cam = torch.as_tensor(pixel_directions(K, H, W), dtype=torch.float32,
                                        device=field.device).reshape(-1, 3)
            hp = hole.nonzero().squeeze(1)
            rgb, _, _ = _march(field, Tb, d_cam, hp.to(field.device))
            img[hp] = rgb.cpu().clamp(0, 1) * 255
        images[b] = (img + 0.5).clamp_(0, 255).to(torch.uint8).reshape(H, W, 3).numpy()
        holes[b] = hole.reshape(H, W).numpy()
    return (images[0], holes[0]) if single else (images, holes)
