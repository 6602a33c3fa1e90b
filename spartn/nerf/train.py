"""Training the per-demonstration field: Algorithm 1 line 4, ``F_Θ^τ ← NeRF({(I_k, T_k)})`` (paper §3.3).

Only the static window is used (steps before the gripper first closes) and the gripper pixels (mask M = 1)
are dropped from the training rays, so whatever the gripper or junk paints there never reaches the loss.
Loss: photometric MSE + total variation on both grids (DVGO), Adam with exponential decay, coarse-to-fine
grids, occupancy-grid empty-space skipping. Same seed and thread count → the same field.
"""

from __future__ import annotations

import hashlib
import json
import time

import numpy as np
import torch

from spartn.nerf.field import DENSITY_UNIT, Field, FieldConfig, resolve_device
from spartn.nerf.rays import EXTENT, camera_rays, inner_box, uncontract
from spartn.nerf.volrend import distortion_loss
from spartn.progress import progress_bar

HASH_VERSION = "nerf-1"


def device_kind(device=None) -> str:
    """The kind of device a field is fitted on (``"cpu"``, ``"cuda"``, …): ``None``/``"auto"`` resolved here. The
    kind, not the index: ``cuda:0`` and ``cuda:1`` fit the same field."""
    return resolve_device(device).type


def input_hash(images: np.ndarray, T_nerf_cam: np.ndarray, K: np.ndarray, mask: np.ndarray | None,
               config: FieldConfig, device="cpu") -> str:
    """sha256 over the training inputs, the config and the device kind. Masked pixels are zeroed first: they do
    not count. A field fitted on CUDA differs from the CPU's in its last bits (other kernels, atomic scatters), so
    the kind is part of the hash, except for the CPU: CPU fields hash as they did before devices were keyed."""
    images = np.asarray(images, dtype=np.uint8)
    if mask is not None:
        images = np.where(np.asarray(mask, bool)[..., None], 0, images)  # (H, W) or per-view (N, H, W) masks
    h = hashlib.sha256(HASH_VERSION.encode())
    cfg = config.to_dict()
    cfg.pop("max_seconds", None)
    for part in (images, np.round(np.asarray(T_nerf_cam, np.float64), 9), np.round(np.asarray(K, np.float64), 9),
                 np.zeros(0) if mask is None else np.asarray(mask, bool)):
        h.update(str(part.shape).encode())
        h.update(np.ascontiguousarray(part).tobytes())
    h.update(json.dumps(cfg, sort_keys=True).encode())
    if (kind := device_kind(device)) != "cpu":
        h.update(f"device={kind}".encode())
    return h.hexdigest()


