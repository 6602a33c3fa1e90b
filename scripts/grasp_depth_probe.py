"""Contact depth of the grasp each deadline expert chooses at step 0: ``python scripts/grasp_depth_probe.py SET N``.

Objects and scene seeds as ``spartn collect --seed 0`` draws them. Depth is ``load_grasps``' contact depth behind
the grasp target (one of ``spartn.sim.grasps.CONTACT_DEPTHS``, 2 cm = mid-pad, −3 mm = past the fingertips).
Prints median, 10th percentile (mm) and the share below 1 cm per expert.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from spartn.sim.collect import episode_objects, episode_seeds
from spartn.sim.expert import make_expert
from spartn.sim.objects import resolve_objects
from spartn.sim.scene import GraspScene, SceneConfig


def probe(object_set: str, n: int, experts=("deadline", "deadline-sticky-anydepth")) -> dict:
    chosen = episode_objects(resolve_objects(object_set), n, 0)
    res = {}
    with GraspScene(SceneConfig()) as scene:
        for name in experts:
            depths = []
            for i in range(n):
                scene.reset(chosen[i], episode_seeds(0, i)[0])
                expert = make_expert(name)
                G, depth = expert.candidates(scene)
                g = expert.choose_grasp(scene)
                match = [j for j in range(len(G)) if np.allclose(G[j], g)] if g is not None else []
                depths.append(float(depth[match[0]]) if match else np.nan)
            d = np.array(depths)
            res[name] = {"median_mm": round(1000 * float(np.nanmedian(d)), 1),
                         "p10_mm": round(1000 * float(np.nanpercentile(d, 10)), 1),
                         "share_below_10mm": round(float(np.mean(d < 0.01)), 2), "episodes": n}
    return res


if __name__ == "__main__":
    print(json.dumps(probe(sys.argv[1], int(sys.argv[2]))))
