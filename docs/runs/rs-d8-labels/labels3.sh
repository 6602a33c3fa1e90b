#!/bin/bash
# issue 17 on robosuite-d8 (hard-linked demos, fields, BC): deadline at alpha 0.05 and alpha auto (beta 3 mm); code 7f0ace1 snapshot /work/snapL2
cd /work
run() { D=$1; shift; /usr/bin/time -f "$D %e s wall" env PYTHONPATH=/work/snapL2 MUJOCO_GL=egl /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment robosuite-lite --out runs/$D "$@"; }
run rs-d8-deadline-a005 --set "methods.run=['bc','spartn']" --set augment.label=deadline --set augment.alpha=0.05
run rs-d8-deadline-aauto --set "methods.run=['bc','spartn']" --set augment.label=deadline --set augment.alpha=auto
