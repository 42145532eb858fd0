"""Rotors: first-order thrust lag, thrust along body -z at each rotor, yaw moment (-1)^i c_tau f_i
(eq. torque), with the thrust lost near a wall."""

from __future__ import annotations

from squeeze_onboard.sim.dynamics.geometry import ArmGeometry
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.vec import Vec2, Vec3, Vec4


@jit
def motor_lag(f: Vec4, cmd: Vec4, alpha: float) -> Vec4:
    """One step of the thrusts [N] towards the commands: the exact discretisation of f' = (cmd - f) / tau
    (``alpha`` = 1 - exp(-dt / tau))."""
    return (f[0] + (cmd[0] - f[0]) * alpha, f[1] + (cmd[1] - f[1]) * alpha,
            f[2] + (cmd[2] - f[2]) * alpha, f[3] + (cmd[3] - f[3]) * alpha)


@jit
def thrust_wrench(p: KernelParams, geo: ArmGeometry, f: Vec4, loss: Vec4, tau: Vec3, Q: Vec2
                  ) -> tuple[float, Vec3, Vec2]:
    """The rotors' force along body z [N] (negative: up) with ``loss`` (the fraction of each rotor's
    thrust lost at a wall), their torque added to ``tau`` [N m, body, about the CG] and, with
    ``torque_on_arm``, rotors 2 and 4's drag torque also added to their hinges' generalised forces ``Q``."""
    e1, e2 = f[0] * (1.0 - loss[0]), f[1] * (1.0 - loss[1])
    e3, e4 = f[2] * (1.0 - loss[2]), f[3] * (1.0 - loss[3])
    r1, r2, r3, r4 = geo.r1, geo.r2, geo.r3, geo.r4
    ky1, ky2, ky3, ky4 = p.ky
    fz = 0.0 - (e1 + e2 + e3 + e4)
    tau = (tau[0] - (r1[1] * e1 + r2[1] * e2 + r3[1] * e3 + r4[1] * e4),
           tau[1] + (r1[0] * e1 + r2[0] * e2 + r3[0] * e3 + r4[0] * e4),
           tau[2] + (ky1 * e1 + ky2 * e2 + ky3 * e3 + ky4 * e4))
    if p.torque_on_arm:
        Q = (Q[0] + ky2 * e2, Q[1] - ky4 * e4)
    return fz, tau, Q
