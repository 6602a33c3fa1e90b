#!/bin/bash
# issue 17 on robosuite-d8 (hard-linked demos, fields, BC), after the PickPlaceCan run: the simulator-only `expert`
# rule with both synthesizers, and the paper's rule at alpha auto. Code 236756d, snapshot /work/snap45.
cd /work
while pgrep -f "out runs/robosuite-ppc8" > /dev/null; do sleep 20; done
run() { D=$1; shift; /usr/bin/time -f "$D %e s wall" env PYTHONPATH=/work/snap45 MUJOCO_GL=egl /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment robosuite-lite --out runs/$D "$@"; }
run rs-d8-expert --set "methods.run=['bc','spartn']" --set augment.label=expert
run rs-d8-oracle-expert --set "methods.run=['bc','spartn-oracle']" --set augment.label=expert
run rs-d8-aauto --set "methods.run=['bc','spartn']" --set augment.alpha=auto