def training_rays(images, T_nerf_cam, K, mask) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every unmasked pixel of every view as a ray: origins (P, 3), dirs (P, 3) with t = depth, rgb (P, 3) in [0, 1]."""
    n, H, W = images.shape[:3]
    origins, dirs = camera_rays(T_nerf_cam, K, H, W)
    keep = np.ones((H, W), bool) if mask is None else ~np.asarray(mask, bool)
    keep = np.broadcast_to(keep, (n, H, W))
    return origins[keep], dirs[keep], images[keep].astype(np.float32) / 255.0


@torch.no_grad()
def visibility_grid(field: Field, T_nerf_cam: np.ndarray, K: np.ndarray, H: int, W: int) -> torch.Tensor:
    """(o, o, o) bool: occupancy cells whose centre projects inside at least one training image, in front of it.

    Cells nobody saw can hold nothing the loss constrains; they are skipped forever (DVGO's mask cache).
    """
    o = field.config.occupancy_res
    c = (torch.arange(o, device=field.device, dtype=torch.float32) + 0.5) * (2.0 * EXTENT / o) - EXTENT
    zz, yy, xx = torch.meshgrid(c, c, c, indexing="ij")
    y = torch.stack([xx, yy, zz], dim=-1).reshape(-1, 3)
    x_world = uncontract(y) * field.half_extent + field.centre
    # Cells also count as seen if a neighbour's centre is (their corners reach into the frusta).
    T_cam_nerf = torch.linalg.inv(torch.as_tensor(T_nerf_cam, dtype=torch.float32, device=field.device))
    Kt = torch.as_tensor(K, dtype=torch.float32, device=field.device)
    seen = torch.zeros(len(y), dtype=torch.bool, device=field.device)
    for T in T_cam_nerf:  # a loop over the ~10–20 training views, not over rays
        p = x_world @ T[:3, :3].T + T[:3, 3]
        z = p[:, 2]
        uv = (p @ Kt.T)[:, :2] / z.clamp_min(1e-6)[:, None]
        margin = 0.1 * W
        seen |= (z > field.config.near) & (uv[:, 0] > -margin) & (uv[:, 0] < W + margin) & \
                (uv[:, 1] > -margin) & (uv[:, 1] < H + margin)
    seen = seen.reshape(o, o, o)
    return torch.nn.functional.max_pool3d(seen[None, None].float(), 3, stride=1, padding=1)[0, 0] > 0


def _psnr_of(mses: list[torch.Tensor]) -> float:
    return float(-10 * np.log10(max(float(torch.stack(mses).mean()), 1e-10)))


@torch.no_grad()
def add_tv_grad_(grid: torch.Tensor, weight: float, buf: torch.Tensor | None = None) -> None:
    """Add ∂/∂x of ``weight · Σ_axis mean((x_{i+1} − x_i)²)`` (total variation, DVGO) to ``grid.grad`` in place.

    Written by hand: autograd over the whole (1, C, D, H, W) grid costs several times more on CPU. ``buf``, a
    flat float tensor of at least ``grid.numel()`` elements reused across calls, holds the differences: a fresh
    grid-sized temporary per axis costs page faults, and the scaled adds need no extra pass (a 192³ colour grid:
    75 instead of 179 ms per call).
    """
    if grid.grad is None:
        grid.grad = torch.zeros_like(grid)
    if buf is None or buf.numel() < grid.numel():
        buf = grid.new_empty(grid.numel())
    for dim in (2, 3, 4):
        n = grid.shape[dim]
        hi, lo = grid.narrow(dim, 1, n - 1), grid.narrow(dim, 0, n - 1)
        d = buf[: hi.numel()].view(hi.shape)
        torch.sub(hi, lo, out=d)
        c = 2.0 * weight / d.numel()
        grid.grad.narrow(dim, 1, n - 1).add_(d, alpha=c)
        grid.grad.narrow(dim, 0, n - 1).sub_(d, alpha=c)


def _resolution_at(config: FieldConfig, step: int) -> int:
    res = config.grid_schedule[0][1]
    for frac, r in config.grid_schedule:
        if step >= int(frac * config.steps):
            res = r
    return int(res)


def _optimizer(field: Field, config: FieldConfig, lr_scale: float) -> torch.optim.Optimizer:
    groups = [
        {"params": [field.density], "lr": config.lr_density * lr_scale, "base_lr": config.lr_density},
        {"params": [field.features, field.background], "lr": config.lr_color * lr_scale, "base_lr": config.lr_color},
    ]
    fused = field.device.type in ("cpu", "cuda")
    return torch.optim.Adam(groups, betas=(0.9, 0.99), eps=1e-15, fused=fused)


def fit(images, T_nerf_cam, K, mask=None, config: FieldConfig | None = None, device=None, quiet: bool = False,
        progress_desc: str = "nerf", box_frusta=None) -> Field:
    """Train a field on posed views (Alg. 1 line 4).

    Args:
        images: (N, H, W, 3) uint8 training views.
        T_nerf_cam: (N, 4, 4) OpenCV camera-to-field poses (in simulation the field frame is world).
        K: (3, 3) intrinsics.
        mask: (H, W) bool, 1 = gripper pixel, excluded from training (paper §3.3), or (N, H, W) one per view
            (e.g. a transforms.json whose frames have different masks); None keeps every pixel.
        config: :class:`FieldConfig` (default values if None).
        device: None → CUDA if available else CPU.
        box_frusta: (N,) bool, the views whose frusta size the inner box (default all; the others add their camera
            centres only): a demo's pre-demo scan views look in from farther away, and a box grown to their frusta
            would spend the grid's cells where no perturbed view of the demo looks.
    Returns:
        the trained :class:`Field` (grids rounded to the float16 precision its file stores);
        ``field.info`` holds ``fit_seconds``, ``steps`` and the final training PSNR.
    """
    config = config or FieldConfig()
    images = np.asarray(images)
    if images.ndim != 4 or images.shape[-1] != 3 or images.dtype != np.uint8:
        raise ValueError(f"images must be (N, H, W, 3) uint8, got {images.shape} {images.dtype}")
    T_nerf_cam = np.asarray(T_nerf_cam, dtype=np.float64).reshape(-1, 4, 4)
    if len(T_nerf_cam) != len(images):
        raise ValueError(f"{len(images)} images but {len(T_nerf_cam)} poses")
    K = np.asarray(K, dtype=np.float64)
    n, H, W = images.shape[:3]
    if mask is not None and np.asarray(mask).shape not in ((H, W), (n, H, W)):
        raise ValueError(f"mask must be {(H, W)} or {(n, H, W)}, got {np.asarray(mask).shape}")
    dev = resolve_device(device)
    start = time.perf_counter()
    torch.manual_seed(config.seed)
    gen = torch.Generator(device=dev).manual_seed(config.seed)

    centre, half = inner_box(T_nerf_cam, K, H, W, config.inner_depth, box_frusta)
    field = Field(config, centre, half, _resolution_at(config, 0), device=dev)
    field.input_hash = input_hash(images, T_nerf_cam, K, mask, config, dev)
    o_np, d_np, c_np = training_rays(images, T_nerf_cam, K, mask)
    if len(o_np) == 0:
        raise ValueError("the mask hides every pixel: nothing to train on")
    origins = torch.as_tensor(o_np, dtype=torch.float32, device=dev)
    dirs = torch.as_tensor(d_np, dtype=torch.float32, device=dev)
    target = torch.as_tensor(c_np, dtype=torch.float32, device=dev)
    with torch.no_grad():  # start the background at the mean colour of what the cameras saw
        field.background.copy_(torch.logit(target.mean(0).clamp(0.02, 0.98)))
    visible = visibility_grid(field, T_nerf_cam, K, H, W)
    field.occupancy.copy_(visible)

    # Fixed sample points per training ray (each ray with its own seeded stratification offset): the
    # contraction is computed once here instead of at every step.
    jitter = torch.rand(len(origins), 1, generator=gen, device=dev)
    ys, sds, cells, vds = [], [], [], []
    for lo in range(0, len(origins), 1 << 15):
        rays = field.normalise_rays(origins[lo:lo + (1 << 15)], dirs[lo:lo + (1 << 15)])
        y_mid, s_delta, _ = field.ray_samples(rays, jitter[lo:lo + (1 << 15)])
        ys.append(y_mid)
        sds.append(s_delta)
        cells.append(field.occupancy_cells(y_mid).int())
        vds.append(rays.viewdirs)
    y_all, sd_all, cell_all, vd_all = torch.cat(ys), torch.cat(sds), torch.cat(cells), torch.cat(vds)
    del ys, sds, cells, vds

    field.train()
    opt = _optimizer(field, config, 1.0)
    tv_buf = torch.empty(0, device=dev)
    mse_hist: list[torch.Tensor] = []
    steps_done = 0
    bar = progress_bar(quiet, "psnr", transient=True)
    task = bar.add_task(progress_desc, total=config.steps, psnr="")
    bar.start()
    for step in range(config.steps):
        res = _resolution_at(config, step)
        if res != field.resolution:
            field.upsample(res)
            opt = _optimizer(field, config, config.lr_decay ** (step / config.steps))
        lr_scale = config.lr_decay ** (step / config.steps)
        for g in opt.param_groups:
            g["lr"] = g["base_lr"] * lr_scale

        idx = torch.randint(len(origins), (config.rays_per_step,), generator=gen, device=dev)
        s_delta = sd_all[idx]
        bg = torch.rand(len(idx), 3, generator=gen, device=dev) if config.random_background else None
        rgb, weights = field.composite(y_all[idx], s_delta, vd_all[idx], cell_all[idx].long(), background=bg)
        mse = torch.mean((rgb - target[idx]) ** 2)
        loss = mse
        if config.opacity_entropy > 0:
            # Rays are either blocked by a surface or see the background, not a fog of both (DVGO).
            bg = (1.0 - weights.sum(-1)).clamp(1e-6, 1 - 1e-6)
            loss = loss + config.opacity_entropy * (-(bg * bg.log() + (1 - bg) * (1 - bg).log())).mean()
        if config.distortion > 0:
            sd = s_delta / DENSITY_UNIT
            s_mid = torch.cumsum(sd, dim=-1) - 0.5 * sd
            loss = loss + config.distortion * distortion_loss(weights, s_mid, sd).mean()
        opt.zero_grad(set_to_none=False)  # keep the grid-sized buffers: fresh ones cost page faults per step
        loss.backward()
        if step % config.tv_every == 0 and step < config.tv_until * config.steps:
            if tv_buf.numel() < field.features.numel():  # the larger grid (C ≥ 3 channels); grows on upsampling
                tv_buf = field.features.new_empty(field.features.numel())
            add_tv_grad_(field.density, config.tv_density * config.tv_every, tv_buf)
            if config.tv_color > 0:
                add_tv_grad_(field.features, config.tv_color * config.tv_every, tv_buf)
        opt.step()
        mse_hist.append(mse.detach())
        steps_done = step + 1
        if step >= config.occupancy_warmup and step % config.occupancy_every == 0:
            field.update_occupancy(visible)
        if step % 25 == 0:
            bar.update(task, psnr=f"{_psnr_of(mse_hist[-25:]):.1f} dB")
        bar.advance(task)
        if config.max_seconds is not None and time.perf_counter() - start > config.max_seconds:
            break
    bar.stop()
    field.quantise_()
    field.eval()
    field.info = {
        "fit_seconds": time.perf_counter() - start,
        "steps": steps_done,
        "train_psnr": _psnr_of(mse_hist[-25:]),
        "views": int(n),
        "device": str(dev),
        "threads": torch.get_num_threads(),
    }
    return field
