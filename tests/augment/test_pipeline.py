"""Alg. 1 lines 10–20 with the homography synthesizer on synthetic demos (no simulator, no NeRF needed)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spartn.augment import AugmentParams, HomographySynthesizer, augment_demo, augmentation_steps
from spartn.augment.synthesizers import homography_warp
from spartn.data import load_demos
from spartn.geometry import decode_action, invert, make_pose, pose_from_vector

#: The benchmark's panda hand in the ee frame (10.5 cm behind the fingertips, DESIGN §5 / GA-DDPG).
HAND = (0.0, 0.0, -0.105)


class ConstantSynth:
    """Renders a constant colour: makes the splice visible."""

    name, rotation_only = "constant", False

    def fit(self, demo, camera, mask):
        return (camera.height, camera.width)

    def render(self, state, T_world_cam):
        return np.full((len(T_world_cam), *state, 3), 7, np.uint8)


class PoseSynth:
    """Renders the camera pose it is asked for (the translation, in 0.01 mm steps mod 256, as the three colour
    channels) and records every pose, so a test sees exactly where the pipeline put the camera."""

    name = "pose"

    def __init__(self, rotation_only: bool = False):
        self.rotation_only = rotation_only
        self.asked: list[np.ndarray] = []

    def fit(self, demo, camera, mask):
        return (camera.height, camera.width)

    def render(self, state, T_world_cam):
        T_world_cam = np.asarray(T_world_cam)
        self.asked.append(T_world_cam.copy())
        return np.broadcast_to(encode_translation(T_world_cam)[:, None, None, :], (len(T_world_cam), *state, 3))


def encode_translation(T_world_cam: np.ndarray) -> np.ndarray:
    return (np.round(T_world_cam[:, :3, 3] * 1e5).astype(np.int64) % 256).astype(np.uint8)


def _augment(small_dataset, synth, **kw):
    path, _, meta = small_dataset
    demo = load_demos(path, ["demo_1"])[0][0]
    params = AugmentParams(synthesizer=synth.name, n_aug=kw.pop("n_aug", 9), steps=kw.pop("steps", None), **kw)
    out, stats = augment_demo(
        demo,
        meta.camera,
        meta.gripper_mask,
        synth,
        synth.fit(demo, meta.camera, meta.gripper_mask),
        params,
        meta.action_scale,
    )
    return demo, meta, out, stats, params


def test_window_is_static_part_and_range(small_dataset):
    path, _, _ = small_dataset
    demo = load_demos(path, ["demo_1"])[0][0]  # 7 steps, gripper closes at step 5
    np.testing.assert_array_equal(augmentation_steps(demo, None), np.arange(5))
    np.testing.assert_array_equal(augmentation_steps(demo, (2, 13)), [2, 3, 4])


@pytest.mark.parametrize("pivot", ["ee", HAND, "cam"])
def test_labels_reach_the_expert_target(small_dataset, pivot):
    """T_world_eetilde @ decode(ã) == T_world_ee[k] @ decode(a_k) for every unclipped sample; gripper copied."""
    demo, meta, out, stats, params = _augment(small_dataset, ConstantSynth(), alpha=0.2, beta=0.003, pivot=pivot)
    assert len(out) == 5 * params.n_aug == stats["samples"]
    k = out.extras["source_step"]
    T_label, g_label = decode_action(out.actions, meta.action_scale)
    T_orig, g_orig = decode_action(demo.actions[k], meta.action_scale)
    unclipped = np.all(np.abs(out.actions[:, :6]) < 1.0 - 1e-9, axis=1)
    assert unclipped.mean() > 0.5
    # float32 storage of the source demo's poses and actions bounds the agreement, not the maths.
    np.testing.assert_allclose(
        (out.T_world_ee @ T_label)[unclipped], (demo.T_world_ee[k] @ T_orig)[unclipped], atol=1e-9
    )
    np.testing.assert_array_equal(g_label, g_orig)
    # The stored perturbation is ε: T_world_eetilde = T_world_ee @ ε.
    np.testing.assert_allclose(
        out.T_world_ee, demo.T_world_ee[k] @ pose_from_vector(out.extras["perturbation"]), atol=1e-12
    )
    angle = Rotation.from_euler("xyz", out.extras["perturbation"][:, 3:]).magnitude()
    assert np.all(angle <= 0.2 * np.sqrt(3) + 1e-9)  # conjugation by the pivot keeps the rotation angle
    if pivot != "cam":  # pivot frames with the ee's axes keep each Euler angle too
        assert np.all(np.abs(out.extras["perturbation"][:, 3:]) <= 0.2 + 1e-9)
    if pivot == "ee":
        assert np.all(np.abs(out.extras["perturbation"][:, :3]) <= 0.003)


@pytest.mark.parametrize("pivot", ["ee", HAND])
def test_render_pose_is_the_perturbed_camera(small_dataset, pivot):
    """DESIGN §2 / Alg. 1 line 15: the synthesizer renders at T_world_camtilde = T_world_ee[k] @ ε @ T_ee_cam, and
    the rendered image (outside the gripper mask) is what it returned for that pose."""
    synth = PoseSynth()
    demo, meta, out, _, _ = _augment(small_dataset, synth, alpha=0.2, beta=0.003, pivot=pivot)
    k = out.extras["source_step"]
    eps = pose_from_vector(out.extras["perturbation"])
    T_ee_cam = meta.camera.T_ee_cam
    expected = demo.T_world_ee[k] @ eps @ T_ee_cam
    asked = np.concatenate(synth.asked)
    np.testing.assert_allclose(asked, expected, atol=1e-12)
    # ... which is not the recorded camera: ε moved it by up to ~|t_ee_cam|·α (here ~2 cm), never by 0.
    shift = np.linalg.norm(asked[:, :3, 3] - (demo.T_world_ee[k] @ T_ee_cam)[:, :3, 3], axis=1)
    assert shift.min() > 1e-4 and shift.max() > 5e-3
    m = meta.gripper_mask
    np.testing.assert_array_equal(out.images[:, ~m], np.repeat(encode_translation(expected)[:, None], (~m).sum(), 1))


def test_rotation_only_render_pose_keeps_the_optical_centre(small_dataset):
    """HA (rotation_only): the camera turns about its own centre (ε = T_ee_cam R T_cam_ee), and it is that camera,
    out.T_world_ee @ T_ee_cam, that the synthesizer is asked to render."""
    synth = PoseSynth(rotation_only=True)
    demo, meta, out, _, _ = _augment(small_dataset, synth, alpha=0.2, beta=0.003)
    k = out.extras["source_step"]
    T_ee_cam = meta.camera.T_ee_cam
    asked = np.concatenate(synth.asked)
    np.testing.assert_allclose(asked, out.T_world_ee @ T_ee_cam, atol=1e-12)
    cam = demo.T_world_ee[k] @ T_ee_cam
    np.testing.assert_allclose(asked[:, :3, 3], cam[:, :3, 3], atol=1e-12)
    angle = Rotation.from_matrix((invert(cam) @ asked)[:, :3, :3]).magnitude()
    assert angle.min() > 1e-3 and angle.max() <= 0.2 * np.sqrt(3) + 1e-9


def test_pivot_point_stays_put_and_the_fingertips_swing(small_dataset):
    """ε about the panda hand (10.5 cm behind the fingertips): with β = 0 the hand origin does not move, the
    tool-centre point swings by up to ~0.105·α, and ε's rotation is the drawn one."""
    demo, meta, out, _, _ = _augment(small_dataset, ConstantSynth(), alpha=0.2, beta=0.0, pivot=HAND)
    k = out.extras["source_step"]
    hand = np.array([0.0, 0.0, -0.105, 1.0])
    np.testing.assert_allclose(out.T_world_ee @ hand, demo.T_world_ee[k] @ hand, atol=1e-12)
    tcp_shift = np.linalg.norm(out.T_world_ee[:, :3, 3] - demo.T_world_ee[k][:, :3, 3], axis=1)
    assert tcp_shift.max() > 0.015 and tcp_shift.max() <= 0.105 * 0.2 * np.sqrt(3) + 1e-9
    # Same draws as pivot="ee" (same seed): only the centre of rotation differs.
    *_, about_ee, _, _ = _augment(small_dataset, ConstantSynth(), alpha=0.2, beta=0.0, pivot="ee")
    np.testing.assert_allclose(out.T_world_ee[:, :3, :3], about_ee.T_world_ee[:, :3, :3], atol=1e-12)


