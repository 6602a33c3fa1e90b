"""Fixtures for the field tests: a tiny PyBullet scene (32×32 views along an approach) and a tiny config."""

from __future__ import annotations

import pytest
import torch

from spartn.nerf import FieldConfig


def tiny_config(**kw) -> FieldConfig:
    """Small enough to fit in a few seconds on one shared core."""
    base = dict(steps=150, rays_per_step=1024, grid_schedule=((0.0, 32), (0.5, 48)), occupancy_res=32,
                occupancy_warmup=24, occupancy_every=8, n_inner=32, n_outer=8, inner_depth=0.3)
    base.update(kw)
    return FieldConfig(**base)


@pytest.fixture(autouse=True)
def one_thread():
    """One torch thread: deterministic reductions and no spin-waiting on the shared cores."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_scene():
    """(views, oracle render function) of a 32×32 synthetic scene with 10 approach views."""
    from spartn.bench.scenes import ObjectScene

    scene = ObjectScene(seed=3, size=32)
    views = scene.demo_views(10)
    yield views, scene
    scene.close()


@pytest.fixture(scope="session")
def fitted_field(tiny_scene):
    """The tiny scene's field at :func:`tiny_config` (shared by the renderer tests)."""
    from spartn.nerf import fit

    views, _ = tiny_scene
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return fit(views.images, views.T_world_cam, views.K, views.mask, tiny_config(), quiet=True)
    finally:
        torch.set_num_threads(before)
