"""Contact detection against the world's obstacles (vertical prisms: boxes and cylinders).

A box turned about its vertical axis (``OB_TURNED``) is tested in its own axes: the point or segment is
turned into them, the box's axis-aligned test runs there, and the contact point and normal are turned
back. Axis-aligned boxes take the direct path, so their arithmetic is what it always was.

Parts: the four guards (rings of radius r_g in the rotor planes, bands of height ``guard_band_height_m``),
the centre body (a sphere of radius r_c, tested in the horizontal plane) and the four arm links
(capsules of radius r_link from the hinge axis to the guard ring's inner edge). Each touching pair
becomes one row of the ``found`` table (state.FD_*): its contact point, the obstacle's outward normal
and the depth; ``contact_force`` turns the rows into forces. A part whose centre (or a link whose axis)
went through a surface has tunnelled: the flight counts as crashed.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.sim.dynamics.geometry import ArmGeometry
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import (
    OB_CENTER_E,
    OB_CENTER_N,
    OB_COS,
    OB_CYLINDER,
    OB_E_MAX,
    OB_E_MIN,
    OB_HALF_E,
    OB_HALF_N,
    OB_N_MAX,
    OB_N_MIN,
    OB_RADIUS,
    OB_SIN,
    OB_TURNED,
    OB_Z_BOTTOM,
    OB_Z_TOP,
    KernelParams,
)
from squeeze_onboard.sim.dynamics.state import (
    FD_ARM,
    FD_DEPTH,
    FD_NORMAL,
    FD_OBSTACLE,
    FD_PART,
    FD_POINT,
    PART_ARM1,
)
from squeeze_onboard.sim.dynamics.vec import Mat3, Vec3, Vec4, transform

FloatTable = NDArray[np.float64]

# Squared-sine floor when projecting a direction into a guard's plane: avoids 0/0 when the guard's
# plane is perpendicular to the direction (a 90-deg tilt), where the ring touches edge-on.
EDGE_ON_FLOOR = 1e-9


@jit
def push_contact(found: FloatTable, n: int, part: int, obstacle: int, arm: int, P: Vec3, normal: Vec3,
                 depth: float) -> int:
    """Write one candidate contact into row ``n`` of ``found``; the next free row."""
    row = found[n]
    row[FD_PART], row[FD_OBSTACLE], row[FD_ARM] = part, obstacle, arm
    row[FD_POINT], row[FD_POINT + 1], row[FD_POINT + 2] = P
    row[FD_NORMAL], row[FD_NORMAL + 1], row[FD_NORMAL + 2] = normal
    row[FD_DEPTH] = depth
    return n + 1


@jit
def prism_distance(ob: FloatTable, Gx: float, Gy: float) -> tuple[float, float, float]:
    """(signed horizontal distance [m] of the point (Gx, Gy) from the obstacle's surface, its outward
    unit normal (n, e)); a point inside a box leaves through the nearest face."""
    if ob[OB_CYLINDER] != 0.0:
        dn, de = Gx - ob[OB_CENTER_N], Gy - ob[OB_CENTER_E]
        dist = math.sqrt(dn * dn + de * de)
        if dist <= 0.0:
            return dist - ob[OB_RADIUS], 1.0, 0.0
        return dist - ob[OB_RADIUS], dn / dist, de / dist
    if ob[OB_TURNED] != 0.0:
        ln, le = to_box_axes(ob, Gx - ob[OB_CENTER_N], Gy - ob[OB_CENTER_E])
        dist, un, ue = rect_distance(ln, le, -ob[OB_HALF_N], ob[OB_HALF_N], -ob[OB_HALF_E], ob[OB_HALF_E])
        un, ue = from_box_axes(ob, un, ue)
        return dist, un, ue
    return rect_distance(Gx, Gy, ob[OB_N_MIN], ob[OB_N_MAX], ob[OB_E_MIN], ob[OB_E_MAX])


@jit
def to_box_axes(ob: FloatTable, dn: float, de: float) -> tuple[float, float]:
    """A horizontal vector (north, east) [m] in a turned box's own axes."""
    c, s = ob[OB_COS], ob[OB_SIN]
    return c * dn + s * de, -s * dn + c * de


