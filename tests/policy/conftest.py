"""Fixtures for the policy tests: a tiny dataset whose image stripes encode the action."""

from __future__ import annotations

import pytest

from tests.policy.synthetic import write_synthetic


@pytest.fixture
def demos_file(tmp_path):
    return write_synthetic(tmp_path / "demos.hdf5")
