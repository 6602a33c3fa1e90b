"""Object sets of the bundled benchmark (DESIGN §5): what is grasped in every demonstration τ of Algorithm 1.

* ``train``        — ``pybullet_data/random_urdfs/000``–``899`` (procedural blobs, the paper's training objects),
* ``heldout-id``   — ``random_urdfs/900``–``999`` (held-out, same distribution: the paper's ShapeNet column),
* ``heldout-ood``  — named everyday objects of ``pybullet_data`` (duck, teddy, mug, …), scaled to fit the 8 cm
  gripper (the paper's YCB column),
* any user URDF / OBJ path or glob (``"my/objs/*.obj"``), comma-separated lists of all of the above,
* ``<any of the above>-long`` (``train-long``, ``heldout-ood-long``, ``duck-long``): each object stretched along its
  longest side to 12 cm, wider than the opening, so the grasp must be turned to the object's yaw (:func:`elongated`),
* ``robosuite:Lift`` / ``robosuite:PickPlaceCan``: a robosuite task, whose object is its own (issue 25; needs the
  ``[robosuite]`` extra, :mod:`spartn.sim.benchmarks`).

Nothing is downloaded: every object ships inside the ``pybullet`` wheel.
"""

from __future__ import annotations

import glob
import os
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet_data

#: Largest bounding-box side a held-out OOD / user object is scaled to (the Panda opens 8 cm).
FIT_EXTENT = 0.065

#: The named everyday objects of pybullet_data: (name, path relative to pybullet_data, largest side in metres).
OOD_OBJECTS: tuple[tuple[str, str, float], ...] = (
    ("duck", "duck_vhacd.urdf", 0.065),
    ("teddy", "teddy_vhacd.urdf", 0.065),
    ("mug", "objects/mug.urdf", 0.07),
    ("soccerball", "soccerball.urdf", 0.05),
    ("lego", "lego/lego.urdf", 0.05),
    ("jenga", "jenga/jenga.urdf", 0.075),
    ("torus", "torus/torus_textured.obj", 0.06),
    ("cube", "cube.urdf", 0.045),
    ("sphere", "sphere2.urdf", 0.05),
    ("toy_cube", "toys/cube.obj", 0.045),
    ("toy_cylinder", "toys/cylinder.obj", 0.055),
    ("toy_prism", "toys/prism.obj", 0.055),
    ("bunny", "bunny.obj", 0.065),
)


#: ``--objects robosuite:TASK`` names a robosuite task (:data:`spartn.envs.robosuite.TASKS`;
#: :mod:`spartn.sim.benchmarks`).
ROBOSUITE_PREFIX = "robosuite:"


#: ``ObjectSpec.stretch`` of an object loaded as its file describes it.
NO_STRETCH = (1.0, 1.0, 1.0)


class ObjectSetError(ValueError):
    """An ``--objects`` spec names nothing that exists."""


@dataclass(frozen=True)
class ObjectSpec:
    """One graspable object.

    ``path`` is a URDF or OBJ file; ``scale`` the global scaling applied when loading it (URDF ``globalScaling``,
    OBJ ``meshScale``); ``stretch`` a further per-axis factor in the mesh's own frame (with its ``meshScale``, before
    the URDF frame's rpy; the ``-long`` sets, :func:`elongated`); ``name`` is what the dataset stores as the demo's
    ``object`` attribute.
    """

    name: str
    path: str
    scale: float = 1.0
    stretch: tuple[float, float, float] = NO_STRETCH

    def to_dict(self) -> dict:
        d = asdict(self)
        if self.stretched:
            d["stretch"] = list(self.stretch)
        else:  # unstretched objects record what they always have
            del d["stretch"]
        return d

    @classmethod
    def from_dict(cls, d: dict) -> ObjectSpec:
        """The spec a dataset or job recorded. A bundled object's path names the ``pybullet_data`` of the install
        that recorded it; where that file is gone (another venv, a moved checkout), it is found in this one's."""
        stretch = tuple(float(x) for x in d.get("stretch", NO_STRETCH))
        return cls(name=str(d["name"]), path=rerooted(str(d["path"])), scale=float(d["scale"]), stretch=stretch)

    @property
    def stretched(self) -> bool:
        return tuple(self.stretch) != NO_STRETCH

    @property
    def is_urdf(self) -> bool:
        return self.path.lower().endswith(".urdf")


