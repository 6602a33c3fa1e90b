"""What the remaining-time input alone does to a policy's motion (issue 16, the idle-tail probe).

For each checkpoint: the open-gripper frames of an expert file before step 19 (its on-path states), predicted with
their own step index and again with every index set to 19, 25 and 39 (where max(20 - t, 1) has saturated at 1, as it
has in every idle-tail sample). Prints one JSON line per checkpoint: the median commanded translation (mm) and
rotation (deg) under each, and their ratio to the true-step median. A policy that learned "at time 1, stay" from
the idle tails commands far less motion at t >= 19 from the same images.

    python time_probe.py DEMOS.hdf5 CKPT...
"""
import json
import sys

import numpy as np

from spartn.data import load_demos
from spartn.data.stats import motion_summary
from spartn.geometry import decode_action
from spartn.policy.inference import Policy

demos, meta = load_demos(sys.argv[1])
images, steps = [], []
for d in demos:
    for t in range(min(19, len(d.actions))):
        if d.actions[t, 6] < 0:
            images.append(d.images[t])
            steps.append(t)
images, steps = np.stack(images), np.asarray(steps)


def motion(actions):
    """(median translation mm, median rotation deg) of (n, 7) normalised commands (spartn info --actions' summary)."""
    m = motion_summary(decode_action(actions, meta.action_scale)[0])
    return m["translation_mm"]["median"], m["rotation_deg"]["median"]


for path in sys.argv[2:]:
    policy = Policy.load(path)
    row = {"checkpoint": path, "frames": len(images)}
    base = motion(policy.predict(images, steps=steps))
    row["true_step"] = {"mm": round(base[0], 2), "deg": round(base[1], 2)}
    for t in (19, 25, 39):
        m = motion(policy.predict(images, steps=np.full_like(steps, t)))
        row[f"step_{t}"] = {"mm": round(m[0], 2), "deg": round(m[1], 2), "mm_ratio": round(m[0] / base[0], 3)}
    print(json.dumps(row), flush=True)
