import json, sys
import numpy as np
from spartn.data import load_demos, demo_names
from spartn.nerf.audit import perturbed_cameras, observed_pixels
from spartn.sim.scene import GraspScene, SceneConfig
from spartn.sim.scan import scan_views, MAX_SCAN
data = sys.argv[1]; n = int(sys.argv[2]); ks = [int(x) for x in sys.argv[3].split(",")]
agg = {k: [] for k in ks}; nv = {k: [] for k in ks}
for name in demo_names(data)[:n]:
    (demo,), meta = load_demos(data, [name], check=False)
    cam = meta.camera; M = np.asarray(meta.gripper_mask, bool)
    attrs = demo.attrs["scene"]; attrs = json.loads(attrs) if isinstance(attrs, str) else attrs
    cfg = SceneConfig.from_dict(attrs.get("config"))
    sc = GraspScene.from_scene_attrs(attrs, cfg)
    train = demo.static_window()
    rng = np.random.default_rng([0, int(name.split('_')[1])])
    T = perturbed_cameras(demo, cam, train, rng, 2, 0.2, 0.003)
    _, od = sc.render_wrist(T)
    T_train = demo.T_world_cam(cam)[train]
    _, td = sc.render_wrist(T_train)
    row = {"demo": name}
    for k in ks:
        v = scan_views(sc, k) if k else None
        if v is None or not len(v["images"]):
            Ts, ds = T_train, td
        else:
            S = v["T_world_ee"] @ cam.T_ee_cam
            Ts, ds = np.concatenate([T_train, S]), np.concatenate([td, sc.render_wrist(S)[1]])
        seen = observed_pixels(T, od, Ts, ds, cam.K, M)
        row[k] = round(float((~seen)[:, ~M].mean()), 4); agg[k].append(row[k])
        nv[k].append(0 if v is None else len(v["images"]))
    sc.close()
    print(json.dumps(row), flush=True)
print(json.dumps({"unobserved": {k: round(float(np.mean(v)), 4) for k, v in agg.items()},
                  "views": {k: float(np.mean(v)) for k, v in nv.items()}}))
