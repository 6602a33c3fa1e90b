"""Training data: memory layout, the validation split, and §3.4's equal-probability mixing of D and D̃."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from spartn.data import DatasetError, DatasetMeta, load_demos, read_meta, write_demos
from spartn.policy.data import MixedSampler, load_training_data
from tests.policy.synthetic import camera, synthetic_demos, write_synthetic


def test_loads_train_and_valid_splits_as_uint8(demos_file):
    data = load_training_data(demos_file)
    meta = read_meta(demos_file)
    assert len(meta.valid) == 1
    assert len(data.valid) == 8 and len(data.original) == 24 and len(data.augmented) == 0
    assert data.original.images.dtype == torch.uint8
    assert data.original.images.shape == (24, 32, 32, 3)
    np.testing.assert_allclose(data.action_scale, meta.action_scale)


def test_mixing_ratio_is_one_half(tmp_path, demos_file):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=30, seed=5, augmented=True)
    data = load_training_data(demos_file, aug)
    sampler = MixedSampler(data.original, data.augmented, batch=64, seed=0)
    fractions = [float(sampler.sample_indices()[0].float().mean()) for _ in range(1000)]
    # The augmented set is 4x larger, yet each sample comes from it with probability 1/2 (paper §3.4).
    # 64,000 Bernoulli(1/2) draws: standard error 0.5 / sqrt(64000) ≈ 0.002; allow 4 of them.
    assert abs(np.mean(fractions) - 0.5) < 4 * 0.5 / np.sqrt(64_000)
    # Per sample, not per batch: a batch's share has the binomial spread, sqrt(0.25 / 64) = 0.0625.
    assert 0.055 < np.std(fractions) < 0.07


def test_mixed_batches_hold_the_right_samples(tmp_path, demos_file):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=2, steps=5, seed=9, augmented=True)
    data = load_training_data(demos_file, aug)
    sampler = MixedSampler(data.original, data.augmented, batch=32, seed=3)
    batch, from_aug = sampler.sample()
    orig_actions = {tuple(a) for a in data.original.actions.tolist()}
    aug_actions = {tuple(a) for a in data.augmented.actions.tolist()}
    for a, flag in zip(batch.actions.tolist(), from_aug.tolist(), strict=True):
        assert tuple(a) in (aug_actions if flag else orig_actions)


def test_without_augmented_set_only_original(demos_file):
    data = load_training_data(demos_file)
    sampler = MixedSampler(data.original, data.augmented, batch=16, seed=0)
    assert not any(bool(sampler.sample()[1].any()) for _ in range(50))


def test_sampler_is_seeded(demos_file):
    data = load_training_data(demos_file)
    a = MixedSampler(data.original, None, batch=16, seed=7)
    b = MixedSampler(data.original, None, batch=16, seed=7)
    c = MixedSampler(data.original, None, batch=16, seed=8)
    ia, ib, ic = (torch.cat([s.sample_indices()[1] for _ in range(5)]) for s in (a, b, c))
    assert torch.equal(ia, ib) and not torch.equal(ia, ic)


def test_augmented_views_of_validation_demos_are_dropped(tmp_path, demos_file):
    valid = read_meta(demos_file).valid  # ["demo_3"]
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=3, seed=1, augmented=True)
    data = load_training_data(demos_file, aug)
    assert valid == ["demo_3"] and len(data.augmented) == 3 * 3


def test_extra_demos_join_the_original_set(demos_file):
    extra = synthetic_demos(2, 5, seed=4, offset=100)
    data = load_training_data(demos_file, extra=extra)
    assert len(data.original) == 24 + 10


def test_mismatched_action_scale_is_rejected(tmp_path, demos_file):
    meta = DatasetMeta(camera=camera(), gripper_mask=np.zeros((32, 32), bool), action_scale=np.full(7, 0.5))
    aug = write_demos(tmp_path / "aug.hdf5", synthetic_demos(1, 3, seed=2, augmented=True), meta)
    with pytest.raises(DatasetError, match="action_scale"):
        load_training_data(demos_file, aug)


def test_mismatched_image_size_is_rejected(tmp_path, demos_file):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=1, steps=3, size=48, augmented=True)
    with pytest.raises(DatasetError, match="image size"):
        load_training_data(demos_file, aug)


def test_extra_file_joins_and_must_share_action_scale(tmp_path, demos_file):
    extra = write_synthetic(tmp_path / "extra.hdf5", n_demos=2, steps=5, seed=6, valid_fraction=0.0)
    assert len(load_training_data(demos_file, extra=extra).original) == 24 + 10
    meta = DatasetMeta(camera=camera(), gripper_mask=np.zeros((32, 32), bool), action_scale=np.full(7, 0.5))
    bad = write_demos(tmp_path / "bad.hdf5", synthetic_demos(1, 3, seed=2), meta)
    with pytest.raises(DatasetError, match="action_scale"):
        load_training_data(demos_file, extra=bad)


def test_augmented_images_stream_from_a_memory_mapped_cache(tmp_path, demos_file):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=5, seed=9, augmented=True)
    data = load_training_data(demos_file, aug)
    images = data.augmented.images
    assert isinstance(images, np.memmap) and not images.flags.writeable
    # every training demo's images, in file order; the validation demo's views (demo_3) are left out
    demos, _ = load_demos(aug, names=["demo_0", "demo_1", "demo_2"])
    np.testing.assert_array_equal(np.asarray(images), np.concatenate([d.images for d in demos]))
    caches = list(tmp_path.glob("aug.hdf5.images-*.npy"))
    assert caches == [Path(images.filename)]
    # a batch's rows are the file's samples: images, actions and poses from one index
    idx = torch.tensor([14, 0, 7, 7, 3])
    batch = data.augmented.take(idx)
    assert batch.images.dtype == torch.uint8
    np.testing.assert_array_equal(batch.images.numpy(), np.concatenate([d.images for d in demos])[idx.numpy()])
    np.testing.assert_array_equal(batch.actions.numpy(), data.augmented.actions.numpy()[idx.numpy()])
    # another load (a second seed, a resume) maps the same cache without decoding again
    stamp = caches[0].stat().st_mtime_ns
    assert Path(load_training_data(demos_file, aug).augmented.images.filename) == caches[0]
    assert caches[0].stat().st_mtime_ns == stamp
    # a rewritten augmented file gets a fresh cache, and the stale one goes
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=5, seed=10, augmented=True)
    fresh = load_training_data(demos_file, aug).augmented.images
    demos, _ = load_demos(aug, names=["demo_0", "demo_1", "demo_2"])
    np.testing.assert_array_equal(np.asarray(fresh), np.concatenate([d.images for d in demos]))
    assert list(tmp_path.glob("aug.hdf5.images-*.npy")) == [Path(fresh.filename)] != caches
    assert not list(tmp_path.glob("*.tmp-*"))


def _cache_removed_after_a_decode(tmp_path, demos_file):
    """(augmented file, its image cache's path, the cache's temp-file prefix ``<cache>.tmp-<host>``): decoded once,
    then the cache deleted, so the next load decodes again."""
    from spartn.atomic import temp_path

    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=4, steps=5, seed=9, augmented=True)
    images = load_training_data(demos_file, aug).augmented.images
    cache = Path(images.filename)
    del images
    cache.unlink()
    return aug, cache, temp_path(cache).name.rsplit("-", 1)[0]


def test_a_decode_keeps_another_live_worker_s_temp_file_of_the_same_cache(tmp_path, demos_file):
    """Two training workers that start together both decode the cache; the one finishing first removed the other's
    temp file (it ends in .npy too) with the stale caches, and the other's rename failed (robosuite-depth, 2026-12-21:
    "cannot write the decoded image cache … (No such file or directory)")."""
    import os

    aug, cache, host = _cache_removed_after_a_decode(tmp_path, demos_file)
    other = tmp_path / f"{host}-{os.getppid()}.npy"  # a live writer's temp: the parent process is alive
    other.write_bytes(b"half a cache, still being written")
    older = tmp_path / "aug.hdf5.images-0123456789abcdef.npy"  # a stale cache of an earlier selection
    older.write_bytes(b"old")
    again = load_training_data(demos_file, aug).augmented.images
    assert Path(again.filename) == cache and other.exists() and not older.exists()


def test_a_decode_killed_part_way_leaves_no_temp_file_behind(tmp_path, demos_file):
    from tests.test_atomic import dead_pid

    aug, cache, host = _cache_removed_after_a_decode(tmp_path, demos_file)
    stale = tmp_path / f"{host}-{dead_pid()}.npy"  # what kill -9 during the decode leaves
    stale.write_bytes(b"half a cache")
    again = load_training_data(demos_file, aug).augmented.images
    assert Path(again.filename) == cache and not stale.exists()


def test_an_unwritable_cache_folder_is_one_line(tmp_path, demos_file, monkeypatch):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=2, steps=3, seed=1, augmented=True)

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(np.lib.format, "open_memmap", refuse)
    with pytest.raises(DatasetError, match=r"aug.hdf5.*cannot write the decoded image cache .*Permission denied"):
        load_training_data(demos_file, aug)
    assert not list(tmp_path.glob("aug.hdf5.images-*"))
