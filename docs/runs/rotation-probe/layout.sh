#!/usr/bin/env bash
# This folder's evaluations laid out as spartn compare's method folders, under /work/cmp/rot.
set -euo pipefail
D=$(cd "$(dirname "$0")" && pwd)
for m in bc dart bc-norot dart-norot; do for s in 0 1; do
  mkdir -p /work/cmp/rot/$m/seed_$s/heldout-ood
  f=${m%-norot}$s; [ "$m" != "${m%-norot}" ] && f=$f-norot
  cp "$D/$f.json" /work/cmp/rot/$m/seed_$s/heldout-ood/results.json
done; done
