#!/usr/bin/env bash
# pl40: paper-lite's 40 + 40 demos (fresh, idle tails fixed), BC and DART trained 6,000 steps, OOD, seeds 0 and 1.
cd /work
while pgrep -f pl10ds.sh > /dev/null; do sleep 20; done
echo "start $(date -u +%FT%TZ)"
PYTHONPATH=/work/snapR /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out runs/pl40 \
  --set "methods.run=['bc','dart']" --set eval.videos=0 --set train.steps=6000 --set "eval.sets=['heldout-ood']" \
  --set "experiment.seeds=[0,1]"
echo "rc=$? $(date -u +%FT%TZ)"
