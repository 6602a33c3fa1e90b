"""``spartn bench collect``: the numbers it promises, measured on one short episode."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from spartn.bench.collect import bench_collect
from spartn.cli import app
from spartn.sim.objects import resolve_objects


def test_bench_collect_times_collection_and_rendering():
    r = bench_collect(resolve_objects("train")[:1], episodes=1, seed=3)
    assert r["episodes"] == 1 and r["workers"] == 1 and r["dart"] is False
    assert r["wall_s"] > 0 and r["observe_ms"] > 0 and r["render_wrist_ms"] > 0
    assert abs(r["episodes_per_s"] - 1 / r["wall_s"]) <= 0.01 / r["wall_s"] + 1e-3  # both rounded for printing
    assert r["success_rate"] in (0.0, 1.0)  # one episode: it either grasped or not


def test_bench_collect_cli_prints_one_json_object():
    result = CliRunner().invoke(app, ["bench", "collect", "--episodes", "1", "--seed", "3", "--json"])
    assert result.exit_code == 0, result.output
    r = json.loads(result.output.strip().splitlines()[-1])
    assert r["episodes"] == 1 and r["steps_per_s"] > 0
