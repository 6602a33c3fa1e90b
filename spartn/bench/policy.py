"""``spartn bench policy``: measured latency of π's ``act`` (the real-time loop) and BC training speed.

Not a stage of Algorithm 1 itself; it checks that line 19's policy runs within the control budget
(target ≤ 10 ms per ``act`` on one CPU thread for the conv encoder at 96×96).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from spartn.geometry import DEFAULT_ACTION_SCALE
from spartn.policy.data import MixedSampler, SampleSet, TrainingData, measure_loader
from spartn.policy.inference import Policy
from spartn.policy.model import BCPolicy, PolicyConfig
from spartn.policy.trainer import TrainConfig, train


def _random_set(n: int, size: int, rng: np.random.Generator) -> SampleSet:
    actions = np.column_stack([rng.uniform(-1, 1, (n, 6)), np.where(rng.random(n) < 0.5, -1.0, 1.0)])
    return SampleSet(
        images=torch.from_numpy(rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8)),
        actions=torch.from_numpy(actions.astype(np.float32)),
        T_world_ee=torch.eye(4).repeat(n, 1, 1),
        steps=torch.from_numpy(np.arange(n, dtype=np.int64) % 20),
    )


def bench_policy(
    encoder: str = "conv",
    image_size: int = 96,
    act_calls: int = 200,
    train_steps: int = 20,
    batch: int = 64,
    checkpoint: str | Path | None = None,
    seed: int = 0,
    train_threads: int = 1,
) -> dict:
    """Time ``Policy.act`` (1 thread, median over ``act_calls`` after warm-up) and ``train`` steps/s.

    Returns a JSON-able dict: ``act_ms_median``, ``act_ms_p90``, ``train_steps_per_s``,
    ``loader_samples_per_s``, and the settings measured.
    """
    rng = np.random.default_rng(seed)
    threads_before = torch.get_num_threads()
    if checkpoint is not None:
        policy = Policy.load(checkpoint, threads=1)
        image_size = policy.image_size[0]
        encoder = policy.config.encoder
    else:
        torch.manual_seed(seed)
        policy = Policy(BCPolicy(PolicyConfig(encoder=encoder, image_size=(image_size, image_size))),
                        DEFAULT_ACTION_SCALE, threads=1)
    H, W = policy.image_size
    images = rng.integers(0, 256, (act_calls + 10, H, W, 3), dtype=np.uint8)
    T = np.eye(4)
    for img in images[:10]:
        policy.act(img, T, step=0)  # the step only matters to a checkpoint with the time input
    times = []
    for img in images[10:]:
        t0 = time.perf_counter()
        policy.act(img, T, step=0)
        times.append(1e3 * (time.perf_counter() - t0))
    torch.set_num_threads(threads_before)

    result = {
        "encoder": encoder,
        "image_size": [H, W],
        "act_threads": 1,
        "act_calls": act_calls,
        "act_ms_median": round(float(np.median(times)), 3),
        "act_ms_p90": round(float(np.percentile(times, 90)), 3),
    }
    if train_steps > 0:
        original, augmented = _random_set(512, H, rng), _random_set(512, H, rng)
        sampler = MixedSampler(original, augmented, batch, seed)
        torch.set_num_threads(train_threads)
        result["loader_samples_per_s"] = round(measure_loader(sampler, 20), 1)
        torch.set_num_threads(threads_before)
        data = TrainingData(original, augmented, _random_set(0, H, rng), DEFAULT_ACTION_SCALE, (H, W), 0.0)
        with tempfile.TemporaryDirectory() as tmp:
            cfg = TrainConfig(data="<in-memory>", encoder=encoder, steps=train_steps, batch=batch, seed=seed,
                              out=tmp, quiet=True, log_every=train_steps, eval_every=train_steps,
                              ckpt_every=10**9, threads=train_threads)
            t0 = time.perf_counter()
            train(cfg, data=data)
            wall = time.perf_counter() - t0
            log_elapsed = torch.load(Path(tmp) / "checkpoint.pt", weights_only=False)["log"][-1]["elapsed_s"]
        result.update({
            "train_steps": train_steps,
            "train_batch": batch,
            "train_threads": train_threads,
            "train_steps_per_s": round(train_steps / log_elapsed, 3),
            "train_wall_s_incl_setup": round(wall, 2),
        })
    return result
