"""``action_errors`` and ``spartn policy-error``: offline action error against recorded labels."""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from typer.testing import CliRunner

from spartn.cli import app
from spartn.data import load_demos
from spartn.policy.offline import action_errors

runner = CliRunner()


class _LabelPolicy:
    """Answers with the recorded label of each frame (looked up by image bytes), plus a fixed offset."""

    def __init__(self, data, offset, flip_gripper=False):
        demos, _ = load_demos(data)
        self.table = {d.images[i].tobytes(): d.actions[i].astype(np.float64) for d in demos
                      for i in range(len(d.actions))}
        self.offset, self.flip = np.asarray(offset, np.float64), flip_gripper
        self.config = SimpleNamespace(proprio=False)

    def predict(self, images, poses=None):
        assert poses is None
        out = np.stack([self.table[im.tobytes()] for im in images]) + self.offset
        if self.flip:
            out[:, 6] = -out[:, 6]
        return out


def test_exact_labels_give_zero_error(demos_file):
    r = action_errors(_LabelPolicy(demos_file, np.zeros(7)), demos_file, batch=5)
    assert r["frames"] == 32
    assert r["translation_abs_error"] == 0 and r["rotation_abs_error"] == 0 and r["gripper_disagreement"] == 0
    assert r["translation_error_m"] == pytest.approx(0, abs=1e-12)
    assert r["rotation_error_rad"] == pytest.approx(0, abs=1e-6)


def test_errors_are_decoded_with_the_action_scale(demos_file):
    delta = 0.1
    r = action_errors(_LabelPolicy(demos_file, [delta, 0, 0, 0, 0, 0, 0], flip_gripper=True), demos_file)
    assert r["translation_abs_error"] == pytest.approx(delta / 3)
    assert r["translation_error_m"] == pytest.approx(0.06 * delta)  # DEFAULT_ACTION_SCALE: 6 cm per unit
    assert r["rotation_error_rad"] == pytest.approx(0, abs=1e-6)
    assert r["gripper_disagreement"] == 1.0


def test_policy_error_command(tmp_path, demos_file):
    out = tmp_path / "run"
    train = runner.invoke(app, ["train", "--data", str(demos_file), "--out", str(out), "--steps", "3", "--batch", "8",
                                "--quiet"])
    assert train.exit_code == 0, train.output
    result = runner.invoke(app, ["policy-error", str(out), "--data", str(demos_file), "--json"])
    assert result.exit_code == 0, result.output
    r = json.loads(result.output)
    assert r["frames"] == 32 and np.isfinite([r["translation_error_m"], r["rotation_error_rad"]]).all()
    text = runner.invoke(app, ["policy-error", str(out), "--data", str(demos_file)])
    assert text.exit_code == 0 and "mm" in text.output and "gripper disagreement" in text.output
    proc = subprocess.run([sys.executable, "-m", "spartn.cli", "policy-error", str(out), "--data",
                           str(tmp_path / "nope.hdf5")], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "nope.hdf5: no such file" in proc.stderr and "Traceback" not in proc.stderr
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    proc = subprocess.run([sys.executable, "-m", "spartn.cli", "policy-error", str(junk), "--data", str(demos_file)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "junk.pt: not a readable checkpoint" in proc.stderr
    assert "Traceback" not in proc.stderr
