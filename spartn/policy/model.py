"""The BC policy π(I, T_world_ee) of Algorithm 1 line 19: an image encoder and an MLP action head.

Encoders (LeRobot habit: a dataclass config beside the model, saved in every checkpoint):
  * ``conv`` — App. D.1: four conv layers + two feed-forward layers, batch norm and ReLU (CPU default);
  * ``resnet18`` — App. C.1: torchvision's ResNet-18 (random init, or a local ImageNet state dict) .
The head is a 3-layer ReLU MLP (512 units for App. C.1) whose pose output goes through tanh, so it predicts
the normalised action of DESIGN §2 directly (× action_scale = the environment's bounds); the gripper is a
separate logit trained with BCE.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

ENCODERS = ("conv", "resnet18")
#: ImageNet statistics for the ResNet input (the pretrained weights expect them).
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass
class PolicyConfig:
    """Everything needed to rebuild a policy network (stored inside each checkpoint)."""

    encoder: str = "conv"
    image_size: tuple[int, int] = (96, 96)
    #: conv encoder: channels of the four conv layers and widths of its two feed-forward layers.
    conv_channels: tuple[int, ...] = (16, 32, 64, 128)
    conv_fc: tuple[int, int] = (256, 256)
    #: hidden widths of the MLP head (two hidden layers + the output layer = 3 layers).
    head_hidden: tuple[int, ...] = (512, 512)
    #: feed T_world_ee (translation + first two rotation columns, 9 numbers) to the head; off as in the paper.
    proprio: bool = False
    #: feed the remaining-time scalar max(horizon − t, 1) / horizon to the head (GA-DDPG's ``use_time``), t
    #: the step index within the episode; off as in the paper (RGB only). Old checkpoints load as False.
    time_input: bool = False
    #: the horizon H of the time input (GA-DDPG's 20-step expert).
    horizon: int = 20

    def __post_init__(self):
        if self.encoder not in ENCODERS:
            raise ValueError(f"unknown encoder {self.encoder!r} (choose from {', '.join(ENCODERS)})")
        self.image_size = tuple(int(s) for s in self.image_size)
        self.conv_channels = tuple(int(c) for c in self.conv_channels)
        self.conv_fc = tuple(int(c) for c in self.conv_fc)
        self.head_hidden = tuple(int(c) for c in self.head_hidden)
        self.time_input = bool(self.time_input)
        self.horizon = int(self.horizon)
        if self.horizon < 1:
            raise ValueError(f"horizon must be at least 1 step, got {self.horizon}")

    def to_dict(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict) -> PolicyConfig:
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def _conv_bn_relu(c_in: int, c_out: int, kernel: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class ConvEncoder(nn.Module):
    """App. D.1 encoder: 4 strided conv layers (BN + ReLU) → flatten → 2 FC layers (BN + ReLU).

    Input (B, 3, H, W) float in [0, 1]; output (B, conv_fc[-1]). At 96×96 the conv stack downsamples
    16× to 6×6, keeping the spatial layout the grasp needs (no global pooling).
    """

    def __init__(self, cfg: PolicyConfig):
        super().__init__()
        layers, c_in = [], 3
        for i, c in enumerate(cfg.conv_channels):
            layers.append(_conv_bn_relu(c_in, c, 5 if i == 0 else 3, 2))
            c_in = c
        self.convs = nn.Sequential(*layers)
        H, W = cfg.image_size
        with torch.no_grad():
            n_flat = self.convs(torch.zeros(1, 3, H, W)).numel()
        fc1, fc2 = cfg.conv_fc
        self.fc = nn.Sequential(
            nn.Linear(n_flat, fc1, bias=False), nn.BatchNorm1d(fc1), nn.ReLU(inplace=True),
            nn.Linear(fc1, fc2, bias=False), nn.BatchNorm1d(fc2), nn.ReLU(inplace=True),
        )
        self.out_dim = fc2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = (x - 0.5) / 0.25
        return self.fc(self.convs(x).flatten(1))


class ResNet18Encoder(nn.Module):
    """App. C.1 encoder: torchvision ResNet-18 without its classifier, (B, 3, H, W) in [0, 1] → (B, 512)."""

    def __init__(self, cfg: PolicyConfig, weights: str | Path | None = None):
        super().__init__()
        from torchvision.models import resnet18

        net = resnet18(weights=None)  # never download; pretrained weights come from a local file
        if weights is not None:
            net.load_state_dict(read_resnet18_weights(weights, net), strict=False)  # the classifier stays new
        net.fc = nn.Identity()
        self.net = net
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)
        self.out_dim = 512

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x - self.mean) / self.std)


#: The one line a conv encoder given pretrained weights fails with (they are ResNet-18's).
CONV_WEIGHTS = "--weights is for the resnet18 encoder (the conv encoder trains from scratch)"


def read_resnet18_weights(path: str | Path, reference: nn.Module | None = None) -> dict[str, torch.Tensor]:
    """The tensors of a local torchvision ResNet-18 state dict (``--weights``, ``train.weights``), its classifier
    (``fc.*``) left out: the policy's head replaces it.

    Raises a one-line ``ValueError`` naming ``path`` when the file is not one: unreadable by ``torch.load``
    (``weights_only``: tensors only, no code), not a dict, without one of ResNet-18's tensors at its shape, or with
    tensors ResNet-18 does not have (a ResNet-34's dict holds every ResNet-18 key, and more). Batch norm's
    ``num_batches_tracked`` may be absent, as in state dicts saved before torch had it.
    ``reference``: the network to check against (default a fresh ``resnet18()``, never downloaded).
    """
    import pickle

    def refuse(reason: str):
        return ValueError(f"{path}: not a ResNet-18 state dict ({reason})")

    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except OSError as err:
        raise refuse(f"torch.load: {err.strerror or err}") from None
    except (EOFError, RuntimeError, pickle.UnpicklingError) as err:
        raise refuse(f"torch.load cannot read it: {type(err).__name__}") from None
    if not isinstance(state, dict):
        raise refuse(f"a {type(state).__name__}")
    if reference is None:
        from torchvision.models import resnet18

        reference = resnet18(weights=None)
    expected = {k: tuple(v.shape) for k, v in reference.state_dict().items() if not k.startswith("fc.")}
    state = {str(k): v for k, v in state.items() if not str(k).startswith("fc.")}
    missing = [k for k in expected if k not in state and not k.endswith("num_batches_tracked")]
    if missing:
        raise refuse(f"missing {missing[:3]} ...")
    unexpected = [k for k in state if k not in expected]
    if unexpected:
        raise refuse(f"unexpected {unexpected[:3]} ...")
    for k, v in state.items():
        got = tuple(v.shape) if isinstance(v, torch.Tensor) else type(v).__name__
        if got != expected[k]:
            raise refuse(f"{k} is {got}, ResNet-18's is {expected[k]}")
    return state


def check_encoder_weights(encoder: str, weights: str | Path | None) -> None:
    """Fail now, in one line, where :func:`build_encoder` would fail once training starts: weights for the conv
    encoder, or a file that is not a ResNet-18 state dict (:func:`read_resnet18_weights`)."""
    if weights is None:
        return
    if encoder != "resnet18":
        raise ValueError(CONV_WEIGHTS)
    read_resnet18_weights(weights)



def build_encoder(cfg: PolicyConfig, weights=None) -> nn.Module:
    if cfg.encoder == "conv":
        if weights is not None:
            raise ValueError(CONV_WEIGHTS)
        return ConvEncoder(cfg)
    return ResNet18Encoder(cfg, weights)


def proprio_features(T_world_ee: torch.Tensor) -> torch.Tensor:
    """(B, 4, 4) → (B, 9): translation and the first two rotation columns (a continuous rotation code)."""
    return torch.cat([T_world_ee[:, :3, 3], T_world_ee[:, :3, 0], T_world_ee[:, :3, 1]], dim=1)


def remaining_time(steps: torch.Tensor, horizon: int) -> torch.Tensor:
    """(B,) step indices t within the episode → (B, 1) ``max(H − t, 1) / H`` in (0, 1] (GA-DDPG's time input).

    Example: with H = 20, t = 0 → 1.0, t = 15 → 0.25, t ≥ 19 → 0.05.
    """
    steps = torch.as_tensor(steps).reshape(-1).double()
    return (torch.clamp(horizon - steps, min=1.0) / horizon).float()[:, None]


@dataclass
class PolicyOutput:
    pose: torch.Tensor  # (B, 6) normalised pose action in [-1, 1]
    gripper_logit: torch.Tensor  # (B,)


class BCPolicy(nn.Module):
    """π(I, T_world_ee[, t]) → (normalised 6-D pose action, gripper logit).

    ``forward`` takes uint8 images (B, H, W, 3) — the dataset's and the camera's format — so inference
    and training share one preprocessing path.
    """

    def __init__(self, cfg: PolicyConfig, weights=None):
        super().__init__()
        self.config = cfg
        self.encoder = build_encoder(cfg, weights)
        n_in = self.encoder.out_dim + (9 if cfg.proprio else 0) + (1 if cfg.time_input else 0)
        layers = []
        for width in cfg.head_hidden:
            layers += [nn.Linear(n_in, width), nn.ReLU(inplace=True)]
            n_in = width
        self.trunk = nn.Sequential(*layers)
        self.pose_head = nn.Linear(n_in, 6)
        self.gripper_head = nn.Linear(n_in, 1)

    @staticmethod
    def preprocess(images: torch.Tensor) -> torch.Tensor:
        """(B, H, W, 3) uint8 → (B, 3, H, W) float in [0, 1]."""
        return images.permute(0, 3, 1, 2).float().div_(255.0)

    def forward_float(self, x: torch.Tensor, T_world_ee: torch.Tensor | None = None,
                      steps: torch.Tensor | None = None) -> PolicyOutput:
        """x: (B, 3, H, W) float in [0, 1] (after image augmentation); T_world_ee (B, 4, 4) if proprio;
        steps (B,) step indices within the episode if time_input."""
        z = self.encoder(x)
        if self.config.proprio:
            if T_world_ee is None:
                raise ValueError("this policy was built with proprio=True and needs T_world_ee")
            z = torch.cat([z, proprio_features(T_world_ee.to(z))], dim=1)
        if self.config.time_input:
            if steps is None:
                raise ValueError("this policy was built with time_input=True and needs the step index")
            z = torch.cat([z, remaining_time(steps, self.config.horizon).to(z)], dim=1)
        h = self.trunk(z)
        return PolicyOutput(torch.tanh(self.pose_head(h)), self.gripper_head(h).squeeze(-1))

    def forward(self, images: torch.Tensor, T_world_ee: torch.Tensor | None = None,
                steps: torch.Tensor | None = None) -> PolicyOutput:
        return self.forward_float(self.preprocess(images), T_world_ee, steps)


