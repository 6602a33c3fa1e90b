#!/bin/bash
# BC seed s trained straight for 6,000 steps (the recipe, time input on, paper-lite-depth's demos), then evaluated on
# paper-lite-depth's 104 OOD scenes with the depth close. Usage: bash bc_6000.sh RUN OUT SEED...
# (RUN: paper-lite-depth's run folder; OUT/seed_<s>/heldout-ood/results.json is summarize.py's method layout.)
set -euo pipefail
run=$1 out=$2
shift 2
for s in "$@"; do
  spartn train --data "$run/collect/demos.hdf5" --out "$out/seed_$s" --steps 6000 --seed "$s" --time-input \
    --ckpt-every 6000 --quiet
  spartn eval --policy "$out/seed_$s/checkpoint.pt" --objects heldout-ood --trials 8 --seed 1000 \
    --out "$out/seed_$s/heldout-ood" --close depth --workers 1 --quiet
done
