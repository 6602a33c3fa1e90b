"""The experiment's report: ``results.json``, ``results.md`` (the paper's Tables 1 and 2), plots and the
per-stage time/cost table, all from what the runner left on disk (so a report can be re-made at any time)."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np

from spartn.atomic import write_text
from spartn.experiments.stats import GATE, mean_se, paired_bootstrap, validity_gate

SET_TITLES = {"heldout-ood": "held-out OOD (paper: YCB)", "heldout-id": "held-out ID (paper: ShapeNet)",
              "robosuite:Lift": "robosuite Lift", "robosuite:PickPlaceCan": "robosuite PickPlaceCan"}


def _eval_results(out: Path, m, seeds, set_name: str) -> list[dict]:
    """The ``results.json`` of every seed of ``m`` evaluated on ``set_name`` (seeds not evaluated are skipped)."""
    paths = (out / "eval" / m.name / f"seed_{seed}" / set_name / "results.json" for seed in seeds)
    return [json.loads(p.read_text()) for p in paths if p.exists()]


def aggregate(out: Path, methods, seeds, sets) -> dict:
    """``{method: {set: {"mean", "se", "seeds", "episodes", "objects"}}}`` from
    ``eval/<method>/seed_<s>/<set>/results.json``; ``episodes`` / ``objects`` are per seed (what was run).

    The standard error is over policy seeds (sample std / √n, 0 for one seed), as in the paper's tables.
    """
    table: dict = {}
    for m in methods:
        for set_name in sets:
            results = _eval_results(out, m, seeds, set_name)
            rates = [float(r["success_rate"]) for r in results]
            if not rates:
                continue
            mean, se = mean_se(rates)
            trials = [r.get("trials", []) for r in results]
            table.setdefault(m.name, {})[set_name] = {
                "mean": mean, "se": se, "seeds": rates, "episodes": [len(t) for t in trials],
                "objects": [len({e["object"] for e in t}) for t in trials]}
    return table


def episodes_heading(table: dict, sets, config: dict) -> str:
    """What each policy seed was evaluated on, per set, from the results (``"held-out OOD 104 episodes (13
    objects × 8)"``); the configured trials per object where the table does not say."""
    parts = []
    for s in sets:
        counts = {(n, k) for cells in table.values() if s in cells
                  for n, k in zip(cells[s].get("episodes", []), cells[s].get("objects", []), strict=True) if n}
        if not counts:
            continue
        if len(counts) == 1:
            (n, k), = counts
            per = f" ({k} objects × {n // k})" if k and n % k == 0 else f" ({k} objects)"
            parts.append(f"{SET_TITLES.get(s, s)}: {n} episodes{per}")
        else:
            parts.append(f"{SET_TITLES.get(s, s)}: {min(n for n, _ in counts)}–{max(n for n, _ in counts)} episodes")
    if not parts:
        return f"{config['eval']['trials']} trials per held-out object"
    return "per policy seed " + "; ".join(parts)


def _episodes(out: Path, name: str, seed, set_name: str) -> dict | None:
    """``{(object, trial): (scene seed, success)}`` of one evaluation, None if it was not run."""
    path = out / "eval" / name / f"seed_{seed}" / set_name / "results.json"
    if not path.exists():
        return None
    return {(t["object"], int(t["trial"])): (t.get("seed"), bool(t["success"]))
            for t in json.loads(path.read_text()).get("trials", [])}


def paired_vs_bc(out: Path, methods, seeds, sets, baseline: str = "bc") -> dict:
    """``{method: {set: paired_bootstrap(...)}}``: each method's paired difference to BC (DESIGN §5).

    Pairs are (policy seed, episode): the seeds both were evaluated with, and the episodes (object, trial) both
    ran, which must have the same scene seed (``trial_seed``), else the set is left out for that method.
    """
    table: dict = {}
    for m in methods:
        if m.name == baseline:
            continue
        for set_name in sets:
            rows_m, rows_b = [], []
            for seed in seeds:
                em, eb = _episodes(out, m.name, seed, set_name), _episodes(out, baseline, seed, set_name)
                if not em or not eb:
                    continue
                keys = sorted(set(em) & set(eb))
                if len(keys) != len(em) or len(keys) != len(eb) or any(em[k][0] != eb[k][0] for k in keys):
                    break  # different scenes: not a paired comparison
                rows_m.append([em[k][1] for k in keys])
                rows_b.append([eb[k][1] for k in keys])
            else:
                if rows_m and len({len(r) for r in rows_m}) == 1:
                    table.setdefault(m.name, {})[set_name] = paired_bootstrap(rows_m, rows_b)
    return table


