"""Object specs a dataset recorded still load where the install that recorded them has gone."""

from __future__ import annotations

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
