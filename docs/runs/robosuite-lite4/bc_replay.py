import sys, numpy as np
sys.path.insert(0, "/work/snapRS")
from spartn.eval.rollout import make_policy, _reset_policy
from spartn.sim.benchmarks import scene_config, make_scene, reset_scene
from spartn.sim.objects import resolve_objects
import json
objs = resolve_objects("robosuite:Lift")
cfg = scene_config(objs, 96, 96, "policy")
scene = make_scene(cfg)
seeds = [t["seed"] for t in json.load(open("/work/runs/robosuite-lite4/eval/bc/seed_2/robosuite:Lift/results.json"))["trials"]]
res2 = {t["seed"]: t["success"] for t in json.load(open("/work/runs/robosuite-lite4/eval/bc/seed_2/robosuite:Lift/results.json"))["trials"]}
res0 = {t["seed"]: t["success"] for t in json.load(open("/work/runs/robosuite-lite4/eval/bc/seed_0/robosuite:Lift/results.json"))["trials"]}
pick = [s for s in seeds if res0[s] and not res2[s]][:2]
for name in ("0", "2"):
    pol = make_policy(f"/work/runs/robosuite-lite4/policies/bc/seed_{name}/checkpoint.pt", threads=1)
    for s in pick:
        reset_scene(scene, objs[0], s); _reset_policy(pol, s)
        if hasattr(pol, "bind_scene"): pol.bind_scene(scene)
        out = []
        for t in range(40):
            img, T = scene.observe()
            a = pol.act(img, T)
            d = scene.object_pose()[:3, 3] - T[:3, 3]
            out.append(f"{t}:{np.linalg.norm(d)*100:.1f}cm g{a[6]:+.2f}")
            if scene.step(a): break
        print(f"seed_{name} scene {s} success={scene.success}", " ".join(out), flush=True)