def _failure_fraction(out: Path, methods, seeds, sets, kind, needs: str | None = None) -> dict:
    """``{method: {set: fraction}}`` of failed episodes (pooled over seeds) for which ``kind(trial, result)`` holds.
    ``needs``: a trial field every failure must record, or the set is left out (older evaluations lack it)."""
    table: dict = {}
    for m in methods:
        for set_name in sets:
            failed = [(t, r) for r in _eval_results(out, m, seeds, set_name) for t in r.get("trials", [])
                      if not t["success"]]
            if failed and (needs is None or all(needs in t for t, _ in failed)):
                table.setdefault(m.name, {})[set_name] = sum(bool(kind(t, r)) for t, r in failed) / len(failed)
    return table


def capped_failures(out: Path, methods, seeds, sets) -> dict:
    """``{method: {set: fraction}}``: of all failed episodes (pooled over seeds), how many ran out of steps.

    A failure is either *capped* (the policy never closed the gripper within ``max_steps``: it hovered or
    drifted) or a closing in the wrong place. The split tells "the policy is lost" from "the grasp is off".
    """
    return _failure_fraction(out, methods, seeds, sets, lambda t, r: t["steps"] >= int(r.get("max_steps", 40)))


def never_closed_failures(out: Path, methods, seeds, sets) -> dict:
    """``{method: {set: fraction}}``: of all failed episodes (pooled over seeds), how many never asked to close
    (the trials' ``first_close`` is None). Only where the policy's g closes, and only for sets whose every failed
    trial records it (evaluations before 2026-12-21 do not). On robosuite, which does not end an episode at a close,
    every failure is capped; this is the split that tells "never closed" from "closed in the wrong place" there."""
    return _failure_fraction(out, methods, seeds, sets, lambda t, r: t["first_close"] is None, needs="first_close")


def _action_error_job(job: dict) -> dict:
    """One policy's offline action error on the data file, written to its cache file (a farm job)."""
    from spartn.distributed import usable_threads
    from spartn.policy import Policy
    from spartn.policy.offline import action_errors

    errors = action_errors(Policy.load(job["checkpoint"], threads=usable_threads(job["threads"])), job["data"])
    write_text(job["cache"], json.dumps({"key": job["key"], "errors": errors}))
    return errors


def action_error_table(out: Path, methods, seeds, data: Path, policy_dir, workers: int = 1,
                       ray_address: str | None = None, resources=None) -> dict:
    """``{method: mean over seeds of spartn.policy.offline.action_errors}`` on ``data`` (cached per policy).

    Each policy's numbers are cached in ``eval/<method>/seed_<s>/action_error.json`` next to its evaluations,
    keyed on the checkpoint's content and the data file's name, size and mtime, so re-making a report costs
    nothing, also after the run folder was moved. The policies not cached are one job each on the runner's farm
    (:func:`spartn.distributed.map_jobs`: ``workers`` local processes, or Ray tasks asking for ``resources``), one
    torch thread each off Ray, as when the driver ran them one by one.
    """
    from spartn.distributed import map_jobs, task_threads
    from spartn.experiments.cache import file_digest, marked_checkpoint

    rows: dict[str, list] = {}
    jobs = []
    for m in methods:
        for seed in seeds:
            done = policy_dir(m, seed) / "done.json"
            if not done.exists():
                continue
            ckpt = marked_checkpoint(done.parent)
            key = {"checkpoint_sha256": file_digest(ckpt), "data": Path(data).name,
                   "data_size": os.path.getsize(data), "data_mtime": os.path.getmtime(data)}
            cache = out / "eval" / m.name / f"seed_{seed}" / "action_error.json"
            slot = rows.setdefault(m.name, [])
            if cache.exists() and (c := json.loads(cache.read_text())).get("key") == key:
                slot.append(c["errors"])
                continue
            slot.append(None)
            jobs.append(((m.name, len(slot) - 1), {"checkpoint": str(ckpt), "data": str(data), "cache": str(cache),
                                                   "key": key}))
    threads = task_threads(workers, ray_address, resources) if ray_address is not None else 1
    results = map_jobs(_action_error_job, [{**job, "threads": threads} for _, job in jobs], workers=workers,
                       ray_address=ray_address, desc="offline action error", quiet=True, resources=resources,
                       device="cpu")
    for ((name, i), _), errors in zip(jobs, results, strict=True):
        rows[name][i] = errors
    return {name: {k: float(np.mean([r[k] for r in rs])) for k in rs[0]} for name, rs in rows.items() if rs}


