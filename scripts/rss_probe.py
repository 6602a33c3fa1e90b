#!/usr/bin/env python
"""Memory of one long evaluation in one process: RSS against episodes finished (issue 20).

    python scripts/rss_probe.py --episodes 2000 [--policy random] [--max-steps 5] [--no-recycle] [--out FILE]

Runs ``spartn.eval.rollout.evaluate`` in-process (``workers=1``: one process, as each of the runner's evaluation
jobs) on the held-out OOD objects and samples the process's resident memory (``VmRSS``) every ``--every`` finished
episodes, counted from the per-trial resume files. By default the evaluation builds a fresh scene every
``RECYCLE_EPISODES`` episodes, as it does; ``--no-recycle`` keeps one scene for all of them, which shows the growth
that recycling removes. ``--max-steps`` shortens episodes: the growth comes from scene resets, not from steps.
Prints one JSON line: RSS at the first sample and at the end, the peak, and MB per 1,000 episodes (least-squares
slopes over all samples and over the second half, past the warm-up).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np


def rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status (Linux only)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--episodes", type=int, default=2000)
    ap.add_argument("--policy", default="random", help="random | expert | a checkpoint")
    ap.add_argument("--objects", default="heldout-ood")
    ap.add_argument("--max-steps", type=int, default=5)
    ap.add_argument("--every", type=int, default=100, help="sample RSS every K finished episodes")
    ap.add_argument("--no-recycle", action="store_true", help="one scene for every episode")
    ap.add_argument("--out", type=Path, help="also write the samples here (JSON)")
    a = ap.parse_args()

    import spartn.eval.rollout as rollout
    from spartn.sim.objects import resolve_objects

    if a.no_recycle:
        rollout.RECYCLE_EPISODES = 10**12
    n_obj = len(resolve_objects(a.objects))
    trials = math.ceil(a.episodes / n_obj)
    work = Path(tempfile.mkdtemp(prefix="spartn-rss-"))
    failure: list[BaseException] = []

    def run() -> None:
        try:
            rollout.evaluate(a.policy, a.objects, trials=trials, seed=0, out_dir=work, workers=1, quiet=True,
                             max_steps=a.max_steps)
        except BaseException as err:  # noqa: BLE001 (reported by the main thread)
            failure.append(err)

    t0 = time.monotonic()
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    samples, parts = [], rollout.trials_dir(work)
    next_at = a.every
    while thread.is_alive():
        time.sleep(0.2)
        done = len(list(parts.glob("*.json"))) if parts.exists() else 0
        if done >= next_at:
            samples.append({"episodes": done, "rss_mb": round(rss_mb(), 1), "s": round(time.monotonic() - t0, 1)})
            print(json.dumps(samples[-1]), file=sys.stderr, flush=True)
            next_at = (done // a.every + 1) * a.every
    if failure:
        raise failure[0]
    ep = np.array([s["episodes"] for s in samples], float)
    mb = np.array([s["rss_mb"] for s in samples], float)
    slope = float(np.polyfit(ep, mb, 1)[0] * 1000) if len(samples) > 1 else float("nan")
    late = ep >= ep.max() / 2 if len(samples) else ep > 0  # past the warm-up (imports, first loads, allocator)
    slope_late = float(np.polyfit(ep[late], mb[late], 1)[0] * 1000) if late.sum() > 1 else float("nan")
    summary = {
        "episodes": n_obj * trials, "policy": a.policy, "objects": a.objects, "max_steps": a.max_steps,
        "recycle_every": None if a.no_recycle else rollout.RECYCLE_EPISODES,
        "rss_first_mb": samples[0]["rss_mb"] if samples else None, "rss_last_mb": samples[-1]["rss_mb"] if samples
        else None, "rss_peak_mb": float(mb.max()) if samples else None,
        "mb_per_1000_episodes": round(slope, 2), "mb_per_1000_episodes_second_half": round(slope_late, 2),
        "seconds": round(time.monotonic() - t0, 1),
    }
    if a.out:
        a.out.write_text(json.dumps({"summary": summary, "samples": samples}, indent=2))
    print(json.dumps(summary))
    import shutil

    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
