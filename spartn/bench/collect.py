"""``spartn bench collect``: demonstration collection speed and wrist-camera render time, on this machine."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from spartn.data import load_demos
from spartn.sim.collect import collect as run_collect
from spartn.sim.scene import GraspScene, SceneConfig


def bench_collect(objs, episodes: int = 20, seed: int = 0, dart: bool = False, workers: int = 1) -> dict:
    """Episodes/s and steps/s of :func:`spartn.sim.collect.collect` on ``objs`` (a resolved object list), and
    the ms of one ``observe`` and one oracle ``render_wrist`` (mean of 20)."""
    with GraspScene(SceneConfig()) as scene:
        scene.reset(objs[0], seed)
        scene.observe()
        t0 = time.perf_counter()
        for _ in range(20):
            scene.observe()
        obs_ms = (time.perf_counter() - t0) / 20 * 1e3
        T = scene.ee_pose() @ scene.T_ee_cam
        t0 = time.perf_counter()
        for _ in range(20):
            scene.render_wrist(T)
        oracle_ms = (time.perf_counter() - t0) / 20 * 1e3
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        path = run_collect(objs, episodes, seed, Path(tmp) / "bench.hdf5", dart=dart, workers=workers, quiet=True)
        wall = time.perf_counter() - t0
        demos, _ = load_demos(path, images=False)
    steps = sum(len(d) for d in demos)
    return {
        "episodes": episodes, "workers": workers, "dart": dart, "wall_s": round(wall, 2),
        "episodes_per_s": round(episodes / wall, 3), "steps_per_s": round(steps / wall, 1),
        "success_rate": float(np.mean([bool(d.success) for d in demos])),
        "observe_ms": round(obs_ms, 2), "render_wrist_ms": round(oracle_ms, 2),
        "projected_200_demos_s": round(200 / (episodes / wall), 1),
    }
