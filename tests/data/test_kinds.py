"""Which kind of file is this: ``validate(path, kind=...)`` tells demonstrations from an augmented set (DESIGN §3),
and the errors it raises survive the trip back from a worker process."""

from __future__ import annotations

import pickle

import h5py
import numpy as np
import pytest

from spartn.data import DatasetError, StaleArtefactError, validate


def _add_augment_keys(f, name):
    n = f[f"data/{name}"].attrs["num_samples"]
    f[f"data/{name}/source_step"] = np.zeros(n, np.int64)
    f[f"data/{name}/perturbation"] = np.zeros((n, 6))


def test_kind_demonstrations_and_augmented(small_dataset, tmp_path):
    path, _, _ = small_dataset
    assert validate(path, kind="demonstrations")["augmented"] is False
    with pytest.raises(DatasetError, match=r"demos\.hdf5: not an augmented set: its demos have no source_step"):
        validate(path, kind="augmented")

    with h5py.File(path, "a") as f:
        for name in f["data"]:
            _add_augment_keys(f, name)
    assert validate(path, kind="augmented")["augmented"] is True
    with pytest.raises(DatasetError, match=r"an augmented set \(its demos have source_step/perturbation\)"):
        validate(path, kind="demonstrations")
    with pytest.raises(ValueError, match="kind 'original'"):
        validate(path, kind="original")


def test_a_file_mixing_both_kinds_is_broken(small_dataset):
    path, _, _ = small_dataset
    with h5py.File(path, "a") as f:
        _add_augment_keys(f, "demo_2")
    with pytest.raises(DatasetError) as err:
        validate(path)
    assert err.value.demo == "demo_2" and "has source_step/perturbation unlike demo_0" in str(err.value)


def test_errors_pickle_intact():
    """A pool worker's exception is pickled back to the parent: it must come back as the same one-line error."""
    err = pickle.loads(pickle.dumps(DatasetError("a.hdf5", "demo_1", "actions", "outside [-1, 1]")))
    assert type(err) is DatasetError and str(err) == "a.hdf5: demo_1: actions: outside [-1, 1]"
    assert (err.path, err.demo, err.field, err.reason) == ("a.hdf5", "demo_1", "actions", "outside [-1, 1]")
    stale = pickle.loads(pickle.dumps(StaleArtefactError("field x was fitted on other inputs (y)")))
    assert type(stale) is StaleArtefactError and str(stale) == "field x was fitted on other inputs (y)"
