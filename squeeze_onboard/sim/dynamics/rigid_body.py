"""The body and its two arms: rates from the angular momentum, the equations of motion, the integrator.

Euler's equation about the CG with the arms' reaction and the two hinge (shape) equations form the
symmetric 5x5 system [[J, A], [A^T, B]] [w_dot; beta_ddot] = [rhs_w; rhs_beta], solved by the Schur
complement of J on scalars (docs/SIMULATOR.md). The paper's eq. (dynamics) is its beta_dot = 0 case.
Integration is semi-implicit Euler: momenta and rates first, then positions and attitude with them.
"""

from __future__ import annotations

import math

from squeeze_onboard.sim.dynamics.geometry import ArmGeometry
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.state import Body
from squeeze_onboard.sim.dynamics.vec import (
    Mat3,
    Vec2,
    Vec3,
    Vec4,
    rotate,
    rotate_back,
    rotate_xy,
    sym_times,
    transform,
)


@jit
def body_rate(R: Mat3, L: Vec3, geo: ArmGeometry, beta_rate: Vec2) -> tuple[Vec3, Vec3]:
    """(body rate w [rad/s], angular momentum H = R^T L [N m s, body]) from the angular momentum
    ``L`` about the CG [N m s, NED]: J w = H - A beta_dot."""
    H = rotate_back(R, L)
    a1, a4 = geo.a1, geo.a4
    bd1, bd2 = beta_rate
    u = (H[0] - a1[0] * bd1 - a4[0] * bd2, H[1] - a1[1] * bd1 - a4[1] * bd2,
         H[2] - a1[2] * bd1 - a4[2] * bd2)
    return sym_times(geo.Ji, u), H


@jit
def inertia_rate_times(p: KernelParams, geo: ArmGeometry, w: Vec3, beta_rate: Vec2) -> Vec3:
    """J_dot w [N m] = 2 tr(S) w - S w - S^T w with S = m (p2 t2^T bd1 + p4 t4^T bd2) - m_t c c_dot^T."""
    m, mt, h = p.m, p.mt, p.h
    wx, wy, wz = w
    bd1, bd2 = beta_rate
    (p2x, p2y), (p4x, p4y), (t2x, t2y), (t4x, t4y) = geo.p2, geo.p4, geo.t2, geo.t4
    cx, cy, cz = geo.c
    cdx, cdy = geo.c_dot
    cdw = cdx * wx + cdy * wy
    cw = cx * wx + cy * wy + cz * wz
    t2w, t4w = t2x * wx + t2y * wy, t4x * wx + t4y * wy
    p2w = p2x * wx + p2y * wy + h * wz
    p4w = p4x * wx + p4y * wy + h * wz
    trS = -mt * (cx * cdx + cy * cdy)
    Swx = m * (p2x * t2w * bd1 + p4x * t4w * bd2) - mt * cx * cdw
    Swy = m * (p2y * t2w * bd1 + p4y * t4w * bd2) - mt * cy * cdw
    Swz = m * (h * t2w * bd1 + h * t4w * bd2) - mt * cz * cdw
    STwx = m * (t2x * p2w * bd1 + t4x * p4w * bd2) - mt * cdx * cw
    STwy = m * (t2y * p2w * bd1 + t4y * p4w * bd2) - mt * cdy * cw
    return (2.0 * trS * wx - Swx - STwx, 2.0 * trS * wy - Swy - STwy, 2.0 * trS * wz - Swz)


@jit
def euler_rhs(p: KernelParams, geo: ArmGeometry, tau: Vec3, w: Vec3, H: Vec3, beta_rate: Vec2) -> Vec3:
    """Right-hand side of J w_dot + A beta_ddot = tau - w x H - J_dot w - sum m rho_k x n_k beta_dot_k^2
    [N m, body], with n_k = d2 p_k / d beta_k^2."""
    m = p.m
    tx, ty, tz = tau
    wx, wy, wz = w
    Hx, Hy, Hz = H
    bd1, bd2 = beta_rate
    n2x, n2y = -geo.p2[0], -geo.p2[1]
    n4x, n4y = -geo.p4[0], -geo.p4[1]
    r2x, r2y, r2z = geo.r2
    r4x, r4y, r4z = geo.r4
    bd1s, bd2s = bd1 * bd1, bd2 * bd2
    jdx, jdy, jdz = inertia_rate_times(p, geo, w, beta_rate)
    rox = tx - (wy * Hz - wz * Hy) - jdx + m * (r2z * n2y * bd1s + r4z * n4y * bd2s)
    roy = ty - (wz * Hx - wx * Hz) - jdy - m * (r2z * n2x * bd1s + r4z * n4x * bd2s)
    roz = (tz - (wx * Hy - wy * Hx) - jdz
           - m * ((r2x * n2y - r2y * n2x) * bd1s + (r4x * n4y - r4y * n4x) * bd2s))
    return (rox, roy, roz)


