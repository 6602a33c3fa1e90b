"""robosuite's Lift and PickPlaceCan through the eye-in-hand camera, with :class:`~spartn.sim.scene.GraspScene`'s
interface (issue 25): Algorithm 1's inputs from an external, widely used simulator.

What each part of the interface is here:

* ``T_world_ee``: the Panda gripper's grip site ``gripper0_right_grip_site`` (robosuite's ``robot0_eef_pos``),
  between the fingertips; its +z is the approach axis, as our EE frame's (DESIGN §1).
* ``T_ee_cam`` and K: from ``robot0_eye_in_hand``'s mount on the hand and its ``fovy``
  (``robosuite.utils.camera_utils``; MuJoCo's camera looks along −z with +y up, so the OpenCV pose is
  ``T_world_cammj @ diag(1, −1, −1, 1)``). MuJoCo reads pixels bottom row first; images here are flipped to the
  usual top row first, the convention K is for.
* The gripper mask M: the robot's geoms in robosuite's segmentation render of the wrist view, fingers open,
  dilated by one pixel (as the bundled benchmark's).
* The oracle view (:meth:`RobosuiteScene.render_wrist`): the same renderer with the robot's geoms moved to a
  hidden geom group, from any camera pose. Shadows and reflections are off in every render, so an observation
  equals the oracle view at its own pose outside the gripper mask (a robot shadow would not).
* Actions: our normalised relative action (DESIGN §2) gives ``T_world_eedes = T_world_ee @ T_ee_eedes``; one of
  our steps servoes robosuite's own OSC_POSE controller to it, sending at each 20 Hz control step the world-frame
  delta (translation, axis-angle) from the current grip-site pose to that fixed goal (:func:`osc_pose_delta`),
  until the hand is within ``settle_pos``/``settle_rot`` of it or ``max_control_steps`` have passed. The
  gripper command g (−1 open, +1 close) is robosuite's own convention.
* Success: the environment's own ``_check_success()``; the episode ends on success or after ``max_steps``.
* Who closes the gripper (:attr:`RobosuiteConfig.close`): the policy's g (``"policy"``), or on Lift, as on the
  bundled benchmark's GA-DDPG protocol, the scene (``"depth"``): the policy only moves, and the scene closes and
  lifts once, after the first step that leaves the cube between the fingers by GA-DDPG's depth heuristic in this
  hand's geometry (:data:`IN_GRIPPER_BOX`, :func:`in_gripper`), or after the last step; success is whether that one
  close lifts the cube.

The start pose of the arm is randomised per seed as the bundled benchmark's (GA-DDPG's ``_sample_ef``): the hand
on a spherical cap around the object, looking at it, rolled, and the OSC drives it there before step 0. So a
demonstration starts tilted and off to a side and turns to the grasp: 6-DoF motion, not a top-down approach only.

Needs the ``[robosuite]`` extra (README "A second benchmark: robosuite"); robosuite is imported only when a scene
is built, so the pure functions here import without it.
"""

from __future__ import annotations

import logging
import os
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.data import CameraInfo
from spartn.geometry import DEFAULT_ACTION_SCALE, decode_action, invert, make_pose, pose_error

#: The tasks adapted, robosuite's environment names. ``object`` is the body the expert grasps.
TASKS = ("Lift", "PickPlaceCan")
#: Episode caps, about twice the expert's longest episodes we measured (Lift 7–11 steps, PickPlaceCan 24–32).
MAX_STEPS = {"Lift": 40, "PickPlaceCan": 60}
CAMERA = "robot0_eye_in_hand"
#: MuJoCo camera axes (looks along −z, +y up) → OpenCV's (+z forward, +y down), on the right.
MJ_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])
#: robosuite's default OSC_POSE output range per control step: metres, then radians (axis-angle).
OSC_OUTPUT_MAX = (0.05, 0.05, 0.05, 0.5, 0.5, 0.5)
#: A geom group MuJoCo does not draw by default (groups 0–2 are drawn): where the oracle view puts the robot.
HIDDEN_GROUP = 5
#: Pre-grasp height above the object (the expert's; the start check asks for a reachable hand there).
STANDOFF = 0.10
#: Who closes the gripper (:attr:`RobosuiteConfig.close`). ``"env"`` (the bundled benchmark's close where a close
#: lifts) has no twin here.
CLOSE_MODES = ("policy", "depth")
#: ``close = "depth"``: GA-DDPG's termination heuristic (``core/utils.py``, ``depth_termination_heuristics``), as the
#: bundled benchmark asks it (:data:`spartn.sim.scene.IN_GRIPPER_BOX`), in the frame of robosuite's grip site: x
#: between the open finger pads (at ±4.2 cm), y across the pads (±1.2 cm), z from 4 cm behind the grip site (the
#: point between the fingertips) to 5 mm behind it; metres. More than ``IN_GRIPPER_PIXELS`` per 64 px of image width
#: of the object's pixels must lie in it.
IN_GRIPPER_BOX = ((-0.035, 0.035), (-0.012, 0.012), (-0.040, -0.005))
IN_GRIPPER_PIXELS = 10
#: ``close = "depth"``: after the close, the hand rises this far (m) with the fingers shut before success is read.
LIFT_AFTER_CLOSE = 0.10


