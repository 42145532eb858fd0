"""Contact forces: a penalty normal force that never pulls, regularised Coulomb friction.

Obstacle contacts are damped at a fixed ratio of the vehicle's effective mass at the contact point
(c = 2 zeta sqrt(k m_eff): the same restitution whatever is hit); the floor has a fixed damper per foot.

Friction within one step: the regularised Coulomb law is a viscous damper of slope mu f_n / v_eps near
stick, and an explicit step of a damper c on an effective mass m is unstable once c dt / m > 2. A folding
arm's guard is light along its fold (about 50 g at the guard), so one pressed 3 N on a wall end at
mu 0.55 (slope 180 N s/m, c dt / m ~ 3.5) chattered at half the step rate: the arm's rate flipped sign
every step while its angle stood still, and an arm IMU sampled on the autopilot's 4-step tick read a
constant fold rate that never happened (issue 25: the app's fold estimate drifted 40 deg in 3 s on an
arm resting on its stop). So the friction of one step never exceeds the force that stops the slip at
that point within the step, |v_t| / (dt / m_t) with m_t the effective mass along the slip: the exact
Coulomb force while sliding, a stop without overshoot near stick.
A contact point on a folding arm moves with its fold rate, and the moment of its force about the hinge
axis is the generalised force on that arm's beta.
"""

from __future__ import annotations

import math

from squeeze_onboard.sim.dynamics.contacts import FloatTable
from squeeze_onboard.sim.dynamics.geometry import ArmGeometry
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.state import (
    CT_DEPTH,
    CT_FORCE,
    CT_OBSTACLE,
    CT_PART,
    CT_POINT,
    FD_ARM,
    FD_DEPTH,
    FD_NORMAL,
    FD_OBSTACLE,
    FD_PART,
    FD_POINT,
)
from squeeze_onboard.sim.dynamics.vec import Mat3, Vec2, Vec3, cross, rotate_back, sym_times, transform


@jit
def point_velocity(geo: ArmGeometry, R: Mat3, v: Vec3, w: Vec3, rP: Vec3, arm: int, beta_rate: Vec2
                   ) -> Vec3:
    """[m/s, NED] of the vehicle's material point at ``rP`` [m, body, from the CG], on ``arm`` (0: the
    body, 1: arm 2, 2: arm 4): the CG's velocity, the rotation and, on an arm, its fold about the hinge
    axis, less the CG's own shift c_dot."""
    cx, cy = geo.c[0], geo.c[1]
    cdx, cdy = geo.c_dot
    qPx, qPy = rP[0] + cx, rP[1] + cy  # relative to the hinge axis
    if arm == 1:
        rdx, rdy = -beta_rate[0] * qPy - cdx, beta_rate[0] * qPx - cdy
    elif arm == 2:
        rdx, rdy = beta_rate[1] * qPy - cdx, -beta_rate[1] * qPx - cdy
    else:
        rdx, rdy = -cdx, -cdy
    wx, wy, wz = w
    ub = (wy * rP[2] - wz * rP[1] + rdx, wz * rP[0] - wx * rP[2] + rdy, wx * rP[1] - wy * rP[0])
    return transform(v, R, ub)


@jit
def inverse_effective_mass(p: KernelParams, geo: ArmGeometry, R: Mat3, rP: Vec3, normal: Vec3, arm: int
                           ) -> float:
    """[1/kg] along ``normal`` (NED) at ``rP`` [m, body]: the rigid body's 1/m_t + (r x n)^T J^-1 (r x n),
    plus the folding arm's (t . n)^2 / B (on the test stand: only the arm, about its hinge)."""
    nb = rotate_back(R, normal)
    if p.clamped:
        inv_m = 0.0
    else:
        cn = cross(rP, nb)
        Jc = sym_times(geo.Ji, cn)
        inv_m = p.inv_mt + (cn[0] * Jc[0] + cn[1] * Jc[1] + cn[2] * Jc[2])
    if arm and not p.rigid:
        tn = nb[1] * (rP[0] + geo.c[0]) - nb[0] * (rP[1] + geo.c[1])
        inv_m += tn * tn * (p.inv_arm_inertia if p.clamped else p.inv_b11)
    if inv_m <= 0.0:
        inv_m = p.inv_mt
    return inv_m


@jit
def slip_inverse_mass(p: KernelParams, geo: ArmGeometry, R: Mat3, rP: Vec3, vP: Vec3, vn: float,
                      normal: Vec3, arm: int) -> float:
    """[1/kg] the inverse effective mass at ``rP`` along the slip, the tangential part of ``vP`` (NED);
    the rigid body's 1/m_t when there is no slip to point along."""
    tx, ty, tz = vP[0] - vn * normal[0], vP[1] - vn * normal[1], vP[2] - vn * normal[2]
    speed = math.sqrt(tx * tx + ty * ty + tz * tz)
    if speed <= 0.0:
        return p.inv_mt
    return inverse_effective_mass(p, geo, R, rP, (tx / speed, ty / speed, tz / speed), arm)


