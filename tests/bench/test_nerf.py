"""``spartn bench nerf`` on one benchmark demo at a tiny config: the JSON it promises, with sane values."""

from __future__ import annotations

from spartn.bench.nerf import bench_nerf
from spartn.sim.collect import collect
from tests.nerf.conftest import tiny_config


def test_bench_nerf_reports_both_renderers(tmp_path):
    data = collect("train", episodes=1, seed=5, out=tmp_path / "demos.hdf5", quiet=True)
    r = bench_nerf(1, data=data, config=tiny_config(holdout_every=4), threads=1, workdir=tmp_path / "work")
    for key in ("fit_seconds_median", "psnr_heldout_mean", "psnr_perturbed_mean", "ssim_perturbed_mean",
                "render_fps", "render_fps_volume", "device", "threads", "psnr_perturbed_splat_mean",
                "bake_seconds_median", "splat_hole_fraction_mean"):
        assert key in r, key
    assert r["demos"] == 1 and r["threads"] == 1 and r["device"] == "cpu"
    assert r["render_fps"] > 0 and r["render_fps_volume"] > 0 and r["bake_seconds_median"] > 0
    # The point renderer reproduces the field it baked: its score against the oracle tracks the volume render's.
    assert abs(r["psnr_perturbed_splat_mean"] - r["psnr_perturbed_mean"]) < 1.5
    assert 0.0 <= r["splat_hole_fraction_mean"] < 0.25
    # Perturbed views rotate some surface in that no training view saw; the field is worst there.
    assert 0.0 < r["unobserved_fraction_mean"] < 0.3
    assert r["psnr_perturbed_observed_mean"] > r["psnr_perturbed_mean"]
