"""Rotation helpers on SO(3) and unit quaternions (w, x, y, z); pure numpy.

A quaternion q rotates body (FRD) vectors into the world (NED) frame: v_ned = R(q) v_frd.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def hat(v: FloatArray) -> FloatArray:
    """The hat map of the paper (section III-D): hat(x) y = x cross y."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """a x b for 3-vectors; np.cross costs ~10 us on them, this ~1 us (the control step budget is 50 us)."""
    a0, a1, a2 = a.tolist()
    b0, b1, b2 = b.tolist()
    return np.array((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0))


def vee(m: FloatArray) -> FloatArray:
    """Inverse of ``hat`` for a skew-symmetric matrix."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def quat_normalize(q: FloatArray) -> FloatArray:
    n = float(np.linalg.norm(q))
    if not math.isfinite(n) or n < 1e-12:
        raise ValueError(f"quaternion {q!r} has no direction (norm {n})")
    out = np.asarray(q, dtype=float) / n
    return out if out[0] >= 0.0 else -out


def quat_multiply(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product a * b (apply b first, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(q: FloatArray) -> FloatArray:
    return np.array([q[0], -q[1], -q[2], -q[3]])


def quat_to_rotation(q: FloatArray) -> FloatArray:
    """Rotation matrix R (body to world) of a unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_to_quat(R: FloatArray) -> FloatArray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, stable near 180 deg)."""
    tr = float(np.trace(R))
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    return quat_normalize(q)


def euler_zyx_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """Quaternion of the aerospace Z-Y-X (yaw, pitch, roll) sequence."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return quat_normalize(
        np.array(
            [
                cr * cp * cy + sr * sp * sy,
                sr * cp * cy - cr * sp * sy,
                cr * sp * cy + sr * cp * sy,
                cr * cp * sy - sr * sp * cy,
            ]
        )
    )


def quat_to_euler_zyx(q: FloatArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad] of the Z-Y-X sequence."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def yaw_of_quat(q_wxyz: tuple[float, float, float, float]) -> float:
    """``yaw_of_rotation(quat_to_rotation(q))`` from the two entries it reads (the same arithmetic)."""
    w, x, y, z = q_wxyz
    return math.atan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))


def yaw_of_rotation(R: FloatArray) -> float:
    """Heading [rad] of the body x axis projected on the horizontal plane (NED: 0 = north, +pi/2 = east)."""
    return math.atan2(R[1, 0], R[0, 0])


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def exp_so3(phi: FloatArray) -> FloatArray:
    """exp(hat(phi)): the rotation by |phi| about phi/|phi| (Rodrigues; series near zero)."""
    theta2 = float(phi @ phi)
    K = hat(phi)
    if theta2 < 1e-12:  # sin(t)/t = 1 - t^2/6, (1 - cos t)/t^2 = 1/2 - t^2/24 to double precision here
        a, b = 1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0
    else:
        theta = math.sqrt(theta2)
        a, b = math.sin(theta) / theta, (1.0 - math.cos(theta)) / theta2
    return np.eye(3) + a * K + b * (K @ K)


def orthonormalize(R: FloatArray) -> FloatArray:
    """The rotation nearest to R (polar decomposition by SVD), for removing integration drift."""
    u, _, vt = np.linalg.svd(R)
    out: FloatArray = u @ vt
    if np.linalg.det(out) < 0.0:
        u[:, -1] = -u[:, -1]
        out = u @ vt
    return out
