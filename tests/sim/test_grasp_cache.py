"""The grasp cache is keyed by the mesh's bytes as well as its path (issue 22): a mesh edited in place is
re-planned, not served the grasps of its old shape."""

from __future__ import annotations

import numpy as np

from spartn.sim.grasps import load_grasps, mesh_digest
from spartn.sim.objects import ObjectSpec


def _box_obj(path, half):
    import trimesh

    trimesh.creation.box(extents=2 * np.asarray(half)).export(path)


def test_an_edited_mesh_is_replanned(tmp_path, monkeypatch):
    monkeypatch.setenv("SPARTN_CACHE", str(tmp_path / "cache"))
    mesh = tmp_path / "box.obj"
    _box_obj(mesh, [0.02, 0.02, 0.02])
    obj = ObjectSpec(name="box", path=str(mesh))
    _, widths, _ = load_grasps(obj)
    cached = list((tmp_path / "cache" / "grasps").glob("box_*.npz"))
    assert len(cached) == 1
    with np.load(cached[0]) as z:
        assert str(z["mesh_sha256"]) == mesh_digest(obj)
    np.testing.assert_array_equal(load_grasps(obj)[1], widths)  # a hit: the same grasps

    _box_obj(mesh, [0.01, 0.03, 0.02])  # same path, another shape: the 4 cm box is now 2 × 6 × 4 cm
    from spartn.sim import grasps, objects

    for fn in (objects.object_geometry, objects._mesh_vertices, objects._mesh_frame_vertices, grasps.object_hull):
        fn.cache_clear()  # this process's memo of the old mesh (a new process has none)
    _, new_widths, _ = load_grasps(obj)
    assert len(list((tmp_path / "cache" / "grasps").glob("box_*.npz"))) == 1  # overwritten in place
    # Every antipodal pair of the first box spans its 4 cm; the second box offers a 2 cm pair as well.
    assert new_widths.min() < widths.min() - 0.01
