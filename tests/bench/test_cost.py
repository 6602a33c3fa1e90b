"""``spartn bench cost``: a profile's units of work counted as the runner makes them, priced at measured rates."""

from __future__ import annotations

import json
import math

import pytest
from typer.testing import CliRunner

from spartn.bench.cost import (
    DEFAULT_UNITS,
    STAGES,
    estimate,
    load_units,
    table_rows,
    units_from_gpu_check,
    window_steps,
)
from spartn.cli import app
from spartn.errors import SpartnInputError
from spartn.experiments.config import load_profile


def tiny_profile(**changes) -> dict:
    """2 methods (bc, spartn) × 2 seeds, 3 expert + 2 DART demos, 5 held-out OOD objects × 2 trials."""
    profile = {
        "experiment": {"seeds": [0, 1], "profile": "tiny"},
        "collect": {"objects": "heldout-ood", "episodes": 3, "dart_episodes": 2},  # 13 objects
        "nerf": {"device": "cpu"},
        "augment": {"n_aug": 4, "window": [5, 13]},
        "train": {"encoder": "conv", "batch": 64, "steps": 100, "device": "cpu"},
        "methods": {"run": ["bc", "spartn"]},
        "eval": {"sets": ["heldout-ood"], "trials": 2, "max_objects": 5, "videos": 0},
    }
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        profile.setdefault(section, {})[key] = value
    return profile


#: One unit of every kind the tiny profile needs, each a distinct value so that a wrong pairing shows.
UNITS = {
    "collect.episode_core_s": 10.0, "collect.dart_episode_core_s": 20.0, "collect.grasp_object_core_s": 3.0,
    "collect.steps_per_episode": 20.0, "collect.dart_steps_per_episode": 25.0,
    "collect.frame_bytes": 1000.0, "collect.dart_frame_bytes": 2000.0, "collect.peak_rss_bytes": 5e8,
    # three demos whose static windows (steps before the first close) are 20, 10 and 4 long
    "collect.static_steps_per_demo": [20, 10, 4],
    "nerf.field_core_s": 60.0, "nerf.field_bytes": 3e7, "nerf.peak_rss_bytes": 1.5e9,
    "augment.frame_core_s.nerf": 0.5, "augment.fit_core_s.nerf": 30.0, "augment.frame_bytes.nerf": 100.0,
    "augment.image_cache_frame_bytes": 10.0, "augment.peak_rss_bytes.nerf": 8e8,
    "train.step_core_s.conv.b64": 0.25, "train.checkpoint_bytes.conv": 7e6, "train.peak_rss_bytes.conv.b64": 1e9,
    "eval.episode_core_s.conv": 4.0, "eval.peak_rss_bytes.conv": 9e8, "eval.video_bytes": 5e5,
}


def test_window_steps_is_the_static_window_inside_the_inclusive_window():
    # static windows 0..19, 0..9, 0..3 against steps 5-13: 9, 5 (steps 5-9) and none
    assert window_steps([20, 10, 4], (5, 13)) == [9, 5, 0]
    assert window_steps([20, 10, 4], None) == [20, 10, 4]
    assert window_steps([14, 13, 6], [5, 13]) == [9, 8, 1]


def test_unit_counts_of_a_tiny_profile_by_hand():
    r = estimate(tiny_profile(), UNITS)
    s = r["stages"]
    assert list(s) == list(STAGES)
    assert s["collect"]["units"] == 3 + 2
    assert s["nerf"]["units"] == 3  # one field per expert demo (spartn renders with NeRF)
    assert s["augment"]["units"] == 4 * (9 + 5 + 0)  # N_aug × in-window steps, one synthesizer
    assert s["train"]["units"] == 2 * 2 * 100  # bc and spartn, 2 seeds, 100 steps
    assert s["dagger"]["units"] == 0
    assert s["eval"]["units"] == 2 * 2 * 5 * 2  # methods × seeds × 5 objects × 2 trials

    h = 3600
    # grasps once per object used: min(13 objects, 5 episodes)
    assert s["collect"]["core_hours"] == pytest.approx((3 * 10 + 2 * 20 + 5 * 3) / h)
    assert s["nerf"]["core_hours"] == pytest.approx(3 * 60 / h)
    assert s["augment"]["core_hours"] == pytest.approx((56 * 0.5 + 3 * 30) / h)
    assert s["train"]["core_hours"] == pytest.approx(400 * 0.25 / h)
    assert s["eval"]["core_hours"] == pytest.approx(40 * 4 / h)
    assert r["total"]["core_hours"] == pytest.approx((85 + 180 + 118 + 100 + 160) / h)

    assert s["collect"]["disk_bytes"] == pytest.approx(3 * 20 * 1000 + 2 * 25 * 2000)
    assert s["nerf"]["disk_bytes"] == pytest.approx(3 * 3e7)
    assert s["augment"]["disk_bytes"] == pytest.approx(56 * (100 + 10))  # the set and its training image cache
    assert s["train"]["disk_bytes"] == pytest.approx(4 * 7e6)  # one checkpoint per policy
    assert s["eval"]["disk_bytes"] == 0  # no videos
    assert s["nerf"]["peak_rss_bytes"] == 1.5e9 and r["total"]["peak_rss_bytes"] == 1.5e9
    # a CPU profile has no GPU-hours to report: "—", not "not measured"
    assert not any(v["gpu_stage"] for v in s.values())
    assert [row[3] for row in table_rows(r)] == ["—"] * 7


