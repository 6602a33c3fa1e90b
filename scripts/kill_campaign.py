#!/usr/bin/env python
"""Kill a stage at random moments, then let it finish, and check the result is an uninterrupted run's.

    python scripts/kill_campaign.py STAGE --kills 20 [--min 0.5 --max 8] [--workers 2]

    STAGE: collect | fit-nerf | augment | train | eval | experiment | all

Each try runs the stage's command (``spartn collect``, ``spartn fit-nerf``, ...) in its own process group and, after
a time drawn from U(--window) × the uninterrupted run's time (default U(0.1, 0.9): a fixed window in seconds lets
the start-up eat every try, and no kill then tests a resume), or U(--min, --max) s, ``kill -9``s the whole group
(main process and workers), as a pre-empted node or the OOM killer would. A try that finishes before its kill
counts as completed and its output is removed, so that every kill hits a run in progress. After ``--kills`` kills,
the same command runs to the end. The script then checks that the output equals an uninterrupted run's (made first,
in another folder), as must the output of every try that finished before its kill (it resumed far enough), and
that nothing else is left in the work folder (no ``*.parts/``, no ``*.tmp-*``, no ``started.json``). It prints one
JSON line per stage and exits 1 if a check fails.

What "equals" means per stage:
- ``collect``, ``augment``: the HDF5 file's bytes.
- ``fit-nerf``: every field's grids, config and input hash (its ``info`` holds the fit's wall time).
- ``train`` (``--resume`` on every try): the final checkpoint's weights and step. Its training log holds wall times.
- ``eval``: ``results.json``'s bytes.
- ``experiment`` (a tiny ``paper-lite``: collect, fields, augment, BC + SPARTN + one DAgger round, eval):
  ``results.json`` without its wall times, and every policy's weights.

``fit-nerf``, ``augment``, ``train`` and ``eval`` start from a collection (and ``eval`` from a policy) this script makes
first; ``augment`` uses ``--synth oracle`` so it needs no fields.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPARTN = [sys.executable, "-m", "spartn.cli"]

STAGES = ("collect", "fit-nerf", "augment", "train", "eval", "experiment")

#: The tiny experiment the campaign runs: paper-lite's settings, scaled down to minutes.
EXPERIMENT_SETTINGS = ["experiment.seeds=[0]", "collect.episodes=3", "collect.dart_episodes=0",
                       "collect.image_size=32", "nerf.steps=150", "augment.n_aug=2", "train.steps=200",
                       "eval.sets=['heldout-ood']", "eval.episodes=3", "eval.max_objects=3", "eval.videos=0",
                       "methods.run=['bc','spartn','dagger']", "dagger.rounds=1", "dagger.episodes_per_round=2"]


def collect_cmd(out: Path, a) -> list[str]:
    return [*SPARTN, "collect", "--objects", a.objects, "--episodes", str(a.episodes), "--seed", "0",
            "--image-size", str(a.image_size), "--expert", a.expert, "--workers", str(a.workers), "--quiet",
            "--out", str(out)]


def fit_cmd(source: Path):
    def cmd(out: Path, a) -> list[str]:
        return [*SPARTN, "fit-nerf", str(source), "--iters", str(a.nerf_iters), "--workers", str(a.workers),
                "--quiet", "--out", str(out)]

    return cmd


def augment_cmd(source: Path):
    def cmd(out: Path, a) -> list[str]:
        return [*SPARTN, "augment", str(source), "--synth", "oracle", "--n-aug", "2", "--workers", str(a.workers),
                "--quiet", "--out", str(out)]

    return cmd


def train_cmd(source: Path):
    def cmd(out: Path, a) -> list[str]:
        return [*SPARTN, "train", "--data", str(source), "--steps", str(a.train_steps), "--ckpt-every",
                str(a.ckpt_every), "--seed", "0", "--resume", "--quiet", "--out", str(out)]

    return cmd


def eval_cmd(policy: Path):
    def cmd(out: Path, a) -> list[str]:
        return [*SPARTN, "eval", "--policy", str(policy), "--objects", "heldout-ood", "--trials", "2", "--seed", "0",
                "--workers", str(a.workers), "--quiet", "--out", str(out)]

    return cmd


def experiment_cmd(out: Path, a) -> list[str]:
    sets = [x for kv in EXPERIMENT_SETTINGS for x in ("--set", kv)]
    return [*SPARTN, "experiment", "paper-lite", "--workers", str(a.workers), "--quiet", *sets, "--out", str(out)]


def run(cmd: list[str], timeout: float | None = None) -> tuple[str, float]:
    """("completed" | "killed" | "failed: …", seconds), the kill hitting the whole process group."""
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        return "killed", time.monotonic() - t0
    if proc.returncode != 0:
        return f"failed: {err.strip().splitlines()[-1] if err.strip() else proc.returncode}", time.monotonic() - t0
    return "completed", time.monotonic() - t0


JUNK = ("*.tmp-*", "*.parts", "started.json")


def junk(folder: Path) -> list[str]:
    """Temp files, shard/trial folders and unfinished-unit markers anywhere under ``folder``."""
    return sorted({str(p.relative_to(folder)) for pat in JUNK for p in folder.rglob(pat)})


def _weights(ckpt: Path) -> dict:
    import torch

    c = torch.load(ckpt, map_location="cpu", weights_only=False)
    return {"step": c.get("step"), **{k: v for k, v in c["model"].items()}}


def same_bytes(a: Path, b: Path) -> bool:
    return a.read_bytes() == b.read_bytes()


def same_weights(a: Path, b: Path) -> bool:
    import torch

    wa, wb = _weights(a), _weights(b)
    return wa.keys() == wb.keys() and all(
        torch.equal(wa[k], wb[k]) if hasattr(wa[k], "shape") else wa[k] == wb[k] for k in wa)


def same_fields(a: Path, b: Path) -> bool:
    """Every field file of ``a`` has ``b``'s grids, config and input hash; ``info`` may differ only in its wall time
    (``fit_seconds``), so the files' bytes do."""
    import torch

    fa, fb = sorted(p.name for p in a.glob("*.field")), sorted(p.name for p in b.glob("*.field"))
    if not fa or fa != fb:
        return False
    for name in fa:
        x, y = (torch.load(d / name, map_location="cpu", weights_only=True) for d in (a, b))
        for payload in (x, y):
            payload["info"] = {k: v for k, v in payload.get("info", {}).items() if k != "fit_seconds"}
        if x.keys() != y.keys() or any(
                not torch.equal(x[k], y[k]) if isinstance(x[k], torch.Tensor) else x[k] != y[k] for k in x):
            return False
    return True


