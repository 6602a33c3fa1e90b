"""Antipodal 6-DoF grasp candidates from each object's mesh (DESIGN §5): the expert behind the demonstrations τ
of Algorithm 1 (line 1).

The object's physics shape is the convex hull of its mesh (see :mod:`spartn.sim.scene`), so grasps are planned
on exactly that hull: contact pairs (p, q) whose surface normals oppose each other within a friction cone, the
fingers' axis along q − p, ten approach directions around that axis, and a box model of the Panda hand and
open fingers to reject candidates that collide with the object. Results are cached per object (``npz`` under
:func:`spartn.sim.assets.cache_dir`), written atomically so parallel workers can share them.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from spartn.atomic import atomic_path
from spartn.geometry import make_pose, pos_quat_from_pose, pose_from_pos_quat
from spartn.sim.objects import ObjectSpec, _mesh_vertices

GRASP_CACHE_VERSION = 11
#: Half-angle of the friction cone used to accept antipodal pairs (radians).
FRICTION_CONE = np.deg2rad(38.0)
AXES_PER_POINT = 4
MAX_PAIRS = 250
MAX_GRASPS = 3000
MAX_WIDTH = 0.072  # the Panda opens 8 cm; keep a margin
MIN_WIDTH = 0.004
#: How far the contact point sits behind the grasp target (EE origin): mid-pad first, then shallower
#: fingertip grasps, which low objects on the table need (the pads span 0–4.7 cm behind the fingertips).
CONTACT_DEPTHS = (0.020, 0.010, 0.002, -0.003)
N_APPROACH = 10

# Box model of the Panda hand in the EE (panda_grasptarget) frame, fingers open at 4 cm: (lo, hi) corners.
HAND_BOX = (np.array([-0.034, -0.106, -0.16]), np.array([0.034, 0.106, -0.037]))
FINGER_BOXES = (
    (np.array([-0.012, 0.038, -0.049]), np.array([0.012, 0.068, 0.008])),
    (np.array([-0.012, -0.068, -0.049]), np.array([0.012, -0.038, 0.008])),
)


@dataclass
class ObjectHull:
    """The convex hull of an object (the physics shape) in its centroid frame.

    ``centroid_offset`` (3,) is the hull centroid in the URDF link frame (scaled); ``vertices`` (V, 3),
    ``faces`` (F, 3), ``plane_normals`` (F, 3) and ``plane_offsets`` (F,) with ``n·x ≤ d`` inside;
    ``stable_quats`` (S, 4) xyzw resting orientations and ``stable_probs`` (S,) their probabilities.
    """

    centroid_offset: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    plane_normals: np.ndarray
    plane_offsets: np.ndarray
    stable_quats: np.ndarray
    stable_probs: np.ndarray

    def rest_quat(self, rng: np.random.Generator) -> np.ndarray:
        """A resting orientation drawn with its stability probability (xyzw)."""
        i = rng.choice(len(self.stable_probs), p=self.stable_probs)
        return self.stable_quats[i]


def _key(obj: ObjectSpec) -> str:
    text = f"{obj.path}|{obj.scale:.6f}|{GRASP_CACHE_VERSION}"
    if obj.stretched:  # unstretched objects keep the keys their caches were written under
        text += "|" + ",".join(f"{x:.6f}" for x in obj.stretch)
    return f"{obj.name}_{hashlib.sha1(text.encode()).hexdigest()[:10]}"


@lru_cache(maxsize=128)
def object_hull(obj: ObjectSpec) -> ObjectHull:
    import trimesh
    from scipy.spatial.transform import Rotation

    v = _mesh_vertices(obj.path, obj.stretch) * obj.scale
    hull = trimesh.convex.convex_hull(v)
    center = np.asarray(hull.center_mass, dtype=np.float64)
    hull.apply_translation(-center)
    T, probs = trimesh.poses.compute_stable_poses(hull)
    keep = probs > 0.02
    if not keep.any():  # spheres and the like: every orientation is as (un)stable as any other
        T, probs = np.eye(4)[None], np.ones(1)
    else:
        T, probs = T[keep][:8], probs[keep][:8]
    quats = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    return ObjectHull(
        centroid_offset=center,
        vertices=np.asarray(hull.vertices, dtype=np.float64),
        faces=np.asarray(hull.faces),
        plane_normals=np.asarray(hull.face_normals, dtype=np.float64),
        plane_offsets=np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0]),
        stable_quats=quats,
        stable_probs=probs / probs.sum(),
    )


def _sample_surface(hull: ObjectHull, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n area-weighted points (n, 3) on the hull with their outward face normals (n, 3)."""
    tri = hull.vertices[hull.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    idx = rng.choice(len(area), size=n, p=area / area.sum())
    u, v = rng.random((2, n))
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tri[idx]
    pts = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
    return pts, hull.plane_normals[idx]


def _ray_exit(hull: ObjectHull, p: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where rays p + t d (n, 3) leave the convex hull: (points (n, 3), exit face normals (n, 3))."""
    nd = d @ hull.plane_normals.T  # (n, F)
    slack = hull.plane_offsets[None, :] - p @ hull.plane_normals.T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(nd > 1e-9, slack / nd, np.inf)
    t = np.where(t < 1e-6, np.inf, t)
    j = np.argmin(t, axis=1)
    tj = t[np.arange(len(p)), j]
    return p + tj[:, None] * d, hull.plane_normals[j]


def points_in_boxes(points: np.ndarray, boxes) -> np.ndarray:
    """(n, 3) points → (n,) bool: inside any of the axis-aligned (lo, hi) boxes."""
    inside = np.zeros(len(points), bool)
    for lo, hi in boxes:
        inside |= np.all((points > lo) & (points < hi), axis=1)
    return inside


def gripper_corners() -> np.ndarray:
    """(24, 3) corners of the hand + finger boxes in the EE frame (for the table clearance test)."""
    out = []
    for lo, hi in (HAND_BOX, *FINGER_BOXES):
        for m in np.ndindex(2, 2, 2):
            out.append(np.where(np.array(m) == 1, hi, lo))
    return np.array(out)


def compute_grasps(obj: ObjectSpec, n_points: int = 500, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Antipodal grasp candidates of ``obj`` in its centroid frame.

    Returns:
        T_obj_grasp (G, 4, 4): EE poses (z = approach, y = finger axis), widths (G,) metres, depths (G,) the
        contact depth behind the grasp target (one of :data:`CONTACT_DEPTHS`).
    """
    hull = object_hull(obj)
    rng = np.random.default_rng(seed)
    p, n = _sample_surface(hull, rng, n_points)
    # Finger axes: the inward normal and AXES_PER_POINT − 1 directions tilted inside the friction cone, so
    # pairs across slanted faces (the sides of flat blobs) are found too.
    p = np.repeat(p, AXES_PER_POINT, axis=0)
    n = np.repeat(n, AXES_PER_POINT, axis=0)
    tilt = rng.normal(size=p.shape)
    tilt -= np.einsum("ij,ij->i", tilt, n)[:, None] * n
    tilt /= np.linalg.norm(tilt, axis=1, keepdims=True)
    angle = rng.uniform(0, FRICTION_CONE, len(p))
    angle[::AXES_PER_POINT] = 0.0
    axis = -np.cos(angle)[:, None] * n + np.sin(angle)[:, None] * tilt
    q, nq = _ray_exit(hull, p, axis)
    width = np.linalg.norm(q - p, axis=1)
    ok = (np.einsum("ij,ij->i", nq, axis) > np.cos(FRICTION_CONE)) & (width > MIN_WIDTH) & (width < MAX_WIDTH)
    p, q, axis, width = p[ok], q[ok], axis[ok], width[ok]
    if len(p) > MAX_PAIRS:
        keep = np.sort(rng.choice(len(p), MAX_PAIRS, replace=False))
        p, q, axis, width = p[keep], q[keep], axis[keep], width[keep]
    dense, _ = _sample_surface(hull, rng, 500)
    dense = np.concatenate([dense, hull.vertices])
    boxes = (HAND_BOX, *FINGER_BOXES)
    theta = 2 * np.pi * np.arange(N_APPROACH) / N_APPROACH
    poses, widths, depths = [], [], []
    for pi, qi, ai, wi in zip(p, q, axis, width, strict=True):
        helper = np.array([1.0, 0, 0]) if abs(ai[0]) < 0.9 else np.array([0, 1.0, 0])
        u = np.cross(ai, helper)
        u /= np.linalg.norm(u)
        v = np.cross(ai, u)
        centre = 0.5 * (pi + qi)
        z = np.cos(theta)[:, None] * u + np.sin(theta)[:, None] * v  # (A, 3) approach axes
        x = np.cross(ai, z)
        R = np.stack([x, np.broadcast_to(ai, z.shape), z], axis=-1)  # (A, 3, 3), columns x, y, z
        local0 = np.einsum("pj,ajk->apk", dense - centre, R)  # object points in each grasp frame at depth 0
        for depth in CONTACT_DEPTHS:
            local = local0 - np.array([0.0, 0.0, depth])
            free = ~points_in_boxes(local.reshape(-1, 3), boxes).reshape(len(theta), -1).any(axis=1)
            for a in np.flatnonzero(free):
                poses.append(make_pose(R[a], centre + depth * z[a]))
                widths.append(wi)
                depths.append(depth)
    if not poses:
        return np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0)
    poses, widths, depths = np.stack(poses), np.asarray(widths), np.asarray(depths)
    if len(poses) > MAX_GRASPS:
        keep = np.sort(rng.choice(len(poses), MAX_GRASPS, replace=False))
        poses, widths, depths = poses[keep], widths[keep], depths[keep]
    return poses, widths, depths


def mesh_digest(obj: ObjectSpec) -> str:
    """sha256 of the bytes the grasps are computed from: the object file and (for a URDF) its visual mesh.

    The cache file's name keys the path and scale; this keys the content, so a mesh edited in place (a user's
    OBJ) is not planned on with the grasps of its old shape."""
    from spartn.sim.objects import object_geometry

    h = hashlib.sha256()
    for part in dict.fromkeys([obj.path, object_geometry(obj.path).mesh_file]):
        with open(part, "rb") as f:
            h.update(hashlib.sha256(f.read()).digest())
    return h.hexdigest()


def load_grasps(obj: ObjectSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cached :func:`compute_grasps` (``<cache>/grasps/<name>_<hash>.npz``).

    A cached file records :func:`mesh_digest`; one whose digest differs from the mesh now on disk is recomputed
    and overwritten (files from before the digest existed carry none and are used as they are)."""
    from spartn.sim.assets import cache_dir

    folder = cache_dir() / "grasps"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{_key(obj)}.npz"
    digest = mesh_digest(obj)
    if path.exists():
        try:
            with np.load(path) as z:
                if "mesh_sha256" not in z or str(z["mesh_sha256"]) == digest:
                    T = pose_from_pos_quat(z["pos"].astype(np.float64), z["quat"].astype(np.float64))
                    return T, z["widths"].astype(np.float64), z["depths"].astype(np.float64)
        except (OSError, ValueError, KeyError):
            pass
    T, w, d = compute_grasps(obj)
    pos, quat = pos_quat_from_pose(T)
    with atomic_path(path, suffix=".npz") as tmp:  # a concurrent reader sees no file or the whole file
        np.savez(tmp, pos=pos.astype(np.float32), quat=quat.astype(np.float32), widths=w.astype(np.float32),
                 depths=d.astype(np.float32), mesh_sha256=np.asarray(digest))
    with np.load(path) as z:  # return exactly what a later cache hit returns (float32 round trip)
        T = pose_from_pos_quat(z["pos"].astype(np.float64), z["quat"].astype(np.float64))
        return T, z["widths"].astype(np.float64), z["depths"].astype(np.float64)
