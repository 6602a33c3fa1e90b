#!/bin/bash
# Copies each row's small outputs here (after labels.sh, labels2.sh, labels3.sh and labels4.sh): runs/ROW/* -> ROW-*.
set -e
for D in rs-d8-future rs-d8-deadline rs-d8-oracle-future rs-d8-oracle-deadline rs-d8-a005 rs-d8-deadline-a005 rs-d8-deadline-aauto rs-d8-expert rs-d8-oracle-expert rs-d8-aauto; do
  [ -f /work/runs/$D/results.json ] || continue
  for f in results.md results.json timings.json config.json; do cp /work/runs/$D/$f /work/main/docs/runs/rs-d8-labels/$D-$f; done
done
