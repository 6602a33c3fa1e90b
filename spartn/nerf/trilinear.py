"""Trilinear lookups of the dense voxel grids, with a scatter backward: the trainer's hot path on CPU.

``F.grid_sample`` gives the same numbers (``align_corners=True``, ``padding_mode="border"``), but on CPU its 3-D
kernel has no SIMD path and its backward allocates and zeroes a gradient the size of the whole grid at every
call (fresh pages: ~23 ms of each 128³ training step went to page faults). Here a lookup is split into

* :func:`corners` — the 8 corner node indices and trilinear weights of every point, computed once per
  point and shared by the density and the colour grid;
* :func:`gather` — per channel, ``F.embedding_bag`` (a vectorised weighted sum of 8 table rows) over the
  channel seen as a ``(nodes, 1)`` table. Its backward ``index_add_``\\ s ``w · ∂L/∂out`` into ``grid.grad`` in
  place, one channel per task (1-D scatters were the fastest CPU variant measured; ``index_add_`` is serial,
  so the channels are spread over the torch threads), the same way :func:`spartn.nerf.train.add_tv_grad_`
  adds the TV gradient: no grid-sized tensor is allocated per step. (One ``embedding_bag`` over a
  channels-last ``(nodes, C)`` table is 4× faster forward, but then the per-channel scatters share cache
  lines between threads and Adam copies channels-last parameters: measured no faster per fit.)

Because the backward writes into ``grid.grad`` instead of returning a gradient, :func:`gather` is for training
(``loss.backward()`` then an optimiser step); ``torch.autograd.grad`` would not see the grid's gradient.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

import torch
import torch.nn.functional as F


def corners(g: torch.Tensor, resolution: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Corner nodes and weights of the trilinear lookup at grid coordinates g (P, 3) in [-1, 1] (x, y, z).

    Coordinates follow ``grid_sample(align_corners=True, padding_mode="border")``: −1 and 1 are the centres of
    the first and last nodes, points outside are clamped onto the border.
    Returns idx (P, 8) int64 flat node indices ``(z·R + y)·R + x`` and w (P, 8) weights summing to 1.
    """
    r = int(resolution)
    x = g.T.add(1.0).mul_(0.5 * (r - 1)).clamp_(0.0, r - 1.0)  # (3, P) node coordinates
    x0 = x.floor().clamp_(max=r - 2.0)
    f = x.sub_(x0)  # (3, P) fractions in [0, 1]
    base = x0[2].mul(r).add_(x0[1]).mul_(r).add_(x0[0]).long()
    offs = torch.tensor([0, 1, r, r + 1, r * r, r * r + 1, r * r + r, r * r + r + 1], device=g.device)
    idx = base[:, None] + offs
    h = 1.0 - f
    zy = (h[2] * h[1], h[2] * f[1], f[2] * h[1], f[2] * f[1])  # contiguous (P,) products: broadcasting over
    w = torch.stack([p * q for p in zy for q in (h[0], f[0])], dim=1)  # tiny inner dims is slow on CPU
    return idx, w


def _tables(grid: torch.Tensor) -> list[torch.Tensor]:
    """A contiguous (1, C, R, R, R) grid → its C channels as (R³, 1) node tables (views)."""
    if not grid.is_contiguous():
        raise ValueError("spartn.nerf.trilinear needs a contiguous (1, C, R, R, R) grid")
    return [ch[:, None] for ch in grid.view(grid.shape[1], -1)]


def _forward(grids, idx: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    cols = [F.embedding_bag(idx, table, per_sample_weights=w, mode="sum") for grid in grids for table in _tables(grid)]
    return cols[0] if len(cols) == 1 else torch.cat(cols, dim=1)


_POOLS: dict[tuple[int, int], ThreadPoolExecutor] = {}


def _scatter_pool(threads: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``threads`` threads (rebuilt in a forked child, whose copy has no threads)."""
    key = (os.getpid(), threads)
    if key not in _POOLS:
        _POOLS[key] = ThreadPoolExecutor(max_workers=threads, thread_name_prefix="spartn-scatter")
    return _POOLS[key]


class _Gather(torch.autograd.Function):
    @staticmethod
    def forward(ctx, idx, w, *grids):
        ctx.save_for_backward(idx, w)
        ctx.grids = grids
        return _forward([g.detach() for g in grids], idx, w)

    @staticmethod
    def backward(ctx, grad_out):
        idx, w = ctx.saved_tensors
        flat = idx.reshape(-1)
        jobs = []
        for grid in ctx.grids:
            if grid.grad is None:
                grid.grad = torch.zeros_like(grid)
            jobs.extend(col for table in _tables(grid.grad) for col in table.unbind(1))
        grad_out = grad_out.T.contiguous()  # (C_total, P)
        # The products here, on the calling thread: an ATen op that goes parallel on a pool thread starts a
        # second OpenMP team, whose spinning threads then halved the speed of everything after the fit.
        vals = [(w * grad_out[k, :, None]).reshape(-1) for k in range(len(jobs))]

        def scatter(k: int) -> None:  # one channel: a serial 1-D index_add_, deterministic at any thread count
            jobs[k].index_add_(0, flat, vals[k])

        # index_add_ is single-threaded on CPU; channels are independent, so spread them over the torch threads.
        n = min(torch.get_num_threads(), len(jobs)) if idx.device.type == "cpu" else 1
        if n > 1:
            list(_scatter_pool(n).map(scatter, range(len(jobs))))
        else:
            for k in range(len(jobs)):
                scatter(k)
        return (None, None) + (None,) * len(ctx.grids)


def gather(grids, idx: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """Trilinear values (P, ΣC) of one or more (1, C, R, R, R) grids of one resolution at :func:`corners`
    ``(idx, w)``, their channels concatenated in order.

    Differentiable in the grids only, with the gradients accumulated straight into ``grid.grad`` (module
    docstring).
    """
    grids = (grids,) if isinstance(grids, torch.Tensor) else tuple(grids)
    if torch.is_grad_enabled() and any(g.requires_grad for g in grids):
        return _Gather.apply(idx, w, *grids)
    return _forward(grids, idx, w)
