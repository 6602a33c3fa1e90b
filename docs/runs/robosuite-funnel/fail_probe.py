"""Failures of one robosuite-lite4 policy on Lift: min hand-cube distance, whether it ever commands close,
the step it first closes and the distance then. Usage: fail_probe.py METHOD SEED [N]"""
import sys, json, numpy as np
from spartn.eval.rollout import make_policy, _reset_policy
from spartn.sim.benchmarks import scene_config, make_scene, reset_scene
from spartn.sim.objects import resolve_objects
method, seed = sys.argv[1], int(sys.argv[2]); n = int(sys.argv[3]) if len(sys.argv) > 3 else 8
objs = resolve_objects("robosuite:Lift")
scene = make_scene(scene_config(objs, 96, 96, "policy"))
trials = json.load(open(f"/work/runs/robosuite-lite4/eval/{method}/seed_{seed}/robosuite:Lift/results.json"))["trials"]
scenes = [t["seed"] for t in trials if not t["success"]][:n]
pol = make_policy(f"/work/runs/robosuite-lite4/policies/{method}/seed_{seed}/checkpoint.pt", threads=1)
rows = []
for s in scenes:
    reset_scene(scene, objs[0], s); _reset_policy(pol, s)
    dmin, first_close, closes = 1e9, None, 0
    for t in range(40):
        img, T = scene.observe()
        a = pol.act(img, T)
        d = float(np.linalg.norm(scene.object_pose()[:3, 3] - T[:3, 3]))
        dmin = min(dmin, d)
        if a[6] > 0:
            closes += 1
            if first_close is None:
                first_close = (t, round(100 * d, 2))
        if scene.step(a):
            break
    rows.append({"scene": s, "success": bool(scene.success), "min_dist_cm": round(100 * dmin, 2),
                 "close_steps": closes, "first_close": first_close, "grasping_end": bool(scene.is_grasping())})
    print(method, seed, rows[-1], flush=True)
json.dump(rows, open(f"/work/probe/{method}{seed}.json", "w"), indent=1)
