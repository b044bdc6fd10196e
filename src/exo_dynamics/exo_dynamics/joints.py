"""Names, index sets and the clinical-degrees <-> model-radians mapping, in one place.

Generalised coordinates (paper eq. 5), index 0..8::

    q = [th1, th2, th3, th4, th5, th6, th7, x0, y0]
         trunk l_hip l_knee l_ankle r_hip r_knee r_ankle pelvis_x pelvis_y

Model angles are radians in the sagittal plane (world x forward, y up, z out of the plane):
th1 and the hips are absolute angles of the trunk and thighs from the x axis; knees and ankles
are relative (modified DH). Motion capture gives clinical angles in degrees (hip flexion +, knee
flexion +, ankle dorsiflexion +); the mapping is::

    th_hip   = -pi/2 + radians(hip_flexion)
    th_knee  =        -radians(knee_flexion)
    th_ankle = +pi/2 + radians(ankle_dorsiflexion)
    th1      = +pi/2                        (upright trunk)

so a standing posture (all clinical angles 0) has thighs and shanks pointing down and feet
pointing forward. Velocities and accelerations map with the sign only.
"""

from __future__ import annotations

import numpy as np

#: Names of the nine generalised coordinates, in model order.
COORDINATE_NAMES: tuple[str, ...] = (
    "trunk", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle", "pelvis_x", "pelvis_y",
)
#: Names of the six actuated leg joints (clinical names), in model order.
JOINT_NAMES: tuple[str, ...] = COORDINATE_NAMES[1:7]
#: Indices (into q) of the actuated joints th2..th7.
ACTIVE = np.arange(1, 7)
#: Indices (into q) of the passive coordinates th1, x0, y0.
PASSIVE = np.array([0, 7, 8])
NQ = 9
NA = 6

#: Upright trunk angle th1 (rad).
TRUNK_UPRIGHT = np.pi / 2

# model = OFFSET + SIGN * radians(clinical), per active joint in JOINT_NAMES order.
_OFFSET = np.array([-np.pi / 2, 0.0, np.pi / 2] * 2)
_SIGN = np.array([1.0, -1.0, 1.0] * 2)


def clinical_deg_to_model(angles_deg):
    """Clinical joint angles (degrees) to model joint angles (radians).

    Parameters
    ----------
    angles_deg : array_like, shape (..., 6)
        Hip flexion, knee flexion, ankle dorsiflexion of the left then the right leg, degrees.

    Returns
    -------
    ndarray, shape (..., 6)
        th2..th7 in radians.
    """
    a = np.asarray(angles_deg, dtype=float)
    _check_last_axis(a, "angles_deg")
    return _OFFSET + _SIGN * np.radians(a)


def model_to_clinical_deg(q_active):
    """Model joint angles th2..th7 (radians, shape (..., 6)) to clinical angles in degrees."""
    q = np.asarray(q_active, dtype=float)
    _check_last_axis(q, "q_active")
    return np.degrees(_SIGN * (q - _OFFSET))


def clinical_rate_to_model(rate_deg):
    """Clinical angular rates or accelerations (deg/s or deg/s^2, shape (..., 6)) to model SI."""
    r = np.asarray(rate_deg, dtype=float)
    _check_last_axis(r, "rate_deg")
    return _SIGN * np.radians(r)


def model_rate_to_clinical_deg(rate):
    """Model rates or accelerations (rad/s or rad/s^2, shape (..., 6)) to clinical degrees."""
    r = np.asarray(rate, dtype=float)
    _check_last_axis(r, "rate")
    return np.degrees(_SIGN * r)


def _check_last_axis(a: np.ndarray, name: str) -> None:
    from .errors import ShapeError

    if a.ndim == 0 or a.shape[-1] != NA:
        raise ShapeError(f"{name}: expected shape (..., {NA}) in joint order {JOINT_NAMES}, "
                         f"got shape {a.shape}")