@jit
def hinge_rhs(p: KernelParams, geo: ArmGeometry, sf: Vec3, w: Vec3, beta_rate: Vec2, Q: Vec2) -> Vec2:
    """Right-hand side of the hinge equations m t_k . a_k = Q_k with the terms in w_dot and beta_ddot
    removed [N m]: a_k = a_cg + w_dot x rho_k + w x (w x rho_k) + 2 w x rho_k_dot + rho_k_ddot, the
    specific force ``sf`` [m/s^2, body] at the CG standing for a_cg (gravity moves the CG and the arm
    alike)."""
    m, C = p.m, p.C
    wx, wy, wz = w
    sfx, sfy = sf[0], sf[1]
    bd1, bd2 = beta_rate
    (t2x, t2y), (t4x, t4y), (cdx, cdy) = geo.t2, geo.t4, geo.c_dot
    n2x, n2y = -geo.p2[0], -geo.p2[1]
    n4x, n4y = -geo.p4[0], -geo.p4[1]
    r2x, r2y, r2z = geo.r2
    r4x, r4y, r4z = geo.r4
    bd1s, bd2s = bd1 * bd1, bd2 * bd2
    ww = wx * wx + wy * wy + wz * wz
    rd2x, rd2y = t2x * bd1 - cdx, t2y * bd1 - cdy
    rd4x, rd4y = t4x * bd2 - cdx, t4y * bd2 - cdy
    wr2 = wx * r2x + wy * r2y + wz * r2z
    wr4 = wx * r4x + wy * r4y + wz * r4z
    ak2x = sfx + wx * wr2 - r2x * ww - 2.0 * wz * rd2y + (1.0 - C) * n2x * bd1s - C * n4x * bd2s
    ak2y = sfy + wy * wr2 - r2y * ww + 2.0 * wz * rd2x + (1.0 - C) * n2y * bd1s - C * n4y * bd2s
    ak4x = sfx + wx * wr4 - r4x * ww - 2.0 * wz * rd4y + (1.0 - C) * n4x * bd2s - C * n2x * bd1s
    ak4y = sfy + wy * wr4 - r4y * ww + 2.0 * wz * rd4x + (1.0 - C) * n4y * bd2s - C * n2y * bd1s
    return (Q[0] - m * (t2x * ak2x + t2y * ak2y), Q[1] - m * (t4x * ak4x + t4y * ak4y))


@jit
def schur_solve(p: KernelParams, geo: ArmGeometry, rhs_w: Vec3, rhs_beta: Vec2) -> tuple[Vec3, Vec2]:
    """(w_dot [rad/s^2], beta_ddot [rad/s^2]) of [[J, A], [A^T, B]] [w_dot; beta_ddot] = [rhs_w; rhs_beta],
    B = m (1 - C) l^2 on the diagonal and -m C t2 . t4 off it."""
    m, C = p.m, p.C
    a1x, a1y, a1z = geo.a1
    a4x, a4y, a4z = geo.a4
    (t2x, t2y), (t4x, t4y) = geo.t2, geo.t4
    rox, roy, roz = rhs_w
    wrx, wry, wrz = sym_times(geo.Ji, rhs_w)  # the body's angular acceleration were the arms locked
    u1x, u1y, u1z = sym_times(geo.Ji, geo.a1)
    u4x, u4y, u4z = sym_times(geo.Ji, geo.a4)
    B12 = -m * C * (t2x * t4x + t2y * t4y)
    K11 = p.b11 - (a1x * u1x + a1y * u1y + a1z * u1z)
    K12 = B12 - (a1x * u4x + a1y * u4y + a1z * u4z)
    K22 = p.b11 - (a4x * u4x + a4y * u4y + a4z * u4z)
    g1 = rhs_beta[0] - (u1x * rox + u1y * roy + u1z * roz)
    g2 = rhs_beta[1] - (u4x * rox + u4y * roy + u4z * roz)
    inv_k = 1.0 / (K11 * K22 - K12 * K12)
    bdd1 = (K22 * g1 - K12 * g2) * inv_k
    bdd2 = (K11 * g2 - K12 * g1) * inv_k
    w_dot = (wrx - u1x * bdd1 - u4x * bdd2, wry - u1y * bdd1 - u4y * bdd2, wrz - u1z * bdd1 - u4z * bdd2)
    return w_dot, (bdd1, bdd2)


