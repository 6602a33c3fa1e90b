"""``observed_pixels``: which pixels of a perturbed view show a surface some training view saw."""

from __future__ import annotations

import numpy as np

from spartn.geometry import make_pose, pose_from_vector
from spartn.nerf.audit import observed_pixels
from spartn.nerf.rays import pixel_directions

H = W = 24
K = np.array([[12.0, 0.0, W / 2], [0.0, 12.0, H / 2], [0.0, 0.0, 1.0]])  # 90° field of view


def plane_depth(T_world_cam: np.ndarray, z_plane: float = 0.0) -> np.ndarray:
    """(H, W) camera z-depth of the plane z = z_plane seen from a camera above it (exact ray–plane hit)."""
    d = pixel_directions(K, H, W) @ T_world_cam[:3, :3].T  # world directions with camera-z 1
    t = (z_plane - T_world_cam[2, 3]) / d[..., 2]
    return np.where(t > 0, t, np.inf)


def looking_down(x: float = 0.0, height: float = 0.5) -> np.ndarray:
    """A camera at (x, 0, height) looking straight down (OpenCV: +z forward = world −z)."""
    return make_pose(np.diag([1.0, -1.0, -1.0]), np.array([x, 0.0, height]))


def test_the_source_view_itself_is_observed_except_where_its_mask_hid_it():
    T = looking_down()
    mask = np.zeros((H, W), bool)
    mask[-6:, 8:16] = True
    d = plane_depth(T)
    seen = observed_pixels(T[None], d[None], T[None], d[None], K, mask)
    assert seen.shape == (1, H, W)
    np.testing.assert_array_equal(seen[0], ~mask)


def test_rotating_past_the_border_leaves_the_new_strip_unobserved():
    src = looking_down()
    tgt = src @ pose_from_vector(np.array([0, 0, 0, 0.0, 0.3, 0.0]))  # yaw about the camera's y axis
    seen = observed_pixels(tgt[None], plane_depth(tgt)[None], src[None], plane_depth(src)[None], K)
    # The camera turned towards +x_cam: its right-hand columns see plane beyond the source's right border.
    frac_by_col = seen[0].mean(axis=0)
    assert frac_by_col[:W // 2].min() == 1.0
    assert frac_by_col[-3:].max() == 0.0
    assert 0.1 < 1 - seen.mean() < 0.5


def test_an_occluder_in_the_source_view_hides_what_is_behind_it():
    src, tgt = looking_down(0.0), looking_down(0.02)
    d_src = plane_depth(src)
    d_src[8:16, 8:16] = 0.2  # something 30 cm above the plane in the source view only (it is gone since)
    seen = observed_pixels(tgt[None], plane_depth(tgt)[None], src[None], d_src[None], K)
    assert not seen[0, 10:14, 8:14].any()  # behind the occluder: never seen
    assert seen[0, :4].all() and seen[0, -4:].all()
    # A second source view without the occluder sees it all.
    both = observed_pixels(tgt[None], plane_depth(tgt)[None], np.stack([src, tgt]),
                           np.stack([d_src, plane_depth(tgt)]), K)
    assert both.all()
