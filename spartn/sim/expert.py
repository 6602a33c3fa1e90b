"""The scripted grasping experts (DESIGN §5) that produce the demonstrations τ of Algorithm 1 (line 1).

:class:`Expert` (the default) is a *deadline planner* after GA-DDPG's OMG expert (``env/panda_scene.py``,
``omg/planner.py``): a fixed horizon of ``HORIZON`` = 20 time-indexed waypoints to one of the object's antipodal
grasps (:mod:`spartn.sim.grasps`), the last ``APPROACH_STEPS`` = 5 of them a straight 8 cm stand-off approach along
the grasp's axis, then close. The grasp is GA-DDPG's rule: among grasps that need at most 90° of hand rotation
from the current hand and do not turn the wrist camera upside down, the nearest in joint space (IK-checked).
Each step's label is the SE(3) delta from the current pose to the next waypoint, clipped to the action bounds
(±6 cm, ±π/6 per axis) and nothing tighter. Every call re-plans from the current state with the *remaining*
steps as the deadline (``max(HORIZON − t, 1)``), so DART's and DAgger's off-path states get a correction spread
over the steps that are left, as GA-DDPG's re-planned labels are. The grasp too is chosen again at every call,
so an action is a function of the state and the step alone. With ``grasp="sticky"`` (``spartn collect --expert
deadline-sticky``) the grasp is chosen once and kept while the hand stays on the plan, and chosen again only where
the hand is off it (DART noise, a policy's own action) or the object moved: OMG's plan-once, and this expert's
behaviour before 0bd3679 (issue 16 measures both).

:class:`StepCappedExpert` is the earlier expert (least rotation from the current hand, per-step caps of
2.5 cm / 0.12 rad, no deadline). Its demos rotate a median 1.4° a step, and on its benchmark DAgger scored below
BC; it stays for comparison (``spartn collect --expert capped``).
"""

from __future__ import annotations

from functools import partial

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.geometry import GRIPPER_CLOSE, GRIPPER_OPEN, clip_action, decode_action, encode_action, invert, make_pose
from spartn.sim.grasps import gripper_corners, load_grasps
from spartn.sim.scene import IK_TOLERANCE_POS, IK_TOLERANCE_ROT, TABLE_TOP_Z, pose_error

STANDOFF = 0.08
MAX_STEP_POS = 0.025
MAX_STEP_ROT = 0.12
AT_GRASP_POS = 0.004
AT_GRASP_ROT = 0.05
#: Where :class:`Expert` closes: within 8 mm / 10° of its grasp. scripts/close_region_probe.py measured closing off a
#: train-object grasp by 5 / 10 / 15 mm (random direction) lift the object 100 / 98 / 90 % of the time, and by
#: 10 / 15 / 30° 100 / 99 / 100 % (docs/runs/close-region). The 4 mm / 2.9° of AT_GRASP_* (the step-capped
#: expert's) is where no policy's rollout lands, so DAgger's relabels never said "close" at a reachable state. A
#: demo is unchanged: its stand-off tail steps are 16 mm, so it still closes at the grasp itself.
CLOSE_POS = 0.008
CLOSE_ROT = float(np.deg2rad(10.0))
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


def lowest_gripper_z(Tw: np.ndarray, standoff: float = STANDOFF) -> np.ndarray:
    """(G,) the lowest world z of the hand + finger box model over each grasp ``Tw`` (G, 4, 4) and its pre-grasp
    ``standoff`` back along the approach axis: the table-clearance test of both experts."""
    corners = gripper_corners()
    Tpre = Tw @ make_pose(np.eye(3), np.array([0.0, 0.0, -standoff]))
    return np.minimum(
        np.min(np.einsum("gij,kj->gki", Tw[:, :3, :3], corners)[..., 2], axis=1) + Tw[:, 2, 3],
        np.min(np.einsum("gij,kj->gki", Tpre[:, :3, :3], corners)[..., 2], axis=1) + Tpre[:, 2, 3])