@jit
def accelerations(p: KernelParams, geo: ArmGeometry, R: Mat3, tau: Vec3, sf: Vec3, w: Vec3, H: Vec3,
                  beta_rate: Vec2, Q: Vec2) -> tuple[Vec3, Vec2]:
    """(w_dot, beta_ddot) under torque ``tau`` [N m, body] and hinge forces ``Q`` [N m]."""
    if p.clamped:
        # test stand: the base is held, each arm is a pendulum of inertia m l^2 about its hinge
        gbx, gby = R[2][0] * p.g, R[2][1] * p.g
        (t2x, t2y), (t4x, t4y) = geo.t2, geo.t4
        bdd1 = (Q[0] + p.m * (gbx * t2x + gby * t2y)) * p.inv_arm_inertia
        bdd2 = (Q[1] + p.m * (gbx * t4x + gby * t4y)) * p.inv_arm_inertia
        return (0.0, 0.0, 0.0), (bdd1, bdd2)
    rhs_w = euler_rhs(p, geo, tau, w, H, beta_rate)
    if p.rigid:
        return sym_times(geo.Ji, rhs_w), (0.0, 0.0)
    return schur_solve(p, geo, rhs_w, hinge_rhs(p, geo, sf, w, beta_rate, Q))


@jit
def quat_step(q: Vec4, w: Vec3, dt: float) -> Vec4:
    """q (x) exp(w dt / 2), renormalised: the attitude after turning at body rate ``w`` for ``dt``."""
    wx, wy, wz = w
    wn = math.sqrt(wx * wx + wy * wy + wz * wz)
    if wn <= 0.0:
        return q
    qw, qx, qy, qz = q
    half = 0.5 * wn * dt
    sc = math.sin(half) / wn
    dw, dx, dy, dz = math.cos(half), wx * sc, wy * sc, wz * sc
    qw, qx, qy, qz = (qw * dw - qx * dx - qy * dy - qz * dz, qw * dx + qx * dw + qy * dz - qz * dy,
                      qw * dy - qx * dz + qy * dw + qz * dx, qw * dz + qx * dy - qy * dx + qz * dw)
    qn = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    return (qw * qn, qx * qn, qy * qn, qz * qn)


@jit
def integrate(p: KernelParams, geo: ArmGeometry, R: Mat3, body: Body, force: Vec3, tau: Vec3,
              beta_acc: Vec2) -> Body:
    """One semi-implicit Euler step of ``body`` under ``force`` [N, body, gravity excluded] and ``tau``
    [N m, body]: momenta and rates first, then positions and the attitude with the new rates."""
    dt = p.dt
    x, v, q, L, beta, beta_rate = body.x, body.v, body.q, body.L, body.beta, body.beta_rate
    if not p.clamped:
        a = rotate(R, force)
        v = (v[0] + a[0] / p.mt * dt, v[1] + a[1] / p.mt * dt, v[2] + (a[2] / p.mt + p.g) * dt)
        dL = rotate(R, tau)
        L = (L[0] + dL[0] * dt, L[1] + dL[1] * dt, L[2] + dL[2] * dt)
    if not p.rigid:
        beta_rate = (beta_rate[0] + beta_acc[0] * dt, beta_rate[1] + beta_acc[1] * dt)
    if not p.clamped:
        x = (x[0] + v[0] * dt, x[1] + v[1] * dt, x[2] + v[2] * dt)
        # the body rate of the updated momenta turns the attitude: the semi-implicit half of the scheme
        w, _ = body_rate(R, L, geo, beta_rate)
        q = quat_step(q, w, dt)
    if not p.rigid:
        beta = (beta[0] + beta_rate[0] * dt, beta[1] + beta_rate[1] * dt)
    return Body(x, v, q, L, beta, beta_rate, body.f)


@jit
def clamped_base(geo: ArmGeometry, R: Mat3, origin: Vec3) -> tuple[Vec3, Vec3]:
    """(CG position [m, NED], velocity [m/s]) on the test stand, the hinge point held at ``origin``."""
    cdx, cdy = geo.c_dot
    return transform(origin, R, geo.c), rotate_xy(R, cdx, cdy)


@jit
def angular_momentum(R: Mat3, geo: ArmGeometry, w: Vec3, beta_rate: Vec2) -> Vec3:
    """L [N m s, NED] about the CG of body rate ``w`` [rad/s] and fold rates: R (J w + A beta_dot), the
    inverse of ``body_rate``."""
    Jw = sym_times(geo.J, w)
    a1, a4 = geo.a1, geo.a4
    bd1, bd2 = beta_rate
    return rotate(R, (Jw[0] + a1[0] * bd1 + a4[0] * bd2, Jw[1] + a1[1] * bd1 + a4[1] * bd2,
                      Jw[2] + a1[2] * bd1 + a4[2] * bd2))
