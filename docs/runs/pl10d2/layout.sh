#!/usr/bin/env bash
# Committed evaluations laid out as spartn compare's method folders, under /work/cmp.
set -euo pipefail
D=/work/main/docs/runs
for m in bc dart; do for s in 0 1 2 3; do
  mkdir -p /work/cmp/st/$m/seed_$s/heldout-ood
  src=$D/pl10d-stable/last/$m$s.json; [ "$m$s" = dart1 ] && src=$D/pl10d-stable/dart1_stable_results.json
  cp "$src" /work/cmp/st/$m/seed_$s/heldout-ood/results.json
done; done
for m in bc dart; do for s in 0 1; do
  mkdir -p /work/cmp/cut/$m/seed_$s/heldout-ood
  cp $D/idle-tails/cut-$m$s.json /work/cmp/cut/$m/seed_$s/heldout-ood/results.json
done; done
