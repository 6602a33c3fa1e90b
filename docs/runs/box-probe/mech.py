import sys, numpy as np
sys.argv = [sys.argv[0], "0.12", "0.09", "cube", "1", "norot", "m", sys.argv[1]]
exec(open(__file__.replace("mech.py", "probe.py")).read().split("from spartn.eval.rollout import evaluate")[0])
from spartn.eval.rollout import make_policy, reset_scene, _reset_policy
from spartn.sim.benchmarks import scene_config
from spartn.sim.scene import GraspScene
obj = boxlike(resolve_objects("cube")[0])
cfg = scene_config([obj], 96, 96, "depth")
scene = GraspScene(cfg)
pol = RotationFree(make_policy("expert", threads=1))
def ang(scene):
    To = scene.object_pose(); Te = scene.ee_pose()
    k = 1  # cube-box: y mesh axis is the thin one? find via hull
    return To, Te
h = G.object_hull(obj); k = int(np.argmin(np.ptp(h.vertices, axis=0)))
for s in range(12):
    reset_scene(scene, obj, 5000 + s); _reset_policy(pol, s); pol.bind_scene(scene)
    To0 = scene.object_pose(); Te0 = scene.ee_pose()
    n0 = To0[:3, k]
    a0 = np.degrees(np.arccos(abs(n0 @ Te0[:3, 1])))  # hand y = closing axis? angle between thin axis and closing axis
    done = False; t = 0
    while not done and t < 40:
        img, T = scene.observe()
        done = scene.step(pol.act(img, T, step=t)); t += 1
    To1 = scene.object_pose()
    n1 = To1[:3, k]
    a1 = np.degrees(np.arccos(abs(n1 @ Te0[:3, 1])))
    print(s, "success", scene.success, "steps", t, f"closing-vs-thin start {a0:.0f} deg, after {a1:.0f}", "obj rot", f"{np.degrees(np.arccos(np.clip((np.trace(To0[:3,:3].T@To1[:3,:3])-1)/2,-1,1))):.0f}", flush=True)
