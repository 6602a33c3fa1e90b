#!/usr/bin/env bash
# After pl40l.sh: the deadline row's exact-render twin (spartn-oracle) in the same run folder (its BC, collect cached).
cd /work
while pgrep -f pl40l.sh > /dev/null; do sleep 20; done
echo "oracle start $(date -u +%FT%TZ)"
PYTHONPATH=/work/snapPL /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out runs/pl40l-deadline \
  --set "methods.run=['bc','spartn','spartn-oracle']" --set eval.videos=0 --set train.steps=6000 --set collect.objects=train-long \
  --set "eval.sets=['heldout-ood-long']" --set "augment.label=deadline"
echo "oracle rc=$? $(date -u +%FT%TZ)"