def same_experiment(a: Path, b: Path) -> bool:
    def results(d: Path) -> dict:
        r = json.loads((d / "results.json").read_text())
        r.pop("timings", None)
        return r

    ckpts = sorted(p.relative_to(a) for p in (a / "policies").rglob("checkpoint.pt"))
    return results(a) == results(b) and bool(ckpts) and all(same_weights(a / c, b / c) for c in ckpts)


def prepare(stage: str, root: Path, a):
    """(command maker, output name, comparison) for ``stage``, making its inputs under ``root`` first."""
    if stage == "collect":
        return collect_cmd, "out.hdf5", same_bytes
    if stage == "experiment":
        return experiment_cmd, "run", same_experiment
    source = root / "source.hdf5"
    if not source.exists():
        status, _ = run(collect_cmd(source, a))
        if status != "completed":
            raise RuntimeError(f"source collection {status}")
    if stage == "fit-nerf":
        return fit_cmd(source), "fields", same_fields
    if stage == "augment":
        return augment_cmd(source), "out.hdf5", same_bytes
    if stage == "train":
        return train_cmd(source), "policy", lambda x, y: same_weights(x / "checkpoint.pt", y / "checkpoint.pt")
    policy = root / "policy"
    if not (policy / "checkpoint.pt").exists():
        status, _ = run(train_cmd(source)(policy, a))
        if status != "completed":
            raise RuntimeError(f"source policy {status}")
    return eval_cmd(policy / "checkpoint.pt"), "eval", lambda x, y: same_bytes(x / "results.json", y / "results.json")


def progress(stage: str, out: Path) -> str:
    """What a killed run left for the next one to resume from, in the stage's unit of work."""
    if stage in ("collect", "augment"):
        return f"{len(list(Path(f'{out}.parts').glob('demo_*.hdf5')))} shards"
    if stage == "fit-nerf":
        return f"{len(list(out.glob('*.field')))} fields"
    if stage == "train":
        import torch

        ckpt = out / "checkpoint.pt"
        return f"step {torch.load(ckpt, weights_only=False)['step'] if ckpt.exists() else 0}"
    if stage == "eval":
        return f"{len(list((out / 'trials.parts').glob('*.json')))} trials"
    return f"{len(list(out.rglob('done.json')))} units"