@jit
def from_box_axes(ob: FloatTable, a: float, b: float) -> tuple[float, float]:
    """A vector in a turned box's own axes back in (north, east)."""
    c, s = ob[OB_COS], ob[OB_SIN]
    return c * a - s * b, s * a + c * b


@jit
def rect_distance(Gx: float, Gy: float, n0: float, n1: float, e0: float, e1: float
                  ) -> tuple[float, float, float]:
    """(signed distance [m] of (Gx, Gy) from the rectangle [n0, n1] x [e0, e1], outward unit normal)."""
    qn = n0 if Gx < n0 else (n1 if Gx > n1 else Gx)
    qe = e0 if Gy < e0 else (e1 if Gy > e1 else Gy)
    dn, de = Gx - qn, Gy - qe
    dist = math.sqrt(dn * dn + de * de)
    if dist > 0.0:
        return dist, dn / dist, de / dist
    south, north, west, east = Gx - n0, n1 - Gx, Gy - e0, e1 - Gy
    if south <= north and south <= west and south <= east:
        return -south, -1.0, 0.0
    if north <= west and north <= east:
        return -north, 1.0, 0.0
    if west <= east:
        return -west, 0.0, -1.0
    return -east, 0.0, 1.0


@jit
def guard_touch(p: KernelParams, R: Mat3, G: Vec3, un: float, ue: float, dist: float
                ) -> tuple[float, Vec3]:
    """(depth [m], contact point [m, NED]) of the guard ring centred at ``G`` on a wall at horizontal
    distance ``dist`` along the outward normal (un, ue); depth <= 0: no contact.

    The ring lies in the body xy plane: its horizontal reach along u is r sqrt(1 - (u.b3)^2), plus half
    the band's height times |u.b3| (the rim the tilt brings nearer touches, not the circle). The depth
    falls off linearly across the band (by |u.b3| per metre of height): the force acts at the centroid of
    that pressure, which moves from the mid-plane (level: no roll moment from a level squeeze) towards
    the near rim."""
    rad, R02, R12, R22 = p.r_g, R[0][2], R[1][2], R[2][2]
    kd = un * R02 + ue * R12
    s = math.sqrt(max(1.0 - kd * kd, EDGE_ON_FLOOR))
    pen = rad * s + p.half_band * abs(kd) - dist
    if pen <= 0.0:
        return pen, G
    hb = band_centroid_m(p.half_band, abs(kd), pen)
    if kd < 0.0:
        hb = -hb
    return pen, (G[0] - rad * (un - kd * R02) / s - hb * R02, G[1] - rad * (ue - kd * R12) / s - hb * R12,
                 G[2] + rad * kd * R22 / s - hb * R22)


@jit
def band_centroid_m(half_height_m: float, slope: float, depth_m: float) -> float:
    """Offset [m] from a guard band's mid-plane, towards its deeper rim, of the centroid of a penalty
    pressure that is ``depth_m`` at that rim and falls by ``slope`` per metre across the band's height."""
    if half_height_m <= 0.0 or slope <= 0.0:
        return 0.0
    height = 2.0 * half_height_m
    shallow = depth_m - slope * height
    if shallow >= 0.0:  # the whole band presses: a trapezoid
        return slope * height * height / (12.0 * (depth_m - 0.5 * slope * height))
    return half_height_m - depth_m / slope / 3.0  # only a strip at the rim: a triangle


@jit
def rotor_wall_loss(p: KernelParams, dist: float) -> float:
    """Fraction of a rotor's thrust lost with its axis ``dist`` [m] from a wall: linear over one rotor
    radius from the disc's edge."""
    return p.loss_frac * min(max(1.0 - (dist - p.r_p) / p.r_p, 0.0), 1.0)