def diagnostics_markdown(capped: dict, errors: dict, methods, sets, data_name: str,
                         never_closed: dict | None = None) -> list[str]:
    """The "why" table under Table 1: failure kind per set (capped; never closed, where the policy closes) and the
    offline action error per method."""
    if not capped and not errors:
        return []
    never_closed = never_closed or {}
    nc_sets = [s for s in sets if any(s in v for v in never_closed.values())]
    lines = [
        "",
        "## Diagnostics",
        "",
        "Capped: the share of failed episodes that used every step without a grasp (the rest closed in the wrong "
        f"place). Action error: mean over seeds of `spartn policy-error` on `{data_name}` "
        + {"heldout-dart.hdf5": "(DART demos on scenes no policy trained on: states off the expert's path, expert "
                                "labels; `report.heldout_dart_episodes`).",
           "dart.hdf5": "(DART's demos: states off the expert's path, expert labels; `dart` trains on them, so its "
                        "row is a training error; `report.heldout_dart_episodes` collects held-out ones)."}.get(
            data_name, "(the training demos, as no DART demos were collected: a training error)."),
    ]
    if nc_sets:
        lines[-1] += (" Never closed: the share of failed episodes in which the policy's g never asked for a close "
                      "(the rest asked, in the wrong place).")
    lines += [
        "",
        "| Method | " + " | ".join([f"capped, {s}" for s in sets] + [f"never closed, {s}" for s in nc_sets])
        + " | translation error (mm) | rotation error (°) | gripper disagreement |",
        "|---|" + "---|" * (len(sets) + len(nc_sets) + 3),
    ]
    for m in methods:
        c = capped.get(m.name, {})
        nc = never_closed.get(m.name, {})
        e = errors.get(m.name)
        cells = [f"{100 * c[s]:.0f} %" if s in c else "—" for s in sets]
        cells += [f"{100 * nc[s]:.0f} %" if s in nc else "—" for s in nc_sets]
        if e:
            cells += [f"{1000 * e['translation_error_m']:.2f}", f"{np.degrees(e['rotation_error_rad']):.2f}",
                      f"{100 * e['gripper_disagreement']:.1f} %"]
        else:
            cells += ["—"] * 3
        lines.append(f"| {m.name} | " + " | ".join(cells) + " |")
    return lines


def _fmt(cell: dict | None) -> str:
    if not cell:
        return "—"
    return f"{100 * cell['mean']:.1f} ± {100 * cell['se']:.1f}"


def _delta(r: dict | None) -> str:
    if not r:
        return "—"
    return f"{100 * r['mean']:+.1f} [{100 * r['ci_low']:+.1f}, {100 * r['ci_high']:+.1f}]"


