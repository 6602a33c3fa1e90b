"""cosine-only (demos160-recipe's raw weights) vs demos160 (constant LR): per-seed success, mean ± SE, paired CIs."""
import json
import sys
from pathlib import Path

import numpy as np

from spartn.experiments.stats import mean_se, paired_bootstrap

here = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("/work/runs/cosine-only")
const = Path(sys.argv[2]) if len(sys.argv) > 2 else Path("/work/runs/demos160")


def flags(path):
    return np.array([t["success"] for t in json.loads(path.read_text())["trials"]], float)


out = {}
for s in ("heldout-ood", "heldout-id"):
    rows = {}
    for m in ("bc", "dart"):
        rows[f"{m}-cosine"] = np.stack([flags(here / f"{m}_seed{k}" / s / "results.json") for k in (0, 1)])
        rows[f"{m}-constant"] = np.stack([flags(const / "eval" / m / f"seed_{k}" / s / "results.json") for k in (0, 1)])
    out[s] = {}
    for name, x in rows.items():
        m, se = mean_se(x.mean(1))
        out[s][name] = {"seeds": [round(v * 100, 1) for v in x.mean(1)], "mean": round(m * 100, 1),
                        "se": round(se * 100, 1)}
    for a, b in (("dart-cosine", "bc-cosine"), ("bc-cosine", "bc-constant"), ("dart-cosine", "dart-constant")):
        ci = paired_bootstrap(rows[a], rows[b])
        out[s][f"{a} - {b}"] = {k: round(v * 100, 1) for k, v in ci.items() if k in ("mean", "ci_low", "ci_high")}
print(json.dumps(out, indent=1))
