"""Camera poses of Algorithm 1 lines 4–5: calibration, COLMAP via pycolmap, and the Eq. 8–10 alignment.

Public API (see docs/poses.md):
  * :func:`camera_poses` → :class:`PoseSolution` — what the NeRF and augmentation stages call.
  * :func:`colmap_poses` → :class:`ColmapResult`; :func:`calibration_poses`; :func:`align` → :class:`Alignment`.
  * :func:`estimate_gripper_mask` / :func:`estimate_mask_file` — the gripper mask M from the data.
"""

from spartn.poses.align import Alignment, align, calibration_poses, corrupt_poses, pose_errors
from spartn.poses.colmap import ColmapError, ColmapResult, colmap_poses
from spartn.poses.mask import estimate_gripper_mask, estimate_mask_file, iou
from spartn.poses.solution import PoseError, PoseSolution, calibration_solution, camera_poses

__all__ = [
    "Alignment",
    "ColmapError",
    "ColmapResult",
    "PoseError",
    "PoseSolution",
    "align",
    "calibration_poses",
    "calibration_solution",
    "camera_poses",
    "colmap_poses",
    "corrupt_poses",
    "estimate_gripper_mask",
    "estimate_mask_file",
    "iou",
    "pose_errors",
]
