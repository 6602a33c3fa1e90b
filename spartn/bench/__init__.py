"""Measurements of the library stages, one layer above them (DESIGN §4): everything that needs the simulator, or
times a stage, to say how well it works.

* :mod:`spartn.bench.nerf` — the oracle audit of fields (``spartn audit-nerf``) and ``spartn bench nerf``;
* :mod:`spartn.bench.poses` — ``spartn bench poses`` (COLMAP vs calibration vs truth, NeRF PSNR on each);
* :mod:`spartn.bench.augment` — ``spartn bench augment`` (frames/s of each synthesizer);
* :mod:`spartn.bench.policy` — ``spartn bench policy`` (act latency, training steps/s);
* :mod:`spartn.bench.collect` — ``spartn bench collect`` (collection and render speed);
* :mod:`spartn.bench.cost` — ``spartn bench cost`` (a profile's work per stage at measured per-unit costs);
* :mod:`spartn.bench.gpu` — ``scripts/gpu_check.sh`` (the GPU smoke check: fields, renders and BC on CUDA, timed);
* :mod:`spartn.bench.scenes` — synthetic PyBullet scenes with ground truth, the fixtures of the stage tests.

The library stages (``data``, ``poses``, ``nerf``, ``augment``, ``policy``) never import this package.
Import submodules directly; this package imports nothing.
"""
