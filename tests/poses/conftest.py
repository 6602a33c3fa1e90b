"""Fixtures of the pose tests: one small textured synthetic scene (rendered once per session, ~1 s)."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.bench.scenes import render_scene, synthetic_demo
from spartn.data import DatasetMeta, write_demos
from spartn.geometry import DEFAULT_ACTION_SCALE


@pytest.fixture(scope="session")
def scene():
    """12 wrist-like frames + 6 scan views of a textured table, 96², with a painted gripper."""
    return render_scene(n_frames=12, size=96, seed=0, n_scan=6)


@pytest.fixture(scope="session")
def colmap_result(scene):
    from spartn.poses import colmap_poses

    return colmap_poses(scene.images, K=scene.K, mask=scene.gripper_mask, seed=0)


@pytest.fixture
def scene_file(tmp_path, scene):
    """The scene as a one-demo DESIGN §3 file (T_ee_cam = I, gripper open throughout)."""
    demo, camera = synthetic_demo(scene)
    demo = demo.replace(scan=None)
    meta = DatasetMeta(camera=camera, gripper_mask=scene.gripper_mask, action_scale=DEFAULT_ACTION_SCALE)
    return write_demos(tmp_path / "scene.hdf5", [demo], meta), demo, camera


def random_poses(rng: np.random.Generator, n: int) -> np.ndarray:
    from spartn.geometry import pose_from_vector

    return pose_from_vector(np.column_stack([rng.uniform(-0.3, 0.3, (n, 3)), rng.uniform(-1, 1, (n, 3))]))
