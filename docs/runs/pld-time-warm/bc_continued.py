"""The warm DAgger's control: BC seed s fine-tuned twice more on D alone, as warm DAgger's two rounds are but with
no relabels (the same 2 × 2,000 steps, recipe, seed and fresh optimizer per round), then evaluated on
paper-lite-depth's 104 held-out OOD scenes with the depth close.

``python bc_continued.py RUN OUT SEED...``: RUN is paper-lite-depth's run folder (its demos and BC policies).
Writes OUT/seed_<s>/round_<r>/ (training) and OUT/seed_<s>/heldout-ood/results.json (the runner's layout, so
summarize.py reads it as a method folder).
"""
import sys
from pathlib import Path

from spartn.eval.rollout import evaluate
from spartn.policy import TrainConfig, train

run, out = Path(sys.argv[1]), Path(sys.argv[2])
for seed in (int(s) for s in sys.argv[3:]):
    ckpt = run / "policies" / "bc" / f"seed_{seed}" / "checkpoint.pt"
    for r in (1, 2):
        ckpt = train(TrainConfig(data=run / "collect" / "demos.hdf5", out=out / f"seed_{seed}" / f"round_{r}",
                                 steps=2000, seed=seed, time_input=True, horizon=20, ckpt_every=2000, quiet=True,
                                 init=ckpt))
    result = evaluate(ckpt, "heldout-ood", trials=8, seed=1000, out_dir=out / f"seed_{seed}" / "heldout-ood",
                      workers=1, quiet=True, close="depth")
    print(seed, result["success_rate"], flush=True)
