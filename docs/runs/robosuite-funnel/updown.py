import numpy as np
from spartn.data import load_demos
from spartn.geometry import decode_action
def stats(path, name):
    demos, meta = load_demos(path)
    up = down = flat = 0; zs=[]
    for d in demos:
        for a, T in zip(d.actions, d.T_world_ee):
            rel, g = decode_action(a, meta.action_scale)
            dz = (T[:3, :3] @ rel[:3, 3])[2]
            if g > 0: continue
            zs.append(dz)
    zs = np.array(zs)
    print(name, "open labels", len(zs), "up>5mm %.2f" % np.mean(zs > 0.005), "down<-5mm %.2f" % np.mean(zs < -0.005))
stats("runs/robosuite-lite4/collect/demos.hdf5", "demos")
stats("runs/robosuite-lite4/collect/dart.hdf5", "dart")
for s in range(4):
    stats(f"runs/robosuite-lite4/policies/dagger/seed_{s}/round_2/dagger.hdf5", f"dagger{s}")
