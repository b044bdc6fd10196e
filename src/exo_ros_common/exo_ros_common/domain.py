"""ROS_DOMAIN_ID allocation, so that parallel runs on one machine never see each other.

A domain is ours while we hold an exclusive ``flock`` on ``$TMPDIR/exo_ros_domain_<id>.lock``;
the lock goes with the process, so a crashed run frees its domain. (No rclpy import here: the
environment must be set before rclpy starts.)
"""

from __future__ import annotations

import fcntl
import os
import tempfile

_HELD: dict[int, object] = {}


def allocate_domain(lo: int = 20, hi: int = 101) -> int:
    """A ROS_DOMAIN_ID in [lo, hi] that no other process on this machine holds (kept until exit)."""
    for domain in range(lo, hi + 1):
        f = open(os.path.join(tempfile.gettempdir(), f"exo_ros_domain_{domain}.lock"), "w")
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _HELD[domain] = f
        return domain
    raise RuntimeError(f"no free ROS_DOMAIN_ID in [{lo}, {hi}]: too many runs on this machine")


def release_domain(domain: int) -> None:
    """Give a domain from :func:`allocate_domain` back (its processes must be gone)."""
    f = _HELD.pop(domain, None)
    if f is not None:
        f.close()


def isolated_environment(domain: int | None = None, log_dir: str | None = None) -> dict[str, str]:
    """os.environ plus loopback-only discovery, a domain of our own and a log folder."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(allocate_domain() if domain is None else domain)
    env["ROS_LOG_DIR"] = log_dir or tempfile.mkdtemp(prefix="exo_roslog_")
    return env
