"""Volume-rendering quadrature: weights are a partition of (at most) one, and match hand examples."""

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spartn.nerf.volrend import (
    accumulate_along_rays,
    composite_background,
    distortion_loss,
    render_weight_from_alpha,
    render_weight_from_density,
)


def test_hand_example():
    # Two unit intervals, sigma = ln 2 each: alpha = 1/2, T = [1, 1/2], w = [1/2, 1/4].
    t0, t1 = torch.tensor([[0.0, 1.0]]), torch.tensor([[1.0, 2.0]])
    w, T, a = render_weight_from_density(t0, t1, torch.full((1, 2), math.log(2.0)))
    assert torch.allclose(a, torch.tensor([[0.5, 0.5]]))
    assert torch.allclose(T, torch.tensor([[1.0, 0.5]]))
    assert torch.allclose(w, torch.tensor([[0.5, 0.25]]))
    rgb = accumulate_along_rays(w, torch.tensor([[[1.0, 0, 0], [0, 1.0, 0]]]))
    assert torch.allclose(rgb, torch.tensor([[0.5, 0.25, 0.0]]))
    out = composite_background(rgb, accumulate_along_rays(w), torch.tensor([0.0, 0.0, 1.0]))
    assert torch.allclose(out, torch.tensor([[0.5, 0.25, 0.25]]))


def test_opaque_sample_hides_the_rest():
    w, _, _ = render_weight_from_density(torch.tensor([[0.0, 1.0, 2.0]]), torch.tensor([[1.0, 2.0, 3.0]]),
                                         torch.tensor([[0.0, 1e4, 5.0]]))
    assert torch.allclose(w, torch.tensor([[0.0, 1.0, 0.0]]))


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 50), min_size=1, max_size=20), st.lists(st.floats(0.001, 1), min_size=20, max_size=20))
def test_weights_sum_at_most_one_and_match_alpha_form(sigmas, deltas):
    n = len(sigmas)
    d = torch.tensor(deltas[:n], dtype=torch.float64)[None]
    t_end = torch.cumsum(d, -1)
    w, T, a = render_weight_from_density(t_end - d, t_end, torch.tensor(sigmas, dtype=torch.float64)[None])
    assert (w >= 0).all()
    assert float(w.sum()) <= 1.0 + 1e-9
    assert math.isclose(float(w.sum()), 1.0 - float(T[0, -1] * (1 - a[0, -1])), abs_tol=1e-9)
    w2, _ = render_weight_from_alpha(a)
    assert torch.allclose(w, w2, atol=1e-6)


def test_distortion_prefers_one_compact_surface():
    s_mid = torch.tensor([[0.5, 1.5, 2.5, 3.5]])
    delta = torch.ones(1, 4)
    compact = distortion_loss(torch.tensor([[0.0, 1.0, 0.0, 0.0]]), s_mid, delta)
    spread = distortion_loss(torch.tensor([[0.5, 0.0, 0.0, 0.5]]), s_mid, delta)
    # Hand values: compact = 1/3 · 1² · 1; spread = 2·0.5·0.5·3 + 1/3·(0.25 + 0.25).
    assert torch.allclose(compact, torch.tensor([1 / 3]))
    assert torch.allclose(spread, torch.tensor([1.5 + 1 / 6]))
