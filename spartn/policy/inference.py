"""Real-time inference with a trained π (the policy of Algorithm 1, run in the benchmark or on a robot).

``Policy.load(path)`` rebuilds the network from the checkpoint alone (its :class:`PolicyConfig`) and
``act(image, T_world_ee, step=t)`` returns the normalised 7-D action of DESIGN §2 — decode it with
:func:`spartn.geometry.decode_action` and the policy's ``action_scale``. This is what ``spartn eval
--policy PATH`` calls. ``step`` (the step index within the episode) is required by a policy trained with
the remaining-time input (``config.time_input``) and ignored otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from spartn.errors import CheckpointError
from spartn.geometry import GRIPPER_CLOSE, GRIPPER_OPEN
from spartn.policy.model import BCPolicy, PolicyConfig


class Policy:
    """A trained BC policy in eval mode: ``act(image uint8 (H, W, 3), T_world_ee (4, 4), step=t) -> (7,)``."""

    def __init__(self, model: BCPolicy, action_scale: np.ndarray, path: Path | None = None, threads: int | None = 1):
        self.model = model.eval()
        self.config: PolicyConfig = model.config
        self.action_scale = np.asarray(action_scale, dtype=np.float64)
        self.image_size = tuple(self.config.image_size)
        self.path = path
        if threads:
            # One intra-op thread: the latency target is per CPU thread, and the benchmark runs many
            # rollouts in parallel processes.
            torch.set_num_threads(int(threads))

    @classmethod
    def load(cls, path: str | Path, device: str | None = None, threads: int | None = 1) -> Policy:
        """Rebuild a policy from ``checkpoint.pt`` (or a run folder containing it)."""
        path = Path(path)
        if path.is_dir():
            path = path / "checkpoint.pt"
        if not path.exists():
            raise FileNotFoundError(2, "no such file", str(path))
        ckpt = read_checkpoint(path, device)
        model = BCPolicy(PolicyConfig.from_dict(ckpt["policy_config"]))
        model.load_state_dict(ckpt["model"])
        return cls(model.to(device or "cpu"), np.asarray(ckpt["action_scale"]), path, threads)

    def reset(self) -> None:
        """Start of an episode (the policy is memoryless)."""

    @torch.no_grad()
    def predict(self, images: np.ndarray, T_world_ee: np.ndarray | None = None,
                steps: np.ndarray | None = None) -> np.ndarray:
        """Batched :meth:`act`: (B, H, W, 3) uint8 (+ (B, 4, 4), + (B,) step indices) → (B, 7) normalised actions."""
        images = np.asarray(images)
        if images.dtype != np.uint8 or images.ndim != 4 or tuple(images.shape[1:]) != (*self.image_size, 3):
            raise ValueError(f"expected uint8 images (B, {self.image_size[0]}, {self.image_size[1]}, 3), "
                             f"got {images.dtype} {images.shape}")
        device = next(self.model.parameters()).device
        x = torch.from_numpy(np.ascontiguousarray(images)).to(device)
        T = None
        if self.config.proprio:
            if T_world_ee is None:
                raise ValueError("this policy uses proprioception: pass T_world_ee")
            T = torch.as_tensor(np.asarray(T_world_ee, dtype=np.float32), device=device).reshape(-1, 4, 4)
        t = None
        if self.config.time_input:
            if steps is None:
                raise ValueError(f"this policy takes the remaining-time input (time_input, horizon "
                                 f"{self.config.horizon}): pass the step index within the episode (step=/steps=)")
            t = torch.as_tensor(np.asarray(steps, dtype=np.int64), device=device).reshape(-1)
            if t.shape[0] != x.shape[0]:
                raise ValueError(f"got {t.shape[0]} step indices for {x.shape[0]} images")
        out = self.model(x, T, t)
        pose = out.pose.double().cpu().numpy()
        grip = np.where(out.gripper_logit.cpu().numpy() > 0.0, GRIPPER_CLOSE, GRIPPER_OPEN)  # sigmoid > 0.5
        return np.concatenate([pose, grip[:, None]], axis=1)

    def act(self, image: np.ndarray, T_world_ee: np.ndarray | None = None, step: int | None = None) -> np.ndarray:
        """One control step: wrist image (H, W, 3) uint8, pose (4, 4) and the step index t within the episode
        (0 at reset; needed when ``config.time_input``) → (7,) normalised action in [−1, 1].

        Pose dims are the tanh head's output; the gripper dim is +1 (close) if σ(logit) > 0.5 else −1.
        """
        T = None if T_world_ee is None else np.asarray(T_world_ee)[None]
        return self.predict(np.asarray(image)[None], T, None if step is None else np.asarray([step]))[0]


def read_checkpoint(path: Path, device: str | None = None, role: str = "") -> dict:
    """The dict of a spartn policy checkpoint (``policy_config`` and ``model`` at least), loaded onto ``device``;
    a one-line CheckpointError naming ``path`` (and ``role``, e.g. ``"init: "``) for a file that is not one."""
    try:
        ckpt = torch.load(path, map_location=device or "cpu", weights_only=False)
    except Exception as err:  # torch raises pickle, zip, EOF or runtime errors for a file it cannot read
        raise CheckpointError(f"{path}: {role}not a readable checkpoint ({type(err).__name__})") from err
    if not isinstance(ckpt, dict) or "policy_config" not in ckpt or "model" not in ckpt:
        raise CheckpointError(f"{path}: {role}not a spartn policy checkpoint")
    return ckpt
