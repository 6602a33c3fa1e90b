import sys, numpy as np
from spartn.data import load_demos
from spartn.geometry import decode_action
path = sys.argv[1]
demos, meta = load_demos(path)
for d in demos:
    pol = np.asarray(d.attrs["dagger_policy_actions"])
    rel, g = decode_action(d.actions, meta.action_scale)
    dz = np.einsum("nij,nj->ni", d.T_world_ee[:, :3, :3], rel[:, :3, 3])[:, 2]
    print(d.name, "succ", int(d.success), "len", len(d), "label close", int((d.actions[:, 6] > 0).sum()),
          "policy close", int((pol[:, 6] > 0).sum()), "up", int(((dz > 0.005) & (g <= 0)).sum()),
          "z0-zmin %.3f" % (d.T_world_ee[0, 2, 3] - d.T_world_ee[:, 2, 3].min()))