def paired_markdown(paired: dict, gate: dict | None, methods, sets) -> list[str]:
    """The "Δ vs BC [95 % CI]" table and the validity gate (DESIGN §5), pass/fail per held-out set."""
    rows = [m for m in methods if m.name in paired]
    if not rows and gate is None:
        return []
    n_res = next((r["n_resamples"] for v in paired.values() for r in v.values()), 0)
    lines = [
        "",
        "## Δ vs BC [95 % CI]",
        "",
        "Paired difference in success (points) to BC on the same scenes (policy seed s against BC's seed s, "
        f"episode by episode); 95 % CI: hierarchical bootstrap over seeds, then episodes within each seed ({n_res:,} "
        "resamples).",
        "",
        "| Method | " + " | ".join(f"Δ vs BC, {SET_TITLES.get(s, s)} [95 % CI]" for s in sets) + " |",
        "|---|" + "---|" * len(sets),
    ]
    for m in rows:
        lines.append(f"| {m.name} | " + " | ".join(_delta(paired[m.name].get(s)) for s in sets) + " |")
    if gate is not None:
        rules = [(r["method"], r["min_gain"]) for r in gate["rules"]]
        lines += [
            "",
            "## Validity gate",
            "",
            "DESIGN §5, checked before any SPARTN claim: "
            + " and ".join(f"{name} ≥ BC + {100 * g:.0f}" for name, g in rules)
            + " points on each held-out set, each with a CI that excludes 0.",
            "",
            "| Set | " + " | ".join(f"{name} (≥ +{100 * g:.0f})" for name, g in rules) + " | gate |",
            "|---|" + "---|" * (len(rules) + 1),
        ]
        for s, row in gate["sets"].items():
            verdict = {True: "pass", False: "fail"}
            cells = [f"{_delta(row[n])} {verdict[row[n]['pass']]}" if row[n]["mean"] is not None
                     else "not run or not paired: fail" for n, _ in rules]
            lines.append(f"| {SET_TITLES.get(s, s)} | " + " | ".join(cells) + f" | **{verdict[row['pass']]}** |")
        lines += ["", f"Gate: **{'PASS' if gate['pass'] else 'FAIL'}**"]
    return lines


def markdown_tables(table: dict, methods, sets, config: dict, timings: dict, diagnostics: list[str] = (),
                    comparison: list[str] = ()) -> str:
    lines = [f"# spartn experiment: {config['experiment'].get('profile', '?')}", ""]
    seeds = config["experiment"]["seeds"]
    lines.append(
        f"Success rate (%), mean ± standard error over {len(seeds)} policy seed(s); "
        f"{episodes_heading(table, sets, config)}, identical scene seeds for every method."
    )
    lines += [
        "",
        "## Table 1",
        "",
        "| Method | Input | " + " | ".join(SET_TITLES.get(s, s) for s in sets) + " |",
        "|---|---|" + "---|" * len(sets),
    ]
    for m in methods:
        lines.append(f"| {m.name} | {m.input} | " + " | ".join(_fmt(table.get(m.name, {}).get(s)) for s in sets) + " |")
    pairs = [(m.name, m.name + "-imgaug") for m in methods if not m.image_aug]
    pairs = [(a, b) for a, b in pairs if a in table and b in table]
    if pairs:
        s0 = sets[0]
        lines += [
            "",
            f"## Table 2 (image augmentation, {SET_TITLES.get(s0, s0)})",
            "",
            "| Method | Image aug. | Success (%) |",
            "|---|---|---|",
        ]
        for a, b in pairs:
            lines.append(f"| {a} | without | {_fmt(table[a].get(s0))} |")
            lines.append(f"| {a} | with | {_fmt(table[b].get(s0))} |")
    lines += list(comparison)
    lines += list(diagnostics)
    lines += ["", "## Where the time went", "", "| stage | wall seconds | what |", "|---|---|---|"]
    for stage, info in timings.items():
        what = ", ".join(f"{k}={v}" for k, v in info.items() if k not in ("seconds", "key", "cached"))
        lines.append(f"| {stage} | {info.get('seconds', '?')} | {what} |")
    lines.append("")
    return "\n".join(lines)


