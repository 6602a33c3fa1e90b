"""The optional remaining-time input max(H − t, 1) / H (GA-DDPG's ``use_time``): stored in the checkpoint, fed by
``Policy.act(..., step=t)``, trained on each sample's step within its episode (``source_step`` when augmented)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from spartn.cli import app
from spartn.data import DatasetMeta, Demo, load_demos, write_demos
from spartn.eval.dagger import relabelled_demo
from spartn.eval.rollout import rollout_episode
from spartn.geometry import DEFAULT_ACTION_SCALE
from spartn.policy import BCPolicy, Policy, PolicyConfig, TrainConfig, train
from spartn.policy.data import MixedSampler, demo_steps, load_training_data
from spartn.policy.model import remaining_time
from spartn.policy.offline import action_errors
from tests.policy.synthetic import SIZE, SMALL_NET, camera, stripes

runner = CliRunner()


def _untrained(horizon: int = 20, seed: int = 0) -> Policy:
    torch.manual_seed(seed)
    cfg = PolicyConfig(image_size=(SIZE, SIZE), time_input=True, horizon=horizon, **SMALL_NET)
    return Policy(BCPolicy(cfg), DEFAULT_ACTION_SCALE, threads=None)


def test_remaining_time_is_max_of_h_minus_t_and_one_over_h():
    # H = 20: t = 0 → 20/20, t = 15 → 5/20, t = 19 → 1/20, and past the horizon it stays at 1/20.
    np.testing.assert_allclose(remaining_time(torch.tensor([0, 15, 19, 30]), 20).numpy()[:, 0],
                               [1.0, 0.25, 0.05, 0.05], rtol=1e-6)


def test_act_without_a_step_is_an_error_and_the_step_changes_the_output():
    policy = _untrained()
    image = np.full((SIZE, SIZE, 3), 128, np.uint8)
    with pytest.raises(ValueError, match="step index"):
        policy.act(image, np.eye(4))
    with pytest.raises(ValueError, match="step index"):
        policy.predict(image[None])
    # The head's weight on the time feature is nonzero at initialisation, so the step moves the action...
    assert not np.allclose(policy.act(image, np.eye(4), step=0)[:6], policy.act(image, np.eye(4), step=10)[:6])
    # ...and max(H − t, 1) saturates: every step from H − 1 on is the same input.
    np.testing.assert_array_equal(policy.act(image, np.eye(4), step=19), policy.act(image, np.eye(4), step=57))
    batched = policy.predict(np.stack([image, image]), steps=np.array([0, 10]))
    np.testing.assert_allclose(batched[1], policy.act(image, np.eye(4), step=10), atol=1e-6)


def _write(path, demos, **attrs):
    meta = DatasetMeta(camera=camera(), gripper_mask=np.zeros((SIZE, SIZE), bool), action_scale=DEFAULT_ACTION_SCALE,
                       attrs=attrs)
    return write_demos(path, demos, meta, valid_fraction=0.0)


def _step_coded_demo(name: str, steps: np.ndarray, extras=None) -> Demo:
    """Samples whose action dim 0 is step / 100 (and whose image stripes show the action), so a sample's step
    can be read back from its label."""
    actions = np.zeros((len(steps), 7))
    actions[:, 0] = steps / 100.0
    actions[:, 6] = -1.0
    return Demo(name=name, images=np.stack([stripes(a) for a in actions]),
                T_world_ee=np.tile(np.eye(4), (len(steps), 1, 1)), actions=actions, extras=extras or {})


def test_samples_carry_their_step_index_original_and_augmented(tmp_path):
    data = _write(tmp_path / "demos.hdf5", [_step_coded_demo(f"demo_{i}", np.arange(n)) for i, n in enumerate((5, 3))])
    source_steps = [np.array([4, 4, 0, 2]), np.array([1, 2])]
    aug = _write(tmp_path / "aug.hdf5", [
        _step_coded_demo(f"demo_{i}", s, {"source_step": s, "perturbation": np.zeros((len(s), 6))})
        for i, s in enumerate(source_steps)], synthesizer="oracle")
    td = load_training_data(data, aug)
    # Original samples: the index within their demo; augmented samples: their source_step.
    np.testing.assert_array_equal(td.original.steps.numpy(), [0, 1, 2, 3, 4, 0, 1, 2])
    np.testing.assert_array_equal(td.augmented.steps.numpy(), np.concatenate(source_steps))
    demos, _ = load_demos(aug)
    np.testing.assert_array_equal(demo_steps(demos[0]), source_steps[0])
    # A mixed mini-batch keeps every sample's step next to its label.
    batch, from_aug = MixedSampler(td.original, td.augmented, batch=64, seed=0).sample()
    assert 0 < int(from_aug.sum()) < 64
    np.testing.assert_array_equal(batch.steps.numpy(), np.round(batch.actions[:, 0].numpy() * 100).astype(int))


def test_dagger_relabels_keep_the_rollout_step_index():
    n = 6
    record = SimpleNamespace(images=np.zeros((n, 8, 8, 3), np.uint8), T_world_ee=np.tile(np.eye(4), (n, 1, 1)),
                             actions=np.zeros((n, 7)), expert_actions=np.zeros((n, 7)), success=False)
    np.testing.assert_array_equal(demo_steps(relabelled_demo(record, "demo_0")), np.arange(n))
    # A windowed relabel (NaN rows where the expert was not asked) keeps each sample's own step, not 0, 1, ...
    record.expert_actions[[0, 1, 5]] = np.nan
    np.testing.assert_array_equal(demo_steps(relabelled_demo(record, "demo_0")), [2, 3, 4])


def test_a_labelling_window_asks_the_expert_only_at_its_steps():
    asked = []

    class CountingExpert:
        def reset(self):
            pass

        def act(self, scene):
            asked.append(True)
            return np.full(7, 0.5)

    class StepPolicy:
        def act(self, image, T_world_ee, step=None):
            return np.zeros(7)

    rec = rollout_episode(_FakeScene(), StepPolicy(), max_steps=8, expert=CountingExpert(), label_steps=(2, 5))
    assert len(asked) == 3 and rec.expert_actions.shape == (8, 7)
    np.testing.assert_array_equal(np.flatnonzero(np.isfinite(rec.expert_actions).all(axis=1)), [2, 3, 4])
    asked.clear()
    rec = rollout_episode(_FakeScene(), StepPolicy(), max_steps=4, expert=CountingExpert())
    assert len(asked) == 4 and np.isfinite(rec.expert_actions).all()


class _FakeScene:
    """Just enough of GraspScene for rollout_episode: it never succeeds, so an episode runs to the cap."""

    config = SimpleNamespace(height=SIZE, width=SIZE)
    success, obj, seed = False, None, 0

    def observe(self):
        return np.zeros((SIZE, SIZE, 3), np.uint8), np.eye(4)

    def step(self, action):
        return False

    def gripper_qpos(self):
        return np.zeros(2)

    def scene_attrs(self):
        return {}


def test_rollout_passes_the_step_index_to_policies_that_take_it():
    seen = []

    class TimedPolicy:
        def act(self, image, T_world_ee, step=None):
            seen.append(step)
            return np.zeros(7)

    class PlainPolicy:  # written before the time input: never given a step
        def act(self, image, T_world_ee):
            return np.zeros(7)

    assert rollout_episode(_FakeScene(), TimedPolicy(), max_steps=5).steps == 5
    assert seen == [0, 1, 2, 3, 4]
    assert rollout_episode(_FakeScene(), PlainPolicy(), max_steps=3).steps == 3
    rec = rollout_episode(_FakeScene(), _untrained(), max_steps=4)  # a time-input Policy runs closed loop
    assert rec.steps == 4


def test_checkpoint_round_trip_and_old_checkpoints(tmp_path):
    data = _write(tmp_path / "demos.hdf5", [_step_coded_demo(f"demo_{i}", np.arange(6)) for i in range(3)])
    out = tmp_path / "run"
    r = runner.invoke(app, ["train", "--data", str(data), "--out", str(out), "--steps", "3", "--batch", "8",
                            "--time-input", "--horizon", "7", "--quiet"])
    assert r.exit_code == 0, r.output
    policy = Policy.load(out, threads=None)
    assert policy.config.time_input is True and policy.config.horizon == 7
    assert json.loads((out / "config.json").read_text())["policy"]["time_input"] is True
    image = np.zeros((SIZE, SIZE, 3), np.uint8)
    with pytest.raises(ValueError, match="step index"):
        policy.act(image)
    # The rebuilt network is the trained one: the same weights answer the same for a given step.
    state = torch.load(out / "checkpoint.pt", weights_only=False)
    model = BCPolicy(PolicyConfig.from_dict(state["policy_config"]))
    model.load_state_dict(state["model"])
    np.testing.assert_array_equal(Policy(model, state["action_scale"], threads=None).act(image, step=3),
                                  policy.act(image, step=3))
    assert action_errors(policy, data)["frames"] == 18  # offline errors feed each frame's step
    # A checkpoint written before the option existed has no time fields: it loads without the time input.
    old = tmp_path / "old.pt"
    plain = train(TrainConfig(data=data, out=tmp_path / "plain", steps=2, batch=8, quiet=True, **SMALL_NET))
    state = torch.load(plain, weights_only=False)
    for key in ("time_input", "horizon"):
        state["policy_config"].pop(key)
    torch.save(state, old)
    legacy = Policy.load(old, threads=None)
    assert legacy.config.time_input is False
    assert legacy.act(image).shape == (7,)


def test_time_input_lets_the_policy_fit_labels_that_only_the_step_explains(tmp_path):
    # The label is the time feature itself, (max(H − t, 1) / H) − 0.5625 for t = 0..7 (H = 8). Demo i shows noise
    # image (t + i) mod 4 at step t, so over the 4 demos every image occurs at every step once: no function of
    # the image alone gets below the label's variance on that grid, 0.125² · (8² − 1) / 12 = 0.08203.
    H = 8
    rng = np.random.default_rng(0)
    pool = rng.integers(0, 256, (4, SIZE, SIZE, 3), dtype=np.uint8)
    label = np.maximum(H - np.arange(8), 1) / H - 0.5625

    def demo(i):
        d = _step_coded_demo(f"demo_{i}", np.arange(8))
        d.actions[:, 0] = label
        d.images[:] = pool[(np.arange(8) + i) % 4]
        return d

    data = _write(tmp_path / "demos.hdf5", [demo(i) for i in range(4)])
    images, steps = np.repeat(pool, 8, axis=0), np.tile(np.arange(8), 4)  # every image at every step
    losses = {}
    for time_input in (False, True):
        cfg = TrainConfig(data=data, out=tmp_path / str(time_input), steps=800, batch=16, lr=1e-3, quiet=True,
                          time_input=time_input, horizon=H, **SMALL_NET)
        policy = Policy.load(train(cfg), threads=None)
        pred = policy.predict(images, steps=steps) if time_input else policy.predict(images)
        losses[time_input] = float(np.mean((pred[:, 0] - label[steps]) ** 2))
    assert losses[False] >= 0.082
    assert losses[True] < 0.01
