"""BC seed 2's failures on robosuite Lift: does it reach the cube and not close? (12 failed scenes of its eval)"""
import sys, json, numpy as np
sys.path.insert(0, "/work/snapRS")
from spartn.eval.rollout import make_policy, _reset_policy
from spartn.sim.benchmarks import scene_config, make_scene, reset_scene
from spartn.sim.objects import resolve_objects
objs = resolve_objects("robosuite:Lift")
scene = make_scene(scene_config(objs, 96, 96, "policy"))
R = lambda s: {t["seed"]: t["success"] for t in json.load(open(f"/work/runs/robosuite-lite4/eval/bc/seed_{s}/robosuite:Lift/results.json"))["trials"]}
res = {s: R(s) for s in (0, 2)}
name = sys.argv[1]
scenes = [s for s in res[2] if not res[int(name)][s]][:12] if name == "2" else [s for s in res[2] if not res[0][s]][:12]
pol = make_policy(f"/work/runs/robosuite-lite4/policies/bc/seed_{name}/checkpoint.pt", threads=1)
rows = []
for s in scenes:
    reset_scene(scene, objs[0], s); _reset_policy(pol, s)
    dmin, closed, t = 1e9, False, 0
    for t in range(40):
        img, T = scene.observe()
        a = pol.act(img, T)
        dmin = min(dmin, float(np.linalg.norm(scene.object_pose()[:3, 3] - T[:3, 3])))
        closed |= bool(a[6] > 0)
        if scene.step(a):
            break
    rows.append({"scene": s, "success": bool(scene.success), "min_dist_cm": round(100 * dmin, 2), "closed_ever": closed})
    print(rows[-1], flush=True)
json.dump(rows, open(f"/work/rsdbg2_seed{name}.json", "w"), indent=1)
