#!/bin/bash
# robosuite-ppc8 resumed for the evaluations the first stop skipped: every method's seed 0 (DART, SPARTN, SPARTN-oracle,
# DAgger; BC's is cached). Code 751f8a4 (snapshot /work/snap46: the profile's label was still the paper's, and
# augment.label=paper keys as it did), after rs-d8-bc-cosine.
cd /work
while pgrep -f "out runs/rs-d8-bc-cosine" > /dev/null; do sleep 20; done
/usr/bin/time -f "robosuite-ppc8 seed 0 %e s wall" env PYTHONPATH=/work/snap46 MUJOCO_GL=egl /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment robosuite-lite --out runs/robosuite-ppc8 --set collect.episodes=8 --set collect.dart_episodes=8 --set collect.objects=robosuite:PickPlaceCan --set "eval.sets=['robosuite:PickPlaceCan']" --set collect.close=policy --set "dagger.label_steps=[0,60]" --set "experiment.seeds=[0]" --set augment.label=paper
