"""Shared fixtures: a small, valid DESIGN §3 dataset made with the library's own writer."""

from __future__ import annotations

import numpy as np
import pytest

from spartn.data import CameraInfo, DatasetMeta, Demo, write_demos
from spartn.geometry import DEFAULT_ACTION_SCALE, clip_action, encode_action, pose_from_vector


def make_camera(h: int = 24, w: int = 32) -> CameraInfo:
    K = np.array([[w / 2, 0, w / 2], [0, w / 2, h / 2], [0, 0, 1.0]])
    T_ee_cam = pose_from_vector(np.array([0.0, -0.05, -0.1, 0.1, 0.0, 0.0]))
    return CameraInfo(K=K, T_ee_cam=T_ee_cam, height=h, width=w)


def make_demo(rng: np.random.Generator, i: int, n: int, camera: CameraInfo) -> Demo:
    T_world_ee = pose_from_vector(np.column_stack([rng.uniform(-0.3, 0.3, (n, 3)), rng.uniform(-1, 1, (n, 3))]))
    rel = pose_from_vector(np.column_stack([rng.uniform(-0.03, 0.03, (n, 3)), rng.uniform(-0.2, 0.2, (n, 3))]))
    gripper = np.where(np.arange(n) >= n - 2, 1.0, -1.0)
    actions, _ = clip_action(encode_action(rel, gripper, DEFAULT_ACTION_SCALE))
    return Demo(
        name=f"demo_{i}",
        images=rng.integers(0, 256, (n, camera.height, camera.width, 3), dtype=np.uint8),
        T_world_ee=T_world_ee,
        actions=actions,
        gripper_qpos=np.full((n, 2), 0.04),
        object=f"obj_{i % 2}",
        success=bool(i % 3),
        attrs={"scene": {"seed": i, "object_pose": [0.1, 0.2, 0.3]}},
    )


@pytest.fixture
def camera() -> CameraInfo:
    return make_camera()


@pytest.fixture
def small_dataset(tmp_path, camera):
    rng = np.random.default_rng(0)
    demos = [make_demo(rng, i, n, camera) for i, n in enumerate([5, 7, 6, 4])]
    mask = np.zeros((camera.height, camera.width), bool)
    mask[-5:, 10:22] = True
    meta = DatasetMeta(camera=camera, gripper_mask=mask, action_scale=DEFAULT_ACTION_SCALE, env_args={"env": "test"})
    path = write_demos(tmp_path / "demos.hdf5", demos, meta, valid_fraction=0.25)
    return path, demos, meta
