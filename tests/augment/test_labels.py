"""Corrective label rules (issue 17): each is a closed form, checked here by its defining property."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from spartn.augment.labels import deadline_label, future_label, label_at_step, paper_label, scale_pose
from spartn.geometry import invert, make_pose

vec3 = st.lists(st.floats(-0.5, 0.5, allow_nan=False), min_size=3, max_size=3)


def _pose(rv, t):
    return make_pose(Rotation.from_rotvec(rv).as_matrix(), np.asarray(t, dtype=np.float64))


@settings(max_examples=50, deadline=None)
@given(vec3, vec3, vec3, vec3)
def test_paper_label_reaches_the_demos_next_pose(rv, t, arv, at):
    eps, a, T = _pose(rv, t)[None], _pose(arv, at), _pose([0.1, -0.2, 0.3], [0.4, 0.0, 0.3])
    np.testing.assert_allclose((T @ eps @ paper_label(eps, a))[0], T @ a, atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(vec3, vec3, st.floats(0.0, 1.0))
def test_scale_pose_is_the_straight_path(rv, t, s):
    T = _pose(rv, t)[None]
    out = scale_pose(T, s)[0]
    np.testing.assert_allclose(Rotation.from_matrix(out[:3, :3]).as_rotvec(), s * np.asarray(rv), atol=1e-9)
    np.testing.assert_allclose(out[:3, 3], s * np.asarray(t), atol=1e-12)


def test_scale_pose_of_a_rotation_is_its_matrix_power():
    R = _pose([0.0, 0.0, 0.8], [0, 0, 0])[None]
    half = scale_pose(R, 0.5)[0]
    np.testing.assert_allclose(half @ half, R[0], atol=1e-12)
    np.testing.assert_allclose(scale_pose(R, 0.0)[0], np.eye(4), atol=1e-15)


@settings(max_examples=30, deadline=None)
@given(vec3, vec3, st.integers(1, 12))
def test_deadline_labels_decay_the_perturbation_linearly_to_zero(rv, t, r):
    """Following deadline labels along a demo, after j steps the hand is at the demo's pose perturbed by
    ε^{(r − j)/r}; after r steps it is exactly on the demo."""
    rng = np.random.default_rng(0)
    acts = [_pose(rng.uniform(-0.1, 0.1, 3), rng.uniform(-0.02, 0.02, 3)) for _ in range(r)]
    demo = [np.eye(4)]
    for a in acts:
        demo.append(demo[-1] @ a)
    eps = _pose(rv, t)[None]
    T = demo[0] @ eps[0]
    for j in range(r):
        residual = invert(demo[j]) @ T
        label = deadline_label(residual[None], acts[j], r - j)[0]
        T = T @ label
        expected = scale_pose(eps, (r - j - 1) / r)[0]
        np.testing.assert_allclose(invert(demo[j + 1]) @ T, expected, atol=1e-9)
    np.testing.assert_allclose(T, demo[-1], atol=1e-9)


def test_deadline_with_one_step_left_is_the_paper_rule_and_without_noise_is_the_demo():
    eps = _pose([0.1, 0.2, -0.1], [0.003, -0.002, 0.001])[None]
    a = _pose([0.02, 0.0, 0.05], [0.0, 0.01, 0.02])
    np.testing.assert_allclose(deadline_label(eps, a, 1), paper_label(eps, a), atol=1e-12)
    np.testing.assert_allclose(deadline_label(np.eye(4)[None], a, 7)[0], a, atol=1e-12)


def test_future_with_k_one_is_the_paper_rule_on_a_consistent_demo():
    a = _pose([0.02, 0.0, 0.05], [0.0, 0.01, 0.02])
    T = np.stack([np.eye(4), a, a @ a, a @ a @ a])
    eps = _pose([0.1, 0.2, -0.1], [0.003, -0.002, 0.001])[None]
    np.testing.assert_allclose(label_at_step("future", eps, T, a, 1, grasp_step=3, k_ahead=1),
                               paper_label(eps, a), atol=1e-12)
    # K = 2 aims two steps ahead; near the end it stops at the grasp step
    np.testing.assert_allclose(label_at_step("future", eps, T, a, 1, grasp_step=3, k_ahead=2),
                               future_label(eps, T[1], T[3]), atol=1e-12)
    np.testing.assert_allclose(label_at_step("future", eps, T, a, 2, grasp_step=3, k_ahead=5),
                               invert(eps) @ a, atol=1e-12)


def test_unknown_rule_and_bad_k_are_errors():
    eps = np.eye(4)[None]
    with pytest.raises(ValueError, match="unknown label rule"):
        label_at_step("dmd", eps, np.stack([np.eye(4)] * 3), np.eye(4), 0, 2)
    with pytest.raises(ValueError, match="k_ahead"):
        label_at_step("future", eps, np.stack([np.eye(4)] * 3), np.eye(4), 0, 2, k_ahead=0)


def test_pipeline_writes_the_chosen_rule_and_records_it(small_dataset):
    """augment_demo with label="deadline": each stored label is deadline_label of its own ε and step."""
    from spartn.augment import AugmentParams, augment_demo
    from spartn.data import load_demos
    from spartn.geometry import clip_action, decode_action, encode_action, pose_from_vector
    from tests.augment.test_pipeline import ConstantSynth

    path, _, meta = small_dataset
    demo = load_demos(path, ["demo_1"])[0][0]  # 7 steps, the gripper closes at step 5
    synth = ConstantSynth()
    params = AugmentParams(synthesizer=synth.name, n_aug=6, steps=None, alpha=0.2, beta=0.003, label="deadline")
    assert params.to_attrs()["label"] == "deadline"
    out, _ = augment_demo(demo, meta.camera, meta.gripper_mask, synth, synth.fit(demo, meta.camera, meta.gripper_mask),
                          params, meta.action_scale)
    k = out.extras["source_step"]
    eps = pose_from_vector(out.extras["perturbation"].astype(np.float64))
    T_a, g = decode_action(demo.actions[k], meta.action_scale)
    want = np.stack([deadline_label(eps[i:i + 1], T_a[i], 5 - k[i])[0] for i in range(len(k))])
    expected, _ = clip_action(encode_action(want, g, meta.action_scale))
    np.testing.assert_allclose(out.actions, expected, atol=1e-6)
    paper = AugmentParams(synthesizer=synth.name, n_aug=6, steps=None, alpha=0.2, beta=0.003)
    out_paper, _ = augment_demo(demo, meta.camera, meta.gripper_mask, synth,
                                synth.fit(demo, meta.camera, meta.gripper_mask), paper, meta.action_scale)
    early = k < 4  # with one step left (k = 4) the two rules agree; before, they must differ
    assert np.abs(out_paper.actions[early] - out.actions[early]).max() > 1e-3
    np.testing.assert_allclose(out_paper.actions[k == 4], out.actions[k == 4], atol=1e-6)
