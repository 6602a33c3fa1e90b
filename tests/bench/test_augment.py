"""``spartn bench augment``: frames per second per synthesizer, as one JSON object."""

from __future__ import annotations

import json
import subprocess
import sys

from typer.testing import CliRunner

from spartn.cli import app


def test_bench_augment_reports_every_synthesizer():
    result = CliRunner().invoke(app, ["bench", "augment", "--demos", "1", "--n-aug", "2", "--synths",
                                      "homography,oracle", "--json"])
    assert result.exit_code == 0, result.output
    r = json.loads(result.output.strip().splitlines()[-1])
    assert set(r["frames_per_second"]) == {"homography", "oracle"}
    assert all(v > 0 for v in r["frames_per_second"].values())
    assert r["demos"] == 1 and r["n_aug"] == 2 and r["image_size"] == [96, 96] and r["nerf_renderer"] == "splat"


def test_bench_augment_bad_renderer_is_one_line():
    proc = subprocess.run([sys.executable, "-m", "spartn.cli", "bench", "augment", "--renderer", "mesh"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and "--renderer 'mesh'" in proc.stderr and "Traceback" not in proc.stderr