def grasp_in_world(scene, T_obj_grasp: np.ndarray, pos_tol: float = AT_GRASP_POS,
                   rot_tol: float = AT_GRASP_ROT) -> tuple[np.ndarray, bool]:
    """(``T_world_grasp``, whether the EE is at it within ``pos_tol`` (m) / ``rot_tol`` (rad))."""
    T_world_grasp = scene.object_pose() @ T_obj_grasp
    pos_err, rot_err = pose_error(scene.ee_pose(), T_world_grasp)
    return T_world_grasp, pos_err < pos_tol and rot_err < rot_tol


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


class StepCappedExpert:
    """The earlier re-planning expert (no deadline, per-step caps): ``act(scene) -> (7,)`` normalised action.
    ``relabel`` is accepted as :class:`Expert` takes it and changes nothing: this expert never closes by the clock."""

    def __init__(self, standoff: float = STANDOFF, max_step_pos: float = MAX_STEP_POS,
                 max_step_rot: float = MAX_STEP_ROT, check_ik: int = 30, relabel: bool = False):
        self.relabel = bool(relabel)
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
        Tpre = Tw @ make_pose(np.eye(3), np.array([0.0, 0.0, -self.standoff]))
        clears = lowest_gripper_z(Tw, self.standoff) > TABLE_TOP_Z + TABLE_CLEARANCE
        feasible = (approach_down < -0.2) & clears
        if not feasible.any():
            feasible = clears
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
        T_world_grasp, arrived = grasp_in_world(scene, T_obj_grasp)
        if arrived:
            return T_world_grasp, True
        T_world_ee = scene.ee_pose()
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




# ---------------------------------------------------------------------- the deadline planner (GA-DDPG's expert)
HORIZON = 20
APPROACH_STEPS = 5
#: GA-DDPG's ``target_hand_filter_angle`` (experiments/config.py): grasps needing more hand rotation are dropped.
MAX_HAND_ROTATION = np.pi / 2
#: World z of the camera's image-down axis above which a grasp would show the scene upside down (GA-DDPG's
#: ``downward_masks``, which drops hand poses whose camera side points down, in its hand frame).
UPSIDE_DOWN_Z = 0.3
#: Weights of the joint-space distance (OMG's ``link_smooth_weight`` favours the proximal joints).
JOINT_WEIGHTS = np.array([1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5])
#: Cost per metre of contact depth shallower than mid-pad (2 cm behind the fingertips), in joint-space radians.
DEPTH_COST = 20.0
#: ``grasp="sticky"``: a hand farther than this from where the last label should have taken it is off the plan,
#: and the grasp is chosen again from the visited state.
OFF_PLAN_POS = 0.005
OFF_PLAN_ROT = 0.03
#: ... and an object that moved more than this since the grasp was chosen.
OBJECT_MOVED_POS = 0.005
OBJECT_MOVED_ROT = 0.05
#: Grasp-choice modes of :class:`Expert`.
GRASP_MODES = ("every", "sticky")
#: Steps past the horizon after which the expert closes wherever it is (the episode then fails honestly). Only an
#: expert that drives its own episode does this; a relabelling expert (``relabel=True``) never closes off the grasp.
OVERTIME = 4


def approach_waypoint(T_world_grasp: np.ndarray, remaining: int, standoff: float = STANDOFF,
                      approach_steps: int = APPROACH_STEPS) -> np.ndarray:
    """Waypoint of the stand-off tail with ``remaining`` steps (≤ ``approach_steps``) to go after it is reached.

    ``T_world_grasp @ [0, 0, −standoff · remaining / approach_steps]``: 0 is the grasp, ``approach_steps`` the
    pre-grasp ``standoff`` back along the approach axis (EE +z).
    """
    depth = standoff * float(remaining) / float(approach_steps)
    return T_world_grasp @ make_pose(np.eye(3), np.array([0.0, 0.0, -depth]))


