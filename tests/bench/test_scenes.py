"""The synthetic scenes' meshes come from the one textured-mesh builder, ``spartn.sim.assets.box_mesh``."""

from __future__ import annotations

import numpy as np

from spartn.sim.assets import box_mesh


def test_flat_square_is_the_top_face_of_a_box():
    cells, half = 4, (0.4, 0.3, 0.05)
    verts, idx, uvs, normals = (np.asarray(a, float) for a in box_mesh((0.4, 0.3, 0.0), cells, faces=((2, 1.0),)))
    assert verts.shape == ((cells + 1) ** 2, 3) and len(idx) == 6 * cells**2
    assert np.all(verts[:, 2] == 0.0)
    np.testing.assert_allclose(sorted(set(verts[:, 0].round(12))), np.linspace(-0.4, 0.4, cells + 1), atol=1e-12)
    np.testing.assert_allclose(sorted(set(verts[:, 1].round(12))), np.linspace(-0.3, 0.3, cells + 1), atol=1e-12)
    # uv spans [0, 1]² linearly in x and y (a texture covers the square once, unmirrored).
    np.testing.assert_allclose(uvs[:, 0], verts[:, 0] / 0.8 + 0.5, atol=1e-12)
    np.testing.assert_allclose(uvs[:, 1], verts[:, 1] / 0.6 + 0.5, atol=1e-12)
    assert np.all(normals == [0.0, 0.0, 1.0])
    tri = verts[idx.astype(int).reshape(-1, 3)]
    face_normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(face_normals[:, 2] > 0)  # counter-clockwise seen from above
    # The same quads as the top (+z, last) face of the whole box, moved down by its half height.
    box_verts = np.asarray(box_mesh(half, cells)[0])
    np.testing.assert_allclose(box_verts[-len(verts):] - [0, 0, half[2]], verts, atol=1e-12)
