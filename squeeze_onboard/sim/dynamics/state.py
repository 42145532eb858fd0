"""The integrated state the kernels advance, and the layout of their contact tables."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.vec import Vec2, Vec3, Vec4

FloatArray = NDArray[np.float64]


class Body(NamedTuple):
    """What the integrator carries from one step to the next."""

    x: Vec3  # [m, NED] CG position
    v: Vec3  # [m/s, NED] CG velocity
    q: Vec4  # body FRD -> NED, (w, x, y, z)
    L: Vec3  # [N m s, NED] angular momentum about the CG
    beta: Vec2  # [rad] fold angles beta1 (arm 2), beta2 (arm 4)
    beta_rate: Vec2  # [rad/s]
    f: Vec4  # [N] actual (lagged) thrusts of motors 1..4


# The state vector ``y`` that Simulation keeps between calls (one flat array: numba takes it by
# reference, where named tuples would cost ~10 us each to pass): slices of 3, 4 or 2 from each offset
Y_X, Y_V, Y_Q, Y_L, Y_BETA, Y_BETA_RATE, Y_F = 0, 3, 6, 10, 13, 15, 17  # as in Body
Y_TIME = 21  # [s] since the reset
Y_SPECIFIC_FORCE, Y_OMEGA_DOT, Y_BETA_ACC = 22, 25, 28  # the last step's (see step.Outputs)
Y_CRASHED, Y_ON_GROUND, Y_N_CONTACTS = 30, 31, 32  # 0.0 / 1.0; a count
Y_OMEGA = 33  # [rad/s, body] the body rate of the stored momenta
Y_SIZE = 36
# The inputs vector ``u``: commanded thrusts [N], external force [N, NED] and torque [N m, FRD], the
# test stand's held hinge point [m, NED]
U_CMD, U_FORCE, U_TORQUE, U_ORIGIN, U_SIZE = 0, 4, 7, 10, 13


@jit
def vec3(a: FloatArray, i: int) -> Vec3:
    return (a[i], a[i + 1], a[i + 2])


@jit
def load_body(y: FloatArray) -> Body:
    return Body(vec3(y, Y_X), vec3(y, Y_V), (y[Y_Q], y[Y_Q + 1], y[Y_Q + 2], y[Y_Q + 3]), vec3(y, Y_L),
                (y[Y_BETA], y[Y_BETA + 1]), (y[Y_BETA_RATE], y[Y_BETA_RATE + 1]),
                (y[Y_F], y[Y_F + 1], y[Y_F + 2], y[Y_F + 3]))


@jit
def store_body(y: FloatArray, body: Body) -> None:
    y[Y_X], y[Y_X + 1], y[Y_X + 2] = body.x
    y[Y_V], y[Y_V + 1], y[Y_V + 2] = body.v
    y[Y_Q], y[Y_Q + 1], y[Y_Q + 2], y[Y_Q + 3] = body.q
    y[Y_L], y[Y_L + 1], y[Y_L + 2] = body.L
    y[Y_BETA], y[Y_BETA + 1] = body.beta
    y[Y_BETA_RATE], y[Y_BETA_RATE + 1] = body.beta_rate
    y[Y_F], y[Y_F + 1], y[Y_F + 2], y[Y_F + 3] = body.f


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
