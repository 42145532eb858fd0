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
from squeeze_onboard.sim.dynamics.params import kernel_params, obstacle_table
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
    Body,
    table_rows,
)
from squeeze_onboard.sim.dynamics.step import Inputs, Outputs, advance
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

        m, M = vehicle.arm_mass_kg, vehicle.center_mass_kg
        self._m = m
        self._mt = vehicle.total_mass_kg
        self._C = m / self._mt
        self._l = vehicle.arm_length_m
        self._h = vehicle.arm_height_m
        self._Js = 0.4 * M * (vehicle.center_diameter_m / 2.0) ** 2
        self._beta_unfolded = vehicle.beta_unfolded_rad
        self._params = kernel_params(vehicle, physics, rigid=rigid, clamped=clamped)
        self._obstacle_table = obstacle_table(world)
        rows = table_rows(len(world.obstacles))
        self._found = np.zeros((rows, FD_COLUMNS))  # the kernel's scratch: candidate contacts
        self._contact_table = np.zeros((rows, CT_COLUMNS))  # the last step's active contacts
        self._external_force_ned_n = (0.0, 0.0, 0.0)
        self._external_torque_frd_nm = (0.0, 0.0, 0.0)
        self._cmd = [0.0, 0.0, 0.0, 0.0]
        start = world.start_ned_m
        self.reset((start[0], start[1], 0.0), world.start_yaw_rad)

    # ------------------------------------------------------------------ public API

    @property
    def time_s(self) -> float:
        return self._t

    @property
    def step_count(self) -> int:
        """Physics steps since the last reset."""
        return self._steps

    @property
    def crashed(self) -> bool:
        return self._crashed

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
        self._x = [pos[0], pos[1], z]
        self._v = list(vel)
        self._q = q
        self._beta = list(beta)
        self._beta_rate = list(beta_rate)
        self._f = list(thrust)
        self._cmd = list(thrust)
        self._t = 0.0
        self._steps = 0
        self._crashed = False
        self._on_ground = False
        self._contacts: list[_RawContact] = []
        self._specific_force_frd = (0.0, 0.0, 0.0)
        self._omega_dot = (0.0, 0.0, 0.0)
        self._beta_acc = (0.0, 0.0)
        # Angular momentum about the CG (NED) of the requested body rate and arm rates.
        R = self._rotation()
        geo = self._geometry(self._beta[0], self._beta[1])
        J, A = geo[0], geo[2]
        bd1, bd2 = self._beta_rate
        Hb = [
            J[0][0] * omega[0] + J[0][1] * omega[1] + J[0][2] * omega[2] + A[0][0] * bd1 + A[0][1] * bd2,
            J[1][0] * omega[0] + J[1][1] * omega[1] + J[1][2] * omega[2] + A[1][0] * bd1 + A[1][1] * bd2,
            J[2][0] * omega[0] + J[2][1] * omega[1] + J[2][2] * omega[2] + A[2][0] * bd1 + A[2][1] * bd2,
        ]
        self._L = [sum(R[i][j] * Hb[j] for j in range(3)) for i in range(3)]
        c = geo[3]
        self._clamp_origin = [self._x[i] - sum(R[i][j] * c[j] for j in range(3)) for i in range(3)]
        self._omega = list(omega)
        self._state: SimState | None = None
        return self.state

    def command_motors(self, thrust_n: VectorLike) -> None:
        """Set the four commanded thrusts [N] of motors 1..4 (the motors follow with their time constant).

        A value <= 0 stops that motor; a positive one is clamped to [motor_thrust_min_n, motor_thrust_max_n].
        A malformed command raises ``MotorCommandError`` and leaves the previous command in force.
        """
        self._cmd = list(self._clamp_thrust(thrust_n))

    def set_external_wrench(
        self,
        force_ned_n: VectorLike = (0.0, 0.0, 0.0),
        torque_frd_nm: VectorLike = (0.0, 0.0, 0.0),
    ) -> None:
        """Apply a constant external force (NED, at the CG) and torque (FRD) until changed (tests, gusts)."""
        force = self._finite_vector(force_ned_n, 3, "force_ned_n")
        torque = self._finite_vector(torque_frd_nm, 3, "torque_frd_nm")
        self._external_force_ned_n = (force[0], force[1], force[2])
        self._external_torque_frd_nm = (torque[0], torque[1], torque[2])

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

    def _rotation(self) -> list[list[float]]:
        w, x, y, z = self._q
        return [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]

    def _geometry(
        self, b1: float, b2: float
    ) -> tuple[list[list[float]], list[list[float]], list[list[float]], tuple[float, float, float]]:
        """(J about the CG, J^-1, A (3x2: arms' angular momentum per unit beta rate), CG in q) at (b1, b2).

        The readable twin of the inner loop's inline code; the tests check both against mass_properties.
        """
        m, mt, C, l, h = self._m, self._mt, self._C, self._l, self._h
        cb1, sb1, cb2, sb2 = math.cos(b1), math.sin(b1), math.cos(b2), math.sin(b2)
        p2 = (-l * cb1, -l * sb1, h)
        p4 = (-l * cb2, l * sb2, h)
        t2 = (l * sb1, -l * cb1, 0.0)
        t4 = (l * sb2, l * cb2, 0.0)
        c = (C * (p2[0] + p4[0]), C * (p2[1] + p4[1]), C * 2.0 * h)
        pts = ((l, 0.0, 0.0), p2, (-l, 0.0, 0.0), p4)
        J = [[self._Js if i == j else 0.0 for j in range(3)] for i in range(3)]
        for p in pts:
            pp = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
            for i in range(3):
                for j in range(3):
                    J[i][j] += m * ((pp if i == j else 0.0) - p[i] * p[j])
        cc = c[0] * c[0] + c[1] * c[1] + c[2] * c[2]
        for i in range(3):
            for j in range(3):
                J[i][j] -= mt * ((cc if i == j else 0.0) - c[i] * c[j])
        Ji = _inverse3(J)
        r2 = (p2[0] - c[0], p2[1] - c[1], p2[2] - c[2])
        r4 = (p4[0] - c[0], p4[1] - c[1], p4[2] - c[2])
        a1 = _cross(r2, t2)
        a4 = _cross(r4, t4)
        A = [[m * a1[i], m * a4[i]] for i in range(3)]
        return J, Ji, A, c

    # ------------------------------------------------------------------ the step loop

    def _advance(self, n: int) -> None:
        """``n`` steps of the compiled physics (``sim.dynamics.step``) from the stored state."""
        body = Body(_floats3(self._x), _floats3(self._v), _floats4(self._q), _floats3(self._L),
                    _floats2(self._beta), _floats2(self._beta_rate), _floats4(self._f))
        inputs = Inputs(_floats4(self._cmd), _floats3(self._external_force_ned_n),
                        _floats3(self._external_torque_frd_nm), _floats3(self._clamp_origin))
        last = Outputs(0, self._on_ground, self._crashed, _floats3(self._specific_force_frd),
                       _floats3(self._omega_dot), _floats2(self._beta_acc))
        self._t, body, out = advance(self._params, self._obstacle_table, n, self._t, body, inputs, last,
                                     self._found, self._contact_table)
        self._x, self._v, self._q, self._L = list(body.x), list(body.v), list(body.q), list(body.L)
        self._beta, self._beta_rate, self._f = list(body.beta), list(body.beta_rate), list(body.f)
        self._steps += n
        self._crashed, self._on_ground = out.crashed, out.on_ground
        self._specific_force_frd, self._omega_dot, self._beta_acc = (
            out.specific_force, out.omega_dot, out.beta_acc)
        self._contacts = [self._raw_contact(row) for row in self._contact_table[:out.n_contacts].tolist()]
        self._omega = list(self._omega_from_momentum())

    def _raw_contact(self, row: list[float]) -> _RawContact:
        ob = int(row[CT_OBSTACLE])
        return (PART_NAMES[int(row[CT_PART])], "ground" if ob == GROUND else self.world.obstacles[ob].name,
                (row[CT_POINT], row[CT_POINT + 1], row[CT_POINT + 2]),
                (row[CT_FORCE], row[CT_FORCE + 1], row[CT_FORCE + 2]), row[CT_DEPTH])

    def _omega_from_momentum(self) -> tuple[float, float, float]:
        if self.clamped:
            return (0.0, 0.0, 0.0)
        R = self._rotation()
        _, Ji, A, _ = self._geometry(self._beta[0], self._beta[1])
        bd1, bd2 = self._beta_rate
        H = [sum(R[j][i] * self._L[j] for j in range(3)) for i in range(3)]
        u = [H[i] - A[i][0] * bd1 - A[i][1] * bd2 for i in range(3)]
        w = [sum(Ji[i][j] * u[j] for j in range(3)) for i in range(3)]
        return (w[0], w[1], w[2])

    # ------------------------------------------------------------------ state output

    def _build_state(self) -> SimState:
        gyro, accel = self._arm_imus()
        return SimState(
            time_s=self._t,
            position_ned_m=_readonly(self._x),
            velocity_ned_m_s=_readonly(self._v),
            quat_wxyz=_readonly(self._q),
            omega_frd_rad_s=_readonly(self._omega),
            beta_rad=_readonly(self._beta),
            beta_rate_rad_s=_readonly(self._beta_rate),
            motor_thrust_n=_readonly(self._f),
            specific_force_frd_m_s2=_readonly(self._specific_force_frd),
            arm_gyro_rad_s=_readonly(gyro, (2, 3)),
            arm_specific_force_m_s2=_readonly(accel, (2, 3)),
            contacts=tuple(
                Contact(part=p, obstacle=o, point_ned_m=pt, force_ned_n=f, penetration_m=d)
                for p, o, pt, f, d in self._contacts
            ),
            on_ground=self._on_ground,
            crashed=self._crashed,
        )

    def _arm_imus(self) -> tuple[list[float], list[float]]:
        """True rate and specific force at each arm IMU in its arm frame (topics.ArmImuSample), flattened.

        a = f_cg + w_dot x rho + w x (w x rho) + 2 w x rho_dot + rho_ddot at the IMU point rho (body,
        from the CG). Accelerations are the last step's (computed at its start): they lag the pose by dt.
        """
        l, h, C = self._l, self._h, self._C
        wx, wy, wz = self._omega
        ax0, ay0, az0 = self._specific_force_frd
        wdx, wdy, wdz = self._omega_dot
        (b1, b2), (bd1, bd2), (bdd1, bdd2) = self._beta, self._beta_rate, self._beta_acc
        c1, s1, c2, s2 = math.cos(b1), math.sin(b1), math.cos(b2), math.sin(b2)
        # per arm: position p, tangent t = dp/dbeta, n = d2p/dbeta2 (horizontal), rate, acceleration
        arms = (
            ((-l * c1, -l * s1), (l * s1, -l * c1), (l * c1, l * s1), bd1, bdd1, b1 - math.pi / 2, 1.0),
            ((-l * c2, l * s2), (l * s2, l * c2), (l * c2, -l * s2), bd2, bdd2, math.pi / 2 - b2, -1.0),
        )
        cx = C * (arms[0][0][0] + arms[1][0][0])
        cy = C * (arms[0][0][1] + arms[1][0][1])
        cz = 2.0 * C * h
        cdx = C * (arms[0][1][0] * bd1 + arms[1][1][0] * bd2)
        cdy = C * (arms[0][1][1] * bd1 + arms[1][1][1] * bd2)
        cddx = C * sum(t[0] * bdd + n[0] * bd * bd for _, t, n, bd, bdd, _, _ in arms)
        cddy = C * sum(t[1] * bdd + n[1] * bd * bd for _, t, n, bd, bdd, _, _ in arms)
        s = self.physics.arm_imu_fraction
        gyro: list[float] = []
        accel: list[float] = []
        for p, t, n, bd, bdd, phi, sign in arms:
            rx, ry, rz = s * p[0] - cx, s * p[1] - cy, h - cz
            vx, vy = s * t[0] * bd - cdx, s * t[1] * bd - cdy  # rho_dot (z: 0)
            ddx = s * (t[0] * bdd + n[0] * bd * bd) - cddx
            ddy = s * (t[1] * bdd + n[1] * bd * bd) - cddy
            wr = wx * rx + wy * ry + wz * rz
            ww = wx * wx + wy * wy + wz * wz
            ax = ax0 + (wdy * rz - wdz * ry) + (wx * wr - rx * ww) + 2.0 * (-wz * vy) + ddx
            ay = ay0 + (wdz * rx - wdx * rz) + (wy * wr - ry * ww) + 2.0 * (wz * vx) + ddy
            az = az0 + (wdx * ry - wdy * rx) + (wz * wr - rz * ww) + 2.0 * (wx * vy - wy * vx)
            rate_z = wz + sign * bd
            cp, sp = math.cos(phi), math.sin(phi)
            # vectors into the arm frame: Rz(phi)^T v
            gyro += [cp * wx + sp * wy, -sp * wx + cp * wy, rate_z]
            accel += [cp * ax + sp * ay, -sp * ax + cp * ay, az]
        return gyro, accel


def _cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _inverse3(J: list[list[float]]) -> list[list[float]]:
    """Inverse of a symmetric positive-definite 3x3 matrix by cofactors."""
    (a, b, c), (_, d, e), (_, _, f) = J
    i11, i12, i13 = d * f - e * e, c * e - b * f, b * e - c * d
    i22, i23, i33 = a * f - c * c, b * c - a * e, a * d - b * b
    inv = 1.0 / (a * i11 + b * i12 + c * i13)
    return [
        [i11 * inv, i12 * inv, i13 * inv],
        [i12 * inv, i22 * inv, i23 * inv],
        [i13 * inv, i23 * inv, i33 * inv],
    ]


def _floats2(v: Sequence[float]) -> tuple[float, float]:
    return (float(v[0]), float(v[1]))


def _floats3(v: Sequence[float]) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def _floats4(v: Sequence[float]) -> tuple[float, float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))
