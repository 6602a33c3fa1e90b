"""spartn.nerf.trilinear against torch's own trilinear lookup (grid_sample), values and gradients."""

import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from spartn.nerf import trilinear


def _reference(grids, p):
    """grid_sample with the field's conventions; returns (P, ΣC) and the grids' gradients for a loss."""
    gs = [g.detach().clone().requires_grad_(True) for g in grids]
    out = torch.cat([F.grid_sample(g, p.reshape(1, 1, 1, -1, 3), mode="bilinear", padding_mode="border",
                                   align_corners=True).reshape(g.shape[1], -1).T for g in gs], dim=1)
    return out, gs


@settings(max_examples=15, deadline=None)
@given(res=st.integers(2, 12), channels=st.sampled_from([(1,), (3,), (1, 3), (1, 12)]), seed=st.integers(0, 10_000))
def test_gather_matches_grid_sample_values_and_gradients(res, channels, seed):
    gen = torch.Generator().manual_seed(seed)
    grids = [torch.randn(1, c, res, res, res, generator=gen) for c in channels]
    p = torch.rand(500, 3, generator=gen) * 2.6 - 1.3  # some points outside [-1, 1]: clamped to the border
    p[:4] = torch.tensor([[1.0, 1.0, 1.0], [-1.0, -1.0, -1.0], [1.0, -1.0, 0.0], [0.0, 0.0, 0.0]])
    ref, ref_grids = _reference(grids, p)
    go = torch.randn(ref.shape, generator=gen)
    (ref * go).sum().backward()

    params = [torch.nn.Parameter(g.clone()) for g in grids]
    idx, w = trilinear.corners(p, res)
    assert torch.allclose(w.sum(1), torch.ones(len(p)), atol=1e-6)
    out = trilinear.gather(params, idx, w)
    assert out.shape == ref.shape
    assert torch.allclose(out, ref, atol=1e-5)
    (out * go).sum().backward()
    for mine, theirs in zip(params, ref_grids, strict=True):
        assert torch.allclose(mine.grad, theirs.grad, atol=1e-5)


def test_backward_accumulates_into_existing_grad_and_is_thread_count_independent():
    gen = torch.Generator().manual_seed(0)
    grid = torch.randn(1, 3, 16, 16, 16, generator=gen)
    p = torch.rand(20_000, 3, generator=gen) * 2 - 1
    go = torch.randn(len(p), 3, generator=gen)
    idx, w = trilinear.corners(p, 16)
    grads = []
    threads = torch.get_num_threads()
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            param = torch.nn.Parameter(grid.clone())
            for _ in range(2):  # two backward passes add up, like two autograd uses of a parameter
                (trilinear.gather(param, idx, w) * go).sum().backward()
            grads.append(param.grad.clone())
    finally:
        torch.set_num_threads(threads)
    once = torch.nn.Parameter(grid.clone())
    (trilinear.gather(once, idx, w) * go).sum().backward()
    assert torch.allclose(grads[0], 2 * once.grad, atol=1e-5)
    assert torch.equal(grads[0], grads[1])  # one serial scatter per channel: bit-identical at any thread count


def test_gather_without_grad_and_rejects_non_contiguous_grids():
    grid = torch.randn(1, 2, 5, 5, 5)
    idx, w = trilinear.corners(torch.zeros(3, 3), 5)
    with torch.no_grad():
        out = trilinear.gather(torch.nn.Parameter(grid), idx, w)
    assert torch.allclose(out, grid[0, :, 2, 2, 2].expand(3, 2))
    with pytest.raises(ValueError, match="contiguous"):
        trilinear.gather(grid.transpose(2, 4), idx, w)
