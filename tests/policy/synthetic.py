"""Synthetic BC datasets written with the library's own writer: each image's stripes encode its action."""

from __future__ import annotations

import numpy as np

from spartn.data import CameraInfo, DatasetMeta, Demo, write_demos
from spartn.geometry import DEFAULT_ACTION_SCALE, pose_from_vector

SIZE = 32


def camera(size: int = SIZE) -> CameraInfo:
    K = np.array([[size / 2, 0, size / 2], [0, size / 2, size / 2], [0, 0, 1.0]])
    return CameraInfo(K=K, T_ee_cam=np.eye(4), height=size, width=size)


def stripes(action: np.ndarray, size: int = SIZE) -> np.ndarray:
    """(7,) normalised action → (size, size, 3) uint8: 7 vertical stripes, grey level (a + 1) / 2."""
    img = np.zeros((size, size, 3), np.uint8)
    edges = np.linspace(0, size, 8).astype(int)
    for k in range(7):
        img[:, edges[k]:edges[k + 1]] = np.uint8(round((action[k] + 1) / 2 * 255))
    return img


def synthetic_demos(n_demos: int, steps: int, seed: int, size: int = SIZE, offset: int = 0,
                    augmented: bool = False) -> list[Demo]:
    """``augmented``: give each demo ``source_step``/``perturbation`` so the file is an augmented set (§3)."""
    rng = np.random.default_rng(seed)
    demos = []
    for i in range(n_demos):
        pose = rng.uniform(-0.7, 0.7, (steps, 6))
        grip = np.where(rng.random(steps) < 0.5, -1.0, 1.0)
        actions = np.column_stack([pose, grip])
        demos.append(Demo(
            name=f"demo_{i + offset}",
            images=np.stack([stripes(a, size) for a in actions]),
            T_world_ee=pose_from_vector(rng.uniform(-0.3, 0.3, (steps, 6))),
            actions=actions,
            extras={"source_step": np.arange(steps), "perturbation": np.zeros((steps, 6))} if augmented else {},
        ))
    return demos


def write_synthetic(path, n_demos: int = 4, steps: int = 8, seed: int = 0, size: int = SIZE, valid_fraction=0.25,
                    offset: int = 0, augmented: bool = False):
    meta = DatasetMeta(camera=camera(size), gripper_mask=np.zeros((size, size), bool),
                       action_scale=DEFAULT_ACTION_SCALE)
    return write_demos(path, synthetic_demos(n_demos, steps, seed, size, offset, augmented), meta,
                       valid_fraction=valid_fraction)


#: A small network so CPU tests stay fast (the widths are config, the structure is App. D.1's).
SMALL_NET = {"conv_channels": (8, 16, 16, 16), "conv_fc": (64, 64), "head_hidden": (64, 64)}
