"""Which check keep = last-stable keeps in each of pl10d's eight runs, from their train_log.jsonl: the window of a
check is the mean training loss of the records since the previous check (10 records of 25 steps each), and the
kept check is the last one whose window is within STABLE_FACTOR of the lowest window so far.
Usage: python kept_steps.py RUNS/pl10d > kept_steps.json"""
import json
import sys
from pathlib import Path

from spartn.policy.trainer import STABLE_FACTOR

root = Path(sys.argv[1])
out = {}
for method in ("bc", "dart"):
    for seed in range(4):
        log = [json.loads(line) for line in open(root / f"policies/{method}/seed_{seed}/train_log.jsonl")]
        floor, window, kept, ratios = float("inf"), [], None, {}
        for r in log:
            window.append(r["loss"])
            if "valid_loss" in r:
                w = sum(window) / len(window)
                floor, window = min(floor, w), []
                ratios[r["step"]] = round(w / floor, 2)
                if w <= STABLE_FACTOR * floor:
                    kept = r["step"]
        out[f"{method}/seed_{seed}"] = {"kept_step": kept, "last_step": log[-1]["step"],
                                        "largest_ratio_after_step_1000": max(v for k, v in ratios.items() if k > 1000),
                                        "last_ratio": ratios[log[-1]["step"]]}
json.dump(out, sys.stdout, indent=1)
print()
