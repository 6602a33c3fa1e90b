"""Object specs a dataset recorded still load where the install that recorded them has gone."""

from __future__ import annotations

import json

import numpy as np
import pytest

from spartn.sim.objects import ObjectSpec, data_path, rerooted


def test_a_bundled_object_recorded_under_another_install_is_found_in_this_one(tmp_path):
    """quick8's demos named their objects under a snapshot's `.venv` symlink; once it was gone, the oracle could not
    rebuild their scenes (docs/runs/quick-gate)."""
    gone = "/elsewhere/.venv/lib/python3.11/site-packages/pybullet_data/random_urdfs/037/037.urdf"
    spec = ObjectSpec.from_dict({"name": "random_037", "path": gone, "scale": 1.0})
    assert spec.path == str(data_path() / "random_urdfs" / "037" / "037.urdf")
    here = data_path() / "duck_vhacd.urdf"
    assert rerooted(str(here)) == str(here)  # an existing path is kept
    mine = tmp_path / "pybullet_data" / "mine.urdf"  # a user's file named like the wheel's folder: not invented
    assert rerooted(str(mine)) == str(mine)
    assert rerooted("/nowhere/cube.urdf") == "/nowhere/cube.urdf"


def _fresh_process_view(monkeypatch):
    """Forget what this process measured, as a new process would."""
    from spartn.sim import objects

    monkeypatch.setattr(objects, "_SCALES", {})
    objects._mesh_vertices.cache_clear()
    objects._mesh_frame_vertices.cache_clear()
    objects.object_geometry.cache_clear()


def test_random_object_scales_are_read_back_from_the_disk_cache_without_loading_a_mesh(tmp_path, monkeypatch):
    """Resolving "train" loaded 895 meshes in every process (~20 s); the scales now come from $SPARTN_CACHE."""
    from spartn.sim import objects

    monkeypatch.setenv("SPARTN_CACHE", str(tmp_path / "cache"))
    _fresh_process_view(monkeypatch)
    cold = objects.random_set(0, 12)
    assert [o.name for o in cold] == [f"random_{i:03d}" for i in range(12)]
    v = objects._mesh_vertices(cold[3].path)  # the rule, by hand, for one of them
    mid, long = np.sort(v.max(0) - v.min(0))[1:]
    assert cold[3].scale == round(float(min(1.0, 0.06 / mid, 0.12 / long)), 6)
    assert len(list((tmp_path / "cache").glob("random_scales-*.json"))) == 1

    _fresh_process_view(monkeypatch)

    def no_mesh(path):
        raise AssertionError(f"loaded {path}")

    monkeypatch.setattr(objects, "_mesh_vertices", no_mesh)
    assert objects.random_set(0, 12) == cold
    assert objects.random_urdf(5) == cold[5]


def test_an_edited_mesh_is_measured_again(tmp_path, monkeypatch):
    import shutil

    from spartn.sim import objects

    monkeypatch.setenv("SPARTN_CACHE", str(tmp_path / "cache"))
    fake = tmp_path / "pybullet_data"
    shutil.copytree(data_path() / "random_urdfs" / "001", fake / "random_urdfs" / "001")
    monkeypatch.setattr(objects, "data_path", lambda: fake)
    _fresh_process_view(monkeypatch)
    before = objects.random_urdf(1)
    assert before.scale < 1.0  # so a 3x larger mesh gets a 3x smaller scale
    mesh = next((fake / "random_urdfs" / "001").glob("*.obj"))
    lines = [" ".join(["v"] + [repr(3.0 * float(x)) for x in line.split()[1:4]]) if line.startswith("v ") else line
             for line in mesh.read_text().splitlines()]
    mesh.write_text("\n".join(lines) + "\n")
    _fresh_process_view(monkeypatch)
    after = objects.random_urdf(1)
    assert abs(after.scale - before.scale / 3.0) < 2e-6
    _fresh_process_view(monkeypatch)
    assert objects.random_urdf(1) == after  # and the new scale is what the cache now holds


def test_a_long_set_stretches_each_object_along_its_longest_side_only():
    """heldout-ood-long (issue 16): every object 12 cm long, wider than the 8 cm opening, its other sides as before."""
    from spartn.sim.objects import LONG_SIDE, _mesh_vertices, resolve_objects

    base, long = resolve_objects("heldout-ood"), resolve_objects("heldout-ood-long")
    assert [o.name + "-long" for o in base] == [o.name for o in long]
    for b, o in zip(base, long, strict=True):
        before = np.sort(np.ptp(_mesh_vertices(b.path, b.stretch), axis=0) * b.scale)
        after = np.sort(np.ptp(_mesh_vertices(o.path, o.stretch), axis=0) * o.scale)
        assert after[2] == pytest.approx(LONG_SIDE, abs=1e-5), o.name
        np.testing.assert_allclose(after[:2], before[:2], atol=1e-6, err_msg=o.name)
        assert sum(s != 1.0 for s in o.stretch) == 1 and o.scale == b.scale
    jenga = resolve_objects("jenga-long")[0]  # a single object's token takes the suffix too
    assert jenga.name == "jenga-long" and max(jenga.stretch) == pytest.approx(0.12 / 0.075, rel=1e-5)


def test_a_stretched_spec_round_trips_and_an_unstretched_one_records_what_it_always_did():
    from spartn.sim.objects import resolve_objects

    duck, long = resolve_objects("duck,duck-long")
    assert set(duck.to_dict()) == {"name", "path", "scale"}
    assert ObjectSpec.from_dict(long.to_dict()) == long and ObjectSpec.from_dict(duck.to_dict()) == duck
    assert ObjectSpec.from_dict(json.loads(json.dumps(long.to_dict()))) == long  # as a dataset's JSON attrs hold it


def test_the_simulated_body_and_its_grasps_are_the_stretched_object(tmp_path, monkeypatch):
    """The physics body, the hull the expert plans on and the grasps all see the 12 cm object, not the 4.5 cm cube."""
    import pybullet as pb

    from spartn.sim.grasps import MAX_WIDTH, load_grasps, object_hull
    from spartn.sim.objects import resolve_objects
    from spartn.sim.scene import GraspScene, SceneConfig

    monkeypatch.setenv("SPARTN_CACHE", str(tmp_path))
    cube = resolve_objects("cube-long")[0]
    assert np.sort(np.ptp(object_hull(cube).vertices, axis=0))[2] == pytest.approx(0.12, abs=1e-4)
    scene = GraspScene(SceneConfig(height=32, width=32))
    scene.reset(cube, 3)
    pb.resetBasePositionAndOrientation(scene._obj, [0, 0, 1], [0, 0, 0, 1], physicsClientId=scene._sim)
    lo, hi = pb.getAABB(scene._obj, physicsClientId=scene._sim)  # in the object's own axes, plus a contact margin
    np.testing.assert_allclose(np.subtract(hi, lo), np.ptp(object_hull(cube).vertices, axis=0), atol=0.006)
    _, widths, _ = load_grasps(cube)
    assert len(widths) and widths.max() <= MAX_WIDTH  # only across the 4.5 cm sides: 12 cm does not fit the hand
    assert widths.max() < 0.06
