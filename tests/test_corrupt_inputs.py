"""Corrupted (not missing) files given to ``train``, ``augment`` and ``fit-nerf``: one line naming the file, exit
code 2, and nothing written."""

from __future__ import annotations

import os
import shutil

import pytest

from tests.cli_run import run_main


def _truncate(p):
    with open(p, "r+b") as f:
        f.truncate(os.path.getsize(p) // 2)


def _garble(p):
    p.write_bytes(b"\x89HDF\r\n\x1a\n" + os.urandom(64))  # the HDF5 signature's look, then noise


@pytest.fixture
def corrupt(tmp_path, small_dataset):
    """name → path of a corrupted copy of the small dataset."""
    good, _, _ = small_dataset
    out = {}
    for name, fn in (("truncated", _truncate), ("garbled", _garble)):
        p = tmp_path / name / "demos.hdf5"
        p.parent.mkdir()
        shutil.copy(good, p)
        fn(p)
        out[name] = p
    return out


def _cli(monkeypatch, capsys, *args) -> tuple[int, list[str]]:
    code, _, err = run_main(monkeypatch, capsys, *args)
    return code, err.strip().splitlines()


def _one_line_exit_2(code, lines, path):
    assert code == 2, lines
    assert len(lines) == 1 and lines[0].startswith("error:") and str(path) in lines[0], lines


@pytest.mark.parametrize("case", ["truncated", "garbled"])
def test_train_on_a_corrupt_dataset_or_augmented_set(tmp_path, monkeypatch, capsys, small_dataset, corrupt, case):
    good, _, _ = small_dataset
    bad = corrupt[case]
    run = tmp_path / "run"
    _one_line_exit_2(*_cli(monkeypatch, capsys, "train", "--data", bad, "--out", run, "--steps", "2", "--quiet"), bad)
    _one_line_exit_2(*_cli(monkeypatch, capsys, "train", "--data", good, "--aug", bad, "--out", run, "--steps", "2",
                           "--quiet"), bad)
    assert not run.exists()


def test_train_resume_from_a_corrupt_checkpoint(tmp_path, monkeypatch, capsys, small_dataset):
    good, _, _ = small_dataset
    run = tmp_path / "run"
    run.mkdir()
    ckpt = run / "checkpoint.pt"
    ckpt.write_bytes(b"PK\x03\x04 not really a zip")
    _one_line_exit_2(*_cli(monkeypatch, capsys, "train", "--data", good, "--out", run, "--steps", "2", "--resume",
                           "--quiet"), ckpt)
    assert sorted(p.name for p in run.iterdir()) == ["checkpoint.pt"]


@pytest.mark.parametrize("case", ["truncated", "garbled"])
def test_augment_a_corrupt_dataset(tmp_path, monkeypatch, capsys, corrupt, case):
    bad, out = corrupt[case], tmp_path / "aug.hdf5"
    _one_line_exit_2(*_cli(monkeypatch, capsys, "augment", bad, "--synth", "homography", "--out", out, "--quiet"), bad)
    assert not out.exists() and not (tmp_path / "aug.hdf5.parts").exists()


def test_augment_with_a_corrupt_cached_field(tmp_path, monkeypatch, capsys, small_dataset):
    good, _, _ = small_dataset
    nerfs = tmp_path / "nerfs"
    nerfs.mkdir()
    field = nerfs / "demo_0.field"
    field.write_bytes(b"garbage")
    out = tmp_path / "aug.hdf5"
    code, lines = _cli(monkeypatch, capsys, "augment", good, "--synth", "nerf", "--nerfs", nerfs, "--demos", "0",
                       "--renderer", "volume", "--n-aug", "2", "--steps", "static", "--out", out, "--quiet")
    _one_line_exit_2(code, lines, field)
    assert not out.exists()


@pytest.mark.parametrize("case", ["truncated", "garbled"])
def test_fit_nerf_on_a_corrupt_dataset(tmp_path, monkeypatch, capsys, corrupt, case):
    bad, out = corrupt[case], tmp_path / "nerfs"
    _one_line_exit_2(*_cli(monkeypatch, capsys, "fit-nerf", bad, "--out", out, "--iters", "2", "--quiet"), bad)
    assert not out.exists()


def test_fit_nerf_on_a_corrupt_transforms_json(tmp_path, monkeypatch, capsys):
    tf = tmp_path / "scene" / "transforms.json"
    tf.parent.mkdir()
    tf.write_text('{"fl_x": 20, "w": 8, "h": 8, "frames": [')
    out = tmp_path / "field.field"
    _one_line_exit_2(*_cli(monkeypatch, capsys, "fit-nerf", "--transforms", tf, "--out", out, "--iters", "2",
                           "--quiet"), tf)
    assert not out.exists()
