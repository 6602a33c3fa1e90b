"""The bundled eye-in-hand grasping scene (DESIGN §5, after GA-DDPG's ``env/panda_scene.py``).

This is where Algorithm 1's inputs come from: the wrist images I_k, the end-effector poses ``T_world_ee_k``, the
hand-eye transform ``T_ee_cam`` and the gripper mask M (§3.3), and — for the oracle synthesizer and the NeRF
fidelity audit — the robot-hidden render of the static scene from any camera pose (``render_wrist``).

Two PyBullet ``DIRECT`` clients: the *main* one simulates Panda + table + floor + object; the *render* one holds
only the static scene (table, floor, object at its current pose) so ``render_wrist`` hides the robot. Both
render with TinyRenderer, no shadows, the same light, so an observation equals ``render_wrist`` at its camera
pose outside the gripper mask.

Conventions: ``T_a_b`` poses (DESIGN §1), OpenCV camera axes, actions per DESIGN §2 applied in the EE frame
through IK: ``T_world_eedes = T_world_ee @ T_ee_eedes``. Approach motions teleport the arm (exact, no physics
time); closing and lifting are simulated.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import pybullet as pb
import pybullet_data

from spartn.atomic import atomic_path
from spartn.data import CameraInfo
from spartn.geometry import (
    DEFAULT_ACTION_SCALE,
    decode_action,
    invert,
    make_pose,
    pos_quat_from_pose,
    pose_error,
    pose_from_pos_quat,
    pose_from_vector,
)
from spartn.sim.objects import ObjectSpec, object_geometry

#: IK accuracy of :meth:`GraspScene.set_ee_pose` / :meth:`GraspScene.step` (position metres, rotation radians).
IK_TOLERANCE_POS = 1e-3
IK_TOLERANCE_ROT = 5e-3
#: Who closes the gripper (:attr:`SceneConfig.close`).
CLOSE_MODES = ("policy", "env", "depth")
#: ``close = "depth"``: GA-DDPG's termination heuristic (``core/utils.py``, ``depth_termination_heuristics``) in our
#: geometry. GA-DDPG counts target-object depth pixels closer than 4.5 cm in a fixed row of its 64² wrist image,
#: the row its camera sees between the fingertips, and retracts once more than 10·(width / 64) are. Here the same
#: question is asked of 3-D points: the target's pixels, back-projected with their depth, that lie in this box of
#: the EE frame (x across the finger pads, y between the open fingers (±4 cm), z behind the fingertips (0) towards
#: the palm; metres), counted against the same 10 per 64 px of width.
IN_GRIPPER_BOX = ((-0.012, 0.012), (-0.035, 0.035), (-0.040, -0.005))
IN_GRIPPER_PIXELS = 10
#: :meth:`GraspScene.closable` runs its test close only where one of the object's grasps is within this distance.
LIFT_TEST_RADIUS = 0.06

#: Table top at z = 0; the floor 25 cm below it (never coplanar, so TinyRenderer cannot z-fight them), so views
#: past the table edge see textured floor rather than the renderer's white void.
TABLE_TOP_Z = 0.0
#: The table is solid (:meth:`GraspScene._move_on_solid_table`): a move that would put the arm more than
#: TABLE_TOLERANCE into it is raised to TABLE_CLEARANCE above it, in at most TABLE_PUSH_ITERATIONS IK solves.
TABLE_TOLERANCE = 0.001
TABLE_CLEARANCE = 0.001
TABLE_PUSH_ITERATIONS = 3
TABLE_SIZE = (1.4, 1.4, 0.05)
TABLE_CENTER_XY = (0.45, 0.0)
FLOOR_Z = -0.25
#: Quads per side of the table top (2.5 cm squares) and of the floor (25 cm): small enough that TinyRenderer's
#: affine texture interpolation stays consistent across viewpoints (measured by COLMAP and NeRF fits).
TABLE_MESH_CELLS = 56
FLOOR_MESH_CELLS = 32
ROBOT_BASE = (-0.05, 0.0, 0.003)

PANDA_ARM_JOINTS = tuple(range(7))
PANDA_FINGER_JOINTS = (9, 10)
PANDA_EE_LINK = 11  # panda_grasptarget: the tool-centre point between the fingertips (DESIGN §1)
PANDA_HAND_LINK = 8
#: The panda hand frame (GA-DDPG's end-effector, the paper's benchmark) in the EE frame: 10.5 cm behind the
#: fingertips along the approach axis, same axes (pybullet_data's ``panda_grasptarget_hand`` joint).
PANDA_HAND_IN_EE = (0.0, 0.0, -0.105)
#: The benchmark's named pivots of :class:`spartn.augment.AugmentParams` (the pipeline knows only points).
NAMED_PIVOTS = {"hand": PANDA_HAND_IN_EE}
FINGER_OPEN = 0.04
HOME_JOINTS = (0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785398)


def named_pivot(pivot):
    """``"hand"`` → :data:`PANDA_HAND_IN_EE` (the point ``AugmentParams.pivot`` takes); any other value as it is."""
    return NAMED_PIVOTS.get(pivot, pivot) if isinstance(pivot, str) else pivot


def _default_T_ee_cam() -> np.ndarray:
    """Wrist camera on the hand (OpenCV axes): 6 cm above the fingers' plane, 5 cm behind the grasp point,
    looking along the approach axis and pitched 12° towards the fingers, which show at the bottom of the image.

    Camera axes in EE axes: x_cam = −y_ee, y_cam = +x_ee, z_cam = +z_ee (then the pitch).
    """
    R_base = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    pitch = pose_from_vector(np.array([0, 0, 0, -np.deg2rad(12.0), 0, 0]))[:3, :3]
    return make_pose(R_base @ pitch, np.array([-0.06, 0.0, -0.05]))


@dataclass
class SceneConfig:
    """Everything that fixes the benchmark (saved in ``env_args``). Sizes in pixels, lengths in metres."""

    height: int = 96
    width: int = 96
    fov: float = 90.0  # vertical field of view, degrees
    near: float = 0.035
    #: Beyond the floor's farthest corner (the 8 m floor around the robot), so no view is cut off by the far
    #: plane. A far plane clips by camera z-depth, and z-depth changes when the camera rotates: at 2 m, floor
    #: that every training view clipped (white) showed up in SPARTN's rotated views, which no static radiance
    #: field can reproduce (0.5–4 % of the pixels of the worst demos' perturbed views). Past the floor is the
    #: renderer's constant white background, the same from every viewpoint.
    far: float = 10.0
    T_ee_cam: list = field(default_factory=lambda: _default_T_ee_cam().tolist())
    action_scale: list = field(default_factory=lambda: DEFAULT_ACTION_SCALE.tolist())
    max_steps: int = 40
    #: Who closes the gripper. ``"policy"``: the action's g > 0 closes and lifts (our benchmark's rule so far).
    #: ``"env"``: GA-DDPG's protocol (``env/panda_scene.py``, ``_termination`` then ``retract``): g is ignored, the
    #: policy only moves, and the environment closes and lifts after the first step that leaves the hand where a
    #: close lifts the object (:meth:`GraspScene.closable`; GA-DDPG's own rule is a depth heuristic).
    #: ``"depth"``: that heuristic (:meth:`GraspScene.object_in_gripper`, :data:`IN_GRIPPER_BOX`): g is ignored, the
    #: environment closes and lifts once, after the first step that leaves the target between the fingers, or
    #: after the last step (GA-DDPG retracts at ``TOTAL_MAX_STEP`` too); success is whether that one close lifts.
    close: str = "policy"
    #: How the first EE pose is drawn: ``"gaddpg"`` (GA-DDPG's ``_sample_ef``: polar angle 0–``ee_polar_deg``
    #: from the vertical, azimuth within ±``ee_azimuth_deg`` of the object→robot direction, ±3 cm jitter, clipped
    #: to a box in front of the robot) or ``"legacy"`` (elevation ``ee_elevation_deg`` and a random roll, the
    #: sampler of datasets collected before 2026-12-15's expert change).
    start_sampler: str = "gaddpg"
    ee_radius: tuple[float, float] = (0.2, 0.5)
    ee_polar_deg: float = 120.0
    ee_jitter: float = 0.03
    #: GA-DDPG's clip of the start position, relative to the robot base: x, y, z (metres).
    ee_box: tuple[tuple[float, float], ...] = ((0.0, 0.5), (-0.3, 0.3), (0.2, 0.6))
    ee_elevation_deg: tuple[float, float] = (35.0, 80.0)
    ee_azimuth_deg: float = 90.0  # half-range around the object→robot direction
    #: Object position (world; the robot base is at x = −0.05): GA-DDPG's 0.40–0.45 m in front of the base.
    object_x: tuple[float, float] = (0.35, 0.40)
    object_y: tuple[float, float] = (-0.125, 0.125)
    lift_steps: int = 10
    lift_height: float = 0.03
    success_height: float = 0.08
    time_step: float = 1.0 / 240.0
    settle_steps: int = 120
    close_substeps: int = 90
    lift_substeps: int = 24
    contact_substeps: int = 8
    light_direction: tuple[float, float, float] = (0.4, -0.3, 1.0)
    #: Render s×s sub-pixels per pixel and average them (a real sensor integrates light over each pixel).
    #: TinyRenderer point-samples pixel centres, so at 1 the fine table texture aliases differently in every
    #: view: a 96×96 frame agrees with an 8×-supersampled one to only 25 dB, which caps any radiance field
    #: fitted to the views. 2 gives 33.6 dB at ~2.5× the render cost.
    supersample: int = 2

    @classmethod
    def from_dict(cls, d: dict | None) -> SceneConfig:
        if d:  # a config saved before supersampling existed was rendered at one sample per pixel
            d = {"supersample": 1, **d}
        if d and "start_sampler" not in d:  # saved before the GA-DDPG start distribution: keep its own
            d = {"start_sampler": "legacy", "ee_azimuth_deg": 70.0, "object_x": (0.45, 0.65),
                 "object_y": (-0.15, 0.15), **d}
        d = dict(d or {})
        known = {f for f in cls.__dataclass_fields__}
        cfg = cls(**{k: v for k, v in d.items() if k in known})
        cfg.ee_radius = tuple(cfg.ee_radius)
        cfg.ee_box = tuple(tuple(b) for b in cfg.ee_box)
        cfg.ee_elevation_deg = tuple(cfg.ee_elevation_deg)
        cfg.object_x, cfg.object_y = tuple(cfg.object_x), tuple(cfg.object_y)
        cfg.light_direction = tuple(cfg.light_direction)
        return cfg

    def to_dict(self) -> dict:
        return asdict(self)


def view_matrix(T_world_cam: np.ndarray) -> list[float]:
    """OpenCV camera pose (4, 4) → PyBullet's column-major OpenGL view matrix (16,) (DESIGN §1 boundary)."""
    T_world_gl = np.asarray(T_world_cam, dtype=np.float64) @ np.diag([1.0, -1.0, -1.0, 1.0])
    return invert(T_world_gl).ravel(order="F").tolist()