@jit
def raise_entry(v: Vec4, k: int, value: float) -> Vec4:
    """``v`` with entry k raised to ``value`` if that is larger."""
    if k == 0:
        return (max(v[0], value), v[1], v[2], v[3])
    if k == 1:
        return (v[0], max(v[1], value), v[2], v[3])
    if k == 2:
        return (v[0], v[1], max(v[2], value), v[3])
    return (v[0], v[1], v[2], max(v[3], value))


@jit
def near(ob: FloatTable, lo: Vec3, hi: Vec3, reach_z: float, reach_ne: float) -> bool:
    """Whether the box [lo, hi] [m, NED] grown by the reaches comes within the obstacle's bounding box."""
    if hi[2] < ob[OB_Z_TOP] - reach_z or lo[2] > ob[OB_Z_BOTTOM] + reach_z:
        return False
    if hi[0] < ob[OB_N_MIN] - reach_ne or lo[0] > ob[OB_N_MAX] + reach_ne:
        return False
    return not (hi[1] < ob[OB_E_MIN] - reach_ne or lo[1] > ob[OB_E_MAX] + reach_ne)


@jit
def part_offset(geo: ArmGeometry, k: int) -> tuple[Vec3, int]:
    """(centre of guard k (0..3) or, k = 4, of the centre body, relative to the CG [m, body]; the arm it
    folds with: 0 none, 1 arm 2, 2 arm 4)."""
    if k == 0:
        return geo.r1, 0
    if k == 1:
        return geo.r2, 1
    if k == 2:
        return geo.r3, 0
    if k == 3:
        return geo.r4, 2
    return (-geo.c[0], -geo.c[1], -geo.c[2]), 0


@jit
def part_contacts(p: KernelParams, obstacles: FloatTable, R: Mat3, x: Vec3, geo: ArmGeometry,
                  found: FloatTable, n: int, crashed: bool) -> tuple[int, bool, Vec4]:
    """Guards and the centre body against every obstacle, appended to ``found`` from row ``n``:
    (rows used, crashed, each rotor's thrust loss at the walls)."""
    loss = (0.0, 0.0, 0.0, 0.0)
    for k in range(5):
        rb, arm = part_offset(geo, k)
        rad = p.r_g if k < 4 else p.r_c
        G = transform(x, R, rb)
        for j in range(obstacles.shape[0]):
            ob = obstacles[j]
            if not near(ob, G, G, rad, p.margin):
                continue
            dist, un, ue = prism_distance(ob, G[0], G[1])
            if dist < 0.0:
                crashed = True  # the part's centre went through the surface: tunnelled
            if k < 4:
                if p.loss_frac > 0.0:
                    loss = raise_entry(loss, k, rotor_wall_loss(p, dist))
                pen, P = guard_touch(p, R, G, un, ue, dist)
            else:
                pen, P = rad - dist, (G[0] - rad * un, G[1] - rad * ue, G[2])
            if pen > 0.0 and ob[OB_Z_TOP] <= P[2] <= ob[OB_Z_BOTTOM]:
                n = push_contact(found, n, k, j, arm, P, (un, ue, 0.0), pen)
    return n, crashed, loss


@jit
def segment_crosses_box(ax: float, ay: float, sx: float, sy: float, ob: FloatTable) -> bool:
    """Whether the 2-D segment A + t s, t in [0, 1], passes through the box's interior (Liang-Barsky)."""
    if ob[OB_TURNED] != 0.0:
        la, lb = to_box_axes(ob, ax - ob[OB_CENTER_N], ay - ob[OB_CENTER_E])
        ls, lt = to_box_axes(ob, sx, sy)
        return segment_crosses_rect(la, lb, ls, lt, -ob[OB_HALF_N], ob[OB_HALF_N], -ob[OB_HALF_E],
                                    ob[OB_HALF_E])
    return segment_crosses_rect(ax, ay, sx, sy, ob[OB_N_MIN], ob[OB_N_MAX], ob[OB_E_MIN], ob[OB_E_MAX])


