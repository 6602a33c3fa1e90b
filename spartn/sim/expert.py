"""The scripted grasping expert (DESIGN §5) that produces the demonstrations τ of Algorithm 1 (line 1).

It picks one of the object's precomputed antipodal grasps (:mod:`spartn.sim.grasps`) that is reachable, clears
the table and needs the least rotation from the current hand pose, then moves along a straight SE(3) path: to a
pre-grasp 8 cm back along the approach axis, down the axis to the grasp, close. Every call re-plans from the
current state, so the expert labels any visited state (DART's noisy states, DAgger's policy states).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.geometry import GRIPPER_CLOSE, GRIPPER_OPEN, clip_action, encode_action, invert, make_pose
from spartn.sim.grasps import gripper_corners, load_grasps
from spartn.sim.scene import IK_TOLERANCE_POS, IK_TOLERANCE_ROT, TABLE_TOP_Z, pose_error

STANDOFF = 0.08
MAX_STEP_POS = 0.025
MAX_STEP_ROT = 0.12
AT_GRASP_POS = 0.004
AT_GRASP_ROT = 0.05
ON_LINE_POS = 0.006
ON_LINE_ROT = 0.06
TABLE_CLEARANCE = 0.001
STALL_STEPS = 3
FLAT_TIP_CLEARANCE = 0.0015


def _rz(theta: float) -> np.ndarray:
    return make_pose(Rotation.from_euler("z", theta).as_matrix(), np.zeros(3))


def step_towards(T_ee_target: np.ndarray, max_pos: float = MAX_STEP_POS, max_rot: float = MAX_STEP_ROT):
    """The relative action ``T_ee_eedes`` covering 1/n of the straight SE(3) path to ``T_ee_target``.

    n = ⌈max(|t| / max_pos, |θ| / max_rot)⌉ (≥ 1), translation and rotation vector both scaled by 1/n, so the
    EE moves on a straight line with its rotation interpolated about one axis, arriving in n equal steps.
    """
    t = T_ee_target[:3, 3]
    rotvec = Rotation.from_matrix(T_ee_target[:3, :3]).as_rotvec()
    n = max(1, int(np.ceil(max(np.linalg.norm(t) / max_pos, np.linalg.norm(rotvec) / max_rot) - 1e-9)))
    return make_pose(Rotation.from_rotvec(rotvec / n).as_matrix(), t / n)


def flat_grasps(scene, T_world_obj: np.ndarray, n_dirs: int = 18) -> np.ndarray:
    """Fallback top-down grasps for objects too flat for antipodal pairs that clear the table.

    The fingers come straight down with their tips ``FLAT_TIP_CLEARANCE`` above the table, the finger axis
    along the horizontal directions in which the object is narrow enough (< 7 cm), centred on the object's
    extent along that axis. Returns ``T_obj_grasp`` (G, 4, 4), narrowest first.
    """
    from spartn.sim.grasps import FINGER_BOXES, object_hull

    v = object_hull(scene.obj).vertices @ T_world_obj[:3, :3].T + T_world_obj[:3, 3]
    tip = FINGER_BOXES[0][1][2]
    out = []
    for th in np.pi * np.arange(n_dirs) / n_dirs:
        a = np.array([np.cos(th), np.sin(th), 0.0])
        b = np.array([-np.sin(th), np.cos(th), 0.0])
        pa, pb = v @ a, v @ b
        width = pa.max() - pa.min()
        if width > 0.07:
            continue
        centre = a * 0.5 * (pa.max() + pa.min()) + b * 0.5 * (pb.max() + pb.min())
        centre[2] = TABLE_TOP_Z + FLAT_TIP_CLEARANCE + tip
        z = np.array([0.0, 0.0, -1.0])
        R = np.column_stack([np.cross(a, z), a, z])
        out.append((width, invert(T_world_obj) @ make_pose(R, centre)))
    out.sort(key=lambda wt: wt[0])
    return np.stack([T for _, T in out]) if out else np.zeros((0, 4, 4))


class Expert:
    """Re-planning antipodal-grasp expert: ``act(scene) -> (7,)`` normalised action (DESIGN §2)."""

    def __init__(self, standoff: float = STANDOFF, max_step_pos: float = MAX_STEP_POS,
                 max_step_rot: float = MAX_STEP_ROT, check_ik: int = 30):
        self.standoff = standoff
        self.max_step_pos = max_step_pos
        self.max_step_rot = max_step_rot
        self.check_ik = check_ik
        self._grasp_key = None
        self._T_obj_grasp: np.ndarray | None = None
        self._T_world_obj_at_plan: np.ndarray | None = None
        self._banned: list[np.ndarray] = []
        self._last_error: float | None = None
        self._stalls = 0

    def reset(self) -> None:
        self._grasp_key = None
        self._T_obj_grasp = None
        self._T_world_obj_at_plan = None
        self._banned = []
        self._last_error = None
        self._stalls = 0

    # ------------------------------------------------------------------ grasp choice
    def choose_grasp(self, scene) -> np.ndarray | None:
        """``T_obj_grasp`` (4, 4) of the best feasible candidate for the current scene, or None."""
        G, _, depth = load_grasps(scene.obj)
        if len(G) == 0:
            return None
        G = np.concatenate([G, G @ _rz(np.pi)])  # the Panda's fingers are symmetric
        depth = np.concatenate([depth, depth])
        T_world_obj = scene.object_pose()
        T_world_ee = scene.ee_pose()
        Tw = T_world_obj @ G
        approach_down = Tw[:, 2, 2]  # world z of the approach axis
        corners = gripper_corners()
        back = make_pose(np.eye(3), np.array([0.0, 0.0, -self.standoff]))
        zmin_grasp = np.min(np.einsum("gij,kj->gki", Tw[:, :3, :3], corners)[..., 2], axis=1) + Tw[:, 2, 3]
        Tpre = Tw @ back
        zmin_pre = np.min(np.einsum("gij,kj->gki", Tpre[:, :3, :3], corners)[..., 2], axis=1) + Tpre[:, 2, 3]
        feasible = (approach_down < -0.2) & (np.minimum(zmin_grasp, zmin_pre) > TABLE_TOP_Z + TABLE_CLEARANCE)
        if not feasible.any():
            feasible = np.minimum(zmin_grasp, zmin_pre) > TABLE_TOP_Z + TABLE_CLEARANCE
        if not feasible.any():  # a flat object: no antipodal pair clears the table; pinch it from above
            G = flat_grasps(scene, T_world_obj)
            depth = np.full(len(G), 0.0)
            Tw = T_world_obj @ G
            approach_down = Tw[:, 2, 2]
            feasible = np.ones(len(G), bool)
            if not feasible.any():
                return None
        for T_banned in self._banned:  # grasps the arm could not get to (joint limits on the way)
            feasible &= np.linalg.norm(G[:, :3, 3] - T_banned[:3, 3], axis=1) + np.linalg.norm(
                G[:, :3, :3] - T_banned[:3, :3], axis=(1, 2)) > 1e-3
        if not feasible.any():
            return None
        idx = np.flatnonzero(feasible)
        R_rel = np.einsum("ji,gjk->gik", T_world_ee[:3, :3], Tw[idx, :3, :3])
        angle = Rotation.from_matrix(R_rel).magnitude()
        # Little rotation, top-down and mid-pad contacts preferred.
        cost = angle + 0.5 * (1.0 + approach_down[idx]) + 20.0 * (0.02 - depth[idx])
        order = idx[np.argsort(cost, kind="stable")]
        for i in order[: self.check_ik]:
            if scene.ik_reachable(Tw[i]) and scene.ik_reachable(Tpre[i]):
                return G[i]
        return G[order[0]]

    def _plan(self, scene) -> np.ndarray | None:
        key = (scene.obj.name if scene.obj else None, scene.seed)
        T_world_obj = scene.object_pose()
        moved = (
            self._T_world_obj_at_plan is None
            or max(pose_error(self._T_world_obj_at_plan, T_world_obj)[0], 0.0) > 0.005
            or pose_error(self._T_world_obj_at_plan, T_world_obj)[1] > 0.05
        )
        if key != self._grasp_key:
            self.reset()
        if moved or self._T_obj_grasp is None or self._stalls >= STALL_STEPS:
            if self._stalls >= STALL_STEPS and self._T_obj_grasp is not None:
                self._banned.append(self._T_obj_grasp)
            self._T_obj_grasp = self.choose_grasp(scene)
            self._grasp_key = key
            self._T_world_obj_at_plan = T_world_obj
            self._stalls, self._last_error = 0, None
        return self._T_obj_grasp

    def _track_progress(self, error: float) -> None:
        """Count steps that got less than a third of a step closer to the waypoint (``error`` in units of the
        step bounds; a free step removes ≥ 1 unit): the arm is stuck, e.g. the IK is at a joint limit."""
        if self._last_error is not None and error > self._last_error - 0.3:
            self._stalls += 1
        else:
            self._stalls = 0
        self._last_error = error

    # ------------------------------------------------------------------ acting
    def target(self, scene) -> tuple[np.ndarray | None, bool]:
        """(``T_world_target`` the next waypoint, ``close``: True when the EE is at the grasp)."""
        T_obj_grasp = self._plan(scene)
        if T_obj_grasp is None:
            return None, False
        T_world_grasp = scene.object_pose() @ T_obj_grasp
        T_world_ee = scene.ee_pose()
        pos_err, rot_err = pose_error(T_world_ee, T_world_grasp)
        if pos_err < AT_GRASP_POS and rot_err < AT_GRASP_ROT:
            return T_world_grasp, True
        T_grasp_ee = invert(T_world_grasp) @ T_world_ee
        lateral = np.linalg.norm(T_grasp_ee[:2, 3])
        along = T_grasp_ee[2, 3]
        _, rot_to_grasp = pose_error(T_world_ee, T_world_grasp)
        on_line = lateral < ON_LINE_POS and rot_to_grasp < ON_LINE_ROT and -self.standoff - 0.01 < along < 0.004
        if on_line:
            return T_world_grasp, False
        return T_world_grasp @ make_pose(np.eye(3), np.array([0.0, 0.0, -self.standoff])), False

    def act(self, scene) -> np.ndarray:
        """The expert's normalised 7-D action at the scene's current state (re-planned; clipped to [−1, 1])."""
        T_world_target, close = self.target(scene)
        if T_world_target is None:  # no feasible grasp: close where we are (the episode fails honestly)
            return encode_action(np.eye(4), GRIPPER_CLOSE, scene.action_scale)
        if close:
            return encode_action(np.eye(4), GRIPPER_CLOSE, scene.action_scale)
        T_ee_target = invert(scene.ee_pose()) @ T_world_target
        pos_err, rot_err = pose_error(scene.ee_pose(), T_world_target)
        self._track_progress(pos_err / self.max_step_pos + rot_err / self.max_step_rot)
        T_ee_eedes = step_towards(T_ee_target, self.max_step_pos, self.max_step_rot)
        action, _ = clip_action(encode_action(T_ee_eedes, GRIPPER_OPEN, scene.action_scale))
        return action


__all__ = ["Expert", "step_towards", "STANDOFF", "IK_TOLERANCE_POS", "IK_TOLERANCE_ROT"]