def deadline_step(T_world_ee: np.ndarray, T_world_grasp: np.ndarray, remaining: int, standoff: float = STANDOFF,
                  approach_steps: int = APPROACH_STEPS) -> np.ndarray:
    """``T_world_target`` of the next step of a time-indexed plan that reaches the grasp in ``remaining`` steps.

    With ``r = remaining`` (≥ 1) and ``A = approach_steps``: while ``r > A`` the plan is the straight SE(3) path
    (translation linear, rotation about one axis) from the current pose to the pre-grasp, divided into the
    ``r − A`` steps left before the tail, and the next waypoint is the first of them; in the tail (``r ≤ A``) it
    is :func:`approach_waypoint` with ``r − 1`` steps to go. Re-planning from a plan's own waypoint gives the
    same next waypoint, so a noise-free rollout follows the plan exactly.
    """
    r = max(int(remaining), 1)
    if r <= approach_steps:
        return approach_waypoint(T_world_grasp, r - 1, standoff, approach_steps)
    T_pre = approach_waypoint(T_world_grasp, approach_steps, standoff, approach_steps)
    T_ee_pre = invert(T_world_ee) @ T_pre
    n = r - approach_steps
    rotvec = Rotation.from_matrix(T_ee_pre[:3, :3]).as_rotvec()
    return T_world_ee @ make_pose(Rotation.from_rotvec(rotvec / n).as_matrix(), T_ee_pre[:3, 3] / n)


