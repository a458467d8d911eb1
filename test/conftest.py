"""Shared fixtures: every test runs in its own ROS domain, on loopback only."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never leave the machine

if "VISFORCE_ENV" not in os.environ:  # pragma: no cover - guidance for a bare `pytest`
    sys.exit("run the tests through `make test` (or `source scripts/env.sh` first)")


@pytest.fixture
def domain_id(monkeypatch: pytest.MonkeyPatch) -> int:
    """A ROS_DOMAIN_ID private to this test (and this xdist worker)."""
    from visforce_runtime.testing import domain_id_for

    did = domain_id_for()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(did))
    return did


@pytest.fixture
def ros(domain_id: int):
    """A RosTestEnv: private context + executor thread + child processes, torn down always."""
    from visforce_runtime.testing import ros_test_env

    with ros_test_env(domain_id) as env:
        yield env


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