@jit
def segment_crosses_rect(ax: float, ay: float, sx: float, sy: float, n0: float, n1: float, e0: float,
                         e1: float) -> bool:
    """Whether the segment A + t s, t in [0, 1], passes through the rectangle's interior."""
    t0, t1 = 0.0, 1.0
    for side in range(4):
        if side == 0:
            pd, qd = -sx, ax - n0
        elif side == 1:
            pd, qd = sx, n1 - ax
        elif side == 2:
            pd, qd = -sy, ay - e0
        else:
            pd, qd = sy, e1 - ay
        if pd == 0.0:
            if qd <= 0.0:
                return False
            continue
        r = qd / pd
        if pd < 0.0:
            if r > t1:
                return False
            t0 = max(t0, r)
        else:
            if r < t0:
                return False
            t1 = min(t1, r)
    return t1 - t0 > 0.0


@jit
def clamp01(t: float) -> float:
    return 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)


@jit
def link_to_cylinder(ob: FloatTable, ax: float, ay: float, sx: float, sy: float, ss: float
                     ) -> tuple[float, float, float, float, float, float]:
    """(axis distance [m] from the post's axis, closest point S (n, e), unit normal from the post, the
    point's segment parameter) of the segment A + t s, ``ss`` = |s|^2."""
    ts = ((ob[OB_CENTER_N] - ax) * sx + (ob[OB_CENTER_E] - ay) * sy) / ss if ss > 0.0 else 0.0
    ts = clamp01(ts)
    Sx, Sy = ax + ts * sx, ay + ts * sy
    dn, de = Sx - ob[OB_CENTER_N], Sy - ob[OB_CENTER_E]
    dist = math.sqrt(dn * dn + de * de)
    if dist <= 0.0:
        return dist, Sx, Sy, 1.0, 0.0, ts
    return dist, Sx, Sy, dn / dist, de / dist, ts


@jit
def link_to_box(ob: FloatTable, ax: float, ay: float, sx: float, sy: float, ss: float
                ) -> tuple[float, float, float, float, float, float]:
    """(distance [m], closest point S (n, e), unnormalised direction from the box, segment parameter) of
    the segment A + t s and the box: the closest pair is an endpoint with the box or a box corner with
    the segment."""
    if ob[OB_TURNED] != 0.0:
        la, lb = to_box_axes(ob, ax - ob[OB_CENTER_N], ay - ob[OB_CENTER_E])
        ls, lt = to_box_axes(ob, sx, sy)
        dist, Sa, Sb, ua, ub, ts = link_to_rect(la, lb, ls, lt, ss, -ob[OB_HALF_N], ob[OB_HALF_N],
                                                -ob[OB_HALF_E], ob[OB_HALF_E])
        Sn, Se = from_box_axes(ob, Sa, Sb)
        un, ue = from_box_axes(ob, ua, ub)
        return dist, Sn + ob[OB_CENTER_N], Se + ob[OB_CENTER_E], un, ue, ts
    return link_to_rect(ax, ay, sx, sy, ss, ob[OB_N_MIN], ob[OB_N_MAX], ob[OB_E_MIN], ob[OB_E_MAX])


@jit
def link_to_rect(ax: float, ay: float, sx: float, sy: float, ss: float, n0: float, n1: float, e0: float,
                 e1: float) -> tuple[float, float, float, float, float, float]:
    """``link_to_box`` against the rectangle [n0, n1] x [e0, e1]."""
    best = math.inf
    Sx = Sy = un = ue = ts = 0.0
    for c in range(6):
        if c < 2:
            tc = float(c)
            Ex, Ey = ax + tc * sx, ay + tc * sy
            Qx = n0 if Ex < n0 else (n1 if Ex > n1 else Ex)
            Qy = e0 if Ey < e0 else (e1 if Ey > e1 else Ey)
        else:
            Qx = n0 if c == 2 or c == 3 else n1
            Qy = e0 if c == 2 or c == 4 else e1
            tc = ((Qx - ax) * sx + (Qy - ay) * sy) / ss if ss > 0.0 else 0.0
            tc = clamp01(tc)
            Ex, Ey = ax + tc * sx, ay + tc * sy
        dn, de = Ex - Qx, Ey - Qy
        dd = dn * dn + de * de
        if dd < best:
            best, Sx, Sy, un, ue, ts = dd, Ex, Ey, dn, de, tc
    return math.sqrt(best), Sx, Sy, un, ue, ts