def data_path() -> Path:
    return Path(pybullet_data.getDataPath())


def rerooted(path: str) -> str:
    """``path`` if it exists; else, for a file under some ``…/pybullet_data/``, the same file under this install's
    :func:`data_path` when it is there (the wheel's objects are the same files); else ``path`` unchanged."""
    if os.path.exists(path) or "pybullet_data" not in Path(path).parts:
        return path
    parts = Path(path).parts
    rel = Path(*parts[len(parts) - parts[::-1].index("pybullet_data"):])
    here = data_path() / rel
    return str(here) if here.exists() else path


@dataclass(frozen=True)
class ObjectGeometry:
    """The first visual mesh of an object at scale 1: file, per-axis scale (3,), frame xyz (3,) and rpy (3,), rgba."""

    mesh_file: str
    mesh_scale: tuple[float, float, float]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    rgba: tuple[float, float, float, float] | None


def _floats(text: str | None, default: str) -> tuple[float, ...]:
    return tuple(float(s) for s in (text or default).split())


@lru_cache(maxsize=2048)
def object_geometry(path: str) -> ObjectGeometry:
    """Parse the first ``<visual><geometry><mesh>`` of a URDF (or take an OBJ as is).

    The benchmark builds every object from this one mesh: visual = the mesh with its material, collision = its
    convex hull (what PyBullet does for a dynamic mesh anyway), so the expert plans on exactly the physics shape.
    """
    if not path.lower().endswith(".urdf"):
        return ObjectGeometry(path, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), None)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as err:
        raise ObjectSetError(f"{path}: cannot parse URDF ({err})") from None
    for el in root.iter("visual"):
        mesh = el.find("geometry/mesh")
        if mesh is None:
            continue
        origin = el.find("origin")
        color = el.find("material/color")
        return ObjectGeometry(
            mesh_file=str(Path(path).parent / mesh.get("filename")),
            mesh_scale=_floats(mesh.get("scale"), "1 1 1"),
            xyz=_floats(origin.get("xyz") if origin is not None else None, "0 0 0"),
            rpy=_floats(origin.get("rpy") if origin is not None else None, "0 0 0"),
            rgba=_floats(color.get("rgba"), "1 1 1 1") if color is not None else None,
        )
    raise ObjectSetError(f"{path}: no visual mesh (only mesh-based URDFs are supported)")


@lru_cache(maxsize=2048)
def _mesh_frame_vertices(path: str, stretch: tuple[float, float, float] = NO_STRETCH) -> np.ndarray:
    """Vertices (V, 3) of the object's mesh at scale 1 in the mesh's own frame (its mesh scale × ``stretch``)."""
    import trimesh

    geo = object_geometry(path)
    try:
        mesh = trimesh.load(geo.mesh_file, force="mesh", process=False)
    except (OSError, ValueError) as err:
        raise ObjectSetError(f"{geo.mesh_file}: cannot load mesh ({err})") from None
    v = np.asarray(mesh.vertices, dtype=np.float64) * np.asarray(geo.mesh_scale) * np.asarray(stretch)
    if len(v) < 4 or not np.all(np.isfinite(v)):
        raise ObjectSetError(f"{geo.mesh_file}: empty or non-finite mesh")
    return v


@lru_cache(maxsize=2048)
def _mesh_vertices(path: str, stretch: tuple[float, float, float] = NO_STRETCH) -> np.ndarray:
    """Vertices (V, 3) of the object's mesh at scale 1 in its URDF link frame (mesh scale × ``stretch``, rpy, xyz
    applied)."""
    from scipy.spatial.transform import Rotation

    geo = object_geometry(path)
    return Rotation.from_euler("xyz", geo.rpy).apply(_mesh_frame_vertices(path, stretch)) + np.asarray(geo.xyz)


#: random_urdfs left out of the sets: 168.obj has only NaN vertices; 295, 297, 602 and 824 are flat sheets
#: (< 2 mm thick, ≤ 1.7 cm wide) that no parallel gripper can pick up from a table.
BROKEN_RANDOM_URDFS = frozenset({168, 295, 297, 602, 824})

