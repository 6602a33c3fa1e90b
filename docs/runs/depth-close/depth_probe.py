"""Expert and random success under close=depth (GA-DDPG's termination heuristic) vs close=env, same scenes."""
import json, sys, time
import numpy as np
from spartn.sim.scene import GraspScene, SceneConfig
from spartn.sim.expert import make_expert
from spartn.sim.objects import resolve_objects
from spartn.eval.rollout import trial_seed, RandomPolicy

def run(set_name, n, close, policy="expert"):
    objs = resolve_objects(set_name)
    scene = GraspScene(SceneConfig(close=close))
    ok, steps, cap = 0, [], 0
    for i in range(n):
        obj = objs[(i * 7) % len(objs)]
        seed = trial_seed(1000, obj.name, i)
        scene.reset(obj, seed)
        ex = make_expert("deadline") if policy == "expert" else RandomPolicy(seed)
        if policy == "expert": ex.reset()
        done = False
        while not done:
            a = ex.act(scene) if policy == "expert" else ex.act(None, None)
            done = scene.step(a)
        ok += scene.success; steps.append(scene.num_steps); cap += scene.num_steps >= scene.config.max_steps
    scene.close()
    return {"set": set_name, "close": close, "policy": policy, "n": n, "success": ok, "rate": ok / n,
            "median_steps": float(np.median(steps)), "at_cap": int(cap)}

if __name__ == "__main__":
    n = int(sys.argv[1])
    for set_name in ("train", "heldout-ood"):
        for close in ("depth", "env"):
            t = time.time(); r = run(set_name, n, close); r["seconds"] = round(time.time() - t, 1)
            print(json.dumps(r), flush=True)
    for set_name in ("heldout-ood",):
        r = run(set_name, n, "depth", "random"); print(json.dumps(r), flush=True)
