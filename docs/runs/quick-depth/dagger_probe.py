"""Why do DAgger round-1 policies collapse (rollouts 75% -> 0%)? Roll BC (round 0) and round 1 out on the
round-2 scenes and describe how each episode ends."""
import json, sys
import numpy as np
from spartn.data import read_meta
from spartn.eval.dagger import episode_plan
from spartn.eval.rollout import rollout_episode
from spartn.policy import Policy
from spartn.sim.benchmarks import config_from_meta, make_scene, reset_scene
from spartn.sim.objects import resolve_objects
from spartn.geometry import decode_action

run, seed, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
meta = read_meta(f"{run}/collect/demos.hdf5")
cfg = config_from_meta(meta)
objs = resolve_objects("train")
picks, seeds = episode_plan(seed, 2, 20, len(objs))
scene = make_scene(cfg)
for rnd in sys.argv[4].split(","):
    prog = json.load(open(f"{run}/policies/dagger/seed_{seed}/progress.json"))
    ck = prog["rounds"][int(rnd)]["checkpoint"]
    pol = Policy.load(ck)
    out = []
    for i in range(n):
        reset_scene(scene, objs[picks[i]], int(seeds[i]))
        obj0 = scene.object_pose()[:3, 3].copy()
        d0 = np.linalg.norm(scene.ee_pose()[:3, 3] - obj0)
        rec = rollout_episode(scene, pol, max_steps=40, record_images=False)
        dist = np.linalg.norm(rec.T_world_ee[:, :3, 3] - obj0, axis=1)
        tr = np.linalg.norm(rec.actions[:, :3] * 0.06, axis=1) * 1000
        out.append({"ok": bool(rec.success), "steps": rec.steps, "d0": round(float(d0), 3),
                    "dmin": round(float(dist.min()), 3), "dend": round(float(dist[-1]), 3),
                    "tr_mm_med": round(float(np.median(tr)), 1), "g>0": int((rec.actions[:, 6] > 0).sum()),
                    "zmin": round(float(rec.T_world_ee[:, 2, 3].min()), 3)})
    print(f"round {rnd}: success {np.mean([o['ok'] for o in out]):.2f}, steps {np.median([o['steps'] for o in out])}, "
          f"dmin med {np.median([o['dmin'] for o in out]):.3f}, dend med {np.median([o['dend'] for o in out]):.3f}, "
          f"tr med {np.median([o['tr_mm_med'] for o in out]):.1f} mm, below table {np.mean([o['zmin'] < 0 for o in out]):.2f}", flush=True)
    for o in out:
        print("   ", json.dumps(o))
scene.close()