@dataclass
class RobosuiteConfig:
    """Everything that fixes the benchmark (saved in ``env_args``). Sizes in pixels, lengths in metres."""

    task: str = "Lift"
    height: int = 96
    width: int = 96
    control_freq: int = 20
    #: One of our steps: OSC control steps until the hand is within settle_pos / settle_rot of the goal.
    max_control_steps: int = 10
    settle_pos: float = 0.003
    settle_rot: float = 0.03
    #: Control steps that a change of the gripper command runs at least (robosuite's Panda gripper moves its
    #: command by 0.2 a control step, so −1 → +1 takes 10).
    gripper_steps: int = 10
    action_scale: list = field(default_factory=lambda: DEFAULT_ACTION_SCALE.tolist())
    max_steps: int | None = None  # None: the task's MAX_STEPS (filled in at construction)
    #: Start pose (GA-DDPG's ``_sample_ef``, DESIGN §5): distance from the object, polar angle from the vertical,
    #: azimuth around the object → robot-base direction, roll about the viewing axis.
    start_radius: tuple[float, float] = (0.15, 0.30)
    start_polar_deg: float = 60.0
    start_azimuth_deg: float = 90.0
    start_roll_deg: float = 45.0
    #: Start poses tried until the IK reaches one (drawn one at a time from the episode's generator).
    start_candidates: int = 10
    #: Who closes the gripper (:data:`CLOSE_MODES`; module docstring). ``"depth"`` only on Lift: PickPlaceCan goes on
    #: after the grasp, so its close stays the policy's.
    close: str = "policy"

    def __post_init__(self) -> None:
        if self.max_steps is None and self.task in MAX_STEPS:
            self.max_steps = MAX_STEPS[self.task]
        if self.close not in CLOSE_MODES:
            raise ValueError(f"close={self.close!r}: robosuite scenes take {' | '.join(CLOSE_MODES)}")
        if self.close == "depth" and self.task != "Lift":
            raise ValueError(f"close='depth': only on Lift ({self.task} goes on after the grasp, so the policy "
                             "closes); use close='policy'")

    @classmethod
    def from_dict(cls, d: dict | None) -> RobosuiteConfig:
        known = set(cls.__dataclass_fields__)
        cfg = cls(**{k: v for k, v in dict(d or {}).items() if k in known})
        cfg.start_radius = tuple(cfg.start_radius)
        return cfg

    def to_dict(self) -> dict:
        d = {**asdict(self), "benchmark": "robosuite"}  # the key spartn.sim.benchmarks dispatches on
        if d["close"] == "policy":  # files and cache keys made before the depth close keep their identity
            del d["close"]
        return d


# ---------------------------------------------------------------------------------------------- pure functions
def osc_pose_delta(T_world_ee: np.ndarray, T_world_eedes: np.ndarray, output_max=OSC_OUTPUT_MAX) -> np.ndarray:
    """The OSC_POSE delta action (6,) in [−1, 1] that moves the hand from ``T_world_ee`` towards ``T_world_eedes``.

    robosuite's OSC (``input_type="delta"``, ``input_ref_frame="world"``, goal from the achieved pose) sets
    ``goal_pos = p + s_p ⊙ a[:3]`` and ``goal_R = Exp(s_r ⊙ a[3:]) @ R``: a world-frame translation and a
    world-frame axis-angle rotation applied on the left, each scaled by ``output_max`` s. So the exact delta is
    ``a = [p_des − p, Log(R_des Rᵀ)] / s``. Where it exceeds [−1, 1], translation and rotation are each shortened
    along their own direction (not clipped per axis, which would bend the path).

    Args:
        T_world_ee: (4, 4) current hand pose.
        T_world_eedes: (4, 4) goal; our action's ``T_world_ee @ T_ee_eedes``.
        output_max: (6,) the controller's output scale.
    Returns:
        (6,) float64.

    Example:
        >>> osc_pose_delta(np.eye(4), make_pose(np.eye(3), [0.01, 0, 0])).round(3).tolist()
        [0.2, 0.0, 0.0, 0.0, 0.0, 0.0]
    """
    s = np.asarray(output_max, dtype=np.float64)
    dp = (T_world_eedes[:3, 3] - T_world_ee[:3, 3]) / s[:3]
    dr = Rotation.from_matrix(T_world_eedes[:3, :3] @ T_world_ee[:3, :3].T).as_rotvec() / s[3:]
    dp = dp / max(1.0, float(np.max(np.abs(dp))))
    dr = dr / max(1.0, float(np.max(np.abs(dr))))
    return np.concatenate([dp, dr])


