"""The baked point renderer (:mod:`spartn.nerf.splat`) against volume rendering of the same field."""

import numpy as np
import pytest

from spartn.nerf import render
from spartn.nerf.metrics import psnr
from spartn.nerf.splat import bake, nearest_sources, render_splat
from tests.nerf.test_render_fast import _perturbed


@pytest.fixture(scope="module")
def fitted(tiny_scene, fitted_field):
    views, _ = tiny_scene
    return views, fitted_field, bake(fitted_field, views.T_world_cam, views.K, 32, 32, views.mask)


def test_splat_agrees_with_volume_rendering_at_perturbed_views(fitted):
    views, field, baked = fitted
    T = _perturbed(views.T_world_cam, seed=2)
    vol, _ = render(field, T, views.K, 32, 32)
    fast, holes = render_splat(field, baked, T, views.K, 32, 32)
    assert fast.shape == vol.shape and fast.dtype == np.uint8
    assert holes.mean() < 0.2  # most pixels come from points
    assert psnr(fast, vol, views.mask) > 30.0
    # Ray-marched holes are the volume render itself.
    np.testing.assert_allclose(fast[holes].astype(int), vol[holes].astype(int), atol=1)


def test_uncovered_views_fall_back_to_volume_rendering(fitted):
    """A target looking away from every source view has no points: every pixel is ray-marched."""
    views, field, baked = fitted
    T = views.T_world_cam[0].copy()
    T[:3, :3] = T[:3, :3] @ np.diag([-1.0, 1.0, -1.0])  # turned round
    fast, holes = render_splat(field, baked, T, views.K, 32, 32)
    vol, _ = render(field, T, views.K, 32, 32)
    assert holes.all()
    np.testing.assert_allclose(fast.astype(int), vol.astype(int), atol=1)


def test_bake_drops_masked_pixels_and_thin_rays(fitted):
    views, field, _ = fitted
    full = bake(field, views.T_world_cam[:1], views.K, 32, 32, None, scale=1.0, margin=0.0)
    masked = bake(field, views.T_world_cam[:1], views.K, 32, 32, views.mask, scale=1.0, margin=0.0)
    assert masked.num_points <= full.num_points - int(views.mask.sum()) + 0  # gripper pixels bake nothing
    assert full.num_points <= 32 * 32
    wide = bake(field, views.T_world_cam[:1], views.K, 32, 32, views.mask, scale=2.0, margin=0.25)
    assert wide.num_points > 3 * masked.num_points


def test_nearest_sources_prefers_position_then_direction():
    T = np.repeat(np.eye(4)[None], 3, axis=0)
    T[1, :3, 3] = [0.0, 0.0, 0.01]
    T[2, :3, 3] = [0.0, 0.0, 0.10]
    target = np.eye(4)
    target[:3, 3] = [0.0, 0.0, 0.02]
    assert list(nearest_sources(T, target, 2)) == [1, 0]
