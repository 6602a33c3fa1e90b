cd /work
for m in bc dart; do for s in 0 1 2 3; do for f in demos dart; do
  env PYTHONPATH=/work/snapL /work/main/.venv/bin/python -c 'from spartn.cli import main; main()' policy-error runs/pl40-long/policies/$m/seed_$s/checkpoint.pt --data runs/perr/ood-long-$f.hdf5 --json > runs/perr/$m$s-$f.json
done; done; done
date -u +%T
