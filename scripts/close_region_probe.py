"""Where closing the gripper still grasps: ``python scripts/close_region_probe.py SET N [--seed S]``.

For N scenes of SET (objects and scene seeds as ``spartn collect --seed S`` draws them) the default expert runs
until it would close (it is at its grasp), then the hand is moved off that pose by a translation of d mm along a
random direction (in the EE frame) or a rotation of θ° about a random axis, and closed there. The success rate per
offset says how far from the planned grasp a close still lifts the object: the tolerance within which a relabelling
expert can honestly say "close" at a state a policy visits (issue 16). Prints JSON.
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from spartn.geometry import GRIPPER_CLOSE, decode_action, make_pose
from spartn.sim.collect import episode_objects, episode_seeds
from spartn.sim.expert import Expert
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import GraspScene, SceneConfig

POS_MM = (0, 5, 10, 15, 20, 30)
ROT_DEG = (5, 10, 15, 20, 30)


def offsets(rng: np.random.Generator, n_dirs: int = 4) -> list[tuple[str, float, np.ndarray]]:
    out = []
    for d in POS_MM:
        for _ in range(n_dirs if d else 1):
            v = rng.normal(size=3)
            out.append(("pos_mm", float(d), make_pose(np.eye(3), d / 1000.0 * v / np.linalg.norm(v))))
    for a in ROT_DEG:
        for _ in range(n_dirs):
            v = rng.normal(size=3)
            R = Rotation.from_rotvec(np.deg2rad(a) * v / np.linalg.norm(v)).as_matrix()
            out.append(("rot_deg", float(a), make_pose(R, np.zeros(3))))
    return out


def probe(object_set: str, n: int, seed: int = 0) -> dict:
    chosen = episode_objects(resolve_objects(object_set), n, seed)
    rng = np.random.default_rng(seed)
    hits: dict[tuple[str, float], list[bool]] = {}
    with GraspScene(SceneConfig()) as scene:
        for i in range(n):
            scene.reset(chosen[i], episode_seeds(seed, i)[0])
            expert = Expert()
            while not scene.done:
                action = expert.act(scene)
                if decode_action(action, scene.action_scale)[1] > 0:
                    break
                scene.step(action)
            if scene.done:
                continue
            T_at = scene.ee_pose()
            steps = scene.num_steps
            state = pb.saveState(physicsClientId=scene._sim)
            for kind, size, T_off in offsets(rng):
                pb.restoreState(state, physicsClientId=scene._sim)
                scene._done, scene._success = False, False
                scene.teleport(T_at @ T_off, steps)
                scene.apply(np.eye(4), GRIPPER_CLOSE)
                hits.setdefault((kind, size), []).append(bool(scene.success))
            pb.removeState(state, physicsClientId=scene._sim)
    rows = [{"offset": kind, "size": size, "success": round(float(np.mean(v)), 3), "closes": len(v)}
            for (kind, size), v in sorted(hits.items())]
    return {"set": object_set, "scenes": n, "seed": seed, "rows": rows}


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("set")
    p.add_argument("n", type=int)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    print(json.dumps(probe(a.set, a.n, a.seed)))
