"""The integrated state the kernels advance, and the layout of their contact tables."""

from __future__ import annotations

from typing import NamedTuple

from squeeze_onboard.sim.dynamics.vec import Vec2, Vec3, Vec4


class Body(NamedTuple):
    """What the integrator carries from one step to the next."""

    x: Vec3  # [m, NED] CG position
    v: Vec3  # [m/s, NED] CG velocity
    q: Vec4  # body FRD -> NED, (w, x, y, z)
    L: Vec3  # [N m s, NED] angular momentum about the CG
    beta: Vec2  # [rad] fold angles beta1 (arm 2), beta2 (arm 4)
    beta_rate: Vec2  # [rad/s]
    f: Vec4  # [N] actual (lagged) thrusts of motors 1..4


# Vehicle parts as the contact tables number them (the names are the ones SimState.contacts carries)
PART_NAMES = ("guard1", "guard2", "guard3", "guard4", "center", "arm1", "arm2", "arm3", "arm4",
              "gear1", "gear2", "gear3", "gear4")
PART_CENTER, PART_ARM1, PART_GEAR1 = 4, 5, 9
GROUND = -1  # the obstacle index of the floor

# Columns of a candidate contact (``found``): what touches what, where, along which outward normal
FD_PART, FD_OBSTACLE, FD_ARM = 0, 1, 2  # FD_ARM: 0 body, 1 arm 2 (beta1), 2 arm 4 (beta2)
FD_POINT = 3  # 3 columns [m, NED]
FD_NORMAL = 6  # 3 columns, unit, NED, pointing out of the obstacle
FD_DEPTH = 9  # [m]
FD_COLUMNS = 10
# Columns of an active contact (``contacts``), the force on the vehicle
CT_PART, CT_OBSTACLE, CT_POINT, CT_FORCE, CT_DEPTH = 0, 1, 2, 5, 8  # point, force: 3 columns each
CT_COLUMNS = 9


def table_rows(n_obstacles: int) -> int:
    """Most contacts one step can have: guards and centre (5) and links (4) on each obstacle, 8 on the
    floor."""
    return 9 * n_obstacles + 8
