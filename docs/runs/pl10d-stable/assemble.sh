#!/usr/bin/env bash
# Lays the re-evaluated weights out as method folders `spartn compare` reads (RUN/eval/METHOD/seed_<s>/<set>/).
#   runs/pl10d-last/eval/{bc,dart}/seed_<s>:   each policy's step-6,000 weights (raw_model), keep = last
#   runs/pl10d-stable/eval/{bc,dart}/seed_<s>: keep = last-stable (DART seed 1 retrained: its rule keeps step 5,250;
#                                               every other run's last check is stable, so its weights are the last)
set -euo pipefail
cd "${1:-/work}"
for m in bc dart; do
  for s in 0 1 2 3; do
    for run in pl10d-last pl10d-stable; do
      mkdir -p runs/$run/eval/$m/seed_$s/heldout-ood
    done
    cp runs/${m}${s}_last/results.json runs/pl10d-last/eval/$m/seed_$s/heldout-ood/results.json
    src=runs/${m}${s}_last/results.json
    [ "$m$s" = dart1 ] && src=runs/dart1_stable_eval/results.json
    cp "$src" runs/pl10d-stable/eval/$m/seed_$s/heldout-ood/results.json
  done
done
