import json, sys
import numpy as np
from spartn.data import load_demos
from spartn.geometry import decode_action
for path in sys.argv[1:]:
    demos, meta = load_demos(path, check=False)
    cos, steps, mags = [], [], []
    for d in demos:
        a = d.attrs["scene"]; a = json.loads(a) if isinstance(a, str) else a
        obj = np.asarray(a["object_pos"])
        for k in range(len(d)):
            T, g = decode_action(d.actions[k], meta.action_scale)
            if g > 0: continue
            t_world = d.T_world_ee[k][:3, :3] @ T[:3, 3]
            to_obj = obj - d.T_world_ee[k][:3, 3]
            if np.linalg.norm(t_world) < 1e-4: continue
            cos.append(t_world @ to_obj / np.linalg.norm(t_world) / np.linalg.norm(to_obj))
            steps.append(int(d.extras["rollout_step"][k]) if "rollout_step" in d.extras else k)
            mags.append(np.linalg.norm(to_obj))
    cos, steps, mags = map(np.asarray, (cos, steps, mags))
    print(path.split('/runs/')[1], "n", len(cos), "cos median %.2f" % np.median(cos), "share cos<0 %.2f" % np.mean(cos < 0),
          "dist median %.3f" % np.median(mags))
    for lo, hi in [(0, 6), (6, 12), (12, 40)]:
        m = (steps >= lo) & (steps < hi)
        if m.any():
            print(f"   steps {lo}-{hi-1}: n {m.sum()}, cos median {np.median(cos[m]):.2f}, cos<0 {np.mean(cos[m] < 0):.2f}, dist {np.median(mags[m]):.3f}")
