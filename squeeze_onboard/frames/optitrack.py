"""OptiTrack Motive (Y-up) <-> NED/FRD, the one place this conversion happens.

Motive streams a right-handed Y-up frame. With the ground plane's x axis pointing north (set in
Motive's calibration) the axes are x_m = north, y_m = up, z_m = east. The rigid body is created with
the vehicle facing Motive's +x, so its body axes at creation are (forward, up, right).

Positions: NED = (x_m, z_m, -y_m). Quaternions (Motive sends x, y, z, w): the same change of basis on
both sides gives q_ned_frd = (w, x_m, z_m, -y_m) (PX4_FACTS, "OptiTrack streams Y-up").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def motive_position_to_ned(position_motive_m: FloatArray) -> FloatArray:
    x, y, z = position_motive_m
    return np.array([x, z, -y], dtype=float)


def ned_position_to_motive(position_ned_m: FloatArray) -> FloatArray:
    n, e, d = position_ned_m
    return np.array([n, -d, e], dtype=float)


def motive_quat_xyzw_to_ned_wxyz(quat_motive_xyzw: FloatArray) -> FloatArray:
    """Motive's (qx, qy, qz, qw) to the body(FRD)-to-NED quaternion (w, x, y, z)."""
    qx, qy, qz, qw = quat_motive_xyzw
    q = np.array([qw, qx, qz, -qy], dtype=float)
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        raise ValueError(f"Motive quaternion {tuple(quat_motive_xyzw)!r} has zero norm")
    q /= n
    return q if q[0] >= 0.0 else -q


def ned_wxyz_to_motive_quat_xyzw(quat_ned_wxyz: FloatArray) -> FloatArray:
    w, x, y, z = quat_ned_wxyz
    return np.array([x, -z, y, w], dtype=float)


def enu_position_to_ned(position_enu_m: FloatArray) -> FloatArray:
    """The paper's arena coordinates (x east, y north, z up) to NED: (y, x, -z)."""
    e, n, u = position_enu_m
    return np.array([n, e, -u], dtype=float)


def ned_position_to_enu(position_ned_m: FloatArray) -> FloatArray:
    n, e, d = position_ned_m
    return np.array([e, n, -d], dtype=float)
