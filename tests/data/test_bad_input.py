"""The malformed-file corpus: each case exits 2 with exactly one line naming file, demo and field."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import h5py
import numpy as np
import pytest


def _truncate(p):
    size = os.path.getsize(p)
    with open(p, "r+b") as f:
        f.truncate(size // 2)


def _not_hdf5(p):
    p.write_text("these are not the demos you are looking for\n")


def _missing_data(p):
    with h5py.File(p, "a") as f:
        del f["data"]


def _edit(fn):
    def apply(p):
        with h5py.File(p, "a") as f:
            fn(f)

    return apply


def _replace(f, key, value):
    del f[key]
    f[key] = value


def _empty_demo(f):
    g = f["data/demo_3"]
    g.attrs["num_samples"] = 0


def _nan_pose(f):
    v = f["data/demo_2/obs/robot0_eef_pos"][()]
    v[3, 1] = np.nan
    _replace(f, "data/demo_2/obs/robot0_eef_pos", v)


# name -> (corruption, substrings the single error line must contain)
CASES = {
    "truncated": (_truncate, ["demos.hdf5"]),
    "not_hdf5": (_not_hdf5, ["not an HDF5 file"]),
    "missing_data": (_missing_data, ["data", "missing"]),
    "missing_obs_key": (
        _edit(lambda f: f.__delitem__("data/demo_1/obs/robot0_eef_pos")),
        ["demo_1", "obs/robot0_eef_pos", "missing"],
    ),
    "nan_pose": (_edit(_nan_pose), ["demo_2", "obs/robot0_eef_pos", "non-finite"]),
    "non_unit_quat": (
        _edit(lambda f: _replace(f, "data/demo_0/obs/robot0_eef_quat", f["data/demo_0/obs/robot0_eef_quat"][()] * 1.1)),
        ["demo_0", "obs/robot0_eef_quat", "unit norm"],
    ),
    "action_out_of_range": (
        _edit(lambda f: _replace(f, "data/demo_1/actions", f["data/demo_1/actions"][()] * 0 + 3.0)),
        ["demo_1", "actions", "outside [-1, 1]"],
    ),
    "mask_shape_mismatch": (
        _edit(lambda f: _replace(f, "spartn/gripper_mask", np.zeros((10, 10), bool))),
        ["demo_0", "spartn/gripper_mask", "differs"],
    ),
    "empty_demo": (_edit(_empty_demo), ["demo_3", "num_samples", "empty demo"]),
    "wrong_dtype": (
        _edit(
            lambda f: _replace(
                f,
                "data/demo_0/obs/robot0_eye_in_hand_image",
                f["data/demo_0/obs/robot0_eye_in_hand_image"][()].astype(np.float32),
            )
        ),
        ["demo_0", "obs/robot0_eye_in_hand_image", "dtype"],
    ),
    "bad_camera_info": (
        _edit(lambda f: f["data/demo_2"].attrs.__setitem__("camera_info", "{not json")),
        ["demo_2", "camera_info", "bad JSON"],
    ),
    "action_scale_length": (
        _edit(lambda f: f["data"].attrs.__setitem__("action_scale", np.ones(6))),
        ["data/attrs/action_scale", "7 positive"],
    ),
    "missing_gripper_mask": (_edit(lambda f: f.__delitem__("spartn/gripper_mask")), ["spartn/gripper_mask", "missing"]),
    "image_size_vs_camera_info": (
        _edit(lambda f: _replace(f, "data/demo_1/obs/robot0_eye_in_hand_image", np.zeros((7, 20, 32, 3), np.uint8))),
        ["demo_1", "obs/robot0_eye_in_hand_image", "camera_info"],
    ),
    "augmented_without_perturbation": (
        _edit(lambda f: f["data/demo_0"].create_dataset("source_step", data=np.zeros(5, np.int64))),
        ["demo_0", "perturbation", "missing"],
    ),
}


def _run_cli(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "spartn.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=120
    )


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Every corrupted file in its own folder, built from one valid file."""
    from spartn.data import DatasetMeta, write_demos
    from spartn.geometry import DEFAULT_ACTION_SCALE
    from tests.conftest import make_camera, make_demo

    root = tmp_path_factory.mktemp("corpus")
    camera = make_camera()
    rng = np.random.default_rng(1)
    demos = [make_demo(rng, i, n, camera) for i, n in enumerate([5, 7, 6, 4])]
    mask = np.zeros((camera.height, camera.width), bool)
    good = write_demos(root / "good.hdf5", demos, DatasetMeta(camera, mask, DEFAULT_ACTION_SCALE))
    paths = {}
    for name, (corrupt, _) in CASES.items():
        d = root / name
        d.mkdir()
        p = d / "demos.hdf5"
        shutil.copy(good, p)
        corrupt(p)
        paths[name] = p
    return good, paths


def test_corpus_has_at_least_twelve_cases():
    assert len(CASES) >= 12


def test_good_file_validates(corpus):
    good, _ = corpus
    r = _run_cli("validate", str(good), cwd=good.parent)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("ok:") and "4 demos" in r.stdout


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_file_gives_one_line(corpus, case):
    _, paths = corpus
    p = paths[case]
    before = sorted(os.listdir(p.parent))
    r = _run_cli("validate", str(p), cwd=p.parent)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.stdout, r.stderr)
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert str(p) in lines[0]
    for expected in CASES[case][1]:
        assert expected in lines[0], lines[0]
    assert sorted(os.listdir(p.parent)) == before  # nothing written


def test_missing_file_and_info(tmp_path, small_dataset):
    r = _run_cli("info", str(tmp_path / "nope.hdf5"), cwd=tmp_path)
    assert r.returncode == 2 and "no such file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    path, _, _ = small_dataset
    r = _run_cli("info", str(path), "--json", cwd=tmp_path)
    assert r.returncode == 0
    import json

    s = json.loads(r.stdout)
    assert s["demos"] == 4 and s["objects"] == ["obj_0", "obj_1"]
