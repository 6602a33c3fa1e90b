"""Image fidelity of rendered views (the audit of Algorithm 1 line 17's ``Ĩ_k``): PSNR and SSIM.

Both accept uint8 (0–255) or float (0–1) images of shape (..., H, W, 3) and an optional
``mask`` (H, W) or (..., H, W) bool with **True = pixel excluded** — the same convention as the gripper
mask M, so ``psnr(render, oracle, gripper_mask)`` scores everything but the gripper.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def _as_float(img) -> np.ndarray:
    a = np.asarray(img)
    return a.astype(np.float64) / 255.0 if a.dtype == np.uint8 else a.astype(np.float64)


def _keep(mask, shape) -> np.ndarray:
    if mask is None:
        return np.ones(shape[:-1], bool)
    return np.broadcast_to(~np.asarray(mask, bool), shape[:-1])


def psnr(a, b, mask=None) -> float:
    """``10 log10(1 / MSE)`` over the unmasked pixels of all images (one number for the whole batch).

    Example:
        >>> psnr(np.zeros((2, 2, 3)), np.full((2, 2, 3), 0.1))
        20.0
    """
    x, y = _as_float(a), _as_float(b)
    if x.shape != y.shape:
        raise ValueError(f"shapes differ: {x.shape} vs {y.shape}")
    keep = _keep(mask, x.shape)
    mse = float(np.mean((x - y)[keep] ** 2))
    return float("inf") if mse == 0 else float(round(-10.0 * np.log10(mse), 10))


def ssim(a, b, mask=None, window: int = 11, sigma: float = 1.5) -> float:
    """Mean structural similarity (Wang et al. 2004; Gaussian window 11, σ 1.5, C1 = 0.01², C2 = 0.03²)
    over the unmasked pixels, channels and images. Identical images give 1.0."""
    x, y = _as_float(a), _as_float(b)
    if x.shape != y.shape:
        raise ValueError(f"shapes differ: {x.shape} vs {y.shape}")
    keep = _keep(mask, x.shape).reshape(-1, *x.shape[-3:-1])
    H, W = x.shape[-3:-1]
    xt = torch.as_tensor(x.reshape(-1, H, W, 3)).permute(0, 3, 1, 2)
    yt = torch.as_tensor(y.reshape(-1, H, W, 3)).permute(0, 3, 1, 2)
    g = torch.exp(-((torch.arange(window, dtype=torch.float64) - window // 2) ** 2) / (2 * sigma**2))
    g = g / g.sum()
    k = (g[:, None] * g[None, :]).expand(3, 1, window, window)

    def blur(t):
        return F.conv2d(F.pad(t, [window // 2] * 4, mode="reflect"), k, groups=3)

    mx, my = blur(xt), blur(yt)
    vx, vy, cxy = blur(xt * xt) - mx**2, blur(yt * yt) - my**2, blur(xt * yt) - mx * my
    c1, c2 = 0.01**2, 0.03**2
    smap = ((2 * mx * my + c1) * (2 * cxy + c2)) / ((mx**2 + my**2 + c1) * (vx + vy + c2))
    smap = smap.mean(1).numpy()  # (B, H, W), averaged over channels
    return float(smap[np.broadcast_to(keep, smap.shape)].mean())
