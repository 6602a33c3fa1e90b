"""Evaluate the last-step weights (``raw_model``) of every qds-recipe policy whose checkpoint kept other weights
(``keep = "best-valid"``), on the runner's scenes: ``python last_weights.py RUN`` writes RUN/eval-last/M/seed_S/.

The runner's evaluation of the same policy is RUN/eval/M/seed_S/heldout-ood (eval seed 1000, 8 trials per OOD
object, GA-DDPG's depth close), so the two differ only in the weights.
"""
import subprocess
import sys
from pathlib import Path

import torch

run = Path(sys.argv[1])
for ckpt_path in sorted(run.glob("policies/*/seed_*/checkpoint.pt")):
    method, seed = ckpt_path.parts[-3], ckpt_path.parts[-2]
    ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
    print(f"{method} {seed}: kept step {ckpt.get('kept_step')} of {ckpt['step']}", flush=True)
    if method == "dagger" or ckpt.get("kept_step", ckpt["step"]) == ckpt["step"]:
        continue  # DAgger's rounds were driven by the kept weights: its last weights are not a separate run
    out = run / "eval-last" / method / seed
    if (out / "heldout-ood" / "results.json").exists():
        continue
    last = out / "last.pt"
    last.parent.mkdir(parents=True, exist_ok=True)
    torch.save({**ckpt, "model": ckpt["raw_model"], "kept_step": ckpt["step"]}, last)
    subprocess.run([sys.executable, "-c", "from spartn.cli import main; main()", "eval", "--policy", str(last),
                    "--objects", "heldout-ood", "--trials", "8", "--seed", "1000", "--close", "depth",
                    "--workers", "2", "--quiet", "--out", str(out / "heldout-ood")], check=True,
                   stdout=subprocess.DEVNULL)
