"""The training recipe on quick-depth-solid's demos and scenes: per-seed OOD success, mean ± SE, paired CIs.

``python summarize.py RECIPE_RUN BASE_RESULTS_JSON``: RECIPE_RUN trained with gradient clip 1.0 and
keep=best-valid (its eval/) and, for BC and DART, the same policies' last weights (its eval-last/, from
last_weights.py, or the kept weights where those were the last) and DAgger's round-1 policies (its
eval-round1/, command.txt's loop); BASE_RESULTS_JSON is quick-depth-solid's
results.json (no clip, last weights: docs/runs/quick-depth-solid/results.json).

Within RECIPE_RUN every policy is evaluated on the same 104 scenes, so method against BC is the hierarchical
paired bootstrap over seeds and episodes (the runner's). quick-depth-solid's per-episode flags did not survive
its machine, only its per-seed rates; recipe against no-clip is therefore a seed-level paired bootstrap (the
same seed trains on the same demos and is evaluated on the same scenes in both runs).
"""
import json
import sys
from pathlib import Path

import numpy as np

from spartn.experiments.stats import mean_se, paired_bootstrap

recipe, base = Path(sys.argv[1]), json.loads(Path(sys.argv[2]).read_text())
SEEDS, SET = (0, 1, 2, 3), "heldout-ood"


def flags(path: Path) -> np.ndarray:
    return np.array([t["success"] for t in json.loads(path.read_text())["trials"]], float)


def runs(method: str, sub: str = "eval") -> np.ndarray:
    rows = []
    for s in SEEDS:
        p = recipe / sub / method / f"seed_{s}" / SET / "results.json"
        rows.append(flags(p if p.exists() else recipe / "eval" / method / f"seed_{s}" / SET / "results.json"))
    return np.stack(rows)


def pct(ci: dict) -> dict:
    return {k: round(v * 100, 1) for k, v in ci.items() if k in ("mean", "ci_low", "ci_high")}


rates = {f"{m} (no clip, last)": np.array(base["methods"][m][SET]["seeds"]) for m in ("bc", "dart", "dagger")}
flag_rows = {f"{m} (clip, best-valid)": runs(m) for m in ("bc", "dart", "dagger")}
flag_rows.update({f"{m} (clip, last)": runs(m, "eval-last") for m in ("bc", "dart")})
flag_rows["dagger round 1 (clip, best-valid)"] = runs("dagger", "eval-round1")
rates.update({name: x.mean(1) for name, x in flag_rows.items()})
out = {"rows": {}, "paired_vs_bc": {}, "seed_level_vs_no_clip": {}}
for name, r in rates.items():
    mean, se = mean_se(r)
    out["rows"][name] = {"seeds": [round(v * 100, 1) for v in r], "mean": round(mean * 100, 1),
                         "se": round(se * 100, 1)}
for rule in ("clip, best-valid", "clip, last"):
    for m in ("dart", "dagger"):
        a, b = f"{m} ({rule})", f"bc ({rule})"
        if a in flag_rows:
            out["paired_vs_bc"][f"{a} - {b}"] = pct(paired_bootstrap(flag_rows[a], flag_rows[b]))
a, b = "dagger round 1 (clip, best-valid)", "bc (clip, best-valid)"
out["paired_vs_bc"][f"{a} - {b}"] = pct(paired_bootstrap(flag_rows[a], flag_rows[b]))
a, b = "dagger (clip, best-valid)", "dagger round 1 (clip, best-valid)"
out["paired_rounds"] = {f"{a} - {b}": pct(paired_bootstrap(flag_rows[a], flag_rows[b]))}
for m in ("bc", "dart", "dagger"):
    for rule in ("clip, best-valid", "clip, last"):
        a, b = f"{m} ({rule})", f"{m} (no clip, last)"
        if a in rates:
            out["seed_level_vs_no_clip"][f"{a} - {b}"] = pct(paired_bootstrap(rates[a][:, None], rates[b][:, None]))
print(json.dumps(out, indent=1))