def in_gripper(depth: np.ndarray, on_object: np.ndarray, K: np.ndarray, T_ee_cam: np.ndarray,
               box=IN_GRIPPER_BOX, pixels_per_64: float = IN_GRIPPER_PIXELS) -> bool:
    """GA-DDPG's depth termination test on one wrist view: whether more than ``pixels_per_64`` per 64 px of image
    width of the object's pixels (``on_object`` (H, W) bool), back-projected with their ``depth`` (H, W, metres
    along the optical axis) through K (pixel centres) and ``T_ee_cam``, lie inside ``box`` ((lo, hi) per EE axis, m).

    The bundled benchmark's :meth:`GraspScene.object_in_gripper <spartn.sim.scene.GraspScene.object_in_gripper>`
    asks the same of its own hand inline."""
    from spartn.nerf.rays import pixel_directions

    H, W = on_object.shape
    p_cam = pixel_directions(K, H, W)[on_object] * np.asarray(depth)[on_object, None]  # rays at z = 1, × depth
    p_ee = p_cam @ np.asarray(T_ee_cam)[:3, :3].T + np.asarray(T_ee_cam)[:3, 3]
    lo, hi = np.asarray(box, dtype=np.float64).T
    inside = ((p_ee >= lo) & (p_ee <= hi)).all(axis=1)
    return int(inside.sum()) > pixels_per_64 * W / 64


