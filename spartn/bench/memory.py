"""``spartn bench memory``: training memory against the size of the augmented set (issue 21).

D̃'s images stream from a memory-mapped cache (:func:`spartn.policy.data.augmented_images`), so a training
process's anonymous memory (its heap: what it cannot give back) should not grow with D̃. For each multiple m of
``base_samples`` this writes a synthetic augmented file of m × ``base_samples`` random 96² views, then trains a
few BC steps on it in a fresh process and reads that process's ``/proc/self/status``:

- ``RssAnon``: the heap. Flat across multiples is the target. ``after_train`` reads it after
  :func:`release_free_heap`: what malloc keeps of memory already freed (training's transient tensors) varied by
  ±25 MiB between identical runs, enough to fail a flatness check on noise; released, it is the same to 0.2 MiB
  (``after_train_unreleased`` keeps the raw figure).
- ``CacheRss``: pages of the mapped cache resident in this process so far: page cache, shared between processes
  and reclaimed by the kernel under pressure. It grows faster than the bytes read, because the kernel maps a
  whole large folio (up to ``read_ahead_kb``) around each faulting row.
- ``RssFile``: every file-backed page, the cache and the shared libraries (torch's alone are ~0.5 GiB).
- ``VmHWM``: the peak resident set.

Linux only (``/proc``).
"""

from __future__ import annotations

import multiprocessing as mp
import tempfile
import time
from pathlib import Path

import numpy as np

from spartn.data import CameraInfo, DatasetMeta, Demo, write_demos
from spartn.geometry import DEFAULT_ACTION_SCALE, pose_from_vector

_STATUS_KEYS = ("VmHWM", "RssAnon", "RssFile")


def _status_mb() -> dict:
    """This process's ``_STATUS_KEYS`` and ``CacheRss`` (resident pages of mapped ``.npy`` files) in MiB."""
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        key, _, value = line.partition(":")
        if key in _STATUS_KEYS:
            out[key] = round(int(value.split()[0]) / 1024, 1)  # kB → MiB
    cache_kb, in_cache = 0, False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        first = line.split(maxsplit=1)[0]
        if "-" in first and not first.endswith(":"):  # a mapping's header: address range, perms, …, path
            in_cache = line.rstrip().endswith(".npy")
        elif in_cache and first == "Rss:":
            cache_kb += int(line.split()[1])
    out["CacheRss"] = round(cache_kb / 1024, 1)
    return out


def release_free_heap() -> bool:
    """Hand memory that malloc holds but nothing uses back to the kernel (glibc's ``malloc_trim(0)``, after a
    garbage collection), so ``RssAnon`` counts live allocations only. False where the C library has no
    ``malloc_trim`` (musl, macOS): the figure then includes what malloc retains."""
    import ctypes
    import ctypes.util
    import gc

    gc.collect()
    try:
        trim = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return False
    trim(0)
    return True


def _demos(n_demos: int, steps: int, size: int, seed: int, augmented: bool):
    """Synthetic demos one at a time (the writer never holds the whole set). Augmented ones are named from
    ``demo_1000`` on, so none shares a name with D's validation demo (whose views training drops)."""
    rng = np.random.default_rng(seed)
    for i in range(1000 if augmented else 0, (1000 if augmented else 0) + n_demos):
        actions = np.column_stack([rng.uniform(-0.5, 0.5, (steps, 6)), np.where(rng.random(steps) < 0.5, -1.0, 1.0)])
        extras = {"source_step": np.arange(steps) % 20, "perturbation": np.zeros((steps, 6))} if augmented else {}
        yield Demo(name=f"demo_{i}", images=rng.integers(0, 256, (steps, size, size, 3), dtype=np.uint8),
                   T_world_ee=pose_from_vector(rng.uniform(-0.3, 0.3, (steps, 6))), actions=actions, extras=extras)


def _meta(size: int) -> DatasetMeta:
    K = np.array([[size / 2, 0, size / 2], [0, size / 2, size / 2], [0, 0, 1.0]])
    return DatasetMeta(camera=CameraInfo(K=K, T_ee_cam=np.eye(4), height=size, width=size),
                       gripper_mask=np.zeros((size, size), bool), action_scale=DEFAULT_ACTION_SCALE)


def _train_and_measure(data: str, aug: str, steps: int, out: str, queue) -> None:
    try:
        queue.put(_measure(data, aug, steps, out))
    except BaseException as err:  # relayed: the parent would otherwise wait on the queue forever
        queue.put({"error": f"{type(err).__name__}: {err}"})
        raise


def _measure(data: str, aug: str, steps: int, out: str) -> dict:
    import torch

    from spartn.policy.data import load_training_data
    from spartn.policy.trainer import TrainConfig, train

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    loaded = load_training_data(data, aug)
    after_load = {**_status_mb(), "seconds": round(time.perf_counter() - t0, 2)}
    cfg = TrainConfig(data=data, aug=aug, steps=steps, batch=64, seed=0, out=out, quiet=True, log_every=steps,
                      eval_every=steps, ckpt_every=10**9, threads=1)
    train(cfg, data=loaded)
    unreleased = _status_mb()
    released = release_free_heap()
    return {"after_load": after_load, "after_train": _status_mb(), "after_train_unreleased": unreleased,
            "heap_released": released, "augmented_samples": len(loaded.augmented)}


def bench_memory(multiples=(1, 10), base_samples: int = 2000, image_size: int = 96, steps: int = 30,
                 seed: int = 0) -> dict:
    """Train ``steps`` BC steps (1 thread) per augmented-set size; the memory figures of each (MiB).

    Returns ``{"rows": [{"multiple", "augmented_samples", "augmented_file_mb", "images_mb", "after_load":
    {...}, "after_train": {...}}], ...settings}``; ``images_mb`` is what D̃'s images would take in RAM.
    """
    steps_per_demo = 100
    rows = []
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data = write_demos(tmp / "demos.hdf5", _demos(10, 20, image_size, seed, False), _meta(image_size),
                           valid_fraction=0.1)
        for m in multiples:
            n_demos = max(1, round(m * base_samples / steps_per_demo))
            aug = write_demos(tmp / f"aug_x{m}.hdf5", _demos(n_demos, steps_per_demo, image_size, seed + m, True),
                              _meta(image_size), valid_fraction=0.0)
            queue = ctx.Queue()
            proc = ctx.Process(target=_train_and_measure, args=(str(data), str(aug), steps, str(tmp / f"run_x{m}"),
                                                                queue))
            proc.start()
            result = queue.get()
            proc.join()
            if "error" in result:
                raise RuntimeError(f"bench memory: training on {aug} failed: {result['error']}")
            n = n_demos * steps_per_demo
            rows.append({"multiple": m,
                         "augmented_file_mb": round(Path(aug).stat().st_size / 2**20, 1),
                         "images_mb": round(n * image_size * image_size * 3 / 2**20, 1), **result})
            Path(aug).unlink()
            for cache in tmp.glob(f"aug_x{m}.hdf5.images-*.npy"):
                cache.unlink()
    return {"rows": rows, "base_samples": base_samples, "image_size": image_size, "train_steps": steps,
            "threads": 1}