class Expert:
    """GA-DDPG-style deadline planner (module docstring): ``act(scene) -> (7,)`` normalised action (DESIGN §2).

    It reads the step index from ``scene.num_steps``, so it labels any visited state of any episode; ``reset()``
    starts a new episode. ``grasp_switches`` counts how often a re-plan chose another grasp (a diagnostic of label
    consistency at off-path states). ``grasp``: ``"every"`` chooses the grasp at every call; ``"sticky"`` keeps it
    while the hand is on the plan (module docstring). ``depth_cost``: the mid-pad contact preference (0: none, the
    rule before 0bd3679, which also picks fingertip contacts).

    ``relabel``: the expert labels states it does not drive (DAgger's rollouts, SPARTN's ``expert`` label rule). It
    then never closes by the clock: past the deadline the label is still the step to the grasp. And it says "close"
    wherever a close works (:meth:`GraspScene.closable`), not only at its own grasp, where no rollout lands. The
    driving expert (``relabel=False``) closes ``OVERTIME`` steps past the horizon wherever it is, so that its own
    episode ends; as a label that close is tied to no image (the policy's time input saturates at the deadline),
    and before this flag it was every DAgger label from step 24 on.
    """

    def __init__(self, horizon: int = HORIZON, approach_steps: int = APPROACH_STEPS, standoff: float = STANDOFF,
                 max_hand_rotation: float = MAX_HAND_ROTATION, check_ik: int = 16, grasp: str = "every",
                 depth_cost: float = DEPTH_COST, relabel: bool = False):
        if not 1 <= approach_steps < horizon:
            raise ValueError(f"need 1 <= approach_steps < horizon, got {approach_steps}, {horizon}")
        if grasp not in GRASP_MODES:
            raise ValueError(f"unknown grasp mode {grasp!r}: choose one of {', '.join(GRASP_MODES)}")
        self.grasp = grasp
        self.depth_cost = float(depth_cost)
        self.relabel = bool(relabel)
        self.horizon = int(horizon)
        self.approach_steps = int(approach_steps)
        self.standoff = float(standoff)
        self.max_hand_rotation = float(max_hand_rotation)
        self.check_ik = int(check_ik)
        self.reset()

    def reset(self) -> None:
        self._key = None
        self._T_obj_grasp: np.ndarray | None = None
        self._T_world_obj_at_choice: np.ndarray | None = None
        self._expected: np.ndarray | None = None
        self.grasp_switches = 0

    # ------------------------------------------------------------------ grasp choice
    def candidates(self, scene) -> tuple[np.ndarray, np.ndarray]:
        """(``T_obj_grasp`` (G, 4, 4), contact depth (G,)) of the object's grasps (and their 180° flips) that clear
        the table."""
        G, _, depth = load_grasps(scene.obj)
        T_world_obj = scene.object_pose()
        if len(G):
            G = np.concatenate([G, G @ _rz(np.pi)])  # the Panda's fingers are symmetric
            depth = np.concatenate([depth, depth])
            keep = lowest_gripper_z(T_world_obj @ G, self.standoff) > TABLE_TOP_Z + TABLE_CLEARANCE
            G, depth = G[keep], depth[keep]
        if len(G) == 0:  # a flat object: no antipodal pair clears the table; pinch it from above
            G = flat_grasps(scene, T_world_obj)
            depth = np.zeros(len(G))
        return G, depth

    def choose_grasp(self, scene) -> np.ndarray | None:
        """GA-DDPG's rule from the current state: ≤ 90° of hand rotation, camera not upside down, nearest in
        (weighted) joint space among the ``check_ik`` candidates nearest in SE(3) whose grasp and pre-grasp the
        IK reaches, plus a preference for mid-pad contacts (``DEPTH_COST`` per metre shallower than 2 cm, as the
        earlier expert had), which keeps the choice from sliding to shallower variants of the same finger pair as the
        hand closes in. Returns ``T_obj_grasp`` (4, 4) or None."""
        G, depth = self.candidates(scene)
        if len(G) == 0:
            return None
        T_world_obj, T_world_ee = scene.object_pose(), scene.ee_pose()
        Tw = T_world_obj @ G
        angle = Rotation.from_matrix(np.einsum("ji,gjk->gik", T_world_ee[:3, :3], Tw[:, :3, :3])).magnitude()
        # Image-down axis of the camera at the grasp, in world: R_world_ee @ R_ee_cam[:, 1].
        down = np.einsum("gij,j->gi", Tw[:, :3, :3], np.asarray(scene.T_ee_cam)[:3, 1])
        ok = (angle <= self.max_hand_rotation) & (down[:, 2] < UPSIDE_DOWN_Z)
        if not ok.any():
            ok = down[:, 2] < UPSIDE_DOWN_Z
        if not ok.any():
            ok = np.ones(len(G), bool)
        idx = np.flatnonzero(ok)
        T_pre = Tw @ make_pose(np.eye(3), np.array([0.0, 0.0, -self.standoff]))
        dist = np.linalg.norm(T_pre[idx, :3, 3] - T_world_ee[:3, 3], axis=1)
        proxy = angle[idx] + dist / 0.1  # 10 cm of travel ~ 1 rad of wrist rotation in joint space
        order = idx[np.argsort(proxy, kind="stable")][: self.check_ik]
        q_now = scene.joint_positions()
        best, best_cost = None, np.inf
        for i in order:
            q = scene.ik_solution(T_pre[i])
            if q is None or not scene.ik_reachable(Tw[i]):
                continue
            cost = float(np.linalg.norm(JOINT_WEIGHTS * (q - q_now))) + self.depth_cost * (0.02 - depth[i])
            if cost < best_cost:
                best, best_cost = G[i], cost
        return best if best is not None else G[order[0]]

    def _plan(self, scene) -> np.ndarray | None:
        key = (scene.obj.name if scene.obj else None, scene.seed)
        if key != self._key:
            self.reset()
            self._key = key
        # "every": chosen again at every call, from the current state only: the label is then a function of the
        # state and the steps left, the same in a demo, at a DART state, a DAgger state or a SPARTN perturbation.
        # "sticky": kept while the hand is where the last label sent it and the object has not moved, so a demo
        # follows one plan (its labels then depend on the episode's start, which no policy sees).
        if self.grasp == "sticky" and self._T_obj_grasp is not None and not self._off_plan(scene):
            return self._T_obj_grasp
        new = self.choose_grasp(scene)
        self._T_world_obj_at_choice = scene.object_pose()
        if self._T_obj_grasp is not None and new is not None and not np.allclose(new, self._T_obj_grasp):
            self.grasp_switches += 1
        self._T_obj_grasp = new
        return self._T_obj_grasp

    def _off_plan(self, scene) -> bool:
        """True when the hand is off the last label's target or the object moved since the grasp was chosen."""
        moved = any(e > tol for e, tol in zip(pose_error(self._T_world_obj_at_choice, scene.object_pose()),
                                              (OBJECT_MOVED_POS, OBJECT_MOVED_ROT), strict=True))
        off = self._expected is None or any(
            e > tol for e, tol in zip(pose_error(self._expected, scene.ee_pose()), (OFF_PLAN_POS, OFF_PLAN_ROT),
                                      strict=True))
        return moved or off

    # ------------------------------------------------------------------ acting
    def remaining(self, scene) -> int:
        """Steps left to the deadline at the scene's current step: ``max(horizon − t, 1)``."""
        return max(self.horizon - int(scene.num_steps), 1)

    def target(self, scene) -> tuple[np.ndarray | None, bool]:
        """(``T_world_target`` the next waypoint, ``close``: True when the EE is at the grasp or, unless
        ``relabel``, out of time)."""
        T_obj_grasp = self._plan(scene)
        if T_obj_grasp is None:
            return None, True
        T_world_grasp, arrived = grasp_in_world(scene, T_obj_grasp, CLOSE_POS, CLOSE_ROT)
        if self.relabel and not arrived:
            arrived = scene.closable()
        if arrived or (not self.relabel and scene.num_steps >= self.horizon + OVERTIME):
            return T_world_grasp, True
        return deadline_step(scene.ee_pose(), T_world_grasp, self.remaining(scene), self.standoff,
                             self.approach_steps), False

    def act(self, scene) -> np.ndarray:
        """The expert's normalised 7-D action at the scene's current state (re-planned; clipped to [−1, 1])."""
        T_world_target, close = self.target(scene)
        if close:
            self._expected = None
            return encode_action(np.eye(4), GRIPPER_CLOSE, scene.action_scale)
        T_world_ee = scene.ee_pose()
        action, _ = clip_action(encode_action(invert(T_world_ee) @ T_world_target, GRIPPER_OPEN, scene.action_scale))
        if self.grasp == "sticky":
            self._expected = T_world_ee @ decode_action(action, scene.action_scale)[0]
        return action


