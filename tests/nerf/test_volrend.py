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


def test_hand_example_with_unequal_intervals():
    # δ = [0.5, 2]: σδ = [ln 2, ln 4] gives α = [1/2, 3/4], T = [1, 1/2], w = [1/2, 3/8].
    t0, t1 = torch.tensor([[0.0, 0.5]]), torch.tensor([[0.5, 2.5]])
    w, T, a = render_weight_from_density(t0, t1, torch.tensor([[2 * math.log(2.0), math.log(2.0)]]))
    assert torch.allclose(a, torch.tensor([[0.5, 0.75]]))
    assert torch.allclose(T, torch.tensor([[1.0, 0.5]]))
    assert torch.allclose(w, torch.tensor([[0.5, 0.375]]))


def test_constant_density_over_unequal_intervals_is_the_exponential_law():
    """Constant σ over [0, L] cut into unequal pieces: opacity 1 − exp(−σL), and each piece's weight is the
    exact integral exp(−σ t_start) − exp(−σ t_end), whatever the partition."""
    sigma, edges = 0.7, torch.tensor([0.0, 0.1, 0.35, 0.75, 1.5], dtype=torch.float64)
    w, T, _ = render_weight_from_density(edges[None, :-1], edges[None, 1:], torch.full((1, 4), sigma,
                                                                                       dtype=torch.float64))
    assert math.isclose(float(accumulate_along_rays(w)), 1.0 - math.exp(-0.7 * 1.5), rel_tol=1e-12)
    exact = torch.exp(-sigma * edges[:-1]) - torch.exp(-sigma * edges[1:])
    assert torch.allclose(w[0], exact, rtol=1e-12, atol=0)
    assert torch.allclose(T[0], torch.exp(-sigma * edges[:-1]), rtol=1e-12, atol=0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 50), st.floats(0.001, 2.0)), min_size=1, max_size=20))
def test_weights_are_the_telescoped_optical_depth(samples):
    """Piecewise-constant σ with any interval lengths δ: w_i = exp(−Σ_{j<i} σ_j δ_j) − exp(−Σ_{j≤i} σ_j δ_j)
    (computed here in float64 numpy, independently of the module), and Σ w = 1 − exp(−Σ σ δ) ≤ 1."""
    import numpy as np

    sig = np.array([s for s, _ in samples])
    d = np.array([dd for _, dd in samples])
    t_end = np.cumsum(d)
    depth = np.concatenate([[0.0], np.cumsum(sig * d)])
    exact = np.exp(-depth[:-1]) - np.exp(-depth[1:])
    to = lambda x: torch.tensor(x, dtype=torch.float64)[None]  # noqa: E731
    w, T, a = render_weight_from_density(to(t_end - d), to(t_end), to(sig))
    np.testing.assert_allclose(w[0].numpy(), exact, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(T[0].numpy(), np.exp(-depth[:-1]), rtol=1e-9, atol=1e-300)
    np.testing.assert_allclose(a[0].numpy(), 1.0 - np.exp(-sig * d), rtol=1e-9, atol=1e-12)
    assert float(w.sum()) <= 1.0 + 1e-12


def test_distortion_with_unequal_intervals_matches_the_double_sum():
    w = torch.tensor([[0.5, 0.2, 0.3]], dtype=torch.float64)
    delta = torch.tensor([[1.0, 0.25, 2.0]], dtype=torch.float64)
    s_mid = torch.cumsum(delta, -1) - delta / 2
    # Direct O(S²) form of mip-NeRF 360's Eq. 15.
    wi, mi = w[0].tolist(), s_mid[0].tolist()
    inter = sum(wi[i] * wi[j] * abs(mi[i] - mi[j]) for i in range(3) for j in range(3))
    intra = sum(wi[i] ** 2 * delta[0, i].item() for i in range(3)) / 3
    assert torch.allclose(distortion_loss(w, s_mid, delta), torch.tensor([inter + intra], dtype=torch.float64))
    # And a hand value: w = [1/2, 1/2], m = [0.5, 2], δ = [1, 2] → 2·¼·1.5 + (¼·1 + ¼·2)/3 = 1.
    two = distortion_loss(torch.tensor([[0.5, 0.5]]), torch.tensor([[0.5, 2.0]]), torch.tensor([[1.0, 2.0]]))
    assert torch.allclose(two, torch.tensor([1.0]))


def test_every_ray_is_its_own_sum():
    """(n_rays, n_samples) in, one value per ray out: opacity (n_rays, 1), distortion (n_rays,)."""
    w = torch.tensor([[0.5, 0.25, 0.0], [0.0, 0.0, 1.0]])
    opacity = accumulate_along_rays(w)
    assert opacity.shape == (2, 1) and torch.allclose(opacity, torch.tensor([[0.75], [1.0]]))
    s_mid = torch.tensor([[0.5, 1.5, 2.5], [0.5, 1.5, 2.5]])
    delta = torch.ones(2, 3)
    # Ray 0: 2·(0.5·0.25·1) + (0.25 + 0.0625)/3; ray 1: one sample, 1/3.
    expected = torch.tensor([0.25 + 0.3125 / 3, 1 / 3])
    assert torch.allclose(distortion_loss(w, s_mid, delta), expected)
