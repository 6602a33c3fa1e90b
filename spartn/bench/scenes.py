"""Synthetic PyBullet test scenes with ground-truth camera poses and an oracle (no ``spartn.sim`` needed).

Fixtures of the tests and benchmarks of the library stages, rendered with PyBullet's CPU ``ER_TINY_RENDERER``
like the benchmark (DESIGN §5), each with a constant "gripper" painted into the bottom of every frame (the mask
M of §3.3) and an oracle that renders the static scene (no gripper) at any pose:

* :class:`SyntheticRenderer` / :func:`render_scene` — a finely textured table with textured blocks seen along a
  wrist-like approach (+ an optional pre-demo scan, §5.1): enough texture for COLMAP (Alg. 1 line 5, App. C.2)
  and the scale/frame solve (Eq. 8–10); :func:`synthetic_demo` wraps it as a ``Demo``.
* :class:`ObjectScene` — the ``pybullet_data`` plane, table and a few objects along an approach, with depth
  (the radiance-field tests, Algorithm 1 line 4).

Nothing here is used by the pipeline on real data.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from spartn.geometry import invert, make_pose
from spartn.sim.assets import box_mesh

#: OpenCV camera axes → OpenGL camera axes (DESIGN §1).
CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


@dataclass
class SyntheticScene:
    """Rendered frames of one synthetic "demo".

    images: (N, H, W, 3) uint8 with the gripper painted in; T_world_cam: (N, 4, 4) OpenCV poses;
    K: (3, 3) intrinsics (pixel centres at u + 0.5); gripper_mask: (H, W) bool;
    scan_images / T_world_cam_scan: the optional pre-demo scan views (§5.1), same conventions.
    """

    images: np.ndarray
    T_world_cam: np.ndarray
    K: np.ndarray
    gripper_mask: np.ndarray
    scan_images: np.ndarray | None = None
    T_world_cam_scan: np.ndarray | None = None


def intrinsics(size: int, fov_deg: float = 90.0) -> np.ndarray:
    """(3, 3) K of a square PyBullet camera: f = (W/2)/tan(fov/2), c = W/2 (pixel centres at u + 0.5, as in
    ``spartn.sim.scene.intrinsics``)."""
    f = 0.5 * size / np.tan(np.deg2rad(fov_deg) / 2)
    c = size / 2.0
    return np.array([[f, 0.0, c], [0.0, f, c], [0.0, 0.0, 1.0]])


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV ``T_world_cam`` (4, 4) at ``eye`` (3,) looking at ``target`` (3,) (+z forward, +y down)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_pose(np.stack([x, y, z], axis=1), eye)


def wrist_trajectory(n: int, rng: np.random.Generator, target=(0.0, 0.0, 0.02)) -> np.ndarray:
    """(n, 4, 4) a wrist-camera approach: from ~0.4 m away and 45° up down to ~0.15 m, sweeping sideways.

    Like the benchmark expert's straight approach (DESIGN §5) but with the small lateral arc a real
    demonstration has; it gives SfM some baseline.
    """
    target = np.asarray(target, float)
    s = np.linspace(0.0, 1.0, n)
    yaw0 = rng.uniform(-np.pi, np.pi)
    yaw = yaw0 + 0.5 * s
    elev = np.deg2rad(50.0 + 20.0 * s)
    radius = 0.40 - 0.25 * s
    eyes = target + radius[:, None] * np.stack(
        [np.cos(elev) * np.cos(yaw), np.cos(elev) * np.sin(yaw), np.sin(elev)], axis=1
    )
    return np.stack([look_at(e, target) for e in eyes])


def scan_trajectory(n: int, target=(0.0, 0.0, 0.02), radius: float = 0.35) -> np.ndarray:
    """(n, 4, 4) the pre-demo scan of §5.1: a fixed ring of views around the workspace centre."""
    target = np.asarray(target, float)
    yaw = np.linspace(0, 2 * np.pi, n, endpoint=False)
    elev = np.deg2rad(55.0)
    eyes = target + radius * np.stack(
        [np.cos(elev) * np.cos(yaw), np.cos(elev) * np.sin(yaw), np.full(n, np.sin(elev))], axis=1
    )
    return np.stack([look_at(e, target) for e in eyes])


def finger_mask(size: int) -> np.ndarray:
    """(size, size) bool: two open fingers rising from the bottom edge (like the benchmark's gripper)."""
    v, u = np.mgrid[0:size, 0:size] / size
    fingers = (np.abs(u - 0.27) < 0.07) | (np.abs(u - 0.73) < 0.07)
    return fingers & (v > 0.78) | ((v > 0.93) & (np.abs(u - 0.5) < 0.3))


def _texture(rng: np.random.Generator, size: int = 256) -> np.ndarray:
    """(size, size, 3) uint8 high-frequency random texture (blobs of colour at several scales)."""
    img = np.zeros((size, size, 3))
    for cells, weight in ((8, 0.5), (16, 0.7), (32, 1.0), (64, 1.0), (128, 0.7)):
        coarse = rng.uniform(0, 1, (cells, cells, 3))
        img += weight * np.kron(coarse, np.ones((size // cells, size // cells, 1)))
    img = (img - img.min()) / (img.max() - img.min())
    return (255 * img).astype(np.uint8)


def _view_matrix(T_world_cam: np.ndarray) -> list[float]:
    """PyBullet's column-major view matrix (OpenGL camera-from-world) from an OpenCV ``T_world_cam``."""
    return list(invert(T_world_cam @ CV_TO_GL).T.reshape(-1))


class _Connection:
    """One PyBullet DIRECT connection (``self.p``, ``self.client``); :meth:`close` or leaving a ``with``
    disconnects it."""

    def __init__(self):
        import pybullet as p

        self.p = p
        self.client = p.connect(p.DIRECT)

    def close(self) -> None:
        if self.client is not None:
            self.p.disconnect(self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class SyntheticRenderer(_Connection):
    """Owns one PyBullet DIRECT connection with the textured table and blocks of ``seed``; renders any pose.

    >>> with SyntheticRenderer(size=96, seed=0) as r:      # doctest: +SKIP
    ...     rgb = r.render(look_at([0.3, 0, 0.3], [0, 0, 0]))   # (96, 96, 3) uint8
    """

    def __init__(self, size: int = 96, seed: int = 0):
        import imageio.v3 as iio

        super().__init__()
        self.size, self.seed = size, seed
        self.rng = np.random.default_rng(seed)
        p, c = self.p, self.client
        with tempfile.TemporaryDirectory() as tmp:
            # A finely triangulated table: TinyRenderer interpolates texture coordinates affinely in screen
            # space, so a texture on large triangles is warped non-projectively and SfM geometry goes wrong.
            verts, idx, uvs, normals = box_mesh((0.4, 0.4, 0.0), 48, faces=((2, 1.0),))  # the top face only
            table_vis = p.createVisualShape(p.GEOM_MESH, vertices=verts, indices=idx, uvs=uvs,
                                            normals=normals, physicsClientId=c)
            table = p.createMultiBody(0, -1, table_vis, basePosition=[0, 0, 0], physicsClientId=c)
            tex_path = Path(tmp) / "table.png"
            iio.imwrite(tex_path, _texture(self.rng, 1024))
            p.changeVisualShape(table, -1, textureUniqueId=p.loadTexture(str(tex_path), physicsClientId=c),
                                physicsClientId=c)
            for i in range(4):
                half = self.rng.uniform(0.015, 0.035, 3)
                bv, bi, bu, _ = box_mesh(half, 6, 6)
                vis = p.createVisualShape(p.GEOM_MESH, vertices=bv, indices=bi, uvs=bu, physicsClientId=c)
                pos = [*self.rng.uniform(-0.08, 0.08, 2), half[2]]
                body = p.createMultiBody(0, -1, vis, basePosition=pos, physicsClientId=c)
                bpath = Path(tmp) / f"box{i}.png"
                iio.imwrite(bpath, _texture(self.rng, 128))
                p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(str(bpath), physicsClientId=c),
                                    physicsClientId=c)
        self._proj = p.computeProjectionMatrixFOV(90.0, 1.0, 0.035, 2.0, physicsClientId=c)
        self.K = intrinsics(size)

    def render(self, T_world_cam: np.ndarray) -> np.ndarray:
        """(4, 4) or (B, 4, 4) OpenCV poses → (…, H, W, 3) uint8 views of the static scene (no gripper)."""
        T = np.asarray(T_world_cam, np.float64)
        flat = T.reshape(-1, 4, 4)
        out = np.empty((len(flat), self.size, self.size, 3), np.uint8)
        for i, pose in enumerate(flat):
            img = self.p.getCameraImage(self.size, self.size, _view_matrix(pose), self._proj,
                                         renderer=self.p.ER_TINY_RENDERER, physicsClientId=self.client)[2]
            out[i] = np.asarray(img, dtype=np.uint8).reshape(self.size, self.size, 4)[..., :3]
        return out.reshape(*T.shape[:-2], self.size, self.size, 3)


def paint_gripper(images: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Paint a dark, slightly shaded gripper (constant in every frame, like a rigid mount) into (…, H, W, 3)."""
    size = mask.shape[1]
    shade = (40 + 30 * np.linspace(0, 1, size))[None, :, None]
    paint = np.broadcast_to(shade, (*mask.shape, 3)).astype(np.uint8)
    out = np.array(images, copy=True)
    out[..., mask, :] = paint[mask]
    return out


def render_scene(
    n_frames: int = 24,
    size: int = 96,
    seed: int = 0,
    n_scan: int = 0,
    gripper: bool = True,
) -> SyntheticScene:
    """Render a textured table with a few textured blocks from :func:`wrist_trajectory`.

    Args:
        n_frames: N demo frames. size: image side (H = W). seed: scene and trajectory seed.
        n_scan: number of pre-demo scan views (0 = none). gripper: paint the constant gripper in.
    Returns:
        :class:`SyntheticScene` (takes ~30 ms a frame on one CPU core at 96²).
    """
    with SyntheticRenderer(size, seed) as renderer:
        T_demo = wrist_trajectory(n_frames, renderer.rng)
        images = renderer.render(T_demo)
        T_scan = scan_trajectory(n_scan) if n_scan else None
        scan = renderer.render(T_scan) if n_scan else None
    mask = finger_mask(size)
    if gripper:
        images = paint_gripper(images, mask)
        scan = None if scan is None else paint_gripper(scan, mask)
    return SyntheticScene(images, T_demo, intrinsics(size), mask, scan, T_scan)


def synthetic_demo(scene: SyntheticScene, name: str = "demo_0"):
    """Wrap a :class:`SyntheticScene` as a (:class:`spartn.data.Demo`, :class:`spartn.data.CameraInfo`) pair.

    The camera is the end effector (``T_ee_cam = I``) and the gripper stays open, so the whole trajectory is
    the static window; scan views, if any, go into ``Demo.scan``.
    """
    from spartn.data.schema import CameraInfo, Demo

    n, size = len(scene.images), scene.images.shape[1]
    actions = np.zeros((n, 7))
    actions[:, 6] = -1.0
    scan = None
    if scene.scan_images is not None:
        scan = {"images": scene.scan_images, "T_world_ee": scene.T_world_cam_scan}
    demo = Demo(name=name, images=scene.images, T_world_ee=scene.T_world_cam, actions=actions, scan=scan)
    return demo, CameraInfo(K=scene.K, T_ee_cam=np.eye(4), height=size, width=size)


# ---------------------------------------------------------------- objects on the pybullet_data table
OBJECTS = ("duck_vhacd.urdf", "random_urdfs/000/000.urdf", "cube_small.urdf", "sphere_small.urdf",
           "random_urdfs/001/001.urdf", "random_urdfs/002/002.urdf")


def gripper_mask(H: int, W: int) -> np.ndarray:
    """(H, W) bool: two finger blocks at the bottom of the image (1 = gripper)."""
    m = np.zeros((H, W), bool)
    h0, w = int(0.78 * H), max(2, W // 8)
    m[h0:, int(0.25 * W):int(0.25 * W) + w] = True
    m[h0:, int(0.75 * W) - w:int(0.75 * W)] = True
    return m


@dataclass
class SyntheticView:
    """Posed views of one synthetic demonstration."""

    images: np.ndarray  # (N, H, W, 3) uint8, gripper painted in
    T_world_cam: np.ndarray  # (N, 4, 4) OpenCV
    K: np.ndarray
    mask: np.ndarray  # (H, W) bool


class ObjectScene(_Connection):
    """One PyBullet DIRECT connection holding a static table-top scene. Call :meth:`close` when done."""

    def __init__(self, seed: int = 0, size: int = 96, fov_deg: float = 90.0, near: float = 0.035,
                 far: float = 2.0, n_objects: int = 3):
        import pybullet_data

        super().__init__()
        p = self.p
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.client)
        self.size, self.fov, self.near, self.far = size, fov_deg, near, far
        rng = np.random.default_rng(seed)
        p.loadURDF("plane.urdf", physicsClientId=self.client)
        p.loadURDF("table/table.urdf", [0.5, 0.0, 0.0], physicsClientId=self.client)
        self.table_top = 0.625
        self.target = np.array([0.5 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), self.table_top + 0.03])
        names = rng.choice(len(OBJECTS), size=n_objects, replace=False)
        for j, k in enumerate(names):
            offset = np.zeros(2) if j == 0 else rng.uniform(-0.15, 0.15, 2)
            pos = [self.target[0] + offset[0], self.target[1] + offset[1], self.table_top + 0.03]
            orn = p.getQuaternionFromEuler([0, 0, rng.uniform(-np.pi, np.pi)])
            p.loadURDF(OBJECTS[k], pos, orn, globalScaling=1.0 if "random" in OBJECTS[k] else 0.6,
                       physicsClientId=self.client)
        self.K = intrinsics(size, fov_deg)
        self.rng = rng

    def render(self, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Oracle views: (B, 4, 4) or (4, 4) OpenCV poses → rgb (…, H, W, 3) uint8, depth (…, H, W) float32."""
        p = self.p
        T = np.asarray(T_world_cam, float)
        single = T.ndim == 2
        proj = p.computeProjectionMatrixFOV(self.fov, 1.0, self.near, self.far)
        rgbs, depths = [], []
        for Ti in T.reshape(-1, 4, 4):
            view = np.linalg.inv(Ti @ CV_TO_GL).flatten(order="F")
            _, _, rgba, zbuf, _ = p.getCameraImage(self.size, self.size, view.tolist(), proj,
                                                   renderer=p.ER_TINY_RENDERER, physicsClientId=self.client)
            rgbs.append(np.asarray(rgba, np.uint8).reshape(self.size, self.size, 4)[..., :3])
            z = np.asarray(zbuf, np.float64).reshape(self.size, self.size)
            depths.append((self.far * self.near / (self.far - (self.far - self.near) * z)).astype(np.float32))
        rgb, depth = np.stack(rgbs), np.stack(depths)
        return (rgb[0], depth[0]) if single else (rgb, depth)

    def approach(self, n: int = 20, start_distance: float = 0.45, end_distance: float = 0.1) -> np.ndarray:
        """(n, 4, 4) camera poses approaching the target along a gently curved path, looking at it."""
        rng = self.rng
        az, el = rng.uniform(-np.pi, np.pi), rng.uniform(0.6, 1.1)
        s = np.linspace(0.0, 1.0, n)
        dist = start_distance + (end_distance - start_distance) * s
        az_path = az + 0.25 * np.sin(np.pi * s) * rng.choice([-1, 1])
        el_path = el + 0.1 * s
        poses = []
        for d, a, e in zip(dist, az_path, el_path, strict=True):
            eye = self.target + d * np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
            poses.append(look_at(eye, self.target))
        return np.stack(poses)

    def demo_views(self, n: int = 20) -> SyntheticView:
        """A demonstration's posed views with the gripper (a grey block) painted into the mask region."""
        T = self.approach(n)
        rgb, _ = self.render(T)
        mask = gripper_mask(self.size, self.size)
        rgb = rgb.copy()
        rgb[:, mask] = np.array([70, 70, 75], np.uint8)
        return SyntheticView(images=rgb, T_world_cam=T, K=self.K.copy(), mask=mask)
