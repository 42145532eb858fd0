"""Air drag: quadratic on the CG's velocity (NED), linear on the body rate."""

from __future__ import annotations

import math

from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.vec import Vec3


@jit
def drag_force(p: KernelParams, v: Vec3) -> Vec3:
    """[N, NED] -k |v| v of the CG velocity ``v`` [m/s, NED]."""
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    return (-p.k_drag * speed * v[0], -p.k_drag * speed * v[1], -p.k_drag * speed * v[2])


@jit
def drag_torque(p: KernelParams, w: Vec3) -> Vec3:
    """[N m, body] -c w of the body rate ``w`` [rad/s]."""
    return (-p.k_wdrag * w[0], -p.k_wdrag * w[1], -p.k_wdrag * w[2])
