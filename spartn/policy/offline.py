"""Offline action error of a policy on a demonstration file: how far its actions are from the expert's labels.

Closed-loop success (``spartn eval``) says *whether* a policy grasps; this says *which* part of its action is
off, on frames it did not train on (e.g. another seed's demos, or DART's). Errors are mean absolute values of
the stored, normalised action dims (DESIGN §2), grouped as translation (dx, dy, dz), rotation (rx, ry, rz) and
gripper (the fraction of frames whose open/close command differs), plus the decoded translation (m) and
rotation angle (rad) errors.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from spartn.data import load_demos
from spartn.geometry import decode_action, invert
from spartn.policy.data import demo_steps


def action_errors(policy, data, batch: int = 256) -> dict:
    """Compare ``policy.predict`` with the recorded actions of every frame of ``data`` (a DESIGN §3 file)."""
    demos, meta = load_demos(data)
    images = np.concatenate([d.images for d in demos])
    labels = np.concatenate([d.actions for d in demos]).astype(np.float64)
    poses = np.concatenate([d.T_world_ee for d in demos])
    steps = np.concatenate([demo_steps(d) for d in demos])
    uses_time = getattr(policy.config, "time_input", False)

    def predict(i: int) -> np.ndarray:
        j = slice(i, i + batch)
        if uses_time:
            return policy.predict(images[j], poses[j] if policy.config.proprio else None, steps=steps[j])
        return policy.predict(images[j], poses[j] if policy.config.proprio else None)

    pred = np.concatenate([predict(i) for i in range(0, len(images), batch)])
    T_pred, _ = decode_action(pred, meta.action_scale)
    T_label, _ = decode_action(labels, meta.action_scale)
    # Angle of the rotation between the predicted and the labelled desired orientation.
    angle = Rotation.from_matrix((invert(T_label) @ T_pred)[:, :3, :3]).magnitude()
    return {
        "frames": int(len(images)),
        "translation_abs_error": float(np.abs(pred[:, :3] - labels[:, :3]).mean()),
        "rotation_abs_error": float(np.abs(pred[:, 3:6] - labels[:, 3:6]).mean()),
        "gripper_disagreement": float(np.mean(np.sign(pred[:, 6]) != np.sign(labels[:, 6]))),
        "translation_error_m": float(np.linalg.norm(T_pred[:, :3, 3] - T_label[:, :3, 3], axis=1).mean()),
        "rotation_error_rad": float(angle.mean()),
    }
