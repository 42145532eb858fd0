"""Attitude and mass geometry of the folding airframe at one instant.

``rotation``: body FRD -> NED from the quaternion (w, x, y, z). ``arm_geometry``: where the folding
arms 2 and 4 are (eq. (cg) for the CG, eq. (moi) for J about O shifted to the CG by the parallel-axis
theorem), the rotors relative to the CG, and A, the arms' angular momentum about the CG per unit fold
rate. All in the q frame (FRD axes, origin at the hinge axis O) or relative to the CG, as named.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.vec import Mat3, Sym3, Vec2, Vec3, Vec4, cross, sym_inverse


class ArmGeometry(NamedTuple):
    """The airframe's shape at (beta1, beta2) and its rate; lengths [m], J [kg m^2]."""

    cos_sin: Vec4  # cos beta1, sin beta1, cos beta2, sin beta2
    p2: Vec2  # rotor 2 in the q frame (its z is h)
    p4: Vec2  # rotor 4
    t2: Vec2  # d p2 / d beta1 = e_z x p2
    t4: Vec2  # d p4 / d beta2 = -e_z x p4
    c: Vec3  # CG in the q frame, eq. (cg)
    c_dot: Vec2  # [m/s] its rate (z: 0)
    J: Sym3  # inertia about the CG, eq. (moi)
    Ji: Sym3  # its inverse
    r1: Vec3  # rotors relative to the CG (body FRD)
    r2: Vec3
    r3: Vec3
    r4: Vec3
    a1: Vec3  # [kg m^2] m rho2 x t2: arm 2's angular momentum about the CG per unit beta1 rate
    a4: Vec3  # m rho4 x t4


@jit
def rotation(q: Vec4) -> Mat3:
    """Body FRD -> NED rotation matrix of the unit quaternion q = (w, x, y, z)."""
    qw, qx, qy, qz = q
    return ((1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy - qw * qz), 2.0 * (qx * qz + qw * qy)),
            (2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz - qw * qx)),
            (2.0 * (qx * qz - qw * qy), 2.0 * (qy * qz + qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)))


@jit
def inertia_about_cg(p: KernelParams, p2: Vec2, p4: Vec2, c: Vec3) -> Sym3:
    """J about the CG: the sphere and four point masses about O (eq. moi), minus m_t (|c|^2 I - c c^T)."""
    m, mt, l, h = p.m, p.mt, p.l, p.h
    p2x, p2y = p2
    p4x, p4y = p4
    cx, cy, cz = c
    hh = h * h
    Jxx = p.Js + m * (p2y * p2y + p4y * p4y + 2.0 * hh)
    Jyy = p.Js + m * (2.0 * l * l + p2x * p2x + p4x * p4x + 2.0 * hh)
    Jzz = p.Js + 4.0 * m * l * l
    Jxy = -m * (p2x * p2y + p4x * p4y)
    Jxz = -m * h * (p2x + p4x)
    Jyz = -m * h * (p2y + p4y)
    cc = cx * cx + cy * cy + cz * cz
    Jxx -= mt * (cc - cx * cx)
    Jyy -= mt * (cc - cy * cy)
    Jzz -= mt * (cc - cz * cz)
    Jxy += mt * cx * cy
    Jxz += mt * cx * cz
    Jyz += mt * cy * cz
    return (Jxx, Jxy, Jxz, Jyy, Jyz, Jzz)


