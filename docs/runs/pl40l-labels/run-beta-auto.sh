#!/usr/bin/env bash
# The deadline row with beta auto (the demos' p90 translation a step) instead of 3 mm, alpha 0.2: does a DART-sized
# translation perturbation close SPARTN's gap to DART? pl40-long's collect/BC/evals and the paper row's fields hard-linked.
cd /work
echo "bauto start $(date -u +%FT%TZ)"
PYTHONPATH=/work/snapPL /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out runs/pl40l-deadline-bauto \
  --set "methods.run=['bc','spartn']" --set eval.videos=0 --set train.steps=6000 --set collect.objects=train-long \
  --set "eval.sets=['heldout-ood-long']" --set "augment.label=deadline" --set augment.beta=auto
echo "bauto rc=$? $(date -u +%FT%TZ)"