#: random_urdfs are procedural blobs up to 9 × 9 × 21 cm (typically 3.3 × 9.2 × 12 cm), wider than the 8 cm
#: Panda opening across their middle side; they are scaled (never enlarged) so the middle side is ≤ 6 cm and
#: the longest ≤ 12 cm: lying on the table, every one can be grasped from above across its middle side.
RANDOM_MAX_MID, RANDOM_MAX_LONG = 0.06, 0.12


def _random_path(i: int) -> str:
    return str(data_path() / "random_urdfs" / f"{i:03d}" / f"{i:03d}.urdf")


def random_urdf(i: int) -> ObjectSpec:
    return random_specs([i])[0]


def random_set(start: int, stop: int) -> list[ObjectSpec]:
    return random_specs([i for i in range(start, stop) if i not in BROKEN_RANDOM_URDFS])


# A random_urdf's scale needs its mesh read (trimesh): ~20 ms an object, ~20 s for the 895 train objects, paid by
# every process that resolves "train" (each collect, DAgger and Ray worker). The scales are kept on disk in
# $SPARTN_CACHE, one file per pybullet_data folder and scale rule, each entry checked against the size and mtime of
# its URDF and its mesh, so an edited file is measured again.
_SCALES: dict[str, dict] = {}  # cache file → its entries, as this process last read or wrote them


def _scale_cache() -> Path:
    import hashlib

    from spartn.sim.assets import cache_dir

    key = hashlib.sha256(f"{data_path()}|{RANDOM_MAX_MID}|{RANDOM_MAX_LONG}|v1".encode()).hexdigest()[:16]
    return cache_dir() / f"random_scales-{key}.json"


def _read_entries(cache: Path) -> dict:
    import json

    try:
        entries = json.loads(cache.read_text())
    except (OSError, ValueError):
        return {}
    return entries if isinstance(entries, dict) else {}


def _stamp(*paths: str) -> list[list[int]]:
    return [[int(st.st_size), int(st.st_mtime_ns)] for st in map(os.stat, paths)]


def _cached_scale(entries: dict, name: str, path: str) -> float | None:
    hit = entries.get(name)
    try:
        if hit is not None and hit["stamp"] == _stamp(path, hit["mesh"]):
            return float(hit["scale"])
    except (OSError, KeyError, TypeError, ValueError):
        pass
    return None


def random_specs(ids: list[int]) -> list[ObjectSpec]:
    """The specs of ``random_urdfs/<i>`` for each id: the mesh's scale (never enlarged) that makes its middle side
    ≤ :data:`RANDOM_MAX_MID` and its longest ≤ :data:`RANDOM_MAX_LONG`, from the disk cache where still valid."""
    import json

    from spartn.atomic import write_text

    cache = _scale_cache()
    entries = _SCALES.setdefault(str(cache), _read_entries(cache))
    out, new = [], {}
    for i in ids:
        path, name = _random_path(i), f"random_{i:03d}"
        scale = _cached_scale(entries, name, path)
        if scale is None:
            v = _mesh_vertices(path)
            extent = np.sort(v.max(0) - v.min(0))
            scale = round(float(min(1.0, RANDOM_MAX_MID / extent[1], RANDOM_MAX_LONG / extent[2])), 6)
            mesh = object_geometry(path).mesh_file
            new[name] = {"scale": scale, "mesh": mesh, "stamp": _stamp(path, mesh)}
        out.append(ObjectSpec(name=name, path=path, scale=scale))
    if new:  # merged with what other processes wrote meanwhile; the last writer wins an entry both measured
        entries.update({**_read_entries(cache), **new})
        write_text(cache, json.dumps(entries, sort_keys=True))
    return out


def fitted(name: str, path: str, extent: float = FIT_EXTENT) -> ObjectSpec:
    """An :class:`ObjectSpec` whose largest bounding-box side is ``extent`` metres (fits the 8 cm gripper)."""
    v = _mesh_vertices(path)
    size = float(np.max(v.max(0) - v.min(0)))
    if size <= 0:
        raise ObjectSetError(f"{path}: degenerate mesh")
    return ObjectSpec(name=name, path=path, scale=round(extent / size, 6))


