#!/bin/bash
# issue 17 label rules on robosuite-d8's demos, fields and BC (hard-linked), code 7f0ace1 snapshot /work/snapL2
cd /work
for L in future deadline; do
  /usr/bin/time -f "$L %e s wall" env PYTHONPATH=/work/snapL2 MUJOCO_GL=egl /work/main/.venv/bin/python -c "from spartn.cli import main; main()" \
    experiment robosuite-lite --out runs/rs-d8-$L --set "methods.run=['bc','spartn']" --set augment.label=$L
done
