"""A small PyBullet scene for testing and benchmarking the field on its own (no ``spartn.sim`` needed).

A textured floor, the ``pybullet_data`` table and a few objects, seen by a 90° FOV wrist-like camera along
an approach trajectory (the views of Algorithm 1 line 4), rendered by TinyRenderer. A gripper-shaped block
is painted into the bottom of every training image (the mask M of §3.3); :meth:`SyntheticScene.render`
is the oracle (no gripper) at any pose.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spartn.geometry import make_pose

CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
OBJECTS = ("duck_vhacd.urdf", "random_urdfs/000/000.urdf", "cube_small.urdf", "sphere_small.urdf",
           "random_urdfs/001/001.urdf", "random_urdfs/002/002.urdf")


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV ``T_world_cam`` (4, 4) at ``eye`` with +z towards ``target`` and −y roughly along ``up``."""
    z = np.asarray(target, float) - np.asarray(eye, float)
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_pose(np.column_stack([x, y, z]), eye)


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


class SyntheticScene:
    """One PyBullet DIRECT connection holding a static table-top scene. Call :meth:`close` when done."""

    def __init__(self, seed: int = 0, size: int = 96, fov_deg: float = 90.0, near: float = 0.035,
                 far: float = 2.0, n_objects: int = 3):
        import pybullet as p
        import pybullet_data

        self.p = p
        self.cid = p.connect(p.DIRECT)
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=self.cid)
        self.size, self.fov, self.near, self.far = size, fov_deg, near, far
        rng = np.random.default_rng(seed)
        p.loadURDF("plane.urdf", physicsClientId=self.cid)
        p.loadURDF("table/table.urdf", [0.5, 0.0, 0.0], physicsClientId=self.cid)
        self.table_top = 0.625
        self.target = np.array([0.5 + rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), self.table_top + 0.03])
        names = rng.choice(len(OBJECTS), size=n_objects, replace=False)
        for j, k in enumerate(names):
            offset = np.zeros(2) if j == 0 else rng.uniform(-0.15, 0.15, 2)
            pos = [self.target[0] + offset[0], self.target[1] + offset[1], self.table_top + 0.03]
            orn = p.getQuaternionFromEuler([0, 0, rng.uniform(-np.pi, np.pi)])
            p.loadURDF(OBJECTS[k], pos, orn, globalScaling=1.0 if "random" in OBJECTS[k] else 0.6,
                       physicsClientId=self.cid)
        f = 0.5 * size / np.tan(np.deg2rad(fov_deg) / 2)
        self.K = np.array([[f, 0, size / 2], [0, f, size / 2], [0, 0, 1.0]])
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
                                                   renderer=p.ER_TINY_RENDERER, physicsClientId=self.cid)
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

    def close(self) -> None:
        if self.cid is not None:
            self.p.disconnect(self.cid)
            self.cid = None

    def __enter__(self) -> SyntheticScene:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
