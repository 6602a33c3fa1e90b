"""Feasibility: upright box-like objects (shortest side horizontal) -- does the non-rotating expert fail?"""
import sys, json, time
import numpy as np
import os; ROOT = os.path.abspath(__file__).rsplit("/docs/", 1)[0]; sys.path.insert(0, ROOT); sys.path.insert(0, ROOT + "/scripts")
import spartn.sim.grasps as G
from spartn.sim import objects as O
from spartn.sim.objects import ObjectSpec, resolve_objects, _mesh_frame_vertices
from rotation_probe import RotationFree

L1, L2 = float(sys.argv[1]), float(sys.argv[2])
THICK = sys.argv[7] if len(sys.argv) > 7 else "0.04:0.06"  # the shortest side, clipped to lo:hi (or one value)
TMIN, TMAX = (float(THICK.split(":")[0]), float(THICK.split(":")[-1]))
def boxlike(obj):
    ext = np.ptp(_mesh_frame_vertices(obj.path, obj.stretch), axis=0) * obj.scale
    order = np.argsort(-ext)
    target = [L1, L2, float(np.clip(ext[order[2]], TMIN, TMAX))]
    st = list(obj.stretch)
    for k, t in zip(order, target):
        st[k] = round(st[k] * t / float(ext[k]), 6)
    return ObjectSpec(name=obj.name + "-box", path=obj.path, scale=obj.scale, stretch=tuple(st))

_orig = G.object_hull.__wrapped__
import functools, trimesh
from scipy.spatial.transform import Rotation
@functools.lru_cache(maxsize=128)
def upright_hull(obj):
    h = _orig(obj)
    if not obj.name.endswith("-box"):
        return h
    ext = np.ptp(h.vertices, axis=0); k = int(np.argmin(ext))
    hull = trimesh.Trimesh(h.vertices, h.faces)
    T, probs = trimesh.poses.compute_stable_poses(hull)
    up = np.abs(T[:, 2, k]) < 0.3
    print(obj.name, "ext", np.round(ext, 3), "poses", len(T), "upright", up.sum(), np.round(probs[up], 3), flush=True)
    if not up.any():
        return h
    h.stable_quats = Rotation.from_matrix(T[up, :3, :3]).as_quat()
    h.stable_probs = probs[up] / probs[up].sum()
    return h
G.object_hull = upright_hull

from spartn.eval.rollout import evaluate, make_policy
from spartn.sim.benchmarks import scene_config
names = sys.argv[3].split(","); trials = int(sys.argv[4]); keep = sys.argv[5] == "rot"
objs = [boxlike(o) for o in resolve_objects(names)]
cfg = scene_config(objs, 96, 96, "depth")
t = time.time()
res = evaluate(RotationFree(make_policy("expert", threads=1), keep_rotation=keep), objs, trials, 1000,
               f"runs/box-probe/out-{L1}-{L2}-{sys.argv[5]}-{sys.argv[6]}", workers=1, config=cfg, quiet=True)
print(sys.argv[5], round(100 * res["success_rate"], 1), {k: round(v, 2) for k, v in res["per_object"].items()}, f"{time.time()-t:.0f}s", flush=True)
