"""Training data for Algorithm 1 line 19: D (original) decoded into memory, D̃ (augmented) memory-mapped.

Both sets are DESIGN §3 files read with :func:`spartn.data.load_demos` (validated). D's images stay uint8
tensors in memory. D̃'s images stream from disk: they are decoded once, demo by demo, into an uncompressed
``.npy`` beside the augmented file (:func:`augmented_images`) and memory-mapped, so a mini-batch is still one
gather, the process's own memory no longer grows with D̃ (27 kB a 96² sample: the paper's 2.3M samples are
62 GB), and training processes on one machine share its pages through the page cache. Mini-batches mix the two
sets with equal probability (paper §3.4).

Every sample also carries its step index t within its episode, for the optional remaining-time input
(GA-DDPG's ``use_time``): a demonstration's or a DAgger rollout's own index, an augmented sample's
``source_step`` (the step of the demo state it perturbs).
"""

from __future__ import annotations

import glob
import hashlib
import json
import re
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np
import torch

from spartn.atomic import atomic_path, sweep_stale
from spartn.data import DatasetError, Demo, load_demos, read_meta
from spartn.data.schema import IMAGE_KEY


@dataclass
class SampleSet:
    """Flat tensors over every sample of a list of demos."""

    images: torch.Tensor | np.ndarray  # (N, H, W, 3) uint8; a read-only np.memmap for D̃ (augmented_images)
    actions: torch.Tensor  # (N, 7) float32, normalised
    T_world_ee: torch.Tensor  # (N, 4, 4) float32
    steps: torch.Tensor  # (N,) int64, step index within the episode (see :func:`demo_steps`)

    def __len__(self) -> int:
        return int(self.actions.shape[0])

    @classmethod
    def from_demos(cls, demos: Sequence[Demo], image_size: tuple[int, int] | None = None) -> SampleSet:
        demos = [d for d in demos if len(d) > 0]
        if not demos:
            H, W = image_size or (0, 0)
            return cls(torch.zeros((0, H, W, 3), dtype=torch.uint8), torch.zeros((0, 7)), torch.zeros((0, 4, 4)),
                       torch.zeros((0,), dtype=torch.int64))
        images = torch.from_numpy(np.ascontiguousarray(np.concatenate([d.images for d in demos]), dtype=np.uint8))
        actions = torch.from_numpy(np.concatenate([d.actions for d in demos]).astype(np.float32))
        poses = torch.from_numpy(np.concatenate([d.T_world_ee for d in demos]).astype(np.float32))
        steps = torch.from_numpy(np.concatenate([demo_steps(d) for d in demos]))
        return cls(images, actions, poses, steps)

    def take(self, index: torch.Tensor) -> SampleSet:
        """The samples at (B,) ``index``; numpy's gather (one memcpy per row) is ~10× torch's for uint8."""
        i = np.asarray(index, dtype=np.int64)
        images = self.images if isinstance(self.images, np.ndarray) else self.images.numpy()
        return SampleSet(torch.from_numpy(np.asarray(images[i])),  # fancy indexing copied the rows already
                         *(torch.from_numpy(t.numpy()[i]) for t in (self.actions, self.T_world_ee, self.steps)))


def demo_steps(demo: Demo) -> np.ndarray:
    """(N,) int64 step index within the episode of each sample of ``demo``: ``source_step`` for augmented
    samples (DESIGN §3), ``rollout_step`` for DAgger's relabelled states (:mod:`spartn.eval.dagger`), else the
    sample's own index (demonstrations start at step 0)."""
    for key in ("source_step", "rollout_step"):
        if key in demo.extras:
            return np.asarray(demo.extras[key], dtype=np.int64).reshape(len(demo))
    return np.arange(len(demo), dtype=np.int64)


def _image_size(demos: Sequence[Demo]) -> tuple[int, int] | None:
    for d in demos:
        if len(d):
            return int(d.images.shape[1]), int(d.images.shape[2])
    return None


@dataclass
class TrainingData:
    """The original training split (plus DAgger extras), the augmented set, and the validation split."""

    original: SampleSet
    augmented: SampleSet
    valid: SampleSet
    action_scale: np.ndarray  # (7,)
    image_size: tuple[int, int]
    load_seconds: float

    def summary(self) -> dict:
        return {
            "original_samples": len(self.original),
            "augmented_samples": len(self.augmented),
            "valid_samples": len(self.valid),
            "image_size": list(self.image_size),
            "load_seconds": round(self.load_seconds, 3),
            "fingerprint": self.fingerprint(),
        }

    def fingerprint(self) -> str:
        """sha256 (16 hex) over every sample's action and pose, set by set: what a resumed run must train on
        again (images are left out to keep it cheap; a changed image set almost always changes a pose too)."""
        import hashlib

        h = hashlib.sha256()
        for part in (self.original, self.augmented, self.valid):
            for t in (part.actions, part.T_world_ee):
                h.update(str(tuple(t.shape)).encode())
                h.update(t.contiguous().numpy().tobytes())
        return h.hexdigest()[:16]


