"""Rendering whole images from a field: Algorithm 1 line 17, ``Ĩ_k = NeRF-Render(T̃_k; F_Θ^τ)``."""

from __future__ import annotations

import numpy as np
import torch

from spartn.nerf.field import Field
from spartn.nerf.rays import pixel_directions


@torch.inference_mode()
def render(field: Field, T_nerf_cam, K, H: int, W: int, batch: int | None = None,
           method: str = "packed") -> tuple[np.ndarray, np.ndarray]:
    """Render images at camera poses, batched over poses and rays.

    ``method="packed"`` (default) evaluates each chunk's occupied samples as one packed list
    (:meth:`Field.render_rays_packed`; chunks of 4096 rays with one torch thread, 65536 with more);
    ``method="dense"`` is the reference renderer (:meth:`Field.render_rays_fast`: depth chunks of 16
    samples with early ray termination, chunks of 65536 rays). Both agree to < 1/255 except for rare
    rounding flips (tests/nerf/test_render_fast.py).

    Args:
        field: a trained :class:`Field`.
        T_nerf_cam: (B, 4, 4) or (4, 4) OpenCV camera-to-field poses (sim: ``T_world_cam``).
        K: (3, 3) intrinsics; H, W: image size.
        batch: rays per chunk (memory ∝ batch × samples per ray); None: the method's default.
        method: "packed" or "dense".
    Returns:
        rgb (B, H, W, 3) uint8 and depth (B, H, W) float32 camera z-depth in metres (``far`` where nothing
        was hit); a (4, 4) pose gives (H, W, 3) and (H, W).
    """
    if method not in ("packed", "dense"):
        raise ValueError(f"unknown render method {method!r} (expected 'packed' or 'dense')")
    if batch is None:
        # One thread: small chunks keep the temporaries in cache. Several: big chunks, as each op is a
        # parallel region whose barrier costs dearly on shared cores (2 threads, 8 views: 0.9 → 4.1 fps).
        batch = 4096 if method == "packed" and torch.get_num_threads() == 1 else 1 << 16
    T = np.asarray(T_nerf_cam, dtype=np.float64)
    single = T.ndim == 2
    T = T.reshape(-1, 4, 4)
    dev = field.device
    Tt = torch.as_tensor(T, dtype=torch.float32, device=dev)
    d_cam = torch.as_tensor(pixel_directions(K, H, W), dtype=torch.float32, device=dev).reshape(-1, 3)
    n_pix = H * W
    total = len(T) * n_pix
    rgb = torch.empty(total, 3, device=dev)
    depth = torch.empty(total, device=dev)
    for lo in range(0, total, batch):
        hi = min(lo + batch, total)
        k = torch.arange(lo, hi, device=dev)
        cam, pix = k // n_pix, k % n_pix
        dirs = torch.einsum("rij,rj->ri", Tt[cam, :3, :3], d_cam[pix])
        origins = Tt[cam, :3, 3]
        rays = field.normalise_rays(origins, dirs)
        if method == "packed":
            c, d, _ = field.render_rays_packed(rays)
        else:
            c, d, _ = field.render_rays_fast(rays)
        rgb[lo:hi], depth[lo:hi] = c, d
    img = (rgb.clamp(0, 1) * 255 + 0.5).to(torch.uint8).reshape(len(T), H, W, 3).cpu().numpy()
    dep = depth.reshape(len(T), H, W).float().cpu().numpy()
    return (img[0], dep[0]) if single else (img, dep)