def test_pivot_values():
    from spartn.augment.pipeline import resolve_pivot
    from spartn.sim.scene import named_pivot

    assert named_pivot("hand") == HAND and named_pivot("ee") == "ee"  # the benchmark names its point
    assert resolve_pivot("0,0.01,-0.1") == (0.0, 0.01, -0.1)
    assert resolve_pivot([0, 0, 1]) == (0.0, 0.0, 1.0)
    assert AugmentParams(pivot="cam").to_attrs()["pivot"] == "cam"
    for bad in ("wrist", "hand", "1,2", [0, 0, float("nan")]):  # the pipeline itself knows no benchmark
        with pytest.raises(ValueError, match="pivot"):
            AugmentParams(pivot=bad)


def test_gripper_is_spliced_back(small_dataset):
    demo, meta, out, _, _ = _augment(small_dataset, ConstantSynth())
    k = out.extras["source_step"]
    m = meta.gripper_mask
    np.testing.assert_array_equal(out.images[:, m], demo.images[k][:, m])
    assert np.all(out.images[:, ~m] == 7)


def test_same_seed_same_samples(small_dataset):
    *_, a, _, _ = _augment(small_dataset, ConstantSynth(), seed=4)
    *_, b, _, _ = _augment(small_dataset, ConstantSynth(), seed=4)
    *_, c, _, _ = _augment(small_dataset, ConstantSynth(), seed=5)
    np.testing.assert_array_equal(a.actions, b.actions)
    assert not np.array_equal(a.actions, c.actions)