def test_dagger_without_bc_trains_round_zero_and_rewrites_its_aggregate():
    profile = tiny_profile(methods__run=["spartn-imgaug", "dagger"], dagger__rounds=2,
                           dagger__episodes_per_round=3, dagger__label_steps=[6, 12],
                           eval__episodes=10, eval__max_objects=3)
    units = {**UNITS, "train.step_core_s.conv.b64.imgaug": 0.5, "dagger.rollout_core_s.conv": 6.0,
             "dagger.peak_rss_bytes.conv": 7e8, "train.peak_rss_bytes.conv.b64.imgaug": 1.2e9}
    s = estimate(profile, units)["stages"]
    assert s["train"]["units"] == 1 * 2 * 100 and s["train"]["core_hours"] == pytest.approx(200 * 0.5 / 3600)
    assert s["dagger"]["units"] == 2 * 2 * 3  # seeds × rounds × rollouts per round
    # no bc policy stands in for round 0: each seed trains rounds + 1 times
    assert s["dagger"]["core_hours"] == pytest.approx((12 * 6.0 + 2 * 3 * 100 * 0.25) / 3600)
    assert s["dagger"]["units_text"] == "12 rollouts + 600 steps"
    # round r rewrites the aggregate of r × 3 rollouts × 6 relabels (steps 6-11); 4 checkpoints per seed
    assert s["dagger"]["disk_bytes"] == pytest.approx(2 * 3 * 6 * (1 + 2) * 1000 + 2 * 4 * 7e6)
    assert s["dagger"]["peak_rss_bytes"] == 1e9  # its retraining's peak (the larger)
    assert s["eval"]["units"] == 2 * 2 * 3 * 4  # ⌈10 episodes / 3 objects⌉ = 4 trials each


@pytest.mark.parametrize("name, stage", [("nerf.field_core_s", "nerf"), ("train.step_core_s.conv.b64", "train"),
                                         ("eval.episode_core_s.conv", "eval")])
def test_hours_scale_linearly_with_a_rate(name, stage):
    base = estimate(tiny_profile(), UNITS)["stages"]
    tripled = estimate(tiny_profile(), {**UNITS, name: 3 * UNITS[name]})["stages"]
    assert tripled[stage]["core_hours"] == pytest.approx(3 * base[stage]["core_hours"])
    for other in set(STAGES) - {stage}:
        assert tripled[other]["core_hours"] == base[other]["core_hours"]


def test_a_missing_unit_is_not_measured_never_zero():
    units = {k: v for k, v in UNITS.items() if k != "augment.frame_core_s.nerf"}
    r = estimate(tiny_profile(), units)
    assert r["stages"]["augment"]["core_hours"] is None
    assert r["stages"]["augment"]["missing"] == ["augment.frame_core_s.nerf"]
    assert r["total"]["core_hours"] is None and "augment.frame_core_s.nerf" in r["missing"]
    assert r["stages"]["train"]["core_hours"] == pytest.approx(400 * 0.25 / 3600)  # the rest is still priced
    row = {row[0]: row for row in table_rows(r)}
    assert row["augment"][2] == "not measured" and row["total"][2] == "not measured"
    # without the demos' static windows the frames themselves are unknown
    r = estimate(tiny_profile(), {k: v for k, v in UNITS.items() if k != "collect.static_steps_per_demo"})
    assert r["stages"]["augment"]["units"] is None and r["stages"]["augment"]["disk_bytes"] is None
    # a GPU profile without GPU rates: "not measured", not 0
    r = estimate(tiny_profile(nerf__device="cuda", train__device="cuda"), UNITS)
    assert r["stages"]["nerf"]["gpu_hours"] is None and r["stages"]["train"]["gpu_stage"]
    assert r["total"]["gpu_hours"] is None
    assert {row[0]: row[3] for row in table_rows(r)}["nerf"] == "not measured"


