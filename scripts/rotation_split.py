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
from pathlib import Path

import numpy as np


def needs_rotation(probe: dict) -> dict[tuple[str, int], tuple[int, bool]]:
    """(object, trial) → (scene seed, whether the non-rotating expert failed there)."""
    return {(t["object"], int(t["trial"])): (int(t["seed"]), not t["success"]) for t in probe["trials"]}


def outcomes(folder: Path, set_name: str, scenes: dict) -> tuple[list[int], np.ndarray, np.ndarray]:
    """Policy seeds, then (S, E) success flags in the probe's scene order, and the (E,) needs-rotation mask.
    Raises ValueError where an evaluation's scenes are not the probe's."""
    keys = sorted(scenes)
    seeds, rows = [], []
    for f in sorted(folder.glob(f"seed_*/{set_name}/results.json"), key=lambda p: int(p.parts[-3][5:])):
        res = json.loads(f.read_text())
        got = {(t["object"], int(t["trial"])): t for t in res["trials"]}
        if set(got) != set(keys) or any(int(got[k]["seed"]) != scenes[k][0] for k in keys):
            raise ValueError(f"{f}: its scenes are not the probe's (other objects, trials or eval seed)")
        seeds.append(int(f.parts[-3][5:]))
        rows.append([float(got[k]["success"]) for k in keys])
    if not rows:
        raise ValueError(f"{folder}: no seed_*/{set_name}/results.json")
    return seeds, np.asarray(rows), np.array([scenes[k][1] for k in keys])


def split(run: Path, set_name: str, probe: dict, methods: list[str], baseline: str = "bc") -> dict:
    from spartn.experiments.stats import paired_bootstrap

    scenes = needs_rotation(probe)
    data = {m: outcomes(run / "eval" / m, set_name, scenes) for m in dict.fromkeys([baseline, *methods])}
    need = data[baseline][2]
    out = {"set": set_name, "scenes": len(need), "need_rotation": int(need.sum()), "methods": {}}
    for m, (seeds, succ, _) in data.items():
        row = {"seeds": seeds}
        for part, mask in (("needs_rotation", need), ("rest", ~need)):
            row[part] = {"success": float(succ[:, mask].mean()),
                         "per_seed": [float(x) for x in succ[:, mask].mean(1)]}
            if m != baseline:
                b_seeds, b_succ, _ = data[baseline]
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
    res = split(args.run, args.set_name, json.loads(args.probe.read_text()), args.methods.split(","), args.baseline)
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