def test_homography_rotates_the_camera_about_its_centre(small_dataset):
    demo, meta, out, _, _ = _augment(small_dataset, HomographySynthesizer(), alpha=0.1, beta=0.003)
    k = out.extras["source_step"]
    cam_tilde = out.T_world_ee @ meta.camera.T_ee_cam
    cam = demo.T_world_ee[k] @ meta.camera.T_ee_cam
    np.testing.assert_allclose(cam_tilde[:, :3, 3], cam[:, :3, 3], atol=1e-12)  # same optical centre
    angles = Rotation.from_matrix((invert(cam) @ cam_tilde)[:, :3, :3]).as_euler("xyz")
    assert np.all(np.abs(angles) <= 0.1 + 1e-9) and np.abs(angles).max() > 0.05


def test_homography_identity_and_refuses_translation(small_dataset):
    path, _, meta = small_dataset
    demo = load_demos(path, ["demo_0"])[0][0]
    synth = HomographySynthesizer()
    state = synth.fit(demo, meta.camera, meta.gripper_mask)
    T = demo.T_world_cam(meta.camera)
    np.testing.assert_array_equal(synth.render(state, T[2:3])[0], demo.images[2])
    shifted = T[2] @ make_pose(np.eye(3), [0.01, 0, 0])
    with pytest.raises(ValueError, match="pure rotations"):
        synth.render(state, shifted[None])


def test_homography_matches_pinhole_projection():
    """A point seen at pixel x in the source appears at K R⁻¹ K⁻¹ x in a camera rotated by R (about its centre)."""
    h = w = 64
    K = np.array([[32.0, 0, 32], [0, 32, 32], [0, 0, 1]])
    img = np.zeros((h, w, 3), np.uint8)
    img[30:34, 40:44] = 255  # a bright square centred at pixel-centre coordinate (42, 32)
    R = Rotation.from_euler("xyz", [0.05, -0.1, 0.08]).as_matrix()
    out = homography_warp(img, K, R)
    x_src = np.array([42.0, 32.0, 1.0])
    x_dst = K @ R.T @ np.linalg.inv(K) @ x_src
    x_dst = x_dst[:2] / x_dst[2]
    ys, xs = np.nonzero(out[..., 0] > 128)
    centre = np.array([xs.mean() + 0.5, ys.mean() + 0.5])
    np.testing.assert_allclose(centre, x_dst, atol=0.75)
    np.testing.assert_allclose(invert(make_pose(R, np.zeros(3)))[:3, :3], R.T)


def test_homography_fill_black_or_edge():
    """Rotated views see past the source frame: black there by default, the nearest edge pixel with "edge";
    inside the source frame both fills give the same pixels."""
    h = w = 32
    K = np.array([[16.0, 0, 16], [0, 16, 16], [0, 0, 1]])
    img = np.random.default_rng(0).integers(40, 255, (h, w, 3), dtype=np.uint8)
    R = Rotation.from_euler("xyz", [0.0, 0.3, 0.0]).as_matrix()
    black = homography_warp(img, K, R)
    edge = homography_warp(img, K, R, fill="edge")
    outside = np.all(black == 0, axis=-1)
    assert outside.mean() > 0.05 and not np.any(np.all(edge == 0, axis=-1))
    # Pixels whose source point has all four bilinear taps inside the source frame.
    v, u = np.mgrid[0:h, 0:w]
    src = np.stack([u + 0.5, v + 0.5, np.ones((h, w))], -1) @ (K @ R @ np.linalg.inv(K)).T
    x, y = src[..., 0] / src[..., 2], src[..., 1] / src[..., 2]
    inside = (x > 1) & (x < w - 1) & (y > 1) & (y < h - 1)
    assert inside.mean() > 0.5
    np.testing.assert_array_equal(black[inside], edge[inside])
    with pytest.raises(ValueError, match="fill"):
        homography_warp(img, K, R, fill="mirror")


def test_window_bounds_are_inclusive_and_the_window_is_used(small_dataset):
    path, _, _ = small_dataset
    demo = load_demos(path, ["demo_1"])[0][0]  # static window 0..4
    np.testing.assert_array_equal(augmentation_steps(demo, (1, 3)), [1, 2, 3])
    _, _, out, stats, _ = _augment(small_dataset, ConstantSynth(), n_aug=2, steps=(1, 3))
    np.testing.assert_array_equal(out.extras["source_step"], [1, 1, 2, 2, 3, 3])
    assert stats["samples"] == 6