def plot_success(table: dict, methods, sets, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [m.name for m in methods if m.name in table]
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(names), 3.2))
    width = 0.8 / max(len(sets), 1)
    for j, s in enumerate(sets):
        means = [100 * table[n].get(s, {}).get("mean", np.nan) for n in names]
        ses = [100 * table[n].get(s, {}).get("se", 0.0) for n in names]
        ax.bar(np.arange(len(names)) + j * width, means, width, yerr=ses, capsize=3, label=SET_TITLES.get(s, s))
    ax.set_xticks(np.arange(len(names)) + width * (len(sets) - 1) / 2, names, rotation=20, fontsize=8)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def plot_fidelity(audit: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    vals = [d["psnr_perturbed"] for d in audit.get("demos", {}).values() if d.get("psnr_perturbed") is not None]
    if not vals:
        return
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.hist(vals, bins=min(20, max(5, len(vals))))
    ax.set_xlabel("PSNR at SPARTN perturbations vs oracle (dB)")
    ax.set_ylabel("fields")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def write_report(out: Path, config: dict, methods, seeds, timings: dict, policy_dir, workers: int = 1,
                 ray_address: str | None = None, resources=None, error_data: Path | None = None) -> dict:
    """Write results.json, results.md and the plots under ``out/report``; returns results.json's content.

    ``policy_dir(method, seed)`` is the runner's folder for a policy (its ``done.json`` names the checkpoint).
    ``workers``, ``ray_address``, ``resources``: where the offline action errors not yet cached are computed
    (:func:`action_error_table`); the tables themselves are made here. ``error_data``: the demos that action error
    is measured on (the runner's held-out DART demos, ``report.heldout_dart_episodes``); None: ``collect/dart.hdf5``
    (``dart``'s own training demos), else ``collect/demos.hdf5``.
    """
    out = Path(out)
    sets = list(config["eval"]["sets"])
    table = aggregate(out, methods, seeds, sets)
    paired = paired_vs_bc(out, methods, seeds, sets)
    for name, per_set in paired.items():
        for set_name, r in per_set.items():
            if set_name in table.get(name, {}):
                table[name][set_name]["vs_bc"] = r
    # The gate needs BC and at least one of its methods in the run (quick runs neither DAgger nor DART).
    names = {m.name for m in methods}
    gate = validity_gate(paired, sets) if "bc" in names and names & {n for n, _ in GATE} else None
    report = out / "report"
    report.mkdir(parents=True, exist_ok=True)
    capped = capped_failures(out, methods, seeds, sets)
    # Whether a policy asked to close only means something where its g closes (not under close = env | depth).
    never = never_closed_failures(out, methods, seeds, sets) \
        if config.get("collect", {}).get("close", "policy") == "policy" else {}
    # Offline action error on DART's demos: states off the expert's path, labelled by the expert.
    # The runner's held-out file exists once its stage ran: no fallback past it, so a missing one fails, not hides.
    data = Path(error_data) if error_data is not None else \
        next((p for p in (out / "collect" / "dart.hdf5", out / "collect" / "demos.hdf5") if p.exists()), None)
    errors = action_error_table(out, methods, seeds, data, policy_dir, workers, ray_address, resources) \
        if data is not None else {}
    results = {"profile": config["experiment"].get("profile"), "methods": table, "gate": gate, "timings": timings,
               "config": config,
               "diagnostics": {"capped_failure_fraction": capped, "never_closed_fraction": never,
                               "action_error": errors,
                               "action_error_data": data.name if data is not None else None}}
    diag = diagnostics_markdown(capped, errors, methods, sets, data.name if data is not None else "—", never)
    for name, text in (
        ("results.json", json.dumps(results, indent=2)),
        ("results.md", markdown_tables(table, methods, sets, config, timings, diag,
                                       paired_markdown(paired, gate, methods, sets))),
    ):
        write_text(out / name, text)
    plot_success(table, methods, sets, report / "success.png")
    audit = out / "nerfs" / "audit.json"
    if audit.exists():
        plot_fidelity(json.loads(audit.read_text()), report / "nerf_fidelity.png")
    aug = out / "augment" / "nerf" / "aug_nerf.hdf5"
    if aug.exists():
        from spartn.augment.figures import show_augmented

        show_augmented(aug, out / "collect" / "demos.hdf5", 0, report / "augmented_views.png")
    # A few rollout videos per method (the first policy seed's), copied so the report folder stands alone.
    (report / "videos").mkdir(exist_ok=True)
    for m in methods:
        for v in sorted((out / "eval" / m.name).glob("seed_*/*/videos/*.mp4"))[:2]:
            shutil.copyfile(v, report / "videos" / f"{m.name}_{v.parent.parent.name}_{v.name}")
    return results
