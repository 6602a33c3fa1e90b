"""``spartn train`` takes original demonstrations as ``--data`` and an augmented set as ``--aug`` (issue 22):
either one swapped is one line naming the file, exit 2, and no run folder."""

from __future__ import annotations

import pytest

from spartn.data import DatasetError
from spartn.policy import TrainConfig, train
from tests.cli_run import run_main
from tests.policy.synthetic import write_synthetic


def _main(monkeypatch, capsys, *args) -> tuple[int, str]:
    code, _, err = run_main(monkeypatch, capsys, *args)
    return code, err


def test_original_demonstrations_are_not_an_augmented_set(tmp_path, demos_file, monkeypatch, capsys):
    out = tmp_path / "run"
    code, err = _main(monkeypatch, capsys, "train", "--data", demos_file, "--aug", demos_file, "--out", out,
                      "--steps", "2", "--quiet")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert lines[0] == (f"error: {demos_file}: not an augmented set: its demos have no source_step/perturbation "
                        "(original demonstrations; make an augmented set with spartn augment)")
    assert not out.exists()


def test_an_augmented_set_is_not_the_demonstrations(tmp_path, demos_file, monkeypatch, capsys):
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=2, steps=4, seed=1, augmented=True)
    out = tmp_path / "run"
    code, err = _main(monkeypatch, capsys, "train", "--data", aug, "--out", out, "--steps", "2", "--quiet")
    assert code == 2 and err.strip() == (f"error: {aug}: an augmented set (its demos have source_step/perturbation),"
                                         " not original demonstrations")
    assert not out.exists()
    # The right way round trains.
    ckpt = train(TrainConfig(data=demos_file, aug=aug, out=tmp_path / "ok", steps=2, batch=4, quiet=True))
    assert ckpt.exists()
    with pytest.raises(DatasetError):
        train(TrainConfig(data=demos_file, aug=demos_file, out=tmp_path / "no", steps=2, quiet=True))


def test_resume_refuses_a_checkpoint_trained_on_other_data(tmp_path, demos_file):
    """A run folder is a cache too: --resume on other data would continue someone else's training silently."""
    aug = write_synthetic(tmp_path / "aug.hdf5", n_demos=2, steps=4, seed=1, augmented=True)
    other = write_synthetic(tmp_path / "other.hdf5", n_demos=2, steps=4, seed=2, augmented=True)
    cfg = dict(data=demos_file, out=tmp_path / "run", batch=4, quiet=True)
    train(TrainConfig(aug=aug, steps=2, **cfg))
    with pytest.raises(ValueError, match=r"--resume: the checkpoint was trained on other data \(24 original \+ 8 "
                                         r"augmented samples, fingerprint [0-9a-f]{16}\); this run has 24 \+ 8"):
        train(TrainConfig(aug=other, steps=4, resume=True, **cfg))
    assert train(TrainConfig(aug=aug, steps=4, resume=True, **cfg)).exists()  # the same data resumes