def remove(path: Path) -> None:
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()


def campaign(stage: str, root: Path, a, rng: random.Random) -> dict:
    try:
        cmd, name, same = prepare(stage, root, a)
    except RuntimeError as err:
        return {"stage": stage, "error": str(err)}
    ref_dir, work = root / stage / "reference", root / stage / "work"
    ref_dir.mkdir(parents=True)
    work.mkdir()
    status, ref_seconds = run(cmd(ref_dir / name, a))
    if status != "completed":
        return {"stage": stage, "error": f"reference run {status}"}
    t_min, t_max = (a.t_min, a.t_max) if a.t_min is not None else (a.window[0] * ref_seconds,
                                                                   a.window[1] * ref_seconds)
    tries, t0, completed_same, left_after = [], time.monotonic(), [], []
    while sum(s == "killed" for s, _ in tries) < a.kills:
        at = rng.uniform(t_min, t_max)
        status, seconds = run(cmd(work / name, a), timeout=at)
        tries.append((status, round(seconds, 2)))
        if status.startswith("failed"):
            break
        if status == "completed":  # finished before its kill (it resumed far enough): check it, then start over,
            completed_same.append(same(work / name, ref_dir / name))  # so that every kill hits a run in progress
            left_after.extend(junk(work))
            remove(work / name)
    resumed_from = progress(stage, work / name)
    final, final_seconds = run(cmd(work / name, a))
    out = work / name
    identical = final == "completed" and same(out, ref_dir / name) and all(completed_same)
    left = [str(p.relative_to(work)) for p in work.iterdir() if p != out] + junk(work) + left_after
    return {
        "stage": stage, "workers": a.workers, "kill_window_s": [round(t_min, 1), round(t_max, 1)],
        "final_run_resumed_from": resumed_from,
        "kills": sum(s == "killed" for s, _ in tries),
        "completed_before_kill": sum(s == "completed" for s, _ in tries),
        "completed_before_kill_identical": sum(completed_same),
        "failed": [s for s, _ in tries if s.startswith("failed")],
        "final_run": final, "final_run_s": round(final_seconds, 1), "uninterrupted_run_s": round(ref_seconds, 1),
        "campaign_s": round(time.monotonic() - t0, 1), "identical_to_uninterrupted": identical,
        "leftover_files": sorted(set(left)),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("stage", help=f"{' | '.join(STAGES)} | all, or a comma-separated list")
    ap.add_argument("--kills", type=int, default=20)
    ap.add_argument("--window", type=float, nargs=2, default=(0.1, 0.9), metavar=("LO", "HI"),
                    help="kill after U(LO, HI) x the uninterrupted run's seconds")
    ap.add_argument("--min", type=float, default=None, dest="t_min", help="kill window start, s (instead)")
    ap.add_argument("--max", type=float, default=None, dest="t_max", help="kill window end, s")
    ap.add_argument("--episodes", type=int, default=12, help="collect: episodes (others' source: the same)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--objects", default="train")
    ap.add_argument("--expert", default="deadline")
    ap.add_argument("--image-size", type=int, default=32)
    ap.add_argument("--nerf-iters", type=int, default=300)
    ap.add_argument("--train-steps", type=int, default=400)
    ap.add_argument("--ckpt-every", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0, help="seed of the kill times")
    ap.add_argument("--keep", action="store_true", help="keep the work folder (printed)")
    a = ap.parse_args()
    if (a.t_min is None) != (a.t_max is None):
        ap.error("give both --min and --max, or neither")
    stages = STAGES if a.stage == "all" else tuple(a.stage.split(","))
    if set(stages) - set(STAGES):
        ap.error(f"unknown stage {sorted(set(stages) - set(STAGES))}: use {', '.join(STAGES)} or all")
    rng = random.Random(a.seed)
    root = Path(tempfile.mkdtemp(prefix=f"spartn-kill-{a.stage}-"))
    ok = True
    for stage in stages:
        summary = campaign(stage, root, a, rng)
        if a.keep:
            summary["folder"] = str(root / stage)
        print(json.dumps(summary), flush=True)
        ok &= bool(summary.get("identical_to_uninterrupted")) and not summary.get("leftover_files") and not \
            summary.get("failed") and "error" not in summary
    if not a.keep:
        shutil.rmtree(root, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
