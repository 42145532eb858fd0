"""The floor (z_ned = 0, normal up): the landing feet (points under the centre body) and the guard
rings' lowest points, with the tip-over check."""

from __future__ import annotations

import math

from squeeze_onboard.sim.dynamics.contacts import EDGE_ON_FLOOR, FloatTable, part_offset, push_contact
from squeeze_onboard.sim.dynamics.geometry import ArmGeometry
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.state import GROUND, PART_GEAR1
from squeeze_onboard.sim.dynamics.vec import Mat3, Vec3, transform

UP_NED = (0.0, 0.0, -1.0)


@jit
def feet_on_floor(p: KernelParams, R: Mat3, x: Vec3, geo: ArmGeometry, found: FloatTable, n: int
                  ) -> tuple[int, bool]:
    """Feet below the floor, appended to ``found`` from row ``n``: (rows used, any foot down)."""
    down = False
    for k in range(4):
        gq = p.gear[k]
        rb = (gq[0] - geo.c[0], gq[1] - geo.c[1], gq[2] - geo.c[2])
        Gz = x[2] + R[2][0] * rb[0] + R[2][1] * rb[1] + R[2][2] * rb[2]
        if Gz > 0.0:
            down = True
            P = transform(x, R, rb)
            n = push_contact(found, n, PART_GEAR1 + k, GROUND, 0, (P[0], P[1], Gz), UP_NED, Gz)
    return n, down


@jit
def rims_on_floor(p: KernelParams, R: Mat3, x: Vec3, geo: ArmGeometry, found: FloatTable, n: int
                  ) -> tuple[int, bool]:
    """Guard rings below the floor (their lowest point: the in-plane direction closest to down, on the
    band's lower edge), appended to ``found`` from row ``n``: (rows used, any ring down)."""
    R02, R12, R22 = R[0][2], R[1][2], R[2][2]
    s = math.sqrt(max(1.0 - R22 * R22, EDGE_ON_FLOOR))
    hb = p.half_band if R22 >= 0.0 else -p.half_band  # towards the band's lower edge
    down = False
    for k in range(4):
        rb, arm = part_offset(geo, k)
        Gz = x[2] + R[2][0] * rb[0] + R[2][1] * rb[1] + R[2][2] * rb[2]
        pen = Gz + p.r_g * s + hb * R22
        if pen <= 0.0:
            continue
        P = transform(x, R, rb)
        P = (P[0] - p.r_g * R22 * R02 / s + hb * R02, P[1] - p.r_g * R22 * R12 / s + hb * R12, pen)
        n = push_contact(found, n, k, GROUND, arm, P, UP_NED, pen)
        down = True
    return n, down


@jit
def floor_contacts(p: KernelParams, R: Mat3, x: Vec3, geo: ArmGeometry, found: FloatTable, n: int,
                   crashed: bool) -> tuple[int, bool, bool]:
    """Feet and rims on the floor: (rows used, on the ground, crashed: also when tipped over on it)."""
    if p.clamped:
        return n, False, crashed
    n, feet = feet_on_floor(p, R, x, geo, found, n)
    n, rims = rims_on_floor(p, R, x, geo, found, n)
    on_ground = feet or rims
    if on_ground and p.cos_crash_tilt > R[2][2]:
        crashed = True  # tipped over
    return n, on_ground, crashed

