"""Inference: ``Policy.load(path).act(image, T_world_ee) -> (7,)`` — the contract ``spartn eval`` relies on."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from spartn.geometry import decode_action
from spartn.policy import BCPolicy, Policy, PolicyConfig, TrainConfig, train
from spartn.policy.data import load_training_data
from tests.policy.synthetic import SMALL_NET


@pytest.fixture
def checkpoint(tmp_path, demos_file):
    cfg = TrainConfig(data=demos_file, out=tmp_path / "run", steps=10, batch=8, quiet=True, **SMALL_NET)
    return train(cfg)


def test_act_contract(checkpoint, demos_file):
    policy = Policy.load(checkpoint, threads=None)
    data = load_training_data(demos_file)
    rng = np.random.default_rng(0)
    for image in [data.original.images[0].numpy(), rng.integers(0, 256, (32, 32, 3), dtype=np.uint8)]:
        action = policy.act(image, np.eye(4))
        assert action.shape == (7,) and action.dtype == np.float64
        assert np.all(np.abs(action[:6]) <= 1.0) and action[6] in (-1.0, 1.0)
        T_ee_eedes, gripper = decode_action(action, policy.action_scale)
        assert T_ee_eedes.shape == (4, 4) and gripper in (-1.0, 1.0)
    policy.reset()


def test_reload_gives_identical_outputs(checkpoint, demos_file):
    images = load_training_data(demos_file).original.images[:8].numpy()
    a = Policy.load(checkpoint, threads=None).predict(images)
    b = Policy.load(checkpoint.parent, threads=None).predict(images)  # a run folder works too
    np.testing.assert_array_equal(a, b)
    # The model trained in memory (eval mode) agrees with the reloaded one: nothing is lost in the file.
    state = torch.load(checkpoint, weights_only=False)
    model = BCPolicy(PolicyConfig.from_dict(state["policy_config"]))
    model.load_state_dict(state["model"])
    np.testing.assert_array_equal(Policy(model, state["action_scale"], threads=None).predict(images), a)


def test_act_equals_batched_predict(checkpoint, demos_file):
    policy = Policy.load(checkpoint, threads=None)
    images = load_training_data(demos_file).original.images[:4].numpy()
    batched = policy.predict(images)
    single = np.stack([policy.act(img, np.eye(4)) for img in images])
    np.testing.assert_allclose(single, batched, atol=1e-6)


def test_gripper_is_thresholded_at_one_half(checkpoint):
    policy = Policy.load(checkpoint, threads=None)
    with torch.no_grad():
        policy.model.gripper_head.weight.zero_()
        policy.model.gripper_head.bias.fill_(0.1)
    assert policy.act(np.zeros((32, 32, 3), np.uint8))[6] == 1.0
    with torch.no_grad():
        policy.model.gripper_head.bias.fill_(-0.1)
    assert policy.act(np.zeros((32, 32, 3), np.uint8))[6] == -1.0


def test_bad_inputs(checkpoint, tmp_path):
    policy = Policy.load(checkpoint, threads=None)
    with pytest.raises(ValueError, match="uint8"):
        policy.act(np.zeros((32, 32, 3), np.float32))
    with pytest.raises(ValueError, match="32, 32"):
        policy.act(np.zeros((96, 96, 3), np.uint8))
    with pytest.raises(FileNotFoundError):
        Policy.load(tmp_path / "missing.pt")
    torch.save({"foo": 1}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a spartn policy"):
        Policy.load(tmp_path / "other.pt")


def test_proprio_policy_uses_the_pose(tmp_path, demos_file):
    ckpt = train(TrainConfig(data=demos_file, out=tmp_path / "p", steps=5, batch=8, quiet=True, proprio=True,
                             **SMALL_NET))
    policy = Policy.load(ckpt, threads=None)
    image = np.zeros((32, 32, 3), np.uint8)
    T = np.eye(4)
    T[:3, 3] = [0.3, -0.2, 0.5]
    assert not np.array_equal(policy.act(image, np.eye(4)), policy.act(image, T))
    with pytest.raises(ValueError, match="T_world_ee"):
        policy.act(image)


def test_encoders_build_at_96(tmp_path):
    torch.manual_seed(0)
    for encoder in ("conv", "resnet18"):
        model = BCPolicy(PolicyConfig(encoder=encoder)).eval()
        out = model(torch.zeros(2, 96, 96, 3, dtype=torch.uint8))
        assert out.pose.shape == (2, 6) and out.gripper_logit.shape == (2,)
    with pytest.raises(ValueError, match="encoder"):
        PolicyConfig(encoder="vit")


def test_resnet18_loads_local_weights(tmp_path):
    from torchvision.models import resnet18

    torch.manual_seed(1)
    reference = resnet18(weights=None)
    torch.save(reference.state_dict(), tmp_path / "resnet18.pth")
    model = BCPolicy(PolicyConfig(encoder="resnet18"), weights=tmp_path / "resnet18.pth")
    assert torch.equal(model.encoder.net.conv1.weight, reference.conv1.weight)
    torch.save({"conv1.weight": torch.zeros(1)}, tmp_path / "bad.pth")
    with pytest.raises((ValueError, RuntimeError)):
        BCPolicy(PolicyConfig(encoder="resnet18"), weights=tmp_path / "bad.pth")
    with pytest.raises(ValueError, match="weights"):
        BCPolicy(PolicyConfig(encoder="conv"), weights=tmp_path / "resnet18.pth")


def test_resnet18_weights_are_checked_whole(tmp_path):
    """``read_resnet18_weights``: the file's tensors without the classifier. A dict saved before batch norm had
    ``num_batches_tracked`` loads; another shape, or another network's extra tensors (ResNet-34 holds every
    ResNet-18 key), is one ValueError line naming the file."""
    from torchvision.models import resnet18, resnet34

    from spartn.policy.model import read_resnet18_weights

    state = resnet18(weights=None).state_dict()
    old = {k: v for k, v in state.items() if not k.endswith("num_batches_tracked")}
    torch.save(old, tmp_path / "old.pth")
    read = read_resnet18_weights(tmp_path / "old.pth")
    assert set(read) == {k for k in old if not k.startswith("fc.")}
    model = BCPolicy(PolicyConfig(encoder="resnet18"), weights=tmp_path / "old.pth")
    assert torch.equal(model.encoder.net.layer4[1].bn2.running_var, old["layer4.1.bn2.running_var"])
    torch.save({**state, "conv1.weight": torch.zeros(64, 3, 3, 3)}, tmp_path / "shape.pth")
    torch.save(resnet34(weights=None).state_dict(), tmp_path / "r34.pth")
    for name, reason in [("shape.pth", r"conv1.weight is \(64, 3, 3, 3\), ResNet-18's is \(64, 3, 7, 7\)"),
                         ("r34.pth", r"unexpected \['layer1.2.conv1.weight'")]:
        with pytest.raises(ValueError, match=rf"^{tmp_path / name}: not a ResNet-18 state dict \({reason}"):
            read_resnet18_weights(tmp_path / name)
