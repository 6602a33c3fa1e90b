"""The dataset's vocabulary (DESIGN.md §3): keys, the ``Demo`` and ``CameraInfo`` records, the error type.

Inputs of Algorithm 1: the demonstrations τ = {(I_k, T_world_ee_k), a_k}, T_ee_cam and the gripper mask M.
Only :mod:`spartn.data.validate` decides whether a file obeys the rules; this module names them.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field

import numpy as np

from spartn.errors import DatasetError, StaleArtefactError  # noqa: F401  (raised here before spartn.errors existed)

SPARTN_VERSION = "0.1.0"

CAMERA_NAME = "robot0_eye_in_hand"
IMAGE_KEY = "robot0_eye_in_hand_image"
DEPTH_KEY = "robot0_eye_in_hand_depth"
EEF_POS_KEY = "robot0_eef_pos"
EEF_QUAT_KEY = "robot0_eef_quat"
GRIPPER_QPOS_KEY = "robot0_gripper_qpos"
GRIPPER_MASK_PATH = "spartn/gripper_mask"
#: Extra per-sample arrays of an augmented file (DESIGN §3).
AUGMENT_KEYS = ("source_step", "perturbation")


@dataclass
class CameraInfo:
    """The wrist camera: intrinsics K (3, 3), hand-eye ``T_ee_cam`` (4, 4, OpenCV axes), image size."""

    K: np.ndarray
    T_ee_cam: np.ndarray
    height: int
    width: int

    def to_json(self) -> str:
        return json.dumps(
            {
                CAMERA_NAME: {
                    "intrinsics": np.asarray(self.K, dtype=float).tolist(),
                    "extrinsics": np.asarray(self.T_ee_cam, dtype=float).tolist(),
                    "height": int(self.height),
                    "width": int(self.width),
                }
            }
        )

    @classmethod
    def from_json(cls, text: str) -> CameraInfo:
        """Parse robomimic's ``camera_info`` attribute; raises ``KeyError``/``ValueError`` on bad content."""
        info = json.loads(text)[CAMERA_NAME]
        K = np.asarray(info["intrinsics"], dtype=np.float64)
        T = np.asarray(info["extrinsics"], dtype=np.float64)
        if K.shape != (3, 3) or T.shape != (4, 4):
            raise ValueError(f"intrinsics must be 3x3 and extrinsics 4x4, got {K.shape} and {T.shape}")
        return cls(K=K, T_ee_cam=T, height=int(info["height"]), width=int(info["width"]))


@dataclass
class Demo:
    """One demonstration (or the augmented samples made from one), arrays over N steps.

    ``T_world_ee`` is (N, 4, 4) float64; in the file it is stored as ``robot0_eef_pos`` + ``robot0_eef_quat``.
    ``actions`` are normalised (DESIGN §2). ``extras`` holds per-sample arrays such as ``source_step`` and
    ``perturbation`` of an augmented file; ``scan`` optional pre-demo views (§5.1): ``images``, ``T_world_ee``;
    ``attrs`` further per-demo attributes (dicts/lists are stored as JSON strings).
    """

    name: str
    images: np.ndarray
    T_world_ee: np.ndarray
    actions: np.ndarray
    gripper_qpos: np.ndarray | None = None
    rewards: np.ndarray | None = None
    dones: np.ndarray | None = None
    depth: np.ndarray | None = None
    object: str | None = None
    success: bool | None = None
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    scan: dict[str, np.ndarray] | None = None
    #: Further per-demo attributes (JSON-able), e.g. the sim scene needed to re-render it (``scene``).
    attrs: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.actions)

    def replace(self, **changes) -> Demo:
        return dataclasses.replace(self, **changes)

    def T_world_cam(self, camera: CameraInfo) -> np.ndarray:
        """(N, 4, 4) camera poses ``T_world_ee @ T_ee_cam`` (Alg. 1 line 4)."""
        return self.T_world_ee @ camera.T_ee_cam

    def static_window(self) -> np.ndarray:
        """Step indices before the gripper is first commanded closed (paper §3.3, static-scene heuristic)."""
        closed = np.flatnonzero(self.actions[:, 6] > 0)
        end = int(closed[0]) if len(closed) else len(self)
        return np.arange(end)


@dataclass
class DatasetMeta:
    """File-level attributes: the camera, the gripper mask M (H, W) bool, action_scale (7,), env_args."""

    camera: CameraInfo
    gripper_mask: np.ndarray
    action_scale: np.ndarray
    env_args: dict = field(default_factory=dict)
    attrs: dict = field(default_factory=dict)
    train: list[str] = field(default_factory=list)
    valid: list[str] = field(default_factory=list)


def demo_key(i: int) -> str:
    return f"demo_{i}"


def demo_index(name: str) -> int:
    return int(name.rsplit("_", 1)[1])
