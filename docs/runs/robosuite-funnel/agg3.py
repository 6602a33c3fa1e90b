import sys, json, numpy as np
from spartn.data import load_demos
from spartn.geometry import decode_action
from scipy.spatial.transform import Rotation
path, name = sys.argv[1], sys.argv[2]
demos, meta = load_demos(path)
d = [x for x in demos if x.name == name][0]
sc = d.attrs["scene"]; sc = json.loads(sc) if isinstance(sc, str) else sc
obj = np.array(sc["object_pos"])
pol = np.asarray(d.attrs["dagger_policy_actions"])
rel, g = decode_action(d.actions, meta.action_scale)
prel, pg = decode_action(pol, meta.action_scale)
for k in range(len(d)):
    T = d.T_world_ee[k]
    off = T[:3, 3] - obj
    tilt = np.degrees(np.arccos(np.clip(-T[2, 2], -1, 1)))
    lw = T[:3, :3] @ rel[k][:3, 3]; pw = T[:3, :3] @ prel[k][:3, 3]
    print(k, "off cm", np.round(100 * off, 1), "tilt %.0f" % tilt, "label cm", np.round(100 * lw, 1),
          "rot %.2f" % Rotation.from_matrix(rel[k][:3, :3]).magnitude(), "policy cm", np.round(100 * pw, 1),
          "g %.1f/%.1f" % (g[k], pg[k]))
