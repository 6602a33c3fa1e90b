"""Compare evaluations across runs (``spartn compare``): each row's success over policy seeds, and paired
differences between rows with the runner's hierarchical bootstrap CI
(:func:`spartn.experiments.stats.paired_bootstrap`).

A *row* is a method folder laid out as the runner writes ``<run>/eval/<method>/``: one ``seed_<s>/<set>/results.json``
per policy seed and held-out set (``spartn eval``'s output). Rows may come from different runs (another recipe, a
longer training, a fine-tuned checkpoint): a pair is paired when both rows were evaluated on the same scenes, which
holds whenever their evaluations used the same objects, trials and ``--seed`` (``spartn.eval.rollout.trial_seed``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from spartn.errors import SpartnInputError
from spartn.experiments.stats import mean_se, paired_bootstrap

_SEED_DIR = re.compile(r"seed_(\d+)$")


def read_outcomes(folder: Path, set_name: str) -> dict[int, tuple[list[tuple], np.ndarray]]:
    """``{policy seed: (scene keys, success flags)}`` of every ``folder/seed_<s>/<set_name>/results.json``.

    The scene key of an episode is ``(object, trial, scene seed)``; episodes are sorted by (object, trial), so two
    rows evaluated on the same scenes give the same key list. Seeds without that set are absent.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise SpartnInputError(f"{folder}: no such folder (name a method folder such as RUN/eval/bc)")
    out: dict[int, tuple[list[tuple], np.ndarray]] = {}
    for sub in sorted(folder.iterdir()):
        match = _SEED_DIR.match(sub.name)
        path = sub / set_name / "results.json"
        if not match or not path.exists():
            continue
        try:
            trials = json.loads(path.read_text())["trials"]
            trials = sorted(trials, key=lambda t: (str(t["object"]), int(t["trial"])))
            keys = [(str(t["object"]), int(t["trial"]), t.get("seed")) for t in trials]
            flags = np.array([float(bool(t["success"])) for t in trials])
        except (ValueError, KeyError, TypeError) as err:
            raise SpartnInputError(f"{path}: not an evaluation's results.json (field 'trials': {err})") from None
        if not trials:
            raise SpartnInputError(f"{path}: field 'trials' is empty")
        out[int(match.group(1))] = (keys, flags)
    return out


def set_names(folder: Path) -> list[str]:
    """The held-out sets any seed of a method folder was evaluated on, sorted."""
    return sorted({p.parent.name for p in Path(folder).glob("seed_*/*/results.json")})


def compare(rows: dict[str, Path], pairs: list[tuple[str, str]] | None = None, sets: list[str] | None = None) -> dict:
    """Success of each row and the paired difference of each pair, per held-out set.

    Args:
        rows: ``{name: method folder}``, in the order to report them.
        pairs: ``(a, b)`` row names; ``a − b`` is reported. Default: every row against the first.
        sets: held-out sets to compare (default: every set some row was evaluated on).
    Returns:
        ``{set: {"rows": {name: {"seeds": {s: rate}, "mean", "se", "episodes"}},
        "paired": {"a - b": paired_bootstrap(...) + {"seeds": [...]}}}}``, rates as fractions. A pair is
        computed over the seeds both rows have; a row or pair without results on a set is absent from it.
    Raises:
        SpartnInputError: an unknown row name in ``pairs``, no results at all, or a pair whose rows were
            evaluated on different scenes (it names both files): a paired difference over other scenes would
            not be one.
    """
    if not rows:
        raise SpartnInputError("compare: name at least one row, NAME=FOLDER")
    names = list(rows)
    pairs = [(a, names[0]) for a in names[1:]] if pairs is None else list(pairs)
    for a, b in pairs:
        for name in (a, b):
            if name not in rows:
                raise SpartnInputError(f"compare: pair {a}:{b} names {name!r}, which is not a row ({', '.join(names)})")
    sets = sets or sorted({s for folder in rows.values() for s in set_names(folder)})
    out: dict = {}
    for set_name in sets:
        outcomes = {name: read_outcomes(folder, set_name) for name, folder in rows.items()}
        table: dict = {"rows": {}, "paired": {}}
        for name, seeds in outcomes.items():
            if not seeds:
                continue
            rates = {s: float(flags.mean()) for s, (_, flags) in seeds.items()}
            mean, se = mean_se(list(rates.values()))
            table["rows"][name] = {"seeds": rates, "mean": mean, "se": se,
                                   "episodes": sorted({len(f) for _, f in seeds.values()})}
        for a, b in pairs:
            common = sorted(set(outcomes[a]) & set(outcomes[b]))
            if not common:
                continue
            for s in common:
                if outcomes[a][s][0] != outcomes[b][s][0]:
                    raise SpartnInputError(
                        f"compare: {rows[a] / f'seed_{s}' / set_name / 'results.json'} and "
                        f"{rows[b] / f'seed_{s}' / set_name / 'results.json'} were evaluated on different scenes "
                        "(objects, trials or --seed differ): not a paired comparison")
            if len({len(outcomes[a][s][1]) for s in common}) != 1:
                raise SpartnInputError(f"compare: {a}:{b} on {set_name}: the seeds ran different numbers of episodes")
            result = paired_bootstrap([outcomes[a][s][1] for s in common], [outcomes[b][s][1] for s in common])
            table["paired"][f"{a} - {b}"] = {**result, "seeds": common}
        if table["rows"]:
            out[set_name] = table
    if not out:
        raise SpartnInputError("compare: no seed_<s>/<set>/results.json under any row's folder")
    return out


def markdown(result: dict) -> str:
    """The comparison as two markdown tables per set: success (mean ± SE, per seed) and paired Δ [95 % CI]."""
    lines: list[str] = []
    for set_name, table in result.items():
        lines += [f"## {set_name}", "", "| Row | success, mean ± SE (points) | per seed | episodes |",
                  "|---|---|---|---|"]
        for name, r in table["rows"].items():
            per_seed = ", ".join(f"{s}: {100 * v:.1f}" for s, v in r["seeds"].items())
            lines.append(f"| {name} | {100 * r['mean']:.1f} ± {100 * r['se']:.1f} | {per_seed} | "
                         f"{'/'.join(map(str, r['episodes']))} |")
        if table["paired"]:
            lines += ["", "| Pair | Δ (points) [95 % CI] | seeds |", "|---|---|---|"]
            for name, r in table["paired"].items():
                lines.append(f"| {name} | {100 * r['mean']:+.1f} [{100 * r['ci_low']:+.1f}, {100 * r['ci_high']:+.1f}] "
                             f"| {', '.join(map(str, r['seeds']))} |")
        lines.append("")
    n_res = next((r["n_resamples"] for t in result.values() for r in t["paired"].values()), None)
    if n_res:
        lines.append(f"95 % CI: hierarchical bootstrap over the pair's seeds, then episodes ({n_res:,} resamples).")
    return "\n".join(lines).rstrip() + "\n"
