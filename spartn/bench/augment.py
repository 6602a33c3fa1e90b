"""``spartn bench augment``: augmented frames per second for each synthesizer on this machine.

Timed region per demo: ``augment_demo`` (noise, labels, rendering, splicing, encoding) — the synthesizer's
``fit`` (NeRF training, scene rebuild) is timed separately as ``fit_seconds``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import torch

from spartn.augment.pipeline import AugmentParams
from spartn.augment.run import fit_and_augment
from spartn.augment.synthesizers import make_synthesizer
from spartn.data import load_demos


def bench_augment(data=None, demos: int = 2, n_aug: int = 20, synths=("homography", "oracle", "nerf"), seed=0,
                  renderer: str = "splat"):
    """Returns ``{"frames_per_second": {synth: fps}, "fit_seconds": {synth: s}, "image_size", "threads", ...}``.

    ``renderer`` is the NeRF synthesizer's (``splat``: baked points, its bake counted in ``fit_seconds``;
    ``volume``: ray marching every pixel).
    """
    with tempfile.TemporaryDirectory() as tmp:
        if data is None:
            from spartn.sim.collect import collect

            data = collect("train", episodes=demos, seed=seed, out=Path(tmp) / "demos.hdf5", quiet=True)
        loaded, meta = load_demos(data)
        loaded = loaded[:demos]
        fps, fit_s = {}, {}
        params = AugmentParams(n_aug=n_aug, seed=seed)
        for name in synths:
            synth = make_synthesizer(name, renderer=renderer)
            frames, render_t, fit_t = 0, 0.0, 0.0
            for demo in loaded:
                out, stats = fit_and_augment(demo, meta, synth, params)
                render_t += stats["augment_seconds"]
                fit_t += stats["fit_seconds"]
                frames += len(out)
            fps[name] = round(frames / render_t, 1) if render_t else None
            fit_s[name] = round(fit_t / max(len(loaded), 1), 2)
    return {
        "frames_per_second": fps,
        "fit_seconds_per_demo": fit_s,
        "image_size": [int(meta.camera.height), int(meta.camera.width)],
        "n_aug": n_aug,
        "nerf_renderer": renderer,
        "demos": len(loaded),
        "threads": torch.get_num_threads(),
        "cpus": os.cpu_count(),
        "device": "cuda" if torch.cuda.is_available() else "cpu",
        "numpy": np.__version__,
    }