@jit
def arm_geometry(p: KernelParams, beta: Vec2, beta_rate: Vec2) -> ArmGeometry:
    """The airframe's shape at fold angles ``beta`` [rad] moving at ``beta_rate`` [rad/s]."""
    C, l, h, m = p.C, p.l, p.h, p.m
    bd1, bd2 = beta_rate
    cb1, sb1, cb2, sb2 = math.cos(beta[0]), math.sin(beta[0]), math.cos(beta[1]), math.sin(beta[1])
    p2x, p2y = -l * cb1, -l * sb1
    p4x, p4y = -l * cb2, l * sb2
    t2x, t2y = -p2y, p2x
    t4x, t4y = p4y, -p4x
    cx = C * (p2x + p4x)
    cy = C * (p2y + p4y)
    cz = 2.0 * C * h
    cdx = C * (t2x * bd1 + t4x * bd2)
    cdy = C * (t2y * bd1 + t4y * bd2)
    J = inertia_about_cg(p, (p2x, p2y), (p4x, p4y), (cx, cy, cz))
    r2x, r2y, r2z = p2x - cx, p2y - cy, h - cz
    r4x, r4y, r4z = p4x - cx, p4y - cy, h - cz
    return ArmGeometry(
        cos_sin=(cb1, sb1, cb2, sb2), p2=(p2x, p2y), p4=(p4x, p4y), t2=(t2x, t2y), t4=(t4x, t4y),
        c=(cx, cy, cz), c_dot=(cdx, cdy), J=J, Ji=sym_inverse(J),
        r1=(l - cx, -cy, -cz), r2=(r2x, r2y, r2z), r3=(-l - cx, -cy, -cz), r4=(r4x, r4y, r4z),
        a1=(-m * r2z * t2y, m * r2z * t2x, m * (r2x * t2y - r2y * t2x)),
        a4=(-m * r4z * t4y, m * r4z * t4x, m * (r4x * t4y - r4y * t4x)),
    )


@jit
def _add_point_mass(J: Sym3, m: float, p: Vec3) -> Sym3:
    """J + m (|p|^2 I - p p^T), each entry as m ((|p|^2 or 0) - p_i p_j)."""
    pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
    return (J[0] + m * (pp - p[0] * p[0]), J[1] + m * (0.0 - p[0] * p[1]), J[2] + m * (0.0 - p[0] * p[2]),
            J[3] + m * (pp - p[1] * p[1]), J[4] + m * (0.0 - p[1] * p[2]), J[5] + m * (pp - p[2] * p[2]))


@jit
def readout_geometry(p: KernelParams, beta: Vec2, beta_rate: Vec2) -> ArmGeometry:
    """``arm_geometry`` with J, J^-1 and A summed mass by mass (J = the sphere, plus each point mass, minus
    m_t at the CG; A = m rho x t): the order of the readable twin that read the state's body rate out of
    the angular momentum, and set the momentum at a reset, before the step was split. Kept for these two
    so that the ground truth stays bit for bit what it was (tests/sim/reference_runs.py); the step itself
    uses ``arm_geometry``'s unrolled sums. The same quantities to rounding (the tests check both against
    ``model.mass_properties``)."""
    geo = arm_geometry(p, beta, beta_rate)
    m, l, h = p.m, p.l, p.h
    J: Sym3 = (p.Js, 0.0, 0.0, p.Js, 0.0, p.Js)
    J = _add_point_mass(J, m, (l, 0.0, 0.0))
    J = _add_point_mass(J, m, (geo.p2[0], geo.p2[1], h))
    J = _add_point_mass(J, m, (-l, 0.0, 0.0))
    J = _add_point_mass(J, m, (geo.p4[0], geo.p4[1], h))
    J = _add_point_mass(J, -p.mt, geo.c)
    t2 = (geo.t2[0], geo.t2[1], 0.0)
    t4 = (geo.t4[0], geo.t4[1], 0.0)
    a1, a4 = cross(geo.r2, t2), cross(geo.r4, t4)
    return ArmGeometry(geo.cos_sin, geo.p2, geo.p4, geo.t2, geo.t4, geo.c, geo.c_dot, J, sym_inverse(J),
                       geo.r1, geo.r2, geo.r3, geo.r4, (m * a1[0], m * a1[1], m * a1[2]),
                       (m * a4[0], m * a4[1], m * a4[2]))
