#!/usr/bin/env bash
# pl10ds: pl10d2's DART with collect.dart_seed=0 (DART's demos on the expert demos' own objects and start scenes).
cd /work
echo "start $(date -u +%FT%TZ)"
PYTHONPATH=/work/snapR /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out runs/pl10ds \
  --set "methods.run=['dart']" --set eval.videos=0 --set train.steps=6000 --set collect.episodes=10 \
  --set collect.dart_episodes=10 --set collect.dart_seed=0 --set "eval.sets=['heldout-ood']"
echo "rc=$? $(date -u +%FT%TZ)"