@jit
def link_axis(p: KernelParams, geo: ArmGeometry, R: Mat3, x: Vec3, k: int) -> tuple[Vec3, Vec3, int]:
    """(hinge-axis end A [m, NED] of arm link k, the vector s from it to the link's far end, the arm it
    folds with)."""
    cb1, sb1, cb2, sb2 = geo.cos_sin
    if k == 0:
        dbx, dby, zk, arm = 1.0, 0.0, 0.0, 0
    elif k == 1:
        dbx, dby, zk, arm = -cb1, -sb1, p.h, 1
    elif k == 2:
        dbx, dby, zk, arm = -1.0, 0.0, 0.0, 0
    else:
        dbx, dby, zk, arm = -cb2, sb2, p.h, 2
    A = transform(x, R, (-geo.c[0], -geo.c[1], zk - geo.c[2]))  # the hinge axis at this arm's height
    s = ((R[0][0] * dbx + R[0][1] * dby) * p.link_len, (R[1][0] * dbx + R[1][1] * dby) * p.link_len,
         (R[2][0] * dbx + R[2][1] * dby) * p.link_len)
    return A, s, arm


@jit
def link_contacts(p: KernelParams, obstacles: FloatTable, R: Mat3, x: Vec3, geo: ArmGeometry,
                  found: FloatTable, n: int, crashed: bool) -> tuple[int, bool]:
    """The arm links against every obstacle, appended to ``found`` from row ``n``: (rows used, crashed).
    A wall end or beam between a guard and the centre body slides along the link (the closest point of
    segment and prism, so the normal is continuous round corners)."""
    if p.r_link <= 0.0:
        return n, crashed
    r = p.r_link
    for k in range(4):
        A, s, arm = link_axis(p, geo, R, x, k)
        B = (A[0] + s[0], A[1] + s[1], A[2] + s[2])
        lo = (min(A[0], B[0]), min(A[1], B[1]), min(A[2], B[2]))
        hi = (max(A[0], B[0]), max(A[1], B[1]), max(A[2], B[2]))
        ss = s[0] * s[0] + s[1] * s[1]
        for j in range(obstacles.shape[0]):
            ob = obstacles[j]
            if not near(ob, lo, hi, r, r):
                continue
            if ob[OB_CYLINDER] != 0.0:
                dist, Sx, Sy, un, ue, ts = link_to_cylinder(ob, A[0], A[1], s[0], s[1], ss)
                if dist <= ob[OB_RADIUS]:
                    crashed = True  # the link's axis went into the post: tunnelled
                    continue
                dist -= ob[OB_RADIUS]
            else:
                dist, Sx, Sy, un, ue, ts = link_to_box(ob, A[0], A[1], s[0], s[1], ss)
                if dist <= 0.0 or segment_crosses_box(A[0], A[1], s[0], s[1], ob):
                    crashed = True  # the link's axis went into the obstacle: tunnelled
                    continue
                un, ue = un / dist, ue / dist
            Pz = A[2] + ts * s[2]
            if r - dist > 0.0 and ob[OB_Z_TOP] <= Pz <= ob[OB_Z_BOTTOM]:
                n = push_contact(found, n, PART_ARM1 + k, j, arm, (Sx - r * un, Sy - r * ue, Pz),
                                 (un, ue, 0.0), r - dist)
    return n, crashed
