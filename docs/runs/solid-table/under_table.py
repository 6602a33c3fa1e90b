"""How often do a run's policies put the fingertips below the table top in held-out OOD episodes?
`python docs/runs/solid-table/under_table.py RUN METHOD SEED N` rolls RUN/policies/METHOD/seed_SEED out on the
first N OOD scenes of the evaluation (objects cycled, scene seeds trial_seed(1000, object, trial)) with the
scene config the run's demos were collected with. Run it from a checkout of the code under test."""
import json, sys
import numpy as np
from spartn.data import read_meta
from spartn.eval.rollout import rollout_episode, trial_seed
from spartn.policy import Policy
from spartn.sim.benchmarks import config_from_meta, make_scene, reset_scene
from spartn.sim.objects import resolve_objects

run, method, seed, n = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
cfg = config_from_meta(read_meta(f"{run}/collect/demos.hdf5"))
objs = resolve_objects("heldout-ood")
policy = Policy.load(f"{run}/policies/{method}/seed_{seed}/checkpoint.pt")
scene = make_scene(cfg)
rows = []
for i in range(n):
    obj = objs[i % len(objs)]
    reset_scene(scene, obj, trial_seed(1000, obj.name, i // len(objs)))
    rec = rollout_episode(scene, policy, max_steps=40, record_images=False)
    rows.append({"success": bool(rec.success), "steps": rec.steps, "zmin": float(rec.T_world_ee[:, 2, 3].min())})
scene.close()
below = [r["zmin"] < 0 for r in rows]
print(json.dumps({"run": run, "method": method, "seed": seed, "close": cfg.close, "n": n,
                  "success": float(np.mean([r["success"] for r in rows])), "below_table": float(np.mean(below)),
                  "success_of_below": float(np.mean([r["success"] for r, b in zip(rows, below) if b])) if any(below) else None}))
