"""A fast finite check for the few values of one control period (no ROS, no numba).

Used by the loop's hot paths (the controller's law call, :meth:`exo_control.laws.base.ControlLaw.torque_one`,
and the nodes' message checks, :mod:`exo_ros_common.messages`), where ``np.isfinite(a).all()``
on a handful of values costs more than the arithmetic it guards.
"""

from __future__ import annotations

import math

import numpy as np


def all_finite(*arrays: np.ndarray) -> bool:
    """True if every value of the float arrays is finite (what ``np.isfinite(a).all()`` of each
    says), in a fraction of its time on the few values of one message: a sum of finite numbers is
    finite and a NaN or an infinity makes it not, so one sum of Python floats decides; only a sum
    that is not finite (a non-finite value, or finite values that overflow) is checked value by
    value.

    Parameters
    ----------
    *arrays : ndarray, any shape, float
    """
    total = 0.0
    for a in arrays:
        total += sum(a.tolist() if a.ndim == 1 else a.ravel().tolist())
    return math.isfinite(total) or all(bool(np.isfinite(a).all()) for a in arrays)
