import json, sys
import numpy as np
from spartn.data import read_meta
from spartn.eval.dagger import episode_plan
from spartn.eval.rollout import rollout_episode
from spartn.policy import Policy
from spartn.sim.benchmarks import config_from_meta, make_scene, reset_scene, make_expert
from spartn.sim.objects import resolve_objects
run, seed, rnd, i = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
meta = read_meta(f"{run}/collect/demos.hdf5"); cfg = config_from_meta(meta)
objs = resolve_objects("train"); picks, seeds = episode_plan(seed, 2, 20, len(objs))
scene = make_scene(cfg)
prog = json.load(open(f"{run}/policies/dagger/seed_{seed}/progress.json"))
pol = Policy.load(prog["rounds"][rnd]["checkpoint"])
reset_scene(scene, objs[picks[i]], int(seeds[i]))
obj0 = scene.object_pose()[:3, 3].copy()
rec = rollout_episode(scene, pol, max_steps=40, expert=make_expert(cfg, "deadline", relabel=True))
from spartn.geometry import decode_action
for k in range(rec.steps):
    T = rec.T_world_ee[k]; to = obj0 - T[:3, 3]
    Ta, _ = decode_action(rec.actions[k], meta.action_scale); Te, _ = decode_action(rec.expert_actions[k], meta.action_scale)
    tw, te = T[:3, :3] @ Ta[:3, 3], T[:3, :3] @ Te[:3, 3]
    c = lambda v: v @ to / (np.linalg.norm(v) * np.linalg.norm(to) + 1e-9)
    print(k, "dist %.3f z %.3f | pol %.1fmm cos %.2f | exp %.1fmm cos %.2f | cos(pol,exp) %.2f" % (np.linalg.norm(to), T[2, 3], 1000*np.linalg.norm(tw), c(tw), 1000*np.linalg.norm(te), c(te), tw @ te / (np.linalg.norm(tw)*np.linalg.norm(te)+1e-9)))
