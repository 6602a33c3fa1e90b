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


def test_low_psnr_flag_follows_an_independently_computed_psnr(tmp_path):
    """audit_fields flags a field whose held-out PSNR (no oracle here) is below the floor. The PSNR is recomputed
    here from the field's own renders of its held-out frames, 10·log10(1 / MSE) over the pixels outside the
    gripper mask, and the floor is put just above and just below it."""
    from spartn.bench.nerf import audit_fields
    from spartn.data import load_demos
    from spartn.nerf import Field, fit_many, render
    from tests.nerf.conftest import tiny_config
    from tests.test_distributed import _synthetic_dataset

    data = _synthetic_dataset(tmp_path / "demos.hdf5", n_demos=1, n_views=8)
    fit_many(data, [0], tmp_path / "nerfs", tiny_config(steps=10, holdout_every=3), quiet=True)
    (demo,), meta = load_demos(data)
    field = Field.load(tmp_path / "nerfs" / "demo_0.field")
    held = field.info["heldout_steps"]
    assert held
    rgb, _ = render(field, demo.T_world_cam(meta.camera)[held], meta.camera.K, meta.camera.height,
                    meta.camera.width)
    keep = ~meta.gripper_mask
    diff = rgb.astype(np.float64) / 255 - demo.images[held].astype(np.float64) / 255
    own = 10 * np.log10(1 / np.mean(diff[:, keep] ** 2))
    for floor, flagged in ((own + 0.5, True), (own - 0.5, False)):
        report = audit_fields(data, tmp_path / "nerfs", psnr_floor=floor, write=False)
        row = report["fields"][0]
        assert abs(row["psnr_heldout"] - own) < 1e-6
        assert row["flagged"] is flagged and report["flagged"] == (["demo_0"] if flagged else [])
