"""The nerf CLI commands end to end on tiny inputs (few optimisation steps: this checks plumbing, not quality)."""

import json
import subprocess
import sys

import imageio.v3 as iio
import numpy as np
from typer.testing import CliRunner

from spartn.cli import app
from spartn.data.transforms_json import write_transforms

runner = CliRunner()


def test_fit_and_render_from_transforms_json(tmp_path, tiny_scene):
    views, _ = tiny_scene
    folder = tmp_path / "scene"
    write_transforms(folder, views.images, views.T_world_cam, views.K, views.mask,
                     names=[f"view_{i:02d}.png" for i in range(len(views.images))])
    res = runner.invoke(app, ["fit-nerf", "--transforms", str(folder / "transforms.json"), "--out",
                              str(tmp_path / "field.pt"), "--iters", "3", "--quiet", "--device", "cpu"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "field.pt").exists()
    res = runner.invoke(app, ["render-nerf", str(tmp_path / "field.pt"), "--transforms", str(folder),
                              "--out", str(tmp_path / "renders")])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in (tmp_path / "renders").iterdir())
    assert names == [f"view_{i:02d}.png" for i in range(len(views.images))]
    assert iio.imread(tmp_path / "renders" / names[0]).shape == (32, 32, 3)


def test_fit_many_and_audit_from_a_dataset(tmp_path):
    from tests.test_distributed import _synthetic_dataset

    data = _synthetic_dataset(tmp_path / "demos.hdf5", n_demos=1, n_views=8)
    res = runner.invoke(app, ["fit-nerf", str(data), "--demos", "0", "--out", str(tmp_path / "nerfs"),
                              "--iters", "3", "--holdout", "4", "--quiet"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["audit-nerf", str(data), "--nerfs", str(tmp_path / "nerfs"), "--json"])
    assert res.exit_code == 0, res.output
    report = json.loads(res.output)
    row = report["fields"][0]
    assert row["demo"] == "demo_0" and np.isfinite(row["psnr_heldout"])
    assert "psnr_perturbed" not in row  # no simulator scene stored with these demos: no oracle
    assert json.loads((tmp_path / "nerfs" / "audit.json").read_text())["flagged"] == report["flagged"]


def test_bad_input_is_one_line_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-c", "from spartn.cli import main; main()", "render-nerf",
                           str(tmp_path / "missing.field"), "--transforms", str(tmp_path)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("error:") and len(proc.stderr.strip().splitlines()) == 1
