"""paper-lite-depth's BC, DART and DAgger with the remaining-time input off, and DAgger warm-started: per-seed
success and paired CIs on both held-out sets.

``python summarize.py PLD PLDNT PLDWS BCWARM BC6000``: PLD is paper-lite-depth (time input on, DAgger from scratch),
PLDNT the same profile with ``train.time_input=false``, PLDWS the same as PLD with ``dagger.warm_start=true`` (its
BC hard-linked from PLD), BCWARM bc_continued.py's output (PLD's BC fine-tuned twice on D alone; held-out OOD only),
BC6000 bc_6000.sh's (BC trained straight for 6,000 steps; held-out OOD only).
All share the demos, the policy seeds and the evaluation scenes, so every comparison is the runner's hierarchical
paired bootstrap (seeds, then episodes).
"""
import json
import sys
from pathlib import Path

import numpy as np

from spartn.experiments.stats import mean_se, paired_bootstrap

SEEDS, SETS = (0, 1, 2, 3), ("heldout-ood", "heldout-id")
pld, pldnt, pldws, bcwarm, bc6000 = (Path(p) for p in sys.argv[1:6])
#: each row's method folder (seed_<s>/<set>/results.json below it)
ROWS = {"bc (time)": pld / "eval" / "bc", "dart (time)": pld / "eval" / "dart",
        "dagger (time)": pld / "eval" / "dagger",
        "bc (no time)": pldnt / "eval" / "bc", "dart (no time)": pldnt / "eval" / "dart",
        "dagger (no time)": pldnt / "eval" / "dagger", "dagger warm (time)": pldws / "eval" / "dagger",
        "bc continued (time)": bcwarm, "bc 6000 steps (time)": bc6000}
PAIRS = [("dart (time)", "bc (time)"), ("dagger (time)", "bc (time)"), ("dagger warm (time)", "bc (time)"),
         ("dart (no time)", "bc (no time)"), ("dagger (no time)", "bc (no time)"),
         ("bc (time)", "bc (no time)"), ("dart (time)", "dart (no time)"), ("dagger (time)", "dagger (no time)"),
         ("dagger warm (time)", "dagger (time)"), ("bc continued (time)", "bc (time)"),
         ("dagger warm (time)", "bc continued (time)"), ("bc 6000 steps (time)", "bc (time)"),
         ("dart (time)", "bc 6000 steps (time)"), ("dagger warm (time)", "bc 6000 steps (time)")]


def outcomes(folder: Path, set_name: str, scenes: list) -> tuple[np.ndarray, list]:
    """(seeds, episodes) success flags; every row must be on the first row's scenes, or the pairing is wrong."""
    rows = []
    for s in SEEDS:
        path = folder / f"seed_{s}" / set_name / "results.json"
        trials = json.loads(path.read_text())["trials"]
        keys = [(t["object"], t["trial"], t["seed"]) for t in trials]
        scenes = scenes or keys
        if keys != scenes:
            raise SystemExit(f"{path}: other scenes than the first row's")
        rows.append([float(t["success"]) for t in trials])
    return np.array(rows), scenes


out = {}
for set_name in SETS:
    flags, scenes = {}, []
    for name, folder in ROWS.items():
        if all((folder / f"seed_{s}" / set_name / "results.json").exists() for s in SEEDS):
            flags[name], scenes = outcomes(folder, set_name, scenes)
    rows = {}
    for name, x in flags.items():
        mean, se = mean_se(x.mean(1))
        rows[name] = {"seeds": [round(100 * v, 1) for v in x.mean(1)], "mean": round(100 * mean, 1),
                      "se": round(100 * se, 1)}
    paired = {f"{a} - {b}": {k: round(100 * v, 1) for k, v in paired_bootstrap(flags[a], flags[b]).items()
                             if k in ("mean", "ci_low", "ci_high")}
              for a, b in PAIRS if a in flags and b in flags}
    out[set_name] = {"rows": rows, "paired": paired}
print(json.dumps(out, indent=1))
