#!/bin/bash
# PickPlaceCan at 8 demos put BC at 1 % and 0 % (robosuite-ppc8, 2 seeds x 100) and DAgger's rollouts at 0-5 %:
# every method at the floor. Does 32 demos lift BC off it? BC only, 2 seeds x 100 placements. Then the BC recipe
# probe on robosuite-d8 (docs/runs/rs-d8-labels/recipe.sh's rows). Code 751f8a4, snapshot /work/snap46.
cd /work
sleep 30; while pgrep -f labels4.sh > /dev/null; do sleep 20; done
run() { D=$1; shift; /usr/bin/time -f "$D %e s wall" env PYTHONPATH=/work/snap46 MUJOCO_GL=egl /work/main/.venv/bin/python -c "from spartn.cli import main; main()" experiment robosuite-lite --out runs/$D "$@"; }
run robosuite-ppc32-bc --set collect.episodes=32 --set collect.dart_episodes=8 --set collect.objects=robosuite:PickPlaceCan --set "eval.sets=['robosuite:PickPlaceCan']" --set collect.close=policy --set "dagger.label_steps=[0,60]" --set "methods.run=['bc']" --set "experiment.seeds=[0,1]"
run rs-d8-bc-cosine --set "methods.run=['bc']" --set train.lr_schedule=cosine
run rs-d8-bc-ema --set "methods.run=['bc']" --set train.ema=0.999
# Measured (2026-12-22 01:21-01:43, 1,308 s wall): collect 32 demos 94 s (expert 31/32, 889 steps), 16 held-out DART
# demos 45 s, 2 BC policies 207 s, eval 2 x 100 placements 952 s. BC: 8.5 +- 2.5 (seed 0 11 %, seed 1 6 %); every
# failure ran to the 60-step cap; 45 % of them never asked to close. Offline error on held-out DART states: 20.3 mm /
# 2.1 deg, gripper disagreement 10.4 %. Four times the demos lift BC from 0.5 % (robosuite-ppc8) to 8.5 %: still at
# the floor, so the profile's protocol on PickPlaceCan would measure nothing at either count.