@jit
def penalty_force(p: KernelParams, depth: float, vP: Vec3, vn: float, normal: Vec3, floor: bool,
                  inv_m: float, inv_m_slip: float) -> tuple[bool, Vec3]:
    """(whether it pushes, the force [N, NED] on the vehicle): normal force k d - c v_n (none rather
    than pulling) plus friction -mu f_n v_t / sqrt(|v_t|^2 + v_eps^2) against the slip velocity ``vP``'s
    tangential part, at most the force that stops the slip within one step (``inv_m_slip``: the inverse
    effective mass along the slip, the module doc); ``vn`` = vP . normal."""
    if floor:
        fn = p.k_gr * depth - p.c_gr * vn
        mu = p.mu_gr
    else:
        fn = p.k_c * depth - (p.c_c + p.zeta_sqrt_k / math.sqrt(inv_m)) * vn
        mu = p.mu_c
    if fn <= 0.0:
        return False, (0.0, 0.0, 0.0)
    vtx, vty, vtz = vP[0] - vn * normal[0], vP[1] - vn * normal[1], vP[2] - vn * normal[2]
    slope = mu * fn / math.sqrt(vtx * vtx + vty * vty + vtz * vtz + p.v_eps2)
    stop = 1.0 / (inv_m_slip * p.dt)  # the damper that takes the slip to zero in one step
    fr = -(slope if slope < stop else stop)
    return True, (fn * normal[0] + fr * vtx, fn * normal[1] + fr * vty, fn * normal[2] + fr * vtz)


@jit
def write_contact(contacts: FloatTable, n: int, found_row: FloatTable, force: Vec3) -> int:
    """Copy a pushing candidate with its force into row ``n`` of ``contacts``; the next free row."""
    row = contacts[n]
    row[CT_PART], row[CT_OBSTACLE] = found_row[FD_PART], found_row[FD_OBSTACLE]
    row[CT_POINT], row[CT_POINT + 1], row[CT_POINT + 2] = (
        found_row[FD_POINT], found_row[FD_POINT + 1], found_row[FD_POINT + 2])
    row[CT_FORCE], row[CT_FORCE + 1], row[CT_FORCE + 2] = force
    row[CT_DEPTH] = found_row[FD_DEPTH]
    return n + 1


@jit
def contact_wrench(p: KernelParams, geo: ArmGeometry, R: Mat3, x: Vec3, v: Vec3, w: Vec3, beta_rate: Vec2,
                   found: FloatTable, n_found: int, was_on_ground: bool, contacts: FloatTable, tau: Vec3
                   ) -> tuple[int, bool, Vec3, Vec3, Vec2]:
    """The forces of the ``n_found`` candidates: (active contacts written to ``contacts``, crashed (a foot
    hit the floor faster than ``crash_speed`` when nothing touched it the step before), their sum
    [N, NED], ``tau`` plus their torque about the CG [N m, body], their generalised forces on beta1,
    beta2 [N m])."""
    n, crashed = 0, False
    force, Q = (0.0, 0.0, 0.0), (0.0, 0.0)
    for i in range(n_found):
        row = found[i]
        arm, floor = int(row[FD_ARM]), row[FD_OBSTACLE] < 0.0
        normal = (row[FD_NORMAL], row[FD_NORMAL + 1], row[FD_NORMAL + 2])
        rP = rotate_back(R, (row[FD_POINT] - x[0], row[FD_POINT + 1] - x[1], row[FD_POINT + 2] - x[2]))
        vP = point_velocity(geo, R, v, w, rP, arm, beta_rate)
        vn = vP[0] * normal[0] + vP[1] * normal[1] + vP[2] * normal[2]
        if floor:
            if -vn > p.crash_speed and not was_on_ground:
                crashed = True  # hit the floor too fast
            inv_m = 0.0
        else:
            inv_m = inverse_effective_mass(p, geo, R, rP, normal, arm)
        pushes, Fw = penalty_force(p, row[FD_DEPTH], vP, vn, normal, floor, inv_m,
                                   slip_inverse_mass(p, geo, R, rP, vP, vn, normal, arm))
        if not pushes:
            continue
        Fb = rotate_back(R, Fw)
        force = (force[0] + Fw[0], force[1] + Fw[1], force[2] + Fw[2])
        moment = cross(rP, Fb)
        tau = (tau[0] + moment[0], tau[1] + moment[1], tau[2] + moment[2])
        if arm:  # its moment about the hinge axis folds the arm
            hinge = (rP[0] + geo.c[0]) * Fb[1] - (rP[1] + geo.c[1]) * Fb[0]
            Q = (Q[0] + hinge, Q[1]) if arm == 1 else (Q[0], Q[1] - hinge)
        n = write_contact(contacts, n, row, Fw)
    return n, crashed, force, tau, Q
