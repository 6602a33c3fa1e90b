#!/bin/bash
# Train pl10d's config (keep = last-stable) on the cut demos, then evaluate on pl10d's 104 held-out OOD scenes.
#   bash train_eval.sh RUNS METHOD SEED...      (METHOD bc -> RUNS/idle/demos.hdf5, dart -> RUNS/idle/dart.hdf5)
set -e
runs=$1; m=$2; shift 2
data=$runs/idle/demos.hdf5; [ "$m" = dart ] && data=$runs/idle/dart.hdf5
for s in "$@"; do
  out=$runs/idle/policies/$m/seed_$s
  python - "$runs" "$m" "$s" "$data" "$out" <<'PY'
import json, sys
from spartn.policy import TrainConfig, train
runs, m, s, data, out = sys.argv[1:]
c = json.load(open(f"{runs}/pl10d/policies/{m}/seed_{s}/config.json"))["train"]
c.update(data=data, out=out, keep="last-stable", quiet=True)
for k in ("head_hidden", "conv_channels", "conv_fc"):
    c[k] = tuple(c[k])
print(train(TrainConfig(**c)))
PY
  spartn eval --policy $out/checkpoint.pt --objects heldout-ood --trials 8 --seed 1000 \
    --out $runs/idle/eval/$m/seed_$s/heldout-ood --close depth --workers 1 --quiet
done
