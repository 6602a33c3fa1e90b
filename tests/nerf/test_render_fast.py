"""The packed renderer (default ``render``) against the reference dense renderer (``method="dense"``)."""

import dataclasses

import numpy as np
import pytest
import torch

from spartn.nerf import Field, render


def _perturbed(T: np.ndarray, seed: int = 0) -> np.ndarray:
    """(N, 4, 4) poses moved by up to 3 mm and rotated by up to ~0.2 rad about a random axis."""
    rng = np.random.default_rng(seed)
    out = T.copy()
    for i in range(len(T)):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        a = rng.uniform(0, 0.2)
        k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * k @ k
        out[i, :3, :3] = T[i, :3, :3] @ R
        out[i, :3, 3] += rng.uniform(-0.003, 0.003, size=3)
    return out


def _assert_close(a: np.ndarray, b: np.ndarray) -> None:
    diff = np.abs(a.astype(int) - b.astype(int)).max(axis=-1)
    assert np.mean(diff <= 2) >= 0.999, f"{np.mean(diff > 2):.4%} of pixels differ by more than 2/255"
    assert diff.max() <= 8


def test_packed_matches_dense(tiny_scene, fitted_field):
    views, _ = tiny_scene
    T = np.concatenate([views.T_world_cam, _perturbed(views.T_world_cam)])
    ref, ref_depth = render(fitted_field, T, views.K, 32, 32, method="dense")
    fast, fast_depth = render(fitted_field, T, views.K, 32, 32)
    _assert_close(fast, ref)
    # Depth differs only by what lies behind early-terminated rays (transmittance < 1e-3 of ≤ far).
    assert np.abs(fast_depth - ref_depth).max() <= 2e-3 * fitted_field.config.far + 1e-4


def test_packed_matches_dense_sh1(tiny_scene, fitted_field):
    """View-dependent colour: the fitted density with random SH features, both renderers."""
    views, _ = tiny_scene
    cfg = dataclasses.replace(fitted_field.config, color="sh1")
    f = Field(cfg, fitted_field.centre, fitted_field.half_extent, fitted_field.resolution)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        f.density.copy_(fitted_field.density)
        f.occupancy.copy_(fitted_field.occupancy)
        f.background.copy_(fitted_field.background)
        f.features.copy_(torch.randn(f.features.shape, generator=g))
    f.eval()
    T = _perturbed(views.T_world_cam, seed=1)
    ref, _ = render(f, T, views.K, 24, 24, method="dense")
    fast, _ = render(f, T, views.K, 24, 24)
    _assert_close(fast, ref)


def test_packed_is_deterministic_and_chunk_invariant(tiny_scene, fitted_field):
    views, _ = tiny_scene
    a, da = render(fitted_field, views.T_world_cam[:4], views.K, 32, 32)
    b, db = render(fitted_field, views.T_world_cam[:4], views.K, 32, 32)
    c, dc = render(fitted_field, views.T_world_cam[:4], views.K, 32, 32, batch=777)
    assert np.array_equal(a, b) and np.array_equal(da, db)
    assert np.array_equal(a, c) and np.array_equal(da, dc)


def test_unknown_method_is_rejected(tiny_scene, fitted_field):
    views, _ = tiny_scene
    with pytest.raises(ValueError, match="unknown render method"):
        render(fitted_field, views.T_world_cam[0], views.K, 8, 8, method="baked")
