"""Behaviour cloning — Algorithm 1 line 19: ``π ← BC(D ∪ D̃)``, and the policy it returns.

* :class:`TrainConfig`, :func:`train` — the trainer (paper §3.4 mixing, App. C.1 / D.1 recipes);
* :class:`Policy` — inference (``Policy.load(path).act(image, T_world_ee) -> (7,)``);
* :class:`PolicyConfig`, :class:`BCPolicy` — the network (conv or ResNet-18 encoder + MLP head);
* :mod:`spartn.policy.losses` — point-matching, MSE and gripper BCE.
"""

from spartn.policy.inference import CheckpointError, Policy
from spartn.policy.model import BCPolicy, PolicyConfig
from spartn.policy.trainer import TrainConfig, train

__all__ = ["BCPolicy", "CheckpointError", "Policy", "PolicyConfig", "TrainConfig", "train"]
