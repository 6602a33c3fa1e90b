#!/usr/bin/env bash
# Warm-started DAgger at 10 demos: round 0 is BC seed s's step-6,000 policy (its last-stable weights, runs/bc<s>_last.pt),
# then 2 rounds x 20 rollouts on train objects, relabels at steps 6-11, each round fine-tuning the previous round's
# policy 2,000 steps on D + relabels (keep = last-stable), then 104 held-out OOD episodes on pl10d's scenes.
# Usage: dagger_warm.sh RUNS SEED...   (RUNS holds pl10d/ and bc<s>_last.pt)
set -euo pipefail
runs=$1; shift
for s in "$@"; do
  spartn dagger --data "$runs/pl10d/collect/demos.hdf5" --objects train --rounds 2 --episodes-per-round 20 \
    --steps 2000 --seed "$s" --init-policy "$runs/bc${s}_last.pt" --warm-start --time-input --horizon 20 \
    --label-steps 6,12 --out "$runs/dagger10w/seed_$s" --quiet
  spartn eval --policy "$runs/dagger10w/seed_$s/checkpoint.pt" --objects heldout-ood --trials 8 --seed 1000 \
    --out "$runs/dagger10w-eval/seed_$s" --close depth --workers 1 --quiet
done