#: The longest side of every object of a ``-long`` set (:func:`elongated`): the train rule's longest, well beyond
#: the 8 cm opening, so the fingers must close across the object's narrower sides.
LONG_SIDE = RANDOM_MAX_LONG


def elongated(obj: ObjectSpec, long_side: float = LONG_SIDE) -> ObjectSpec:
    """``obj`` stretched along its longest mesh axis until that side is ``long_side`` metres (never shrunk); its
    other sides stay as they were, so what fitted the hand across them still does. Named ``<name>-long``.

    Why (issue 16): our sets' objects are ≤ 6.5 cm (OOD) or ~8 cm (train) long, so the Panda's 8 cm opening closes
    round them at almost any yaw and a hand that never rotates still lifts 95–98 % of them
    (``scripts/rotation_probe.py``, docs/results.md). GA-DDPG's YCB objects (boxes, bottles, a bowl) are wider than
    the opening along one side; so is every object of a ``-long`` set, whose grasp must be turned to its yaw."""
    if obj.path.startswith(ROBOSUITE_PREFIX):
        raise ObjectSetError(f"{obj.name}: a robosuite task's object cannot be elongated")
    ext = np.ptp(_mesh_frame_vertices(obj.path, obj.stretch), axis=0) * obj.scale
    k = int(np.argmax(ext))
    stretch = list(obj.stretch)
    stretch[k] = round(stretch[k] * max(1.0, long_side / float(ext[k])), 6)
    return ObjectSpec(name=f"{obj.name}-long", path=obj.path, scale=obj.scale, stretch=tuple(stretch))


def _expand(token: str) -> list[ObjectSpec]:
    token = token.strip()
    if token.endswith("-long") and not token.lower().endswith((".urdf", ".obj")):
        return [elongated(o) for o in _expand(token[: -len("-long")])]
    if token == "train":
        return random_set(0, 900)
    if token == "heldout-id":
        return random_set(900, 1000)
    if token == "heldout-ood":
        return [fitted(n, str(data_path() / rel), ext) for n, rel, ext in OOD_OBJECTS]
    names = {n: (rel, ext) for n, rel, ext in OOD_OBJECTS}
    if token in names:
        rel, ext = names[token]
        return [fitted(token, str(data_path() / rel), ext)]
    if token.startswith("random_") and token[7:].isdigit():
        return [random_urdf(int(token[7:]))]
    if token.startswith(ROBOSUITE_PREFIX):  # a robosuite task (spartn.sim.benchmarks); its object is its own
        from spartn.envs.robosuite import TASKS

        task = token[len(ROBOSUITE_PREFIX):]
        if task not in TASKS:
            raise ObjectSetError(f"--objects {token!r}: robosuite tasks are {', '.join(TASKS)}")
        return [ObjectSpec(name=task, path=token)]
    paths = sorted(glob.glob(os.path.expanduser(token))) if any(c in token for c in "*?[") else [token]
    paths = [p for p in paths if os.path.isfile(p) and p.lower().endswith((".urdf", ".obj"))]
    if not paths:
        raise ObjectSetError(
            f"--objects {token!r}: not a set (train, heldout-id, heldout-ood, each also as NAME-long), a known "
            "object name, nor an existing .urdf/.obj file or glob"
        )
    return [fitted(Path(p).stem, os.path.abspath(p)) for p in paths]


def resolve_objects(spec: str | list[str]) -> list[ObjectSpec]:
    """Turn an ``--objects`` spec into object specs, in a fixed order (duplicates dropped).

    Args:
        spec: ``"train"``, ``"heldout-id"``, ``"heldout-ood"``, an OOD object name (``"duck"``), ``random_042``,
            a URDF/OBJ path or glob, ``robosuite:TASK``, or a comma-separated string / list of these.
    Returns:
        list[ObjectSpec]. Raises :class:`ObjectSetError` (a ``ValueError``) when a token matches nothing.
    """
    tokens = spec.split(",") if isinstance(spec, str) else [t for s in spec for t in str(s).split(",")]
    out: list[ObjectSpec] = []
    seen: set[str] = set()
    for token in tokens:
        if not token.strip():
            continue
        for obj in _expand(token):
            if obj.name not in seen:
                seen.add(obj.name)
                out.append(obj)
    if not out:
        raise ObjectSetError(f"--objects {spec!r} is empty")
    return out
