"""A private local Ray cluster for a test module's fixture (one start per module: ~10 s each here)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

import pytest


@contextmanager
def local_ray(temp_dir, num_cpus: int, **init) -> Iterator:
    """``ray`` initialised on a fresh local cluster of ``num_cpus`` CPUs, its files under ``temp_dir``; shut down
    after. Token auth is off (set before the import: Ray reads the mode once, when first imported; with it the client
    would write a token into ~/.ray, and the tests write nothing to the home folder)."""
    os.environ["RAY_AUTH_MODE"] = "disabled"
    ray = pytest.importorskip("ray")
    if ray.is_initialized():
        ray.shutdown()
    ray.init(num_cpus=num_cpus, include_dashboard=False, log_to_driver=False, _temp_dir=str(temp_dir), **init)
    try:
        yield ray
    finally:
        ray.shutdown()