def look_at(p_world: np.ndarray, target_world: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """``T_world_ee`` at ``p_world`` with its approach axis (+z) on ``target_world``, rolled by ``roll`` about it.

    Roll 0 puts EE +y as close to world +z as it can go: the Panda hand's wrist camera sits 5 cm along EE +y, so it
    rides above the fingers and the image is upright.
    """
    z = np.asarray(target_world, dtype=np.float64) - np.asarray(p_world, dtype=np.float64)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    y = up - np.dot(up, z) * z
    if np.linalg.norm(y) < 1e-6:
        y = np.array([1.0, 0.0, 0.0]) - z[0] * z
    y /= np.linalg.norm(y)
    x = np.cross(y, z)
    R = np.column_stack([x, y, z]) @ Rotation.from_euler("z", roll).as_matrix()
    return make_pose(R, p_world)


def top_down(yaw: np.ndarray) -> np.ndarray:
    """(..., 3, 3) hand rotations with the approach axis (+z) straight down and EE +x at ``yaw`` in the table."""
    yaw = np.asarray(yaw, dtype=np.float64)
    x = np.stack([np.cos(yaw), np.sin(yaw), np.zeros_like(yaw)], axis=-1)
    z = np.broadcast_to(np.array([0.0, 0.0, -1.0]), x.shape)
    return np.stack([x, np.cross(z, x), z], axis=-1)


def default_egl() -> None:
    """Render with EGL unless the user chose a backend: MuJoCo's default (GLFW) needs a display, and on the
    CPU-only machine we measured, EGL (Mesa's software driver) rendered while OSMesa failed (issue 25)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    if os.environ["MUJOCO_GL"] == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")


def preload_triton() -> None:
    """Load triton's bundled LLVM before MuJoCo's renderer loads the GL driver's. Mesa's software driver links its
    own LLVM, and a process that rendered a robosuite view first segfaulted when torch later imported triton (in
    ``torch.use_deterministic_algorithms``, i.e. in every BC training that followed a collection in the same
    process). In this order both work. Without triton (it ships with CUDA builds of torch) there is nothing to do."""
    try:
        import triton._C.libtriton  # noqa: F401
    except ImportError:
        pass


#: robosuite's logger. Its import and every ``robosuite.make`` log a dozen warnings that do not concern the Panda
#: tasks here (a missing private macro file, mink, robosuite_models, controller parts the Panda lacks: torso, head,
#: legs, base, left), several times a scene. ``SPARTN_ROBOSUITE_LOG=1`` shows them.
ROBOSUITE_LOGGER = "robosuite_logs"


class _ErrorsOnly(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.ERROR


def import_robosuite():
    """``import robosuite`` with its warnings (:data:`ROBOSUITE_LOGGER`) and its import-time prints (gym) kept
    quiet; errors still show. ``SPARTN_ROBOSUITE_LOG=1`` leaves robosuite's output alone."""
    import contextlib
    import io

    if os.environ.get("SPARTN_ROBOSUITE_LOG") == "1":
        import robosuite

        return robosuite
    logger = logging.getLogger(ROBOSUITE_LOGGER)
    if not any(isinstance(f, _ErrorsOnly) for f in logger.filters):
        logger.addFilter(_ErrorsOnly())
    with contextlib.redirect_stdout(io.StringIO()):
        import robosuite
        import robosuite.controllers
        import robosuite.wrappers  # noqa: F401  (prints about gym when robosuite.make first loads it)
    return robosuite


# ---------------------------------------------------------------------------------------------- the scene
class RobosuiteScene:
    """One robosuite task (``Lift`` or ``PickPlaceCan``, Panda) with :class:`~spartn.sim.scene.GraspScene`'s
    interface.

    >>> scene = RobosuiteScene(RobosuiteConfig(task="Lift"))      # doctest: +SKIP
    >>> scene.reset(seed=0)
    >>> image, T_world_ee = scene.observe()
    >>> done = scene.step(np.zeros(7))
    """

    def __init__(self, config: RobosuiteConfig | None = None):
        self.config = config or RobosuiteConfig()
        if self.config.task not in TASKS:
            raise ValueError(f"unknown robosuite task {self.config.task!r}: {' | '.join(TASKS)}")
        default_egl()
        preload_triton()
        robosuite = import_robosuite()
        from robosuite.controllers import load_composite_controller_config

        controller = load_composite_controller_config(controller="BASIC", robot="Panda")
        arm = controller["body_parts"]["right"]
        arm.update(input_type="delta", input_ref_frame="world", output_max=list(OSC_OUTPUT_MAX),
                   output_min=[-v for v in OSC_OUTPUT_MAX])
        self.env = robosuite.make(
            self.config.task, robots="Panda", controller_configs=controller, has_renderer=False,
            has_offscreen_renderer=True, use_camera_obs=False, use_object_obs=True, hard_reset=False,
            ignore_done=True, horizon=10**9, initialization_noise=None, control_freq=self.config.control_freq,
            seed=0,
        )
        self.action_scale = np.asarray(self.config.action_scale, dtype=np.float64)
        self.env.reset()
        sim = self.env.sim
        self._robot = self.env.robots[0]
        self._site = self._robot.eef_site_id["right"]
        self._cam = sim.model.camera_name2id(CAMERA)
        # Every geom of the robot's kinematic tree (arm, mount, hand, fingers): the mask and the hidden set.
        root = sim.model.body_rootid[sim.model.body_name2id(self._robot.robot_model.root_body)]
        self._robot_geoms = np.flatnonzero(sim.model.body_rootid[sim.model.geom_bodyid] == root)
        self._robot_groups = sim.model.geom_group[self._robot_geoms].copy()
        ctx = sim._render_context_offscreen
        import mujoco

        ctx.scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        ctx.scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        ctx.vopt.geomgroup[HIDDEN_GROUP] = 0
        from robosuite.utils.camera_utils import get_camera_intrinsic_matrix

        self.K = get_camera_intrinsic_matrix(sim, CAMERA, self.config.height, self.config.width)
        self.T_ee_cam = invert(self.ee_pose()) @ self._camera_pose()
        self.object_body = self._object_body()
        self._mask: np.ndarray | None = None
        self.seed: int | None = None
        self._steps, self._done, self._success, self._gripper = 0, False, False, -1.0

    # ------------------------------------------------------------------ state
    def _object_body(self) -> int:
        env = self.env
        if self.config.task == "Lift":
            return int(env.cube_body_id)
        return int(env.obj_body_id[env.obj_to_use])

    def _camera_pose(self) -> np.ndarray:
        """``T_world_cam`` (4, 4, OpenCV axes) of the wrist camera, from MuJoCo's camera frame."""
        d = self.env.sim.data
        return make_pose(d.cam_xmat[self._cam].reshape(3, 3), d.cam_xpos[self._cam]) @ MJ_TO_CV

    def ee_pose(self) -> np.ndarray:
        """``T_world_ee`` (4, 4): the grip site between the fingertips."""
        d = self.env.sim.data
        return make_pose(d.site_xmat[self._site].reshape(3, 3), d.site_xpos[self._site])

    def object_pose(self) -> np.ndarray:
        """``T_world_obj`` (4, 4) of the task's object (the cube, the can)."""
        d = self.env.sim.data
        return make_pose(d.body_xmat[self.object_body].reshape(3, 3), d.body_xpos[self.object_body])

    def robot_base(self) -> np.ndarray:
        """(3,) world position of the robot's base body."""
        sim = self.env.sim
        return sim.data.body_xpos[sim.model.body_name2id(self._robot.robot_model.root_body)].copy()

    def start_object_pose(self) -> np.ndarray:
        """``T_world_obj`` (4, 4) at the start of the episode (after the hand reached its start pose)."""
        return self._T_world_obj0.copy()

    def gripper_qpos(self) -> np.ndarray:
        """(2,) finger joint positions (metres; robosuite's ``robot0_gripper_qpos``)."""
        idx = self._robot._ref_gripper_joint_pos_indexes["right"]
        return np.asarray(self.env.sim.data.qpos[idx], dtype=np.float64).copy()

    def gripper_width(self) -> float:
        """Distance between the fingers (m): about 0.08 open, 0 closed on nothing."""
        q = self.gripper_qpos()
        return float(q[0] - q[1])

    def is_grasping(self) -> bool:
        """robosuite's own grasp test: both finger pads touch the object."""
        env = self.env
        obj = env.cube if self.config.task == "Lift" else env.objects[env.object_id]
        return bool(env._check_grasp(gripper=self._robot.gripper["right"], object_geoms=obj))

    # ------------------------------------------------------------------ episode
    def reset(self, seed: int) -> None:
        """New episode: robosuite's own object placement drawn from ``seed``, then the hand driven to a start pose
        on a cap around the object, looking at it (:class:`RobosuiteConfig` ``start_*``), fingers open.

        The same seed gives the same episode: robosuite's generator is reseeded in place (its placement samplers
        hold it) and the start pose comes from ``np.random.default_rng([seed, 1])``.
        """
        self.seed = int(seed)
        env = self.env
        env.rng.bit_generator.state = np.random.default_rng(self.seed).bit_generator.state
        env.reset()
        rng = np.random.default_rng([self.seed, 1])
        self.T_world_ee0 = self._drive_to_start(rng)
        self._mask = None
        self._steps, self._done, self._success, self._gripper = 0, False, False, -1.0
        self._T_world_obj0 = self.object_pose()

    def _start_pose(self, rng: np.random.Generator) -> np.ndarray:
        cfg = self.config
        center = self.object_pose()[:3, 3]
        base = self.robot_base()
        to_robot = np.arctan2(base[1] - center[1], base[0] - center[0])
        polar = rng.uniform(0.0, np.deg2rad(cfg.start_polar_deg))
        azim = to_robot + np.deg2rad(rng.uniform(-cfg.start_azimuth_deg, cfg.start_azimuth_deg))
        r = rng.uniform(*cfg.start_radius)
        roll = np.deg2rad(rng.uniform(-cfg.start_roll_deg, cfg.start_roll_deg))
        d = np.array([np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)])
        return look_at(center + r * d, center, roll)

    def _drive_to_start(self, rng: np.random.Generator) -> np.ndarray:
        """Teleport the arm to the first sampled start pose that the IK reaches inside the joint limits' margin and
        from which a top-down hand above the object (at one of four yaws) is reachable too; else to the closest
        candidate. Then hold it for a few control steps with the fingers opening. Returns the start ``T_world_ee``.
        """
        cfg = self.config
        best, best_q = np.inf, None
        q_home = self.env.sim.data.qpos[self._robot._ref_joint_pos_indexes].copy()
        above = self.object_pose()[:3, 3] + np.array([0.0, 0.0, STANDOFF])
        for _ in range(cfg.start_candidates):
            target = self._start_pose(rng)
            err = self._teleport(target, q_home)
            cost = err[0] + 0.1 * err[1]
            if cost < best:
                best, best_q = cost, self.env.sim.data.qpos[self._robot._ref_joint_pos_indexes].copy()
            if err[0] < 2 * cfg.settle_pos and err[1] < 2 * cfg.settle_rot:
                yaw = np.arctan2(target[1, 0], target[0, 0]) + np.pi / 2 * np.arange(4)
                if any(self.ik_reachable(make_pose(R, above)) for R in top_down(yaw)):
                    best_q = self.env.sim.data.qpos[self._robot._ref_joint_pos_indexes].copy()
                    break
        self._set_arm(best_q)
        self._servo(self.ee_pose(), -1.0, cfg.gripper_steps, min_steps=cfg.gripper_steps)
        return self.ee_pose()

    def ik_reachable(self, T_world_ee: np.ndarray, tol_pos: float = 0.005, tol_rot: float = 0.05) -> bool:
        """Whether the IK, started from the current joints and kept inside the joint-limit margin, reaches
        ``T_world_ee``. The arm is put back where it was (joints, velocities, MuJoCo's derived quantities)."""
        import mujoco

        sim = self.env.sim
        qpos, qvel = sim.data.qpos.copy(), sim.data.qvel.copy()
        try:
            err = self._teleport(T_world_ee, qpos[self._robot._ref_joint_pos_indexes])
        finally:
            sim.data.qpos[:], sim.data.qvel[:] = qpos, qvel
            mujoco.mj_forward(sim.model._model, sim.data._data)
        return err[0] < tol_pos and err[1] < tol_rot

    def _set_arm(self, q: np.ndarray) -> None:
        import mujoco

        sim = self.env.sim
        sim.data.qpos[self._robot._ref_joint_pos_indexes] = q
        sim.data.qvel[self._robot._ref_joint_vel_indexes] = 0.0
        mujoco.mj_forward(sim.model._model, sim.data._data)

    def _teleport(self, T_world_ee: np.ndarray, q0: np.ndarray, iters: int = 200, damping: float = 0.05,
                  margin: float = 0.15):
        """Damped least-squares IK on the arm joints from ``q0`` (MuJoCo's site Jacobian), joints kept ``margin``
        rad inside their limits and left at the solution. Returns the residual (position m, rotation rad).

        The margin matters: a start at a joint limit (wrist joint 6 at 3.75 rad) left the OSC, which knows no
        limits, pushing into it for the rest of the episode (3 of 100 Lift episodes stuck before it)."""
        import mujoco

        sim = self.env.sim
        m, d = sim.model._model, sim.data._data
        qi, vi = self._robot._ref_joint_pos_indexes, self._robot._ref_joint_vel_indexes
        lo, hi = m.jnt_range[self._robot._ref_joint_indexes].T
        lo, hi = lo + margin, hi - margin
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        q = np.clip(np.asarray(q0, dtype=np.float64), lo, hi)
        for _ in range(iters):
            d.qpos[qi] = q
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            T = self.ee_pose()
            e = np.concatenate([T_world_ee[:3, 3] - T[:3, 3],
                                Rotation.from_matrix(T_world_ee[:3, :3] @ T[:3, :3].T).as_rotvec()])
            if np.linalg.norm(e[:3]) < 1e-4 and np.linalg.norm(e[3:]) < 1e-3:
                break
            mujoco.mj_jacSite(m, d, jacp, jacr, self._site)
            J = np.vstack([jacp, jacr])[:, vi]
            dq = J.T @ np.linalg.solve(J @ J.T + damping**2 * np.eye(6), e)
            q = np.clip(q + np.clip(dq, -0.2, 0.2), lo, hi)
        self._set_arm(q)
        return pose_error(self.ee_pose(), T_world_ee)

    def _servo(self, T_world_eedes: np.ndarray, gripper: float, max_steps: int, min_steps: int = 0) -> None:
        """Control steps of robosuite's OSC towards the fixed goal ``T_world_eedes`` (see the module docstring)."""
        cfg = self.config
        for k in range(max_steps):
            if k >= min_steps:
                err = pose_error(self.ee_pose(), T_world_eedes)
                if err[0] < cfg.settle_pos and err[1] < cfg.settle_rot:
                    break
            action = np.concatenate([osc_pose_delta(self.ee_pose(), T_world_eedes), [gripper]])
            self.env.step(action)

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """The wrist image I (H, W, 3) uint8 and ``T_world_ee`` (4, 4) at the current state."""
        return self._render(), self.ee_pose()

    def step(self, action: np.ndarray) -> bool:
        """Apply one normalised 7-D action (DESIGN §2); returns ``done`` (success, or ``max_steps`` actions)."""
        if self._done:
            return True
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(7), -1.0, 1.0)
        T_ee_eedes, g = decode_action(a, self.action_scale)
        return self.apply(T_ee_eedes, float(g))

    def apply(self, T_ee_eedes: np.ndarray, gripper: float, obey_close: bool = False) -> bool:
        """:meth:`step` with an un-normalised, unclipped relative action (DART executes noisy ones this way).

        Under ``config.close == "depth"`` g is ignored (the fingers stay open), and after the move the scene closes
        and lifts once if the cube is between the fingers (:meth:`object_in_gripper`) or this was the last step;
        the episode ends there. ``obey_close``: the gripper does what g says in every close mode, as under
        ``"policy"`` (a demonstration runs so: the expert's close and lift are the expert's)."""
        if self._done:
            return True
        self._steps += 1
        depth_close = self.config.close == "depth" and not obey_close
        g = 1.0 if gripper > 0 and not depth_close else -1.0
        min_steps = self.config.gripper_steps if g != self._gripper else 0
        self._gripper = g
        self._servo(self.ee_pose() @ np.asarray(T_ee_eedes, dtype=np.float64), g, self.config.max_control_steps,
                    min_steps=min_steps)
        last = self._steps >= self.config.max_steps
        if depth_close and (last or self.object_in_gripper()):
            self._close_and_lift()
            self._success, self._done = bool(self.env._check_success()), True
            return True
        self._success = bool(self.env._check_success())
        self._done = self._success or last
        return self._done

    def object_in_gripper(self) -> bool:
        """GA-DDPG's depth termination heuristic (:data:`IN_GRIPPER_BOX`, :func:`in_gripper`) on the wrist view
        now: reads only what the wrist camera sees (depth, and the object's segmentation), as on the bundled
        benchmark."""
        import mujoco

        _, depth = self._render_depth()
        seg = self._render(segmentation=True)
        geoms = np.flatnonzero(self.env.sim.model.geom_bodyid == self.object_body)
        on_object = (seg[..., 0] == int(mujoco.mjtObj.mjOBJ_GEOM)) & np.isin(seg[..., 1], geoms)
        return in_gripper(depth, on_object, self.K, self.T_ee_cam)

    def _close_and_lift(self) -> None:
        """``close = "depth"``'s one grasp: the fingers shut where the hand is, then the hand rises
        :data:`LIFT_AFTER_CLOSE` with them shut."""
        cfg = self.config
        T = self.ee_pose()
        self._servo(T, 1.0, cfg.gripper_steps, min_steps=cfg.gripper_steps)
        self._gripper = 1.0
        up = T.copy()
        up[2, 3] += LIFT_AFTER_CLOSE
        self._servo(up, 1.0, 4 * cfg.max_control_steps)

    @property
    def success(self) -> bool:
        return self._success

    @property
    def done(self) -> bool:
        return self._done

    @property
    def num_steps(self) -> int:
        return self._steps

    # ------------------------------------------------------------------ camera
    def camera_info(self) -> CameraInfo:
        return CameraInfo(K=self.K.copy(), T_ee_cam=self.T_ee_cam.copy(), height=self.config.height,
                          width=self.config.width)

    def _render(self, segmentation: bool = False) -> np.ndarray:
        """The wrist camera's render, top row first (MuJoCo reads pixels bottom row first)."""
        out = self.env.sim.render(width=self.config.width, height=self.config.height, camera_name=CAMERA,
                                  segmentation=segmentation)
        return np.ascontiguousarray(out[::-1])

    def _render_depth(self) -> tuple[np.ndarray, np.ndarray]:
        """(rgb uint8 (H, W, 3), depth float32 (H, W) metres along the optical axis), top row first."""
        from robosuite.utils.camera_utils import get_real_depth_map

        rgb, z = self.env.sim.render(width=self.config.width, height=self.config.height, camera_name=CAMERA,
                                     depth=True)
        depth = get_real_depth_map(self.env.sim, z)  # MuJoCo's [0, 1] z-buffer → metres
        return np.ascontiguousarray(rgb[::-1]), np.ascontiguousarray(depth[::-1], dtype=np.float32)

    def segmentation(self) -> np.ndarray:
        """(H, W) int: the MuJoCo geom id under each wrist pixel, −1 where no geom is."""
        import mujoco

        seg = self._render(segmentation=True)
        return np.where(seg[..., 0] == int(mujoco.mjtObj.mjOBJ_GEOM), seg[..., 1], -1)

    def gripper_mask(self) -> np.ndarray:
        """M (H, W) bool: the robot's pixels in the wrist view with the fingers open (at reset), dilated by one
        pixel. Fixed for all frames, as the paper assumes (§3.3). A scene not reset yet is reset (seed 0) first:
        the fingers robosuite builds the Panda with are not yet open as wide as at an episode's start."""
        if self.seed is None:
            self.reset(0)
        if self._mask is None:
            from scipy.ndimage import binary_dilation

            robot = np.isin(self.segmentation(), self._robot_geoms)
            self._mask = binary_dilation(robot, iterations=1)
        return self._mask.copy()

    def render_wrist(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The oracle view: the scene as it is now with the robot hidden, from the OpenCV camera pose(s)
        ``T_world_cam`` (4, 4) or (B, 4, 4). Returns rgb uint8 (…, H, W, 3) and depth float32 (…, H, W), metres
        along the optical axis, as :meth:`GraspScene.render_wrist <spartn.sim.scene.GraspScene.render_wrist>`.

        The wrist camera's computed pose (``data.cam_xpos``/``cam_xmat``, which only rendering reads) is set to
        each pose in turn and restored after; no physics state is touched.
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        sim = self.env.sim
        model, data = sim.model, sim.data
        saved_pos, saved_mat = data.cam_xpos[self._cam].copy(), data.cam_xmat[self._cam].copy()
        model.geom_group[self._robot_geoms] = HIDDEN_GROUP
        try:
            rgbs, depths = [], []
            for T_cv in T.reshape(-1, 4, 4):
                T_mj = T_cv @ MJ_TO_CV  # MJ_TO_CV is its own inverse
                data.cam_xpos[self._cam] = T_mj[:3, 3]
                data.cam_xmat[self._cam] = T_mj[:3, :3].ravel()
                rgb, depth = self._render_depth()
                rgbs.append(rgb)
                depths.append(depth)
        finally:
            model.geom_group[self._robot_geoms] = self._robot_groups
            data.cam_xpos[self._cam], data.cam_xmat[self._cam] = saved_pos, saved_mat
        H, W = self.config.height, self.config.width
        return (np.stack(rgbs).reshape(*T.shape[:-2], H, W, 3), np.stack(depths).reshape(*T.shape[:-2], H, W))

    # ------------------------------------------------------------------ records
    def env_args(self) -> dict:
        """robomimic's ``env_args`` for the dataset file (``type`` 1 is robomimic's robosuite env type)."""
        return {"env_name": self.config.task, "type": 1, "spartn_adapter": "spartn.envs.robosuite",
                "env_kwargs": {"robots": "Panda", "control_freq": self.config.control_freq,
                               "camera_names": [CAMERA], "camera_heights": self.config.height,
                               "camera_widths": self.config.width},
                "spartn_config": self.config.to_dict()}

    def scene_attrs(self) -> dict:
        """JSON-able record of the episode's start (``Demo.attrs["scene"]``): seed, object and hand poses."""
        from spartn.geometry import pos_quat_from_pose

        p, q = pos_quat_from_pose(self._T_world_obj0)
        pe, qe = pos_quat_from_pose(self.T_world_ee0)
        return {"task": self.config.task, "seed": self.seed, "object_pos": p.tolist(), "object_quat": q.tolist(),
                "ee_pos": pe.tolist(), "ee_quat": qe.tolist(), "config": self.config.to_dict()}

    @classmethod
    def from_scene_attrs(cls, attrs: dict | str, config: RobosuiteConfig | None = None) -> RobosuiteScene:
        """Rebuild a demo's static scene from its ``scene_attrs`` (the oracle synthesizer's and the ``expert``
        label rule's): the episode's reset from its seed, checked against the object and hand poses the demo
        recorded (robosuite's placement and our start pose are functions of the seed). ``config`` overrides the
        stored one (another image size)."""
        if isinstance(attrs, str):
            import json

            attrs = json.loads(attrs)
        scene = cls(config or RobosuiteConfig.from_dict(attrs.get("config")))
        scene.reset(int(attrs["seed"]))
        from spartn.geometry import pose_from_pos_quat

        for name, now, pos, quat in (("object", scene._T_world_obj0, "object_pos", "object_quat"),
                                     ("hand", scene.T_world_ee0, "ee_pos", "ee_quat")):
            err = pose_error(now, pose_from_pos_quat(np.asarray(attrs[pos]), np.asarray(attrs[quat])))
            if err[0] > 1e-4 or err[1] > 1e-3:
                scene.close()
                raise RuntimeError(f"robosuite {scene.config.task} seed {attrs['seed']}: the {name}'s start pose is "
                                   f"{err[0] * 1000:.2f} mm / {np.degrees(err[1]):.2f}° from the demo's (another "
                                   "robosuite or MuJoCo version?)")
        return scene

    def teleport(self, T_world_ee: np.ndarray, step: int) -> tuple[float, float]:
        """Put the hand at ``T_world_ee`` by IK (joints inside the limits' margin) as step ``step`` of the episode,
        for the ``expert`` label rule. Returns the residual (position m, rotation rad)."""
        q = self.env.sim.data.qpos[self._robot._ref_joint_pos_indexes].copy()
        err = self._teleport(np.asarray(T_world_ee, dtype=np.float64), q)
        self._steps = int(step)
        return err

    def close(self) -> None:
        env, self.env = getattr(self, "env", None), None
        if env is not None:
            env.close()

    def __enter__(self) -> RobosuiteScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["CLOSE_MODES", "IN_GRIPPER_BOX", "TASKS", "RobosuiteConfig", "RobosuiteScene", "in_gripper", "look_at",
           "osc_pose_delta", "pose_error", "top_down"]