EXPERTS = {"deadline": Expert, "deadline-sticky": partial(Expert, grasp="sticky"),
           # 2d32ac7's expert, the one docs/runs/gate2-probe ran: sticky grasp, no contact-depth preference
           "deadline-sticky-anydepth": partial(Expert, grasp="sticky", depth_cost=0.0),
           "capped": StepCappedExpert}


def make_expert(name: str = "deadline", relabel: bool = False):
    """``"deadline"`` (GA-DDPG's horizon planner, the default), ``"deadline-sticky"`` (the same planner keeping
    its grasp while on the plan), ``"deadline-sticky-anydepth"`` (that, without the mid-pad contact preference:
    the expert of 2d32ac7) or ``"capped"`` (the earlier expert). ``relabel``: for labelling states another policy
    visits (:class:`Expert`)."""
    if name not in EXPERTS:
        raise ValueError(f"unknown expert {name!r}: choose one of {', '.join(EXPERTS)}")
    return EXPERTS[name](relabel=relabel)


__all__ = ["EXPERTS", "Expert", "StepCappedExpert", "approach_waypoint", "deadline_step", "make_expert",
           "step_towards", "STANDOFF", "HORIZON", "APPROACH_STEPS", "IK_TOLERANCE_POS", "IK_TOLERANCE_ROT"]