def test_augmented_demo_carries_the_source_records(small_dataset):
    """Per sample: the source step's gripper opening, zero reward, not done; per demo: its object, success flag
    and scene record (nothing else of the source's attrs)."""
    path, _, meta = small_dataset
    demo = load_demos(path, ["demo_1"])[0][0]
    demo.attrs = {**demo.attrs, "dart_steps": [3]}  # a source attr that does not describe augmented samples
    synth = ConstantSynth()
    out, _ = augment_demo(demo, meta.camera, meta.gripper_mask, synth, synth.fit(demo, meta.camera, None),
                          AugmentParams(synthesizer="constant", n_aug=3, steps=None), meta.action_scale)
    k = out.extras["source_step"]
    assert out.images.dtype == np.uint8 and out.extras["source_step"].dtype == np.int64
    np.testing.assert_array_equal(out.gripper_qpos, demo.gripper_qpos[k])
    np.testing.assert_array_equal(out.rewards, np.zeros(len(k)))
    assert out.dones.dtype == bool and out.dones.shape == (len(k),) and not out.dones.any()
    assert out.object == demo.object and out.success == demo.success
    assert out.attrs == {"scene": demo.attrs["scene"]}


def test_a_window_past_the_demo_gives_an_empty_but_well_formed_demo(small_dataset):
    demo, meta, out, stats, _ = _augment(small_dataset, ConstantSynth(), steps=(50, 60))
    h, w = meta.camera.height, meta.camera.width
    assert stats == {"samples": 0, "clipped": 0} and len(out) == 0
    assert out.images.shape == (0, h, w, 3) and out.images.dtype == np.uint8
    assert out.T_world_ee.shape == (0, 4, 4) and out.actions.shape == (0, 7)
    assert out.extras["source_step"].shape == (0,) and out.extras["source_step"].dtype == np.int64
    assert out.extras["perturbation"].shape == (0, 6)
    assert out.gripper_qpos is None and out.object == demo.object


def test_clipped_labels_are_counted(small_dataset):
    """stats["clipped"] = samples whose exact corrective label (ε⁻¹ a, recomputed here) leaves [-1, 1]."""
    from spartn.geometry import corrective_action, encode_action

    demo, meta, out, stats, _ = _augment(small_dataset, ConstantSynth(), alpha=0.5, beta=0.05, n_aug=20)
    k = out.extras["source_step"]
    T_orig, g = decode_action(demo.actions[k], meta.action_scale)
    raw = encode_action(corrective_action(pose_from_vector(out.extras["perturbation"]), T_orig), g,
                        meta.action_scale)
    expected = int(np.any(np.abs(raw) > 1.0, axis=1).sum())
    assert 0 < expected < len(k) and stats["clipped"] == expected
    np.testing.assert_allclose(out.actions, np.clip(raw, -1, 1), atol=1e-12)


def test_labels_use_the_files_action_scale(small_dataset):
    """A set normalised by another action_scale: decoding and encoding both use it, not the default."""
    path, _, meta = small_dataset
    demo = load_demos(path, ["demo_1"])[0][0]
    scale = np.array([0.1, 0.1, 0.1, 0.8, 0.8, 0.8, 1.0])
    synth = ConstantSynth()
    params = AugmentParams(synthesizer="constant", n_aug=6, steps=None, alpha=0.1, beta=0.002)
    out, _ = augment_demo(demo, meta.camera, meta.gripper_mask, synth, synth.fit(demo, meta.camera, None), params,
                          scale)
    k = out.extras["source_step"]
    T_label, _ = decode_action(out.actions, scale)
    T_orig, _ = decode_action(demo.actions[k], scale)
    np.testing.assert_allclose(out.T_world_ee @ T_label, demo.T_world_ee[k] @ T_orig, atol=1e-9)


def test_params_attrs():
    """What an augmented file's /data attrs record (DESIGN §3): the window as [first, last] or "static", the
    pivot as a name or an [x, y, z] list."""
    a = AugmentParams(synthesizer="nerf", n_aug=4, alpha=0.1, beta=0.002, steps=(5, 13), seed=3).to_attrs()
    assert a == {"synthesizer": "nerf", "n_aug": 4, "alpha": 0.1, "beta": 0.002, "steps": [5, 13], "seed": 3,
                 "pivot": "ee", "label": "paper", "label_k": 3, "noise_auto": ""}
    b = AugmentParams(steps=None, pivot=HAND).to_attrs()
    assert b["steps"] == "static" and b["pivot"] == [0.0, 0.0, -0.105] and isinstance(b["pivot"], list)
