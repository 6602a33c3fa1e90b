#!/usr/bin/env bash
# pl10d2: paper-lite at 10 + 10 demos, BC and DART, 6000 steps, OOD only; two phases (seeds 0,1 then 0-3).
cd /work
run() {
PYTHONPATH=/work/snapR /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment paper-lite --out runs/pl10d2 \
  --set "methods.run=['bc','dart']" --set eval.videos=0 --set train.steps=6000 --set collect.episodes=10 \
  --set collect.dart_episodes=10 --set "eval.sets=['heldout-ood']" "$@"
}
echo "phase A start $(date -u +%FT%TZ)"
run --set "experiment.seeds=[0,1]"; echo "phase A rc=$? $(date -u +%FT%TZ)"
mkdir -p runs/pl10d2-A && cp runs/pl10d2/{results.md,results.json,timings.json} runs/pl10d2-A/
run; echo "phase B rc=$? $(date -u +%FT%TZ)"
