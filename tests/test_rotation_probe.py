"""scripts/rotation_probe.py's wrapper: the hand keeps translating and closing, never rotates, and the wrapped
policy sees what it would see unwrapped (issue 16's question of whether the benchmark needs rotation)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from spartn.geometry import decode_action

_SPEC = importlib.util.spec_from_file_location(
    "rotation_probe", Path(__file__).resolve().parents[1] / "scripts" / "rotation_probe.py")
rotation_probe = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(rotation_probe)


class _Timed:
    def __init__(self):
        self.seen, self.resets = [], []

    def reset(self, seed=None):
        self.resets.append(seed)

    def act(self, image, T_world_ee, step=None):
        self.seen.append(step)
        return np.array([0.1, -0.2, 0.3, 0.5, -0.4, 0.9, 1.0])


class _Old:  # a policy written before the time input: act has no step
    def act(self, image, T_world_ee):
        return [0.0, 0.0, 0.5, 0.2, 0.2, 0.2, -1.0]


def test_the_wrapper_removes_rotation_and_keeps_translation_close_and_step():
    inner = _Timed()
    policy = rotation_probe.RotationFree(inner)
    policy.reset(seed=7)
    a = policy.act(np.zeros((8, 8, 3), np.uint8), np.eye(4), step=3)
    assert inner.seen == [3] and inner.resets == [7]
    np.testing.assert_array_equal(a[[0, 1, 2, 6]], [0.1, -0.2, 0.3, 1.0])
    T, g = decode_action(a)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-12)
    assert g > 0 and np.linalg.norm(T[:3, 3]) > 0
    kept = rotation_probe.RotationFree(_Timed(), keep_rotation=True).act(None, np.eye(4), step=0)
    np.testing.assert_array_equal(kept, _Timed().act(None, None))


def test_a_policy_without_a_step_argument_is_called_without_one():
    a = rotation_probe.RotationFree(_Old()).act(None, np.eye(4), step=5)
    np.testing.assert_array_equal(a, [0.0, 0.0, 0.5, 0.0, 0.0, 0.0, -1.0])
