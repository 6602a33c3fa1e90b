"""``spartn train`` and ``spartn bench policy``: thin shells over the library."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
from typer.testing import CliRunner

from spartn.cli import app
from spartn.policy import Policy

runner = CliRunner()


def test_train_command_writes_a_loadable_checkpoint(tmp_path, demos_file):
    out = tmp_path / "run"
    args = ["train", "--data", str(demos_file), "--out", str(out), "--steps", "6", "--batch", "8", "--seed", "3",
            "--quiet", "--loss", "point-matching"]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "checkpoint.pt" in result.output and "valid loss" in result.output
    assert Policy.load(out, threads=None).act(_blank()).shape == (7,)
    assert (out / "loss_curve.png").exists() and (out / "train_log.jsonl").exists()
    # --init fine-tunes that checkpoint; one of another architecture is refused in one line, with no run folder.
    result = runner.invoke(app, [*args[:4], str(tmp_path / "tuned"), *args[5:], "--init", str(out / "checkpoint.pt")])
    assert result.exit_code == 0, result.output
    assert json.loads((tmp_path / "tuned" / "config.json").read_text())["train"]["init"] == str(out / "checkpoint.pt")
    result = runner.invoke(app, [*args[:4], str(tmp_path / "wide"), *args[5:], "--proprio",
                                 "--init", str(out / "checkpoint.pt")])
    assert result.exit_code != 0 and "init: policy_config.proprio" in str(result.exception)
    assert not (tmp_path / "wide").exists()


def _blank():
    return np.zeros((32, 32, 3), np.uint8)


def test_train_command_bad_input_is_one_line(tmp_path, demos_file):
    cmd = [sys.executable, "-m", "spartn.cli", "train", "--data", str(demos_file), "--out", str(tmp_path / "r"),
           "--encoder", "vit"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error:") and "encoder" in proc.stderr and "Traceback" not in proc.stderr
    missing = subprocess.run([*cmd[:5], str(tmp_path / "nope.hdf5"), *cmd[6:8]], capture_output=True, text=True,
                             timeout=120)
    assert missing.returncode == 2 and "no such file" in missing.stderr


def test_bench_policy_json():
    result = runner.invoke(app, ["bench", "policy", "--json", "--image-size", "32", "--act-calls", "5",
                                 "--train-steps", "2", "--batch", "4"])
    assert result.exit_code == 0, result.output
    r = json.loads(result.output)
    assert r["act_ms_median"] > 0 and r["train_steps_per_s"] > 0 and r["image_size"] == [32, 32]