def load_training_data(
    data: str | Path,
    aug: str | Path | None = None,
    extra: str | Path | Sequence[Demo] | None = None,
) -> TrainingData:
    """Read D (train split per ``/mask/train``, validation per ``/mask/valid``), D̃ and extra demos.

    Augmented demos made from a validation demo (``demo_<i>`` named after its source) are dropped, so
    the validation loss never sees views of its own scenes. ``extra`` (DAgger's aggregated relabels, a
    list of :class:`Demo` or a §3 file) joins the original set.
    """
    t0 = time.perf_counter()
    demos, meta = load_demos(data, kind="demonstrations")
    valid_names = set(meta.valid)
    train = [d for d in demos if d.name not in valid_names]
    valid = [d for d in demos if d.name in valid_names]
    scale = np.asarray(meta.action_scale, dtype=np.float64)
    if extra is not None:
        train = train + (load_extra_demos(extra, data) if isinstance(extra, str | Path) else list(extra))
    size = _image_size(train) or _image_size(valid)
    if size is None:
        raise DatasetError(data, None, None, "no training samples")
    for d in train:
        if len(d):
            _check_image_size(data, d.name, d.images.shape, size)
    augmented = SampleSet.from_demos([], size)
    if aug is not None:
        aug_demos, aug_meta = load_demos(aug, images=False, kind="augmented")
        _check_scale(aug, aug_meta.action_scale, scale)
        aug_demos = [d for d in aug_demos if d.name not in valid_names and len(d)]
        if aug_demos:
            poses = SampleSet.from_demos(aug_demos)  # images=False: (N, 0, 0, 3)
            augmented = SampleSet(augmented_images(aug, [d.name for d in aug_demos], size), poses.actions,
                                  poses.T_world_ee, poses.steps)
    return TrainingData(
        original=SampleSet.from_demos(train, size),
        augmented=augmented,
        valid=SampleSet.from_demos(valid, size),
        action_scale=scale,
        image_size=size,
        load_seconds=time.perf_counter() - t0,
    )


def _check_image_size(path, name: str, shape, size: tuple[int, int]) -> None:
    if tuple(shape[1:3]) != tuple(size):
        raise DatasetError(path, name, f"obs/{IMAGE_KEY}",
                           f"image size {tuple(shape[1:3])} differs from the training set's {size}")


def augmented_images(path: str | Path, names: Sequence[str], size: tuple[int, int]) -> np.ndarray:
    """The images of demos ``names`` of the §3 file ``path``, concatenated, as a read-only memory map.

    They are decoded once, one demo at a time (memory bounded by the largest demo), into
    ``<file>.images-<key>.npy`` beside the file and renamed into place when complete (:mod:`spartn.atomic`);
    ``key`` hashes the file's size and mtime, ``names`` and ``size``, so a rewritten file or another selection
    gets a new cache and older caches of the same file are removed. Later calls (another seed, a resume) map the
    cache at once.

    Raises:
        DatasetError: a demo's images are not (n, H, W, 3) uint8 of ``size``, or the cache cannot be written
            beside the file.
    """
    path = Path(path)
    stat = path.stat()
    key = hashlib.sha256(json.dumps([stat.st_size, stat.st_mtime_ns, list(names), list(size)]).encode())
    cache = path.with_name(f"{path.name}.images-{key.hexdigest()[:16]}.npy")
    if not cache.exists():
        sweep_stale(target=cache)  # a decode killed part-way left its temp file (as large as the cache) here
        with h5py.File(path, "r") as f:
            shapes = {}
            for name in names:
                ds = f["data"][name]["obs"][IMAGE_KEY]
                if ds.ndim != 4 or ds.shape[3] != 3 or ds.dtype != np.uint8:
                    raise DatasetError(path, name, f"obs/{IMAGE_KEY}",
                                       f"images {ds.dtype} {tuple(ds.shape)}, not uint8 (n, H, W, 3)")
                _check_image_size(path, name, ds.shape, size)
                shapes[name] = ds.shape[0]
            try:
                with atomic_path(cache, suffix=".npy") as tmp:
                    out = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.uint8,
                                                    shape=(sum(shapes.values()), *size, 3))
                    start = 0
                    for name, n in shapes.items():
                        f["data"][name]["obs"][IMAGE_KEY].read_direct(out, dest_sel=np.s_[start:start + n])
                        start += n
                    out.flush()
                    del out
            except OSError as err:
                raise DatasetError(path, None, f"obs/{IMAGE_KEY}", f"cannot write the decoded image cache {cache.name} "
                                   f"beside the file ({err.strerror or err})") from None
        # Older caches of this file go; temp files (``….npy.tmp-<host>-<pid>.npy``) also end in .npy, and one may
        # be another training worker decoding the same cache right now (two seeds start together): keep those.
        stale = re.compile(rf"{re.escape(path.name)}\.images-[0-9a-f]{{16}}\.npy")
        for old in path.parent.glob(f"{glob.escape(path.name)}.images-*.npy"):
            if old != cache and stale.fullmatch(old.name):
                old.unlink(missing_ok=True)
    return np.load(cache, mmap_mode="r")


