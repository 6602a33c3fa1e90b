#!/usr/bin/env bash
# Issue 17 on the bundled benchmark's -long paper-lite (pl40-long's demos, BC policies and BC evaluations hard-linked):
# SPARTN (NeRF) with the paper's label, then with the deadline label (the paper row's fields hard-linked).
cd /work
run() {
PYTHONPATH=/work/snapPL /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out "runs/$1" \
  --set "methods.run=['bc','spartn']" --set eval.videos=0 --set train.steps=6000 --set collect.objects=train-long \
  --set "eval.sets=['heldout-ood-long']" --set "augment.label=$2"
}
echo "paper start $(date -u +%FT%TZ)"
run pl40l-paper paper; echo "paper rc=$? $(date -u +%FT%TZ)"
cp -al runs/pl40l-paper/nerfs runs/pl40l-deadline/
echo "deadline start $(date -u +%FT%TZ)"
run pl40l-deadline deadline; echo "deadline rc=$? $(date -u +%FT%TZ)"
