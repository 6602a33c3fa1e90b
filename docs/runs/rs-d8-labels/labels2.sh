#!/bin/bash
# issue 17 on robosuite-d8 (hard-linked demos, fields, BC), after labels.sh; code 7f0ace1 snapshot /work/snapL2
cd /work
while pgrep -f labels.sh > /dev/null; do sleep 10; done
run() { D=$1; shift; /usr/bin/time -f "$D %e s wall" env PYTHONPATH=/work/snapL2 MUJOCO_GL=egl /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment robosuite-lite --out runs/$D "$@"; }
run rs-d8-oracle-future --set "methods.run=['bc','spartn-oracle']" --set augment.label=future
run rs-d8-oracle-deadline --set "methods.run=['bc','spartn-oracle']" --set augment.label=deadline
run rs-d8-a005 --set "methods.run=['bc','spartn']" --set augment.alpha=0.05