def intrinsics(height: int, width: int, fov_deg: float) -> np.ndarray:
    """K (3, 3) of a pinhole camera with vertical FOV ``fov_deg``; pixel (u, v) spans [u, u+1) so the principal
    point is (W/2, H/2) — the COLMAP / nerfstudio convention (pixel centres at u + 0.5)."""
    f = 0.5 * height / np.tan(np.deg2rad(fov_deg) / 2)
    return np.array([[f, 0.0, width / 2], [0.0, f, height / 2], [0.0, 0.0, 1.0]])


def linearize_depth(zbuf: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth-buffer values in [0, 1] → metric z-depth along the optical axis (float32)."""
    zbuf = np.asarray(zbuf, dtype=np.float64)
    return (far * near / (far - (far - near) * zbuf)).astype(np.float32)


class GraspScene:
    """One benchmark scene: a Panda with a wrist camera, a textured table and one object.

    >>> scene = GraspScene(SceneConfig())                     # doctest: +SKIP
    >>> scene.reset(resolve_objects("duck")[0], seed=0)
    >>> image, T_world_ee = scene.observe()
    >>> done = scene.step(np.zeros(7))
    """

    def __init__(self, config: SceneConfig | None = None):
        self.config = config or SceneConfig()
        if self.config.close not in CLOSE_MODES:
            raise ValueError(f"unknown close mode {self.config.close!r}: choose one of {', '.join(CLOSE_MODES)}")
        self.T_ee_cam = np.asarray(self.config.T_ee_cam, dtype=np.float64)
        self.action_scale = np.asarray(self.config.action_scale, dtype=np.float64)
        self.K = intrinsics(self.config.height, self.config.width, self.config.fov)
        self._proj = pb.computeProjectionMatrixFOV(
            self.config.fov, self.config.width / self.config.height, self.config.near, self.config.far
        )
        self._sim = pb.connect(pb.DIRECT)
        self._ren = pb.connect(pb.DIRECT)
        for c in (self._sim, self._ren):
            pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
        from spartn.sim.assets import texture_path

        self._texture_files = {"table": str(texture_path("table")), "floor": str(texture_path("floor"))}
        self._mask: np.ndarray | None = None
        self.obj: ObjectSpec | None = None
        self.seed: int | None = None
        self._probe: GraspScene | None = None  # close_would_lift's copy of the world, built on first use
        self._closed = False

    # ------------------------------------------------------------------ building the world
    def _build_static(self, c: int) -> int:
        """Table + floor in client ``c``; returns the object-free body count. Every surface is kept apart."""
        pb.resetSimulation(physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.config.time_step, physicsClientId=c)
        half = np.asarray(TABLE_SIZE) / 2
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=c)
        vis = self._box_visual(c, half, TABLE_MESH_CELLS)
        self._table = pb.createMultiBody(
            0, col, vis, [*TABLE_CENTER_XY, TABLE_TOP_Z - half[2]], physicsClientId=c
        )
        tex = pb.loadTexture(self._texture_files["table"], physicsClientId=c)
        pb.changeVisualShape(self._table, -1, textureUniqueId=tex, rgbaColor=[1, 1, 1, 1], physicsClientId=c)
        fhalf = [4.0, 4.0, 0.05]
        fvis = self._box_visual(c, fhalf, FLOOR_MESH_CELLS)
        floor = pb.createMultiBody(0, -1, fvis, [0.0, 0.0, FLOOR_Z - fhalf[2]], physicsClientId=c)
        ftex = pb.loadTexture(self._texture_files["floor"], physicsClientId=c)
        pb.changeVisualShape(floor, -1, textureUniqueId=ftex, rgbaColor=[1, 1, 1, 1], physicsClientId=c)
        return self._table

    @staticmethod
    def _box_visual(c: int, half, cells: int) -> int:
        """A finely split box visual (see :func:`spartn.sim.assets.box_mesh` for why not ``GEOM_BOX``), loaded
        from its cached OBJ file (see :func:`spartn.sim.assets.box_mesh_file` for why not from memory)."""
        from spartn.sim.assets import box_mesh_file

        return pb.createVisualShape(pb.GEOM_MESH, fileName=str(box_mesh_file(half, cells)), physicsClientId=c)

    def _load_object(self, c: int, obj: ObjectSpec, pos, quat) -> int:
        """The object as one convex-hull body centred on its hull centroid (the expert plans on the same hull)."""
        geo = object_geometry(obj.path)
        centroid = self._object_centroid(obj)
        scale = (np.asarray(geo.mesh_scale) * np.asarray(obj.stretch) * obj.scale).tolist()
        frame_quat = pb.getQuaternionFromEuler(geo.rpy)
        frame_pos = (np.asarray(geo.xyz) * obj.scale - centroid).tolist()
        kw = dict(fileName=geo.mesh_file, meshScale=scale, physicsClientId=c)
        col = pb.createCollisionShape(
            pb.GEOM_MESH, collisionFramePosition=frame_pos, collisionFrameOrientation=frame_quat, **kw
        )
        vkw = dict(visualFramePosition=frame_pos, visualFrameOrientation=frame_quat, **kw)
        if geo.rgba is not None:
            vkw["rgbaColor"] = list(geo.rgba)
        vis = pb.createVisualShape(pb.GEOM_MESH, **vkw)
        body = pb.createMultiBody(0.1, col, vis, list(pos), list(quat), physicsClientId=c)
        pb.changeDynamics(
            body, -1, lateralFriction=1.0, spinningFriction=0.005, rollingFriction=0.0005,
            restitution=0.0, physicsClientId=c,
        )
        return body

    def _object_centroid(self, obj: ObjectSpec) -> np.ndarray:
        from spartn.sim.grasps import object_hull

        return object_hull(obj).centroid_offset

    def _load_robot(self) -> None:
        c = self._sim
        self._robot = pb.loadURDF(
            wrist_panda_urdf(), ROBOT_BASE, useFixedBase=True,
            flags=pb.URDF_ENABLE_CACHED_GRAPHICS_SHAPES, physicsClientId=c,
        )
        info = [pb.getJointInfo(self._robot, j, physicsClientId=c) for j in PANDA_ARM_JOINTS]
        self._lower = np.array([i[8] for i in info])
        self._upper = np.array([i[9] for i in info])
        for j in PANDA_FINGER_JOINTS:
            pb.changeDynamics(self._robot, j, lateralFriction=1.5, spinningFriction=0.01, physicsClientId=c)
        self._set_joints(np.asarray(HOME_JOINTS))
        self._set_fingers(FINGER_OPEN)

    # ------------------------------------------------------------------ public API
    def reset(self, obj: ObjectSpec, seed: int) -> None:
        """New episode: object at a random planar pose, EE on a sphere of radius 0.2–0.5 m facing it (DESIGN §5).

        All randomness comes from ``np.random.default_rng(seed)``; the same (object, seed) gives the same scene,
        image bytes included, on every machine.
        """
        rng = np.random.default_rng(seed)
        self.obj, self.seed = obj, int(seed)
        cfg = self.config
        self._build_static(self._sim)
        self._load_robot()
        # Object: random yaw, a random resting face among the hull's stable ones, settled by physics.
        from spartn.sim.grasps import object_hull

        hull = object_hull(obj)
        xy = np.array([rng.uniform(*cfg.object_x), rng.uniform(*cfg.object_y)])
        yaw = rng.uniform(-np.pi, np.pi)
        q_rest = hull.rest_quat(rng)
        R = pose_from_vector(np.array([0, 0, 0, 0, 0, yaw]))[:3, :3] @ pose_from_pos_quat(np.zeros(3), q_rest)[:3, :3]
        zmin = float(np.min(hull.vertices @ R.T, axis=0)[2])
        T_world_obj = make_pose(R, np.array([xy[0], xy[1], TABLE_TOP_Z - zmin + 0.002]))
        pos, quat = pos_quat_from_pose(T_world_obj)
        # Robot out of the way while the object settles.
        self._obj = self._load_object(self._sim, obj, pos, quat)
        for _ in range(cfg.settle_steps):
            pb.stepSimulation(physicsClientId=self._sim)
        self._settle_object()
        self._T_world_obj0 = self.object_pose()
        self.T_world_ee0 = self._sample_ee_pose(rng)
        self._steps = 0
        self._done = False
        self._success = False
        self._lifted = 0.0
        # The oracle client: the static scene only.
        self._build_static(self._ren)
        p0, q0 = pos_quat_from_pose(self._T_world_obj0)
        self._ren_obj = self._load_object(self._ren, obj, p0, q0)
        self._ren_obj_pose = self._T_world_obj0.copy()

    def _settle_object(self) -> None:
        """Zero the object's velocity so the first step of every episode starts from rest."""
        pb.resetBaseVelocity(self._obj, [0, 0, 0], [0, 0, 0], physicsClientId=self._sim)

    def _sample_ee_pose(self, rng: np.random.Generator) -> np.ndarray:
        """GA-DDPG's ``_sample_ef``: a point on a sphere around the object, the EE z axis pointing at it.

        Rejection-sampled (same generator, so still deterministic) until the IK reaches it within tolerance.
        """
        if self.config.start_sampler == "legacy":
            return self._first_reachable(self._legacy_starts(rng))
        if self.config.start_sampler != "gaddpg":
            raise ValueError(f"unknown start_sampler {self.config.start_sampler!r}: gaddpg | legacy")
        return self._first_reachable(self._gaddpg_starts(rng))

    def _gaddpg_starts(self, rng: np.random.Generator):
        """Candidate start poses of GA-DDPG's ``_sample_ef`` (``start_sampler="gaddpg"``), drawn lazily from rng."""
        cfg = self.config
        center = self._T_world_obj0[:3, 3]
        base = np.asarray(ROBOT_BASE)
        to_robot = np.arctan2(base[1] - center[1], base[0] - center[0])
        lo = np.array([b[0] for b in cfg.ee_box]) + np.array([base[0], base[1], TABLE_TOP_Z])
        hi = np.array([b[1] for b in cfg.ee_box]) + np.array([base[0], base[1], TABLE_TOP_Z])
        for _ in range(60):
            polar = rng.uniform(0.0, np.deg2rad(cfg.ee_polar_deg))
            azim = to_robot + np.deg2rad(rng.uniform(-cfg.ee_azimuth_deg, cfg.ee_azimuth_deg))
            r = rng.uniform(*cfg.ee_radius)
            jitter = rng.uniform(-cfg.ee_jitter, cfg.ee_jitter, 3)
            d = np.array([np.sin(polar) * np.cos(azim), np.sin(polar) * np.sin(azim), np.cos(polar)])
            p = np.clip(center + r * d + jitter, lo, hi)
            if np.linalg.norm(p - center) >= 0.12:
                yield look_at_pose(p, center)

    def _legacy_starts(self, rng: np.random.Generator):
        """Candidate start poses of datasets collected before the GA-DDPG distribution (``start_sampler="legacy"``)."""
        cfg = self.config
        center = self._T_world_obj0[:3, 3]
        to_robot = np.arctan2(ROBOT_BASE[1] - center[1], ROBOT_BASE[0] - center[0])
        for _ in range(60):
            r = rng.uniform(*cfg.ee_radius)
            elev = np.deg2rad(rng.uniform(*cfg.ee_elevation_deg))
            azim = to_robot + np.deg2rad(rng.uniform(-cfg.ee_azimuth_deg, cfg.ee_azimuth_deg))
            roll = rng.uniform(-np.pi / 4, np.pi / 4)
            d = np.array([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
            p = center + r * d
            if not (np.hypot(p[0] - ROBOT_BASE[0], p[1] - ROBOT_BASE[1]) < 0.3 or p[2] > 0.75):
                yield look_at_pose(p, center, roll)

    def _first_reachable(self, poses) -> np.ndarray:
        """Teleport to the first of ``poses`` the IK reaches within tolerance (else the one it got closest to) and
        return ``T_world_ee``. Candidates are drawn one at a time, so the generator's draws stop where it does."""
        best, best_err = None, np.inf
        for T in poses:
            err = self.set_ee_pose(T)
            if err[0] < IK_TOLERANCE_POS and err[1] < IK_TOLERANCE_ROT:
                return self.ee_pose()
            if err[0] + 0.1 * err[1] < best_err:
                best, best_err = T, err[0] + 0.1 * err[1]
        self.set_ee_pose(best)
        return self.ee_pose()

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """The wrist image I (H, W, 3) uint8 and ``T_world_ee`` (4, 4) at the current state."""
        rgb, _ = self._render(self._sim, self.ee_pose() @ self.T_ee_cam, depth=False)
        return rgb, self.ee_pose()

    def observe_depth(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(image (H, W, 3) uint8, depth (H, W) float32 metres, ``T_world_ee`` (4, 4))."""
        rgb, depth = self._render(self._sim, self.ee_pose() @ self.T_ee_cam, depth=True)
        return rgb, depth, self.ee_pose()

    def step(self, action: np.ndarray) -> bool:
        """Apply one normalised 7-D action (DESIGN §2); returns ``done``.

        ``g ≤ 0``: move the EE to ``T_world_ee @ T_ee_eedes`` (IK teleport; if the hand touches the object a few
        physics substeps let the object react). ``g > 0``: close the fingers, lift 10 × 3 cm, score success
        (object raised > 8 cm) and end the episode. The episode also ends after ``max_steps`` actions. With
        ``config.close`` ``"env"`` or ``"depth"`` g is ignored and the scene closes by its own rule
        (:class:`SceneConfig`).
        """
        if self._done:
            return True
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(7), -1.0, 1.0)
        T_ee_eedes, g = decode_action(a, self.action_scale)
        return self.apply(T_ee_eedes, float(g))

    def apply(self, T_ee_eedes: np.ndarray, gripper: float, obey_close: bool = False) -> bool:
        """:meth:`step` with an un-normalised, unclipped relative action (DART executes noisy ones this way).

        ``obey_close``: g > 0 closes and lifts in every close mode, as under ``"policy"``. A demonstration runs
        so (:func:`spartn.sim.collect.run_expert_episode`): the expert's close is the expert's decision, as a
        GA-DDPG expert episode ends in ``retract`` when its plan does."""
        if self._done:
            return True
        self._steps += 1
        if gripper > 0 and (obey_close or self.config.close == "policy"):
            self._grasp_and_lift()
            self._done = True
            return True
        self._move_on_solid_table(self.ee_pose() @ np.asarray(T_ee_eedes, dtype=np.float64))
        self._react_to_contact()
        last = self._steps >= self.config.max_steps
        if self.config.close == "env" and self.closable():
            self._grasp_and_lift()
            self._done = True
        elif self.config.close == "depth" and (last or self.object_in_gripper()):
            self._grasp_and_lift()  # one close: at the heuristic, or at the cap (GA-DDPG's retract)
            self._done = True
        else:
            self._done = last
        return self._done

    def object_in_gripper(self) -> bool:
        """GA-DDPG's depth termination heuristic (:data:`IN_GRIPPER_BOX`): whether more than
        :data:`IN_GRIPPER_PIXELS` per 64 px of width of the target object's wrist-view pixels lie, by their depth,
        between the open fingers. Reads only the image and depth the wrist camera sees (with the object's
        segmentation), as a real robot's heuristic would."""
        if self.obj is None:
            return False
        from spartn.nerf.rays import pixel_directions

        H, W = self.config.height, self.config.width
        _, depth, seg = self._render(self._sim, self.ee_pose() @ self.T_ee_cam, depth=True, seg=True)
        on_object = ((seg & ((1 << 24) - 1)) == self._obj).all(axis=(1, 3))  # every sub-pixel on the target
        p_cam = pixel_directions(self.K, H, W)[on_object] * depth[on_object, None]  # (n, 3): rays at z = 1 × depth
        p_ee = p_cam @ self.T_ee_cam[:3, :3].T + self.T_ee_cam[:3, 3]
        lo, hi = np.asarray(IN_GRIPPER_BOX).T
        inside = ((p_ee >= lo) & (p_ee <= hi)).all(axis=1)
        return int(inside.sum()) > IN_GRIPPER_PIXELS * W / 64

    def camera_info(self) -> CameraInfo:
        return CameraInfo(K=self.K.copy(), T_ee_cam=self.T_ee_cam.copy(), height=self.config.height,
                          width=self.config.width)

    def gripper_mask(self) -> np.ndarray:
        """M (H, W) bool: pixels of the open gripper in the wrist image (segmentation at the home
        configuration, dilated by one pixel). Fixed for all frames, as the paper assumes (§3.3)."""
        if self._mask is None:
            self._mask = self._compute_mask()
        return self._mask.copy()

    def render_wrist(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The oracle view: the static scene (table, floor, object at its current pose), robot hidden.

        Args:
            T_world_cam: (4, 4) or (B, 4, 4) OpenCV camera poses.
        Returns:
            rgb uint8 (…, H, W, 3), depth float32 (…, H, W) metres along the optical axis.
        """
        T = np.asarray(T_world_cam, dtype=np.float64)
        self._sync_render_object()
        if T.ndim == 2:
            return self._render(self._ren, T, depth=True)
        out = [self._render(self._ren, t, depth=True) for t in T.reshape(-1, 4, 4)]
        rgb = np.stack([o[0] for o in out]).reshape(*T.shape[:-2], self.config.height, self.config.width, 3)
        depth = np.stack([o[1] for o in out]).reshape(*T.shape[:-2], self.config.height, self.config.width)
        return rgb, depth

    def set_ee_pose(self, T_world_ee: np.ndarray) -> tuple[float, float]:
        """Teleport the arm to ``T_world_ee`` by iterated IK (fingers unchanged). Returns the residual
        (position error m, rotation error rad); within :data:`IK_TOLERANCE_POS` / :data:`IK_TOLERANCE_ROT`
        whenever the pose is reachable."""
        T_world_ee = np.asarray(T_world_ee, dtype=np.float64)
        err = self._solve_ik(T_world_ee)
        if err[0] < IK_TOLERANCE_POS and err[1] < IK_TOLERANCE_ROT:
            return err
        # The local IK got stuck (a joint limit on the way): retry from the home configuration, keep the best.
        q_first = self._joints()
        self._set_joints(np.asarray(HOME_JOINTS))
        err_home = self._solve_ik(T_world_ee)
        if err_home[0] + 0.1 * err_home[1] < err[0] + 0.1 * err[1]:
            return err_home
        self._set_joints(q_first)
        return err

    def _solve_ik(self, T_world_ee: np.ndarray) -> tuple[float, float]:
        """Iterated PyBullet IK from the current joints (each solve re-seeded by the last); sets the joints."""
        pos, quat = pos_quat_from_pose(T_world_ee)
        err = (np.inf, np.inf)
        for _ in range(8):
            q = pb.calculateInverseKinematics(
                self._robot, PANDA_EE_LINK, pos.tolist(), quat.tolist(),
                maxNumIterations=50, residualThreshold=1e-6, physicsClientId=self._sim,
            )
            self._set_joints(np.clip(np.asarray(q[:7]), self._lower, self._upper))
            err = pose_error(self.ee_pose(), T_world_ee)
            if err[0] < IK_TOLERANCE_POS * 0.2 and err[1] < IK_TOLERANCE_ROT * 0.2:
                break
        return err

    def teleport(self, T_world_ee: np.ndarray, step: int) -> tuple[float, float]:
        """Put the arm at ``T_world_ee`` as step ``step`` of the episode (a visited state of a recorded episode,
        e.g. to ask the expert for its label there); returns the IK residual as :meth:`set_ee_pose` does."""
        err = self.set_ee_pose(T_world_ee)
        self._steps = int(step)
        return err

    def closable(self, radius: float = LIFT_TEST_RADIUS) -> bool:
        """Whether a close here lifts the object: :meth:`close_would_lift`, run only where one of the object's
        grasps (:func:`spartn.sim.grasps.load_grasps`) is within ``radius`` of the hand (a test costs ~0.1 s)."""
        from spartn.sim.grasps import load_grasps

        if self._done or self.obj is None:
            return False
        G = load_grasps(self.obj)[0]
        if len(G):
            points = np.einsum("ij,gj->gi", self.object_pose(), G[:, :, 3])[:, :3]
            if np.min(np.linalg.norm(points - self.ee_pose()[:3, 3], axis=1)) > radius:
                return False
        elif np.linalg.norm(self.object_pose()[:3, 3] - self.ee_pose()[:3, 3]) > radius:
            return False  # a flat object without antipodal grasps: its centroid stands in
        return self.close_would_lift()

    def close_would_lift(self) -> bool:
        """Whether closing the gripper now would grasp and lift the object: the close of :meth:`step` (g > 0), run
        in a probe physics client of its own that holds a copy of this state (object pose and velocity, arm and
        finger joints), so this scene is left exactly as it was. PyBullet's ``saveState``/``restoreState`` is not
        exact once the fingers have touched the object (a close and restore moved a later lift by 4°), so it is not
        used. The relabelling expert's close label (issue 16): "close" exactly where a close works, a function of
        the state that no tolerance around one planned grasp is."""
        if self._done:
            return self._success
        if self._probe is None:
            self._probe = GraspScene(self.config)
        probe = self._probe
        if probe.obj is not self.obj or probe.seed != self.seed:  # another episode: rebuild its copy of the world
            probe._build_static(probe._sim)
            probe._load_robot()
            pos, quat = pos_quat_from_pose(self.object_pose())
            probe._obj = probe._load_object(probe._sim, self.obj, pos, quat)
            probe.obj, probe.seed = self.obj, self.seed
        pos, quat = pb.getBasePositionAndOrientation(self._obj, physicsClientId=self._sim)
        lin, ang = pb.getBaseVelocity(self._obj, physicsClientId=self._sim)
        pb.resetBasePositionAndOrientation(probe._obj, pos, quat, physicsClientId=probe._sim)
        pb.resetBaseVelocity(probe._obj, lin, ang, physicsClientId=probe._sim)
        probe._set_joints(self._joints())
        probe._set_fingers(FINGER_OPEN)
        for j, width in zip(PANDA_FINGER_JOINTS, self.gripper_qpos(), strict=True):
            pb.resetJointState(probe._robot, j, float(width), physicsClientId=probe._sim)
        probe._grasp_and_lift()
        return bool(probe._success)

    def joint_positions(self) -> np.ndarray:
        """(7,) the arm's joint angles (radians)."""
        return self._joints().copy()

    def ik_solution(self, T_world_ee: np.ndarray, slack: float = 2.0) -> np.ndarray | None:
        """(7,) joints that put the EE at ``T_world_ee`` (within ``slack`` × tolerance), or None; the arm is left
        where it was."""
        q = self._joints()
        err = self.set_ee_pose(T_world_ee)
        q_goal = self._joints().copy()
        self._set_joints(q)
        return q_goal if err[0] < slack * IK_TOLERANCE_POS and err[1] < slack * IK_TOLERANCE_ROT else None

    def ik_reachable(self, T_world_ee: np.ndarray, slack: float = 2.0) -> bool:
        """Whether IK reaches ``T_world_ee`` within ``slack`` × tolerance; the arm is left where it was."""
        return self.ik_solution(T_world_ee, slack) is not None

    def scene_attrs(self) -> dict:
        """JSON-able record of the static scene (stored as ``Demo.attrs["scene"]``): enough to rebuild it."""
        p, q = pos_quat_from_pose(self._T_world_obj0)
        pe, qe = pos_quat_from_pose(self.T_world_ee0)
        return {
            "object": self.obj.to_dict(),
            "seed": self.seed,
            "object_pos": p.tolist(),
            "object_quat": q.tolist(),
            "ee_pos": pe.tolist(),
            "ee_quat": qe.tolist(),
            "config": self.config.to_dict(),
        }

    @classmethod
    def from_scene_attrs(cls, attrs: dict, config: SceneConfig | None = None) -> GraspScene:
        """Rebuild the exact static scene of a demo (object at its initial pose, robot at the first EE pose).

        ``config`` overrides the stored one (e.g. another image size for the oracle renders)."""
        if isinstance(attrs, str):
            import json

            attrs = json.loads(attrs)
        scene = cls(config or SceneConfig.from_dict(attrs.get("config")))
        scene._restore(attrs)
        return scene

    def _restore(self, attrs: dict) -> None:
        self.obj = ObjectSpec.from_dict(attrs["object"])
        self.seed = attrs.get("seed")
        self._build_static(self._sim)
        self._load_robot()
        self._T_world_obj0 = pose_from_pos_quat(np.asarray(attrs["object_pos"]), np.asarray(attrs["object_quat"]))
        p0, q0 = pos_quat_from_pose(self._T_world_obj0)
        self._obj = self._load_object(self._sim, self.obj, p0, q0)
        self.T_world_ee0 = pose_from_pos_quat(np.asarray(attrs["ee_pos"]), np.asarray(attrs["ee_quat"]))
        self.set_ee_pose(self.T_world_ee0)
        self._build_static(self._ren)
        self._ren_obj = self._load_object(self._ren, self.obj, p0, q0)
        self._ren_obj_pose = self._T_world_obj0.copy()
        self._steps, self._done, self._success, self._lifted = 0, False, False, 0.0

    def object_pose(self) -> np.ndarray:
        """``T_world_obj`` (4, 4): the object's hull-centroid frame."""
        p, q = pb.getBasePositionAndOrientation(self._obj, physicsClientId=self._sim)
        return pose_from_pos_quat(np.asarray(p), np.asarray(q))

    def object_height(self) -> float:
        """How far the object's centroid is above its initial height (metres)."""
        return float(self.object_pose()[2, 3] - self._T_world_obj0[2, 3])

    def ee_pose(self) -> np.ndarray:
        """``T_world_ee`` (4, 4) of ``panda_grasptarget``."""
        s = pb.getLinkState(self._robot, PANDA_EE_LINK, computeForwardKinematics=True, physicsClientId=self._sim)
        return pose_from_pos_quat(np.asarray(s[4]), np.asarray(s[5]))

    def gripper_qpos(self) -> np.ndarray:
        """(2,) finger joint positions (metres, 0.04 = open)."""
        return np.array([pb.getJointState(self._robot, j, physicsClientId=self._sim)[0] for j in PANDA_FINGER_JOINTS])

    @property
    def success(self) -> bool:
        return self._success

    @property
    def done(self) -> bool:
        return self._done

    @property
    def num_steps(self) -> int:
        return self._steps

    def close(self) -> None:
        if not self._closed:
            for c in (self._sim, self._ren):
                pb.disconnect(physicsClientId=c)
            if self._probe is not None:
                self._probe.close()
            self._closed = True

    def __enter__(self) -> GraspScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:  # noqa: BLE001 — interpreter shutdown
            pass

    # ------------------------------------------------------------------ internals
    def _set_joints(self, q: np.ndarray) -> None:
        for j, v in zip(PANDA_ARM_JOINTS, q, strict=True):
            pb.resetJointState(self._robot, j, float(v), physicsClientId=self._sim)
        pb.setJointMotorControlArray(
            self._robot, list(PANDA_ARM_JOINTS), pb.POSITION_CONTROL, targetPositions=[float(v) for v in q],
            forces=[240.0] * 7, physicsClientId=self._sim,
        )

    def _set_fingers(self, width: float) -> None:
        for j in PANDA_FINGER_JOINTS:
            pb.resetJointState(self._robot, j, width, physicsClientId=self._sim)
        pb.setJointMotorControlArray(
            self._robot, list(PANDA_FINGER_JOINTS), pb.POSITION_CONTROL, targetPositions=[width, width],
            forces=[40.0, 40.0], physicsClientId=self._sim,
        )

    def _joints(self) -> np.ndarray:
        return np.array([pb.getJointState(self._robot, j, physicsClientId=self._sim)[0] for j in PANDA_ARM_JOINTS])

    def _move_on_solid_table(self, T_world_target: np.ndarray) -> None:
        """Move the hand to ``T_world_target``, except through the table: where the arm would overlap it, the
        target is raised by the overlap (vertically, orientation kept), as a position-controlled arm pressing on a
        table is held at its surface. Before 2026-12-18 the IK teleport let the hand pass through the table top,
        and a policy that came down too steeply flew on underneath it (half of the BC rollouts of one
        depth-close run), seeing views no demonstration has; GA-DDPG's arm, with physics, stops on the table."""
        T = np.array(T_world_target, dtype=np.float64)
        self.set_ee_pose(T)
        for _ in range(TABLE_PUSH_ITERATIONS):
            depth = self.table_overlap()
            if depth <= TABLE_TOLERANCE:
                return
            T[2, 3] += depth + TABLE_CLEARANCE
            self.set_ee_pose(T)

    def table_overlap(self) -> float:
        """How deep (metres, ≥ 0) any link of the arm or hand reaches into the table at the current joints."""
        points = pb.getClosestPoints(self._robot, self._table, 0.0, physicsClientId=self._sim)
        return max((-float(p[8]) for p in points), default=0.0)

    def _react_to_contact(self) -> None:
        """If the teleported hand overlaps the object, let physics push it out (a few substeps only)."""
        if pb.getClosestPoints(self._robot, self._obj, 0.0, physicsClientId=self._sim):
            for _ in range(self.config.contact_substeps):
                pb.stepSimulation(physicsClientId=self._sim)
            self._set_joints(self._joints())

    def _grasp_and_lift(self) -> None:
        cfg, c = self.config, self._sim
        z0 = self.object_pose()[2, 3]
        pb.setJointMotorControlArray(
            self._robot, list(PANDA_FINGER_JOINTS), pb.POSITION_CONTROL, targetPositions=[0.0, 0.0],
            forces=[60.0, 60.0], physicsClientId=c,
        )
        for _ in range(cfg.close_substeps):
            pb.stepSimulation(physicsClientId=c)
        T = self.ee_pose()
        for _ in range(cfg.lift_steps):
            T = T.copy()
            T[2, 3] += cfg.lift_height
            q = self._ik(T)
            pb.setJointMotorControlArray(
                self._robot, list(PANDA_ARM_JOINTS), pb.POSITION_CONTROL, targetPositions=q.tolist(),
                forces=[240.0] * 7, physicsClientId=c,
            )
            for _ in range(cfg.lift_substeps):
                pb.stepSimulation(physicsClientId=c)
        self._lifted = float(self.object_pose()[2, 3] - z0)
        self._success = self._lifted > cfg.success_height

    def _ik(self, T_world_ee: np.ndarray) -> np.ndarray:
        pos, quat = pos_quat_from_pose(T_world_ee)
        q = pb.calculateInverseKinematics(
            self._robot, PANDA_EE_LINK, pos.tolist(), quat.tolist(), maxNumIterations=50,
            residualThreshold=1e-6, physicsClientId=self._sim,
        )
        return np.clip(np.asarray(q[:7]), self._lower, self._upper)

    def _sync_render_object(self) -> None:
        T = self.object_pose()
        if not np.array_equal(T, self._ren_obj_pose):
            p, q = pos_quat_from_pose(T)
            pb.resetBasePositionAndOrientation(self._ren_obj, p.tolist(), q.tolist(), physicsClientId=self._ren)
            self._ren_obj_pose = T

    def _render(self, c: int, T_world_cam: np.ndarray, depth: bool, seg: bool = False):
        cfg = self.config
        s, H, W = int(cfg.supersample), cfg.height, cfg.width
        flags = 0 if seg else pb.ER_NO_SEGMENTATION_MASK
        # The projection depends on the field of view and aspect only, so s·H × s·W is the same camera, finer.
        _, _, rgba, zbuf, segbuf = pb.getCameraImage(
            W * s, H * s, viewMatrix=view_matrix(T_world_cam), projectionMatrix=self._proj,
            shadow=0, lightDirection=list(cfg.light_direction), lightAmbientCoeff=0.6, lightDiffuseCoeff=0.45,
            lightSpecularCoeff=0.0, renderer=pb.ER_TINY_RENDERER, flags=flags, physicsClientId=c,
        )
        rgba = np.asarray(rgba, dtype=np.uint8).reshape(H, s, W, s, 4)
        if s == 1:
            rgb = rgba[:, 0, :, 0, :3].copy()
        else:  # box filter over each pixel's s×s sub-pixels
            rgb = np.rint(rgba[..., :3].mean(axis=(1, 3), dtype=np.float32)).astype(np.uint8)
        d = None
        if depth:
            d = linearize_depth(np.reshape(zbuf, (H, s, W, s)), cfg.near, cfg.far).mean(axis=(1, 3))
            d = d.astype(np.float32)
        if seg:  # (H, s, W, s): the body id of every sub-pixel
            return rgb, d, np.reshape(np.asarray(segbuf), (H, s, W, s))
        return rgb, d

    def _compute_mask(self) -> np.ndarray:
        """Segmentation of the robot in the wrist view at the home configuration, open fingers, 1-px dilation."""
        from scipy.ndimage import binary_dilation

        probe = GraspScene.__new__(GraspScene)
        probe.__dict__.update({k: v for k, v in self.__dict__.items() if k in ("config", "T_ee_cam", "_proj")})
        c = pb.connect(pb.DIRECT)
        try:
            pb.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=c)
            probe._sim = c
            robot = pb.loadURDF(wrist_panda_urdf(), ROBOT_BASE, useFixedBase=True, physicsClientId=c)
            probe._robot = robot
            for j, v in zip(PANDA_ARM_JOINTS, HOME_JOINTS, strict=True):
                pb.resetJointState(robot, j, v, physicsClientId=c)
            for j in PANDA_FINGER_JOINTS:
                pb.resetJointState(robot, j, FINGER_OPEN, physicsClientId=c)
            _, _, segbuf = probe._render(c, probe.ee_pose() @ self.T_ee_cam, depth=False, seg=True)
        finally:
            pb.disconnect(physicsClientId=c)
        # A pixel is the robot's if any of its sub-pixels is: blended edge pixels carry gripper colour too.
        robot_px = ((segbuf & ((1 << 24) - 1)) == robot).any(axis=(1, 3))
        return binary_dilation(robot_px, iterations=1)


def wrist_panda_urdf() -> str:
    """pybullet_data's Panda with the visual meshes of the arm links (link0–link7) removed, cached.

    The wrist camera sees only the hand and fingers; the arm's 94k visual triangles sit behind it in every
    wrist view yet cost TinyRenderer ~35 ms a frame. Collision shapes and kinematics are untouched.
    """
    import hashlib
    import xml.etree.ElementTree as ET
    from pathlib import Path

    from spartn.sim.assets import cache_dir

    src = Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"
    # Keyed by the source URDF's location and bytes: the copy names that install's meshes by absolute path, so
    # another pybullet_data (another venv sharing $SPARTN_CACHE, an upgrade) gets its own copy.
    key = hashlib.sha256(str(src.resolve()).encode() + src.read_bytes()).hexdigest()[:12]
    path = cache_dir() / f"panda_wrist_v1_{key}.urdf"
    if path.exists():
        return str(path)
    tree = ET.parse(src)
    for link in tree.getroot().iter("link"):
        if link.get("name", "").startswith("panda_link"):
            for vis in link.findall("visual"):
                link.remove(vis)
    for mesh in tree.getroot().iter("mesh"):
        name = mesh.get("filename", "")
        if name.startswith("package://"):
            mesh.set("filename", str(src.parent / name[len("package://"):]))
    with atomic_path(path) as tmp:
        tree.write(tmp)
    return str(path)


def look_at_pose(p_world: np.ndarray, target_world: np.ndarray, roll: float = 0.0) -> np.ndarray:
    """``T_world_ee`` at ``p_world`` whose approach axis (EE +z) points at ``target_world``, rolled by ``roll``
    about it (roll 0: EE +x as close to world −z as possible... i.e. the camera above the fingers)."""
    z = np.asarray(target_world, dtype=np.float64) - np.asarray(p_world, dtype=np.float64)
    z /= np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = up - np.dot(up, z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x = -x / np.linalg.norm(x)  # EE +x points "down": the camera (at EE −x) rides above the fingers
    y = np.cross(z, x)
    R = np.column_stack([x, y, z]) @ pose_from_vector(np.array([0, 0, 0, 0, 0, roll]))[:3, :3]
    return make_pose(R, p_world)


__all__ = [
    "IK_TOLERANCE_POS",
    "IK_TOLERANCE_ROT",
    "GraspScene",
    "SceneConfig",
    "intrinsics",
    "linearize_depth",
    "look_at_pose",
    "pose_error",
    "view_matrix",
]
