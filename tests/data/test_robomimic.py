"""robomimic's own SequenceDataset reads our original and augmented files (DESIGN §3's promise)."""

from __future__ import annotations

import numpy as np
import robomimic.utils.obs_utils as ObsUtils
from robomimic.utils.dataset import SequenceDataset

from spartn.data import read_meta

OBS = ("robot0_eye_in_hand_image", "robot0_eef_pos", "robot0_eef_quat")


def load_with_robomimic(path, split="train"):
    ObsUtils.initialize_obs_modality_mapping_from_dict({"rgb": [OBS[0]], "low_dim": list(OBS[1:])})
    return SequenceDataset(
        hdf5_path=str(path),
        obs_keys=OBS,
        dataset_keys=("actions", "rewards", "dones"),
        load_next_obs=False,
        frame_stack=1,
        seq_length=1,
        pad_frame_stack=True,
        pad_seq_length=True,
        get_pad_mask=False,
        goal_mode=None,
        hdf5_cache_mode="low_dim",
        hdf5_use_swmr=True,
        hdf5_normalize_obs=False,
        filter_by_attribute=split,
    )


def test_robomimic_reads_our_file(small_dataset):
    path, demos, _ = small_dataset
    split = read_meta(path)
    assert split.valid, "the fixture should have a validation demo"
    for name, keys in (("train", split.train), ("valid", split.valid)):
        ds = load_with_robomimic(path, name)
        chosen = [d for d in demos if d.name in set(keys)]
        assert len(ds) == sum(len(d) for d in chosen)
        item = ds[0]
        assert item["obs"][OBS[0]].shape == (1, 24, 32, 3)
        first = sorted(chosen, key=lambda d: int(d.name[5:]))[0]
        np.testing.assert_allclose(item["actions"][0], first.actions[0], atol=1e-6)
        np.testing.assert_array_equal(item["obs"][OBS[0]][0], first.images[0])
