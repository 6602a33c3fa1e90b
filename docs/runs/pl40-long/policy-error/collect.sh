cd /work
C="env PYTHONPATH=/work/snapL /work/main/.venv/bin/python -c 'from spartn.cli import main; main()'"
date -u +%T
eval $C collect --objects heldout-ood-long --episodes 26 --seed 7 --expert deadline --close depth --workers 2 --out runs/perr/ood-long-demos.hdf5
eval $C collect --objects heldout-ood-long --episodes 26 --seed 7 --expert deadline --close depth --workers 2 --dart --out runs/perr/ood-long-dart.hdf5
date -u +%T
for m in bc dart; do for s in 0 1 2 3; do for f in demos dart; do
  echo "== $m $s $f"; eval $C policy-error runs/pl40-long/policies/$m/seed_$s/checkpoint.pt --data runs/perr/ood-long-$f.hdf5 --json runs/perr/$m$s-$f.json
done; done; done
date -u +%T
