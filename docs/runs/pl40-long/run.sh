#!/usr/bin/env bash
# pl40-long: pl40's protocol on the -long objects (train-long demos; held-out OOD-long and ID-long), BC and DART.
cd /work
run() { PYTHONPATH=/work/snapL /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out runs/pl40-long \
  --set "methods.run=['bc','dart']" --set eval.videos=0 --set train.steps=6000 --set collect.objects=train-long \
  --set "eval.sets=['heldout-ood-long','heldout-id-long']" "$@"; }
echo "A start $(date -u +%FT%TZ)"
run --set "experiment.seeds=[0,1]"
echo "A rc=$? $(date -u +%FT%TZ)"
cp runs/pl40-long/results.md runs/pl40-long/results-A.md; cp runs/pl40-long/timings.json runs/pl40-long/timings-A.json
echo "B start $(date -u +%FT%TZ)"
run
echo "B rc=$? $(date -u +%FT%TZ)"
