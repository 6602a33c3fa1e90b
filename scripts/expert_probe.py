"""Expert success and per-step motion on an object set: ``python scripts/expert_probe.py SET N [EXPERT]``.

Runs N expert episodes (objects and scene seeds exactly as ``spartn collect --seed 0`` draws them) without writing a
dataset, and prints the success rate, the episode lengths and the per-step rotation (°) and translation (mm) of the
open-gripper actions (median, p90, max): the numbers of docs/sim.md's expert table. ``grasp_switches``: how many
episodes changed their grasp along the way, and how many changes in all (the deadline experts only).
"""

from __future__ import annotations

import sys
import time

import numpy as np

from spartn.geometry import decode_action, rotation_angle
from spartn.sim.collect import episode_objects, episode_seeds
from spartn.sim.expert import make_expert
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import GraspScene, SceneConfig


def probe(object_set: str, n: int, expert_name: str = "deadline") -> dict:
    chosen = episode_objects(resolve_objects(object_set), n, 0)
    rots, trans, lengths, failures, switches = [], [], [], [], []
    t0 = time.perf_counter()
    with GraspScene(SceneConfig()) as scene:
        for i in range(n):
            scene.reset(chosen[i], episode_seeds(0, i)[0])
            expert = make_expert(expert_name)
            steps, done = 0, False
            while not done:
                action = expert.act(scene)
                T, g = decode_action(action, scene.action_scale)
                if g <= 0:
                    rots.append(np.degrees(rotation_angle(T[:3, :3])))
                    trans.append(1000 * np.linalg.norm(T[:3, 3]))
                done = scene.step(action)
                steps += 1
            lengths.append(steps)
            switches.append(int(getattr(expert, "grasp_switches", 0)))
            if not scene.success:
                failures.append(chosen[i].name)
    def q(v):
        return {"median": round(float(np.median(v)), 1), "p90": round(float(np.percentile(v, 90)), 1),
                "max": round(float(np.max(v)), 1)}
    return {"set": object_set, "episodes": n, "expert": expert_name, "success": (n - len(failures)) / n,
            "failures": failures, "steps": q(lengths), "rotation_deg": q(rots), "translation_mm": q(trans),
            "grasp_switches": {"episodes_with_any": int(np.count_nonzero(switches)), "total": int(sum(switches))},
            "seconds": round(time.perf_counter() - t0, 1)}


if __name__ == "__main__":
    import json

    print(json.dumps(probe(sys.argv[1], int(sys.argv[2]), *(sys.argv[3:4] or ["deadline"]))))
