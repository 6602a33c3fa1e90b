#!/bin/bash
# Copies each row's small outputs here (run from /work, after labels.sh and labels2.sh).
set -e
for D in rs-d8-future rs-d8-deadline rs-d8-oracle-future rs-d8-oracle-deadline rs-d8-a005 rs-d8-deadline-a005 rs-d8-deadline-aauto; do
  [ -f runs/$D/results.json ] || continue
  for f in results.md results.json timings.json config.json; do cp runs/$D/$f docs/runs/rs-d8-labels/$D-$f; done
done
