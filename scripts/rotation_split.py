"""Success on the scenes that need the hand to rotate, and on the rest: ``python scripts/rotation_split.py RUN SET
PROBE.json [--methods bc,dart] [--baseline bc] [--json OUT]``.

``PROBE.json`` is ``scripts/rotation_probe.py expert SET`` 's results on the same scene seeds as ``RUN``'s
evaluation of ``SET``: a scene *needs rotation* where the expert, with its actions' rotation zeroed, failed. For each
method of ``RUN/eval/METHOD/seed_*/SET/results.json`` it prints the success rate on the two kinds of scene and the
paired difference to the baseline on each, with the hierarchical bootstrap 95 % CI of ``spartn experiment``
(:func:`spartn.experiments.stats.paired_bootstrap`). Issue 16: does a corrective method's gain sit where the
benchmark asks for rotation?
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def needs_rotation(probe: dict) -> tuple[list[tuple], np.ndarray]:
    """The probe's scene keys ``(object, trial, scene seed)``, sorted by (object, trial) as ``spartn compare``'s
    :func:`read_outcomes` gives them, and per scene whether the non-rotating expert failed there (E,) bool."""
    trials = sorted(probe["trials"], key=lambda t: (str(t["object"]), int(t["trial"])))
    keys = [(str(t["object"]), int(t["trial"]), t.get("seed")) for t in trials]
    return keys, np.array([not t["success"] for t in trials])


def outcomes(folder: Path, set_name: str, keys: list[tuple]) -> tuple[list[int], np.ndarray]:
    """Policy seeds and their (S, E) success flags on the probe's scenes (``keys``), read by ``spartn compare``'s
    :func:`read_outcomes`. Raises ValueError where an evaluation's scenes are not the probe's."""
    from spartn.experiments.compare import read_outcomes

    per_seed = read_outcomes(folder, set_name)
    if not per_seed:
        raise ValueError(f"{folder}: no seed_*/{set_name}/results.json")
    for s, (got, _) in per_seed.items():
        if got != keys:
            raise ValueError(f"{folder}/seed_{s}/{set_name}/results.json: its scenes are not the probe's "
                             "(other objects, trials or eval seed)")
    seeds = sorted(per_seed)
    return seeds, np.stack([per_seed[s][1] for s in seeds])


def split(run: Path, set_name: str, probe: dict, methods: list[str], baseline: str = "bc") -> dict:
    from spartn.experiments.stats import paired_bootstrap

    keys, need = needs_rotation(probe)
    data = {m: outcomes(run / "eval" / m, set_name, keys) for m in dict.fromkeys([baseline, *methods])}
    out = {"set": set_name, "scenes": len(need), "need_rotation": int(need.sum()), "methods": {}}
    for m, (seeds, succ) in data.items():
        row = {"seeds": seeds}
        for part, mask in (("needs_rotation", need), ("rest", ~need)):
            row[part] = {"success": float(succ[:, mask].mean()),
                         "per_seed": [float(x) for x in succ[:, mask].mean(1)]}
            if m != baseline:
                b_seeds, b_succ = data[baseline]
                common = [s for s in seeds if s in b_seeds]
                mi, bi = [seeds.index(s) for s in common], [b_seeds.index(s) for s in common]
                row[part]["vs_" + baseline] = paired_bootstrap(succ[mi][:, mask], b_succ[bi][:, mask])
        out["methods"][m] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path)
    ap.add_argument("set_name")
    ap.add_argument("probe", type=Path)
    ap.add_argument("--methods", default="bc,dart")
    ap.add_argument("--baseline", default="bc")
    ap.add_argument("--json", type=Path)
    args = ap.parse_args()
    try:
        res = split(args.run, args.set_name, json.loads(args.probe.read_text()), args.methods.split(","),
                    args.baseline)
    except (OSError, ValueError, KeyError) as err:  # a missing file or folder, other scenes, not a probe's JSON
        print(f"rotation_split: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    print(f"{args.set_name}: {res['need_rotation']} of {res['scenes']} scenes need rotation (the non-rotating "
          "expert fails there)")
    for m, row in res["methods"].items():
        cells = []
        for part in ("needs_rotation", "rest"):
            c = row[part]
            text = f"{part} {100 * c['success']:.1f} ({', '.join(f'{100 * x:.1f}' for x in c['per_seed'])})"
            d = c.get("vs_" + args.baseline)
            if d:
                text += f" Δ {100 * d['mean']:+.1f} [{100 * d['ci_low']:+.1f}, {100 * d['ci_high']:+.1f}]"
            cells.append(text)
        print(f"  {m}: " + "; ".join(cells))
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
