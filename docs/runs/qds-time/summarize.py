"""The remaining-time input on qds-recipe's setting: per-seed OOD success and paired CIs.

``python summarize.py TIME_RUN RECIPE_RUN``: TIME_RUN is qds-time (``train.time_input = true``), RECIPE_RUN is
qds-recipe (the same profile with it off). Both ran the same demos, policy seeds and 104 held-out OOD scenes, so
every comparison is the runner's hierarchical paired bootstrap (seeds, then episodes). Each run's eval-round1/
holds its DAgger round-1 policies' evaluation (command.txt's loop).
"""
import json
import sys
from pathlib import Path

import numpy as np

from spartn.experiments.stats import mean_se, paired_bootstrap

SEEDS, SET = (0, 1, 2, 3), "heldout-ood"
runs = {"time": Path(sys.argv[1]), "no time": Path(sys.argv[2])}


SCENES: list = []  # (object, trial, scene seed) per episode, the same for every row or the pairing is wrong


def flags(root: Path, sub: str, method: str) -> np.ndarray:
    rows = []
    for s in SEEDS:
        trials = json.loads((root / sub / method / f"seed_{s}" / SET / "results.json").read_text())["trials"]
        scenes = [(t["object"], t["trial"], t["seed"]) for t in trials]
        if not SCENES:
            SCENES.extend(scenes)
        if scenes != SCENES:
            raise SystemExit(f"{root / sub / method / f'seed_{s}'}: other scenes than the first row's")
        rows.append([t["success"] for t in trials])
    return np.array(rows, float)


def pct(ci: dict) -> dict:
    return {k: round(v * 100, 1) for k, v in ci.items() if k in ("mean", "ci_low", "ci_high")}


rows = {}
for tag, root in runs.items():
    for m in ("bc", "dart", "dagger"):
        rows[f"{m} ({tag})"] = flags(root, "eval", m)
    rows[f"dagger round 1 ({tag})"] = flags(root, "eval-round1", "dagger")
out = {"rows": {}, "paired": {}}
for name, x in rows.items():
    mean, se = mean_se(x.mean(1))
    out["rows"][name] = {"seeds": [round(v * 100, 1) for v in x.mean(1)], "mean": round(mean * 100, 1),
                         "se": round(se * 100, 1)}
pairs = [(f"{m} ({t})", f"bc ({t})") for t in runs for m in ("dart", "dagger", "dagger round 1")]
pairs += [(f"dagger ({t})", f"dagger round 1 ({t})") for t in runs]
pairs += [(f"{m} (time)", f"{m} (no time)") for m in ("bc", "dart", "dagger", "dagger round 1")]
for a, b in pairs:
    out["paired"][f"{a} - {b}"] = pct(paired_bootstrap(rows[a], rows[b]))
print(json.dumps(out, indent=1))
