"""The pre-demo scan (paper §5.1): wrist views from a fixed set of poses around the object, before the approach.

The paper's real-robot protocol: "we program the robot to collect a few images of the scene from a fixed set of
poses before the start of each demonstration". A perturbed view of the static window rotates in scene that no
approach frame saw (``spartn.nerf.audit.observed_pixels``); on the bundled benchmark most of it is background
above the table edge, seen by the early frames' borders. The scan gives the field those directions.

The pose set is fixed relative to the object's start position and the object→robot direction (azimuth 0°): one
camera high beyond the object (30° from the vertical, azimuth 180°, 0.3 m away), two at the sides on the robot's
side (60°, ±60°, 0.4 m) and two at the sides beyond it (60°, ±120°, 0.25 m), each looking at the object; then the
same five tilted by ±25° about the hand's x and y axes. Those distances are what the Panda reaches with the
camera looking at the object (poses straight between the object and the robot are out of its reach). ``k``
takes the first ``k`` (at most :data:`MAX_SCAN`): the five look-at views first, then one tilt of every position,
and so on. A pose the arm cannot reach (IK) is left out, so a demo can have fewer than ``k`` views.

How the views are made: the arm is not moved. Each view is the static scene rendered at the pose (the oracle
render) with the open fingers, which never move in the image, copied in from the start frame. The benchmark's
arm links are invisible, so that is the image the wrist camera takes at the pose (``observe`` equals the oracle
outside the gripper mask, ``tests/sim/test_scene.py``), and the demonstration that follows is the one collected
without a scan, byte for byte. On a robot the scan moves the arm, takes K pictures and comes back; links of the
arm that enter a view there are not in the demonstration's frames, so mask them or choose poses that avoid them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.geometry import make_pose
from spartn.sim.scene import ROBOT_BASE, look_at_pose

#: (polar angle from the vertical, azimuth from the object→robot direction, distance to the object): degrees, m.
SCAN_POSITIONS = ((30.0, 180.0, 0.3), (60.0, 60.0, 0.4), (60.0, -60.0, 0.4), (60.0, 120.0, 0.25),
                  (60.0, -120.0, 0.25))
#: Each position's tilts after its look-at view: rotation vectors about the hand's own axes (radians).
SCAN_TILTS = tuple(np.deg2rad(25.0) * np.array(v, dtype=np.float64)
                   for v in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0)))
MAX_SCAN = len(SCAN_POSITIONS) * (1 + len(SCAN_TILTS))
#: Lowest camera height above the table a scan pose may have (metres).
MIN_HEIGHT = 0.1


def check_scan_size(k: int) -> None:
    """Raise ``ValueError`` (``"scan: …"``) for a scan size ``k`` outside 0–:data:`MAX_SCAN`."""
    if not 0 <= int(k) <= MAX_SCAN:
        raise ValueError(f"scan: need 0 <= K <= {MAX_SCAN} views, got {k}")


def scan_poses(center, k: int, robot_base=ROBOT_BASE) -> np.ndarray:
    """(k, 4, 4) ``T_world_ee`` of the first ``k`` poses of the fixed scan set around ``center`` (the object's
    start position, world frame). Raises ``ValueError`` for ``k`` outside 0–:data:`MAX_SCAN`."""
    check_scan_size(k)
    center = np.asarray(center, dtype=np.float64)
    to_robot = np.arctan2(robot_base[1] - center[1], robot_base[0] - center[0])
    looks = []
    for polar, azimuth, radius in SCAN_POSITIONS:
        p, a = np.deg2rad(polar), to_robot + np.deg2rad(azimuth)
        pos = center + radius * np.array([np.sin(p) * np.cos(a), np.sin(p) * np.sin(a), np.cos(p)])
        pos[2] = max(pos[2], center[2] + MIN_HEIGHT)
        looks.append(look_at_pose(pos, center))
    poses = list(looks)
    for tilt in SCAN_TILTS:
        R = make_pose(Rotation.from_rotvec(tilt).as_matrix(), np.zeros(3))
        poses += [T @ R for T in looks]
    return np.stack(poses[: int(k)]) if k else np.zeros((0, 4, 4))


def scan_views(scene, k: int) -> dict[str, np.ndarray] | None:
    """The scan of the episode ``scene`` was just reset to: ``{"images": (S, H, W, 3) uint8, "T_world_ee":
    (S, 4, 4)}`` for the reachable ones of the first ``k`` scan poses (S ≤ k), or None for ``k == 0``.

    Reads the scene and renders only: the arm, the object and every random stream are left as they were, so a
    demo collected with a scan is the demo collected without one.
    """
    if not k:
        return None
    reachable = [T for T in scan_poses(scene.object_pose()[:3, 3], k) if scene.ik_reachable(T)]
    poses = np.stack(reachable) if reachable else np.zeros((0, 4, 4))
    start, _ = scene.observe()
    images = np.zeros((len(poses), *start.shape), np.uint8)
    if len(poses):
        mask = scene.gripper_mask()
        images[:], _ = scene.render_wrist(poses @ scene.T_ee_cam)
        images[:, mask] = start[mask]
    return {"images": images, "T_world_ee": poses}


__all__ = ["MAX_SCAN", "SCAN_POSITIONS", "SCAN_TILTS", "check_scan_size", "scan_poses", "scan_views"]
