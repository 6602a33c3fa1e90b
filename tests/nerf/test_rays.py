"""Rays and the contracted scene parametrisation."""

import numpy as np
import torch

from spartn.nerf.rays import (
    EXTENT,
    OUTER,
    camera_rays,
    contract,
    inner_box,
    pixel_directions,
    sample_depths,
    uncontract,
)


def test_contract_is_identity_inside_and_bounded_outside():
    x = torch.tensor([[0.3, -0.9, 0.1], [5.0, 0.0, 0.0], [-100.0, 20.0, 3.0]])
    y = contract(x)
    assert torch.allclose(y[0], x[0])
    assert y.abs().max() < EXTENT
    assert torch.allclose(y[1], torch.tensor([1.0 + OUTER * 0.8, 0.0, 0.0]))
    assert torch.allclose(uncontract(y), x, rtol=1e-4)


def test_pixel_rays_reproject_to_their_pixels():
    K = np.array([[40.0, 0, 16], [0, 40.0, 12], [0, 0, 1]])
    T = np.eye(4)
    T[:3, 3] = [0.1, 0.2, 0.3]
    o, d = camera_rays(T[None], K, 24, 32)
    assert o.shape == d.shape == (1, 24, 32, 3)
    p = d[0] * 2.0  # depth 2 in the camera frame (R = I): z = 2
    uv = (p @ K.T)[..., :2] / p[..., 2:]
    assert np.allclose(uv[5, 7], [7.5, 5.5])
    assert np.allclose(pixel_directions(K, 24, 32)[..., 2], 1.0)


def test_samples_span_near_to_far_and_increase():
    K = np.array([[16.0, 0, 16], [0, 16.0, 16], [0, 0, 1]])
    T = np.stack([np.eye(4), np.eye(4)])
    T[1, :3, 3] = [0.0, 0.0, 0.2]
    centre, half = inner_box(T, K, 32, 32, 0.3)
    assert np.all(np.abs(T[:, :3, 3] - centre) <= half + 1e-9)  # cameras inside the inner box
    o = torch.tensor((T[:, :3, 3] - centre) / half, dtype=torch.float32)
    d = torch.tensor(np.array([[0.0, 0.0, 1.0], [0.5, -0.5, 1.0]]) / half, dtype=torch.float32)
    t = sample_depths(o, d, 0.035, 2.0, 16, 8, jitter=torch.rand(2, 1))
    assert t.shape == (2, 25)
    assert torch.allclose(t[:, 0], torch.tensor(0.035)) and torch.allclose(t[:, -1], torch.tensor(2.0))
    assert (t[:, 1:] >= t[:, :-1]).all()