def test_gpu_rates_from_gpu_check_price_the_gpu_stages():
    line = {"device": "cuda", "small": False, "nerf_fit_s_per_field": [10.0, 14.0], "augment_frames": 576,
            "augment_s": 28.8, "bc_recipe": "resnet18/point-matching", "bc_steps_per_s": 20.0}
    rates = units_from_gpu_check(line)
    assert rates == {"nerf.field_gpu_s": 12.0, "augment.frame_gpu_s.nerf": pytest.approx(0.05),
                     "train.step_gpu_s.resnet18.b100.imgaug": 0.05}
    with pytest.raises(ValueError, match="measured no GPU rate"):
        units_from_gpu_check({**line, "small": True})
    profile = tiny_profile(nerf__device="cuda", train__device="cuda", train__encoder="resnet18", train__batch=100)
    r = estimate(profile, {**UNITS, **rates})
    assert r["stages"]["nerf"]["gpu_hours"] == pytest.approx(3 * 12.0 / 3600)
    # bc's plain steps take the image-augmentation rate, an upper bound, and say so
    assert r["stages"]["train"]["gpu_hours"] == pytest.approx(400 * 0.05 / 3600)
    assert any("upper bound" in n for n in r["stages"]["train"]["notes"])


def test_load_units_wants_every_entry_traced_to_a_command(tmp_path):
    entry = {"value": 1.0, "unit": "core-s", "command": "x", "date": "2026-12-21", "machine": "2-core CPU, no GPU"}
    path = tmp_path / "units.json"
    path.write_text(json.dumps({"units": {"a": entry, "b": {k: v for k, v in entry.items() if k != "command"}}}))
    with pytest.raises(SpartnInputError, match="unit 'b': missing command"):
        load_units(path)
    path.write_text(json.dumps({"units": {"a": {**entry, "value": float("nan")}}}))
    with pytest.raises(SpartnInputError, match="not a finite number"):
        load_units(path)


def test_the_committed_units_price_every_cpu_stage_of_the_paper_profile():
    raw = json.loads(DEFAULT_UNITS.read_text())["units"]
    assert all(e["machine"] == "2-core CPU, no GPU" and e["command"] for e in raw.values())
    assert not [k for k in raw if "gpu" in k]  # no GPU was available: no GPU rate may be claimed
    r = estimate(load_profile("paper"), load_units(DEFAULT_UNITS))
    for stage in STAGES:
        s = r["stages"][stage]
        assert s["units"] > 0 and math.isfinite(s["core_hours"]) and s["core_hours"] > 0, stage
        assert math.isfinite(s["disk_bytes"]) and math.isfinite(s["peak_rss_bytes"]), stage
    assert r["stages"]["collect"]["units"] == 2500 + 2500
    assert r["stages"]["augment"]["units"] == 3 * 2500 * 9 * 100  # HA, NeRF, oracle sets; 9 steps in 5-13
    assert r["stages"]["train"]["units"] == 9 * 4 * 100_000
    assert r["stages"]["eval"]["units"] == 10 * 4 * (13 * 10 + 100 * 10)
    # paper trains and fits on CUDA: those GPU-hours are not measured, and say so
    gpu = {k: v["gpu_hours"] for k, v in r["stages"].items() if v["gpu_stage"]}
    assert set(gpu) == {"nerf", "augment", "train", "dagger"} and set(gpu.values()) == {None}


def test_cli_prints_the_table_and_json():
    runner = CliRunner()
    result = runner.invoke(app, ["bench", "cost", "--profile", "paper", "--json"])
    assert result.exit_code == 0, result.output
    r = json.loads(result.output.strip().splitlines()[-1])
    assert r["profile"] == "paper" and r["total"]["gpu_hours"] is None
    result = runner.invoke(app, ["bench", "cost", "--profile", "paper", "--cores", "2"])
    assert result.exit_code == 0, result.output
    assert "not measured" in result.output and "dagger" in result.output
