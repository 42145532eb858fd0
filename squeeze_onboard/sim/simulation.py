"""Rigid-body + folding-arm physics of SQUEEZE: the project's ground truth.

Model (docs/SIMULATOR.md has the derivation):

* Bodies: the centre body (sphere M of diameter D plus the point masses m of motors 1 and 3, which
  do not fold) and two point masses m at the tips of arms 2 and 4, hinged about the body z axis through
  the geometric centre O. The mass distribution is the paper's lumped model, so the CG and J(beta)
  are eq. (cg) and eq. (moi) (checked against ``model.mass_properties`` by the tests).
* State: CG position and velocity (NED), attitude quaternion (body FRD -> NED), the total angular
  momentum about the CG in NED, fold angles beta1 (arm 2), beta2 (arm 4) and their rates, four motor
  thrusts. Tracking the CG makes the translational equation exact (eq. dynamics, first row, with every
  external force); integrating the world angular momentum directly makes it exactly conserved when no
  external torque acts, whatever the arms do.
* Rotation: H = J(beta) Omega + A(beta) beta_dot (the arms' relative angular momentum). The shape
  equations (one per hinge, the arm's moment balance about its hinge axis) and the body's Euler equation
  form a symmetric 5x5 mass matrix [[J, A], [A^T, B]] solved by a Schur complement on scalars.
  The paper's eq. (dynamics) is the beta_dot = 0 case: J Omega_dot = tau - Omega x J Omega.
* Forces: thrust along body -z at the rotor positions (which follow the arms), yaw moment
  (-1)^i c_tau f_i (eq. torque), first-order motor lag, quadratic drag, penalty contacts with
  regularised Coulomb friction for the guards, the arm links (capsules from hinge to guard), the centre
  body and the landing feet; obstacle contacts are damped at a fixed ratio of their effective mass.
* Integration: semi-implicit Euler at a fixed step: momenta and rates first, then
  positions with the new rates; attitude by the exponential map and renormalisation, so it stays on SO(3).

Everything is deterministic scalar float arithmetic in a fixed order: the same inputs give the same
run bit for bit. The step loop is written with local scalars because it must cost < 50 us.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.errors import ConfigError, SqueezeError
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.sim.dynamics.geometry import readout_geometry, rotation
from squeeze_onboard.sim.dynamics.imu import arm_imus
from squeeze_onboard.sim.dynamics.params import kernel_params, obstacle_table, params_array
from squeeze_onboard.sim.dynamics.rigid_body import angular_momentum
from squeeze_onboard.sim.dynamics.state import (
    CT_COLUMNS,
    CT_DEPTH,
    CT_FORCE,
    CT_OBSTACLE,
    CT_PART,
    CT_POINT,
    FD_COLUMNS,
    GROUND,
    PART_NAMES,
    U_CMD,
    U_FORCE,
    U_ORIGIN,
    U_SIZE,
    U_TORQUE,
    Y_BETA,
    Y_BETA_RATE,
    Y_CRASHED,
    Y_F,
    Y_L,
    Y_N_CONTACTS,
    Y_OMEGA,
    Y_ON_GROUND,
    Y_Q,
    Y_SIZE,
    Y_SPECIFIC_FORCE,
    Y_TIME,
    Y_V,
    Y_X,
    table_rows,
)
from squeeze_onboard.sim.dynamics.step import advance
from squeeze_onboard.sim.params import PhysicsParams
from squeeze_onboard.sim.state import Contact, SimState
from squeeze_onboard.sim.world import World

FloatArray = NDArray[np.float64]
VectorLike = Sequence[float] | NDArray[Any]  # any float array or sequence; converted to floats on entry

_QUAT_NORM_MIN = 1e-9  # a quaternion shorter than this has no usable direction


# (part, obstacle, point NED, force NED on the vehicle, penetration): a Contact before it is built
_RawContact = tuple[str, str, tuple[float, float, float], tuple[float, float, float], float]


class MotorCommandError(SqueezeError, ValueError):
    """A motor command was malformed (wrong length, not finite); the simulator state is unchanged."""


def _readonly(values: VectorLike, shape: tuple[int, ...] | None = None) -> FloatArray:
    arr = np.array(values, dtype=float)
    if shape is not None:
        arr = arr.reshape(shape)
    arr.setflags(write=False)
    return arr


class Simulation:
    """Fixed-step physics of one SQUEEZE in a ``World`` (see the module docstring and docs/SIMULATOR.md).

    ``rigid=True`` locks both arms at 90 deg (a conventional rigid quadrotor of the same mass and size).
    ``clamped=True`` holds the centre body still (a test stand: the hinge point stays where ``reset``
    put it, the CG moves with the arms): only the arms move.
    ``seed`` seeds ``self.rng``; the physics itself draws no random numbers.
    """

    def __init__(
        self,
        vehicle: VehicleParams,
        physics: PhysicsParams,
        world: World,
        *,
        rigid: bool = False,
        seed: int = 0,
        clamped: bool = False,
    ) -> None:
        if physics.rotor_radius_m >= vehicle.guard_radius_m:
            raise ConfigError(
                f"physics.rotor_radius_m ({physics.rotor_radius_m} m) must be smaller than "
                f"vehicle.guard_radius_m ({vehicle.guard_radius_m} m): the guard surrounds the propeller"
            )
        self.vehicle = vehicle
        self.physics = physics
        self.world = world
        self.rigid = rigid
        self.clamped = clamped
        self.rng = np.random.default_rng(seed)
        self.dt_s = physics.dt_s

        self._mt = vehicle.total_mass_kg
        self._C = vehicle.arm_mass_kg / self._mt
        self._h = vehicle.arm_height_m
        self._beta_unfolded = vehicle.beta_unfolded_rad
        self._params = kernel_params(vehicle, physics, rigid=rigid, clamped=clamped)
        self._params_array = params_array(self._params)
        self._obstacle_table = obstacle_table(world)
        rows = table_rows(len(world.obstacles))
        self._found = np.zeros((rows, FD_COLUMNS))  # the kernel's scratch: candidate contacts
        self._contact_table = np.zeros((rows, CT_COLUMNS))  # the last step's active contacts
        self._y = np.zeros(Y_SIZE)  # the state the kernel advances (dynamics.state.Y_*)
        self._u = np.zeros(U_SIZE)  # its inputs: motor commands, external wrench, test-stand origin
        start = world.start_ned_m
        self.reset((start[0], start[1], 0.0), world.start_yaw_rad)
        # Compile the step now (or load it from numba's disk cache: dynamics/jit.py), before a flight's
        # clock starts, not in its first step: zero steps on copies leave the state as reset made it.
        advance(self._params_array, self._obstacle_table, 0, self._y.copy(), self._u.copy(), self._found,
                self._contact_table)

    # ------------------------------------------------------------------ public API

    @property
    def time_s(self) -> float:
        return float(self._y[Y_TIME])

    @property
    def step_count(self) -> int:
        """Physics steps since the last reset."""
        return self._steps

    @property
    def crashed(self) -> bool:
        return bool(self._y[Y_CRASHED])

    def rest_height_ned_m(self) -> float:
        """CG z [m, NED] at which the level, unfolded vehicle rests on its feet on the floor."""
        cz = 2.0 * self._C * self._h
        sink = self._mt * self.physics.gravity_m_s2 / (4.0 * self.physics.ground_stiffness_n_m)
        return -(self.physics.gear_depth_m - cz) + sink

    def reset(
        self,
        position_ned_m: VectorLike,
        yaw_rad: float,
        *,
        velocity_ned_m_s: VectorLike = (0.0, 0.0, 0.0),
        omega_frd_rad_s: VectorLike = (0.0, 0.0, 0.0),
        beta_rad: VectorLike | None = None,
        beta_rate_rad_s: VectorLike = (0.0, 0.0),
        motor_thrust_n: VectorLike | None = None,
        quat_wxyz: VectorLike | None = None,
    ) -> SimState:
        """Place the vehicle level, CG at ``position_ned_m``, heading ``yaw_rad``; time restarts at 0.

        A position below the floor (or on it) puts the level vehicle at rest on its feet. Arms start
        unfolded unless ``beta_rad`` is given; motors start stopped unless ``motor_thrust_n`` is given
        (the commanded thrust is set to the same values). ``quat_wxyz`` (body FRD -> NED) replaces the
        level attitude and ``yaw_rad``; the position is then taken as given. Until the first step the
        state's accelerations (specific forces) are zero and it has no contacts.
        """
        pos = self._finite_vector(position_ned_m, 3, "position_ned_m")
        vel = self._finite_vector(velocity_ned_m_s, 3, "velocity_ned_m_s")
        omega = self._finite_vector(omega_frd_rad_s, 3, "omega_frd_rad_s")
        beta = self._finite_vector(
            (self._beta_unfolded, self._beta_unfolded) if beta_rad is None or self.rigid else beta_rad,
            2, "beta_rad")
        beta_rate = self._finite_vector((0.0, 0.0) if self.rigid else beta_rate_rad_s, 2, "beta_rate_rad_s")
        if not math.isfinite(yaw_rad):
            raise ValueError(f"yaw_rad must be finite, got {yaw_rad!r}")
        thrust = (0.0, 0.0, 0.0, 0.0) if motor_thrust_n is None else self._clamp_thrust(motor_thrust_n)
        if quat_wxyz is None:
            rest_z = self.rest_height_ned_m()
            z = pos[2] if pos[2] < rest_z else rest_z
            q = [math.cos(yaw_rad / 2.0), 0.0, 0.0, math.sin(yaw_rad / 2.0)]
        else:
            z = pos[2]
            raw = self._finite_vector(quat_wxyz, 4, "quat_wxyz")
            norm = math.sqrt(sum(v * v for v in raw))
            if norm < _QUAT_NORM_MIN:
                raise ValueError(f"quat_wxyz: {raw!r} has no direction")
            q = [v / norm for v in raw]
        y = self._y
        y[:] = 0.0
        y[Y_X:Y_X + 3] = (pos[0], pos[1], z)
        y[Y_V:Y_V + 3] = vel
        y[Y_Q:Y_Q + 4] = q
        y[Y_BETA:Y_BETA + 2] = beta
        y[Y_BETA_RATE:Y_BETA_RATE + 2] = beta_rate
        y[Y_F:Y_F + 4] = thrust
        y[Y_OMEGA:Y_OMEGA + 3] = omega
        self._u[U_CMD:U_CMD + 4] = thrust
        self._steps = 0
        self._contacts: list[_RawContact] = []
        # angular momentum about the CG (NED) of the requested body rate and arm rates; the hinge point
        # the test stand holds
        R = rotation((q[0], q[1], q[2], q[3]))
        b, bd = (beta[0], beta[1]), (beta_rate[0], beta_rate[1])
        geo = readout_geometry(self._params, b, bd)
        y[Y_L:Y_L + 3] = angular_momentum(R, geo, (omega[0], omega[1], omega[2]), bd)
        c = geo.c
        self._u[U_ORIGIN:U_ORIGIN + 3] = [y[Y_X + i] - (R[i][0] * c[0] + R[i][1] * c[1] + R[i][2] * c[2])
                                          for i in range(3)]
        self._state: SimState | None = None
        return self.state

    def command_motors(self, thrust_n: VectorLike) -> None:
        """Set the four commanded thrusts [N] of motors 1..4 (the motors follow with their time constant).

        A value <= 0 stops that motor; a positive one is clamped to [motor_thrust_min_n, motor_thrust_max_n].
        A malformed command raises ``MotorCommandError`` and leaves the previous command in force.
        """
        self._u[U_CMD:U_CMD + 4] = self._clamp_thrust(thrust_n)

    def set_external_wrench(
        self,
        force_ned_n: VectorLike = (0.0, 0.0, 0.0),
        torque_frd_nm: VectorLike = (0.0, 0.0, 0.0),
    ) -> None:
        """Apply a constant external force (NED, at the CG) and torque (FRD) until changed (tests, gusts)."""
        force = self._finite_vector(force_ned_n, 3, "force_ned_n")
        torque = self._finite_vector(torque_frd_nm, 3, "torque_frd_nm")
        self._u[U_FORCE:U_FORCE + 3] = force
        self._u[U_TORQUE:U_TORQUE + 3] = torque

    def step(self, n: int = 1) -> SimState:
        """Advance ``n`` physics steps of ``dt_s`` and return the state after the last one."""
        if n < 0:
            raise ValueError(f"step count must be >= 0, got {n}")
        if n:
            self._advance(n)
            self._state = None
        return self.state

    @property
    def state(self) -> SimState:
        """Ground truth after the last step (built on demand and cached until the next step)."""
        if self._state is None:
            self._state = self._build_state()
        return self._state

    # ------------------------------------------------------------------ helpers

    @staticmethod
    def _finite_vector(values: VectorLike, n: int, name: str) -> tuple[float, ...]:
        try:
            out = tuple(float(v) for v in values)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{name}: expected {n} numbers, got {values!r}") from exc
        if len(out) != n:
            raise ValueError(f"{name}: expected {n} values, got {len(out)}")
        if not all(math.isfinite(v) for v in out):
            raise ValueError(f"{name}: values must be finite, got {out!r}")
        return out

    def _clamp_thrust(self, thrust_n: VectorLike) -> tuple[float, float, float, float]:
        try:
            values = self._finite_vector(thrust_n, 4, "motor thrust command")
        except ValueError as exc:
            raise MotorCommandError(str(exc)) from exc
        lo, hi = self.vehicle.motor_thrust_min_n, self.vehicle.motor_thrust_max_n
        out = tuple(0.0 if f <= 0.0 else min(max(f, lo), hi) for f in values)
        return (out[0], out[1], out[2], out[3])

    # ------------------------------------------------------------------ the step loop

    def _advance(self, n: int) -> None:
        """``n`` steps of the compiled physics (``sim.dynamics.step``) from the stored state."""
        advance(self._params_array, self._obstacle_table, n, self._y, self._u, self._found,
                self._contact_table)
        self._steps += n
        count = int(self._y[Y_N_CONTACTS])
        self._contacts = [self._raw_contact(row) for row in self._contact_table[:count].tolist()]

    def _raw_contact(self, row: list[float]) -> _RawContact:
        ob = int(row[CT_OBSTACLE])
        return (PART_NAMES[int(row[CT_PART])], "ground" if ob == GROUND else self.world.obstacles[ob].name,
                (row[CT_POINT], row[CT_POINT + 1], row[CT_POINT + 2]),
                (row[CT_FORCE], row[CT_FORCE + 1], row[CT_FORCE + 2]), row[CT_DEPTH])

    # ------------------------------------------------------------------ state output

    def _build_state(self) -> SimState:
        y = self._y
        imus = np.empty((2, 6))
        arm_imus(self._params_array, self.physics.arm_imu_fraction, y, imus)
        return SimState(
            time_s=float(y[Y_TIME]),
            position_ned_m=_readonly(y[Y_X:Y_X + 3]),
            velocity_ned_m_s=_readonly(y[Y_V:Y_V + 3]),
            quat_wxyz=_readonly(y[Y_Q:Y_Q + 4]),
            omega_frd_rad_s=_readonly(y[Y_OMEGA:Y_OMEGA + 3]),
            beta_rad=_readonly(y[Y_BETA:Y_BETA + 2]),
            beta_rate_rad_s=_readonly(y[Y_BETA_RATE:Y_BETA_RATE + 2]),
            motor_thrust_n=_readonly(y[Y_F:Y_F + 4]),
            specific_force_frd_m_s2=_readonly(y[Y_SPECIFIC_FORCE:Y_SPECIFIC_FORCE + 3]),
            arm_gyro_rad_s=_readonly(imus[:, 0:3]),
            arm_specific_force_m_s2=_readonly(imus[:, 3:6]),
            contacts=tuple(
                Contact(part=p, obstacle=o, point_ned_m=pt, force_ned_n=f, penetration_m=d)
                for p, o, pt, f, d in self._contacts
            ),
            on_ground=bool(y[Y_ON_GROUND]),
            crashed=bool(y[Y_CRASHED]),
        )