def load_extra_demos(path: str | Path, data: str | Path) -> list[Demo]:
    """Every demo of a §3 file joining D (DAgger's aggregate); its action_scale must be D's."""
    demos, meta = load_demos(path)
    _check_scale(path, meta.action_scale, np.asarray(read_meta(data).action_scale, dtype=np.float64))
    return demos


def _check_scale(path, other, scale) -> None:
    if not np.allclose(np.asarray(other, dtype=np.float64), scale):
        raise DatasetError(path, None, "data/attrs/action_scale", f"{np.asarray(other).tolist()} differs from "
                           f"the original set's {scale.tolist()}")


class MixedSampler:
    """Mini-batches from D and D̃ with equal probability per sample (paper §3.4).

    Each of the B samples first picks its set (D̃ with probability ``p_aug`` = 0.5, 0 with no D̃), then
    a uniform index inside it. One seeded :class:`torch.Generator` drives everything, so a seed fixes
    the batch sequence, and its state is saved in checkpoints for an exact ``--resume``.
    """

    def __init__(self, original: SampleSet, augmented: SampleSet | None, batch: int, seed: int, p_aug: float = 0.5):
        if len(original) == 0:
            raise ValueError("the original set is empty")
        self.original = original
        self.augmented = augmented if augmented is not None and len(augmented) else None
        self.batch = int(batch)
        self.p_aug = p_aug if self.augmented is not None else 0.0
        self.generator = torch.Generator().manual_seed(int(seed))

    def sample_indices(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(B,) bool ``from_aug`` and (B,) indices into the chosen set."""
        g = self.generator
        from_aug = torch.rand(self.batch, generator=g) < self.p_aug
        u = torch.rand(self.batch, generator=g)
        n_orig = len(self.original)
        n_aug = len(self.augmented) if self.augmented is not None else 1
        idx = torch.where(from_aug, (u * n_aug).long().clamp_max(n_aug - 1), (u * n_orig).long().clamp_max(n_orig - 1))
        return from_aug, idx

    def sample(self) -> tuple[SampleSet, torch.Tensor]:
        """One mini-batch and its (B,) ``from_aug`` flags (row b came from D̃ iff ``from_aug[b]``)."""
        from_aug, idx = self.sample_indices()
        if self.augmented is None or not bool(from_aug.any()):
            return self.original.take(idx), from_aug
        flags = from_aug.numpy()
        parts = (self.original.take(idx[~from_aug]), self.augmented.take(idx[from_aug]))
        fields = []
        for name in ("images", "actions", "T_world_ee", "steps"):
            orig, aug = (getattr(p, name).numpy() for p in parts)
            dst = np.empty((self.batch, *orig.shape[1:]), dtype=orig.dtype)
            dst[~flags], dst[flags] = orig, aug
            fields.append(torch.from_numpy(dst))
        return SampleSet(*fields), from_aug

    def state_dict(self) -> dict:
        return {"generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        self.generator.set_state(state["generator"])


def measure_loader(sampler: MixedSampler, batches: int = 50) -> float:
    """Samples per second drawn by ``sampler`` (gather + uint8 → float), a benchmark helper."""
    t0 = time.perf_counter()
    for _ in range(batches):
        b, _ = sampler.sample()
        b.images.permute(0, 3, 1, 2).float().div_(255.0)
    return batches * sampler.batch / (time.perf_counter() - t0)


