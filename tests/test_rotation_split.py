"""scripts/rotation_split.py: success split by whether the non-rotating expert failed on a scene (issue 16)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

_SPEC = importlib.util.spec_from_file_location(
    "rotation_split", Path(__file__).resolve().parents[1] / "scripts" / "rotation_split.py")
rotation_split = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rotation_split)


def _trials(successes, seeds=None):
    seeds = seeds or list(range(100, 100 + len(successes)))
    return [{"object": f"o{i % 2}", "trial": i // 2, "seed": s, "success": bool(x)}
            for i, (x, s) in enumerate(zip(successes, seeds, strict=True))]


def _write(run: Path, method: str, seed: int, successes, seeds=None):
    f = run / "eval" / method / f"seed_{seed}" / "long" / "results.json"
    f.parent.mkdir(parents=True)
    f.write_text(json.dumps({"trials": _trials(successes, seeds)}))


def test_each_method_is_split_on_the_probes_failures_and_paired_with_bc_there(tmp_path):
    probe = {"trials": _trials([0, 0, 1, 1, 1, 1])}  # scenes 0 and 1 need rotation
    _write(tmp_path, "bc", 0, [0, 0, 1, 1, 1, 0])
    _write(tmp_path, "bc", 1, [1, 0, 1, 1, 0, 1])
    _write(tmp_path, "dart", 0, [1, 1, 1, 1, 1, 0])
    _write(tmp_path, "dart", 1, [1, 1, 1, 0, 0, 1])
    res = rotation_split.split(tmp_path, "long", probe, ["dart"])
    assert (res["scenes"], res["need_rotation"]) == (6, 2)
    bc, dart = res["methods"]["bc"], res["methods"]["dart"]
    assert bc["needs_rotation"]["per_seed"] == [0.0, 0.5] and bc["rest"]["per_seed"] == [0.75, 0.75]
    assert dart["needs_rotation"]["success"] == 1.0 and dart["rest"]["success"] == pytest.approx(0.625)
    assert dart["needs_rotation"]["vs_bc"]["mean"] == pytest.approx(0.75)
    assert dart["rest"]["vs_bc"]["mean"] == pytest.approx(-0.125)
    assert "vs_bc" not in bc["rest"]


def test_an_evaluation_on_other_scenes_is_refused(tmp_path):
    probe = {"trials": _trials([0, 1])}
    _write(tmp_path, "bc", 0, [1, 1], seeds=[100, 999])  # the second scene drawn from another seed
    with pytest.raises(ValueError, match="not the probe's"):
        rotation_split.split(tmp_path, "long", probe, [])
