"""What a DART file's labels ask for, from the file alone: ``python docs/runs/dart-labels/labels.py FILE...``.

Per file: the open-gripper labels' rotation (°) and translation (mm) on the step right after a noised command (the
demo's ``dart_steps`` attribute) against the other open-gripper steps, and the demos whose expert said "close"
before the scene closed: with ``close = "depth"`` the scene closes only when its depth heuristic fires or at the
40-step cap, so such a demo repeats the same state with a zero-motion close label until the cap (its "idle tail").
Prints one JSON object per file.
"""

from __future__ import annotations

import json
import sys

import h5py
import numpy as np

from spartn.geometry import decode_action, rotation_angle


def summary(path: str) -> dict:
    after, other, tails, n_steps, n_demos = [], [], [], 0, 0
    with h5py.File(path, "r") as f:
        scale = f["data"].attrs["action_scale"]
        for name in sorted(f["data"].keys(), key=lambda k: int(k.split("_")[1])):
            g = f["data"][name]
            actions = g["actions"][:]
            noised = set(json.loads(g.attrs.get("dart_steps", "[]")))
            n_demos += 1
            n_steps += len(actions)
            closes = np.flatnonzero(actions[:, 6] > 0)
            if len(closes):
                tails.append({"demo": name, "first_close": int(closes[0]), "close_steps": int(len(closes)),
                              "steps": int(len(actions))})
            for k, a in enumerate(actions):
                if a[6] > 0:
                    continue
                T = decode_action(a, scale)[0]
                row = (float(np.degrees(rotation_angle(T[:3, :3]))), float(1000 * np.linalg.norm(T[:3, 3])))
                (after if (k - 1) in noised else other).append(row)

    def q(rows, i):
        v = [r[i] for r in rows]
        return {"median": round(float(np.median(v)), 1), "p90": round(float(np.percentile(v, 90)), 1),
                "max": round(float(np.max(v)), 1)} if v else None

    return {"file": path, "demos": n_demos, "steps": n_steps,
            "after_noise": {"steps": len(after), "rotation_deg": q(after, 0), "translation_mm": q(after, 1)},
            "other_open": {"steps": len(other), "rotation_deg": q(other, 0), "translation_mm": q(other, 1)},
            "idle_tails": {"demos": len(tails), "close_label_steps": int(sum(t["close_steps"] for t in tails)),
                           "share_of_steps": round(sum(t["close_steps"] for t in tails) / max(n_steps, 1), 3),
                           "per_demo": tails}}


if __name__ == "__main__":
    for p in sys.argv[1:]:
        print(json.dumps(summary(p)))
