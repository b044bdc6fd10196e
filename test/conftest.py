"""Test-wide set-up: ROS 2 isolation, shared data location, seeded randomness.

Every test process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, a ROS_DOMAIN_ID of its own
(locked with flock, so parallel test runs on one machine never share a domain) and a temporary
ROS_LOG_DIR, before anything imports rclpy. Tests that start node processes take a further
domain each from :func:`ros_domain`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np
import pytest

from exo_ros_common.domain import allocate_domain, release_domain

ROOT = Path(__file__).resolve().parents[1]
#: Real recorded walking data beside the project (CI has it; a user's fresh clone may not).
SHARED_GAIT = ROOT.parent / "shared" / "gait"

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = str(allocate_domain())
os.environ["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="exo_test_roslog_")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def ros_domain():
    """A fresh ROS_DOMAIN_ID for the node processes of one test (freed after it)."""
    domain = allocate_domain()
    yield domain
    release_domain(domain)


@pytest.fixture
def rng() -> np.random.Generator:
    """Seeded random numbers (the same in every run)."""
    return np.random.default_rng(20260329)


@pytest.fixture(scope="session")
def shared_gait() -> Path:
    """The ../shared/gait folder, or skip with the reason."""
    if not SHARED_GAIT.is_dir():
        pytest.skip(f"real gait data not found at {SHARED_GAIT} (only present beside the project "
                    "in CI and development checkouts)")
    return SHARED_GAIT
