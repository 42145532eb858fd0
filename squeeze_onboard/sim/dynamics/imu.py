"""Ground truth of the arm IMUs (topics.ArmImuSample): the true rate and specific force at each arm IMU,
in its arm frame, from the state vector after a step."""

from __future__ import annotations

import math

from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import params_from_array
from squeeze_onboard.sim.dynamics.state import (
    Y_BETA,
    Y_BETA_ACC,
    Y_BETA_RATE,
    Y_OMEGA,
    Y_OMEGA_DOT,
    Y_SPECIFIC_FORCE,
    FloatArray,
    vec3,
)
from squeeze_onboard.sim.dynamics.vec import Vec2, Vec3


@jit
def imu_reading(w: Vec3, w_dot: Vec3, f_cg: Vec3, rho: Vec3, rho_dot: Vec2, rho_ddot: Vec2) -> Vec3:
    """[m/s^2, body] a = f_cg + w_dot x rho + w x (w x rho) + 2 w x rho_dot + rho_ddot at the point rho
    [m, body, from the CG] moving at rho_dot and accelerating at rho_ddot (both horizontal)."""
    wx, wy, wz = w
    wdx, wdy, wdz = w_dot
    rx, ry, rz = rho
    vx, vy = rho_dot
    wr = wx * rx + wy * ry + wz * rz
    ww = wx * wx + wy * wy + wz * wz
    return (f_cg[0] + (wdy * rz - wdz * ry) + (wx * wr - rx * ww) + 2.0 * (-wz * vy) + rho_ddot[0],
            f_cg[1] + (wdz * rx - wdx * rz) + (wy * wr - ry * ww) + 2.0 * (wz * vx) + rho_ddot[1],
            f_cg[2] + (wdx * ry - wdy * rx) + (wz * wr - rz * ww) + 2.0 * (wx * vy - wy * vx))


@jit
def arm_imus(params: FloatArray, imu_fraction: float, y: FloatArray, out: FloatArray) -> None:
    """Rates [rad/s] into ``out[k, 0:3]`` and specific forces [m/s^2] into ``out[k, 3:6]`` of the IMUs
    on arms 2 (k = 0) and 4 (k = 1), ``imu_fraction`` of the way from hinge to motor. Accelerations are
    the last step's (computed at its start): they lag the pose by dt."""
    p = params_from_array(params)
    l, h, C = p.l, p.h, p.C
    w, w_dot, f_cg = vec3(y, Y_OMEGA), vec3(y, Y_OMEGA_DOT), vec3(y, Y_SPECIFIC_FORCE)
    b1, b2 = y[Y_BETA], y[Y_BETA + 1]
    bd1, bd2 = y[Y_BETA_RATE], y[Y_BETA_RATE + 1]
    bdd1, bdd2 = y[Y_BETA_ACC], y[Y_BETA_ACC + 1]
    c1, s1, c2, s2 = math.cos(b1), math.sin(b1), math.cos(b2), math.sin(b2)
    # per arm: position p, tangent t = dp/dbeta, n = d2p/dbeta2 (horizontal)
    p2, t2, n2 = (-l * c1, -l * s1), (l * s1, -l * c1), (l * c1, l * s1)
    p4, t4, n4 = (-l * c2, l * s2), (l * s2, l * c2), (l * c2, -l * s2)
    cx, cy, cz = C * (p2[0] + p4[0]), C * (p2[1] + p4[1]), 2.0 * C * h
    cdx, cdy = C * (t2[0] * bd1 + t4[0] * bd2), C * (t2[1] * bd1 + t4[1] * bd2)
    cddx = C * ((t2[0] * bdd1 + n2[0] * bd1 * bd1) + (t4[0] * bdd2 + n4[0] * bd2 * bd2))
    cddy = C * ((t2[1] * bdd1 + n2[1] * bd1 * bd1) + (t4[1] * bdd2 + n4[1] * bd2 * bd2))
    s = imu_fraction
    for k in range(2):
        if k == 0:
            pk, tk, nk, bd, bdd, phi, sign = p2, t2, n2, bd1, bdd1, b1 - math.pi / 2, 1.0
        else:
            pk, tk, nk, bd, bdd, phi, sign = p4, t4, n4, bd2, bdd2, math.pi / 2 - b2, -1.0
        rho = (s * pk[0] - cx, s * pk[1] - cy, h - cz)
        rho_dot = (s * tk[0] * bd - cdx, s * tk[1] * bd - cdy)
        rho_ddot = (s * (tk[0] * bdd + nk[0] * bd * bd) - cddx, s * (tk[1] * bdd + nk[1] * bd * bd) - cddy)
        ax, ay, az = imu_reading(w, w_dot, f_cg, rho, rho_dot, rho_ddot)
        cp, sp = math.cos(phi), math.sin(phi)
        # vectors into the arm frame: Rz(phi)^T v
        out[k, 0], out[k, 1], out[k, 2] = cp * w[0] + sp * w[1], -sp * w[0] + cp * w[1], w[2] + sign * bd
        out[k, 3], out[k, 4], out[k, 5] = cp * ax + sp * ay, -sp * ax + cp * ay, az
