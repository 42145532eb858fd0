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
from squeeze_onboard.model.geometry import ROTOR_YAW_SIGNS
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.sim.params import PhysicsParams
from squeeze_onboard.sim.state import Contact, SimState
from squeeze_onboard.sim.world import World

FloatArray = NDArray[np.float64]
VectorLike = Sequence[float] | NDArray[Any]  # any float array or sequence; converted to floats on entry

# Squared-sine floor when projecting a direction into a guard's plane: avoids 0/0 when the guard's
# plane is perpendicular to the direction (a 90-deg tilt), where the ring touches edge-on.
_EDGE_ON_FLOOR = 1e-9
_QUAT_NORM_MIN = 1e-9  # a quaternion shorter than this has no usable direction
GUARD_NAMES = ("guard1", "guard2", "guard3", "guard4")
GEAR_NAMES = ("gear1", "gear2", "gear3", "gear4")
ARM_NAMES = ("arm1", "arm2", "arm3", "arm4")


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
        self._beta_folded = vehicle.beta_folded_rad
        tau = vehicle.motor_time_constant_s
        self._motor_alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.dt_s / tau)
        self._yaw_coeff = tuple(float(s) * vehicle.yaw_moment_coeff_m for s in ROTOR_YAW_SIGNS)
        # Obstacles as flat tuples for the inner loop: (name, is_cylinder, n_min, n_max, e_min, e_max,
        # centre_n, centre_e, radius, z_top, z_bottom).
        self._obstacles = tuple(
            (
                o.name,
                o.shape == "cylinder",
                o.center_ne_m[0] - o.half_size_ne_m[0],
                o.center_ne_m[0] + o.half_size_ne_m[0],
                o.center_ne_m[1] - o.half_size_ne_m[1],
                o.center_ne_m[1] + o.half_size_ne_m[1],
                o.center_ne_m[0],
                o.center_ne_m[1],
                o.radius_m,
                o.z_top_ned_m,
                o.z_bottom_ned_m,
            )
            for o in world.obstacles
        )
        a, d = physics.gear_half_span_m, physics.gear_depth_m
        self._gear_q = ((a, a, d), (a, -a, d), (-a, -a, d), (-a, a, d))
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
        ph, vp = self.physics, self.vehicle
        dt = self.dt_s
        m, mt, C, l, h, Js = self._m, self._mt, self._C, self._l, self._h, self._Js
        g = ph.gravity_m_s2
        rigid, clamped = self.rigid, self.clamped
        stops = ph.hinge_stops and not rigid
        k_spring, rest = vp.spring_stiffness_nm_rad, vp.spring_rest_rad
        c_hinge = ph.hinge_damping_nm_s_rad
        k_stop, c_stop = ph.stop_stiffness_nm_rad, ph.stop_damping_nm_s_rad
        b_unf, b_fold = self._beta_unfolded, self._beta_folded
        alpha = self._motor_alpha
        ky1, ky2, ky3, ky4 = self._yaw_coeff
        torque_on_arm = ph.rotor_torque_on_arm
        r_g = vp.guard_radius_m
        r_c = vp.center_diameter_m / 2.0
        r_p = ph.rotor_radius_m
        loss_frac = ph.wall_thrust_loss
        half_band = 0.5 * ph.guard_band_height_m
        margin = max(r_g + half_band, 2.0 * r_p) if loss_frac > 0.0 else r_g + half_band
        k_c, c_c, mu_c = ph.contact_stiffness_n_m, ph.contact_damping_n_s_m, ph.contact_friction
        # c = 2 zeta sqrt(k m_eff) = zeta_sqrt_k / sqrt(1 / m_eff): zeta sets restitution, whatever is hit
        zeta_sqrt_k = 2.0 * ph.contact_damping_ratio * math.sqrt(k_c)
        r_link = ph.arm_link_radius_m
        link_len = max(l - r_g, 0.0)  # the link ends where the guard ring begins
        inv_mt = 1.0 / mt
        v_eps2 = ph.friction_velocity_m_s**2
        k_gr, c_gr, mu_gr = ph.ground_stiffness_n_m, ph.ground_damping_n_s_m, ph.ground_friction
        crash_speed = ph.crash_impact_speed_m_s
        cos_crash_tilt = math.cos(ph.crash_tilt_rad)
        k_drag, k_wdrag = ph.drag_coeff_n_s2_m2, ph.angular_drag_nm_s_rad
        gear = self._gear_q
        obstacles = self._obstacles
        efx, efy, efz = self._external_force_ned_n
        etx, ety, etz = self._external_torque_frd_nm
        cmd1, cmd2, cmd3, cmd4 = self._cmd
        B11 = m * (1.0 - C) * l * l
        inv_B11 = 1.0 / B11
        inv_arm_inertia = 1.0 / (m * l * l)
        sqrt, cos, sin = math.sqrt, math.cos, math.sin

        px, py, pz = self._x
        ox, oy, oz = self._clamp_origin
        vx, vy, vz = self._v
        qw, qx, qy, qz = self._q
        Lx, Ly, Lz = self._L
        b1, b2 = self._beta
        bd1, bd2 = self._beta_rate
        f1, f2, f3, f4 = self._f
        t = self._t
        crashed = self._crashed
        contacts: list[_RawContact] = []
        on_ground = False
        was_on_ground = self._on_ground
        sfx = sfy = sfz = 0.0
        wdx = wdy = wdz = 0.0
        bdd1 = bdd2 = 0.0

        for _ in range(n):
            # --- motors: exact discretisation of the first-order lag
            f1 += (cmd1 - f1) * alpha
            f2 += (cmd2 - f2) * alpha
            f3 += (cmd3 - f3) * alpha
            f4 += (cmd4 - f4) * alpha

            # --- rotation matrix (body -> NED)
            R00 = 1.0 - 2.0 * (qy * qy + qz * qz)
            R01 = 2.0 * (qx * qy - qw * qz)
            R02 = 2.0 * (qx * qz + qw * qy)
            R10 = 2.0 * (qx * qy + qw * qz)
            R11 = 1.0 - 2.0 * (qx * qx + qz * qz)
            R12 = 2.0 * (qy * qz - qw * qx)
            R20 = 2.0 * (qx * qz - qw * qy)
            R21 = 2.0 * (qy * qz + qw * qx)
            R22 = 1.0 - 2.0 * (qx * qx + qy * qy)

            # --- geometry: eq. (cg), eq. (moi) (about O, then shifted to the CG), arm tangents
            cb1, sb1, cb2, sb2 = cos(b1), sin(b1), cos(b2), sin(b2)
            p2x, p2y = -l * cb1, -l * sb1
            p4x, p4y = -l * cb2, l * sb2
            t2x, t2y = -p2y, p2x  # d p2 / d beta1 = e_z x p2
            t4x, t4y = p4y, -p4x  # d p4 / d beta2 = -e_z x p4
            cx = C * (p2x + p4x)
            cy = C * (p2y + p4y)
            cz = 2.0 * C * h
            cdx = C * (t2x * bd1 + t4x * bd2)
            cdy = C * (t2y * bd1 + t4y * bd2)
            hh = h * h
            Jxx = Js + m * (p2y * p2y + p4y * p4y + 2.0 * hh)
            Jyy = Js + m * (2.0 * l * l + p2x * p2x + p4x * p4x + 2.0 * hh)
            Jzz = Js + 4.0 * m * l * l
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
            i11 = Jyy * Jzz - Jyz * Jyz
            i12 = Jxz * Jyz - Jxy * Jzz
            i13 = Jxy * Jyz - Jxz * Jyy
            i22 = Jxx * Jzz - Jxz * Jxz
            i23 = Jxy * Jxz - Jxx * Jyz
            i33 = Jxx * Jyy - Jxy * Jxy
            inv_det = 1.0 / (Jxx * i11 + Jxy * i12 + Jxz * i13)
            i11 *= inv_det
            i12 *= inv_det
            i13 *= inv_det
            i22 *= inv_det
            i23 *= inv_det
            i33 *= inv_det
            if clamped:
                # test stand: the hinge point O is held, so the CG moves with the arms
                px = ox + R00 * cx + R01 * cy + R02 * cz
                py = oy + R10 * cx + R11 * cy + R12 * cz
                pz = oz + R20 * cx + R21 * cy + R22 * cz
                vx = R00 * cdx + R01 * cdy
                vy = R10 * cdx + R11 * cdy
                vz = R20 * cdx + R21 * cdy
            # rotor positions relative to the CG (FRD)
            r1x, r1y, r1z = l - cx, -cy, -cz
            r3x, r3y, r3z = -l - cx, -cy, -cz
            r2x, r2y, r2z = p2x - cx, p2y - cy, h - cz
            r4x, r4y, r4z = p4x - cx, p4y - cy, h - cz
            # A = m [rho2 x t2, rho4 x t4]: the arms' angular momentum about the CG per unit beta rate
            a1x, a1y, a1z = -m * r2z * t2y, m * r2z * t2x, m * (r2x * t2y - r2y * t2x)
            a4x, a4y, a4z = -m * r4z * t4y, m * r4z * t4x, m * (r4x * t4y - r4y * t4x)

            # --- body rate from the angular momentum: J Omega = R^T L - A beta_dot
            if clamped:
                wx = wy = wz = 0.0
                Hx = Hy = Hz = 0.0
            else:
                Hx = R00 * Lx + R10 * Ly + R20 * Lz
                Hy = R01 * Lx + R11 * Ly + R21 * Lz
                Hz = R02 * Lx + R12 * Ly + R22 * Lz
                ux = Hx - a1x * bd1 - a4x * bd2
                uy = Hy - a1y * bd1 - a4y * bd2
                uz = Hz - a1z * bd1 - a4z * bd2
                wx = i11 * ux + i12 * uy + i13 * uz
                wy = i12 * ux + i22 * uy + i23 * uz
                wz = i13 * ux + i23 * uy + i33 * uz

            # --- forces (body FRD, without gravity) and torques about the CG
            Fbx = Fby = Fbz = 0.0
            Twx = Twy = Twz = 0.0  # contact forces in NED, rotated to the body once
            tx, ty, tz = etx, ety, etz
            Q1 = Q2 = 0.0
            loss1 = loss2 = loss3 = loss4 = 0.0
            if contacts:
                contacts = []
            on_ground = False

            # --- contact detection: candidates (part, obstacle, arm, point NED, outward normal NED, depth,
            # on the floor). Guards and centre body against obstacles, with the rotors' near-wall loss.
            found: list[tuple[str, str, int, float, float, float, float, float, float, float, bool]] = []
            for k in range(5):
                if k == 0:
                    rbx, rby, rbz, arm, rad, part = r1x, r1y, r1z, 0, r_g, "guard1"
                elif k == 1:
                    rbx, rby, rbz, arm, rad, part = r2x, r2y, r2z, 1, r_g, "guard2"
                elif k == 2:
                    rbx, rby, rbz, arm, rad, part = r3x, r3y, r3z, 0, r_g, "guard3"
                elif k == 3:
                    rbx, rby, rbz, arm, rad, part = r4x, r4y, r4z, 2, r_g, "guard4"
                else:
                    rbx, rby, rbz, arm, rad, part = -cx, -cy, -cz, 0, r_c, "center"
                Gx = px + R00 * rbx + R01 * rby + R02 * rbz
                Gy = py + R10 * rbx + R11 * rby + R12 * rbz
                Gz = pz + R20 * rbx + R21 * rby + R22 * rbz
                for ob in obstacles:
                    if Gz < ob[9] - rad or Gz > ob[10] + rad:
                        continue
                    if Gx < ob[2] - margin or Gx > ob[3] + margin:
                        continue
                    if Gy < ob[4] - margin or Gy > ob[5] + margin:
                        continue
                    if ob[1]:
                        dn, de = Gx - ob[6], Gy - ob[7]
                        dist = sqrt(dn * dn + de * de)
                        if dist <= 0.0:
                            un, ue = 1.0, 0.0
                        else:
                            un, ue = dn / dist, de / dist
                        dist -= ob[8]
                    else:
                        qn = ob[2] if Gx < ob[2] else (ob[3] if Gx > ob[3] else Gx)
                        qe = ob[4] if Gy < ob[4] else (ob[5] if Gy > ob[5] else Gy)
                        dn, de = Gx - qn, Gy - qe
                        dist = sqrt(dn * dn + de * de)
                        if dist > 0.0:
                            un, ue = dn / dist, de / dist
                        else:
                            # centre inside the box: push out through the nearest face
                            faces = (Gx - ob[2], ob[3] - Gx, Gy - ob[4], ob[5] - Gy)
                            j = faces.index(min(faces))
                            un, ue = ((-1.0, 0.0), (1.0, 0.0), (0.0, -1.0), (0.0, 1.0))[j]
                            dist = -faces[j]
                    if dist < 0.0:
                        crashed = True  # the part's centre went through the surface: tunnelled
                    if loss_frac > 0.0 and k < 4:
                        lossk = loss_frac * min(max(1.0 - (dist - r_p) / r_p, 0.0), 1.0)
                        if k == 0:
                            loss1 = max(loss1, lossk)
                        elif k == 1:
                            loss2 = max(loss2, lossk)
                        elif k == 2:
                            loss3 = max(loss3, lossk)
                        else:
                            loss4 = max(loss4, lossk)
                    if k < 4:
                        # the ring lies in the body xy plane: its horizontal reach along u is
                        # r sqrt(1 - (u.b3)^2), plus half the band's height times |u.b3| (the rim the
                        # tilt brings nearer touches, not the circle)
                        kd = un * R02 + ue * R12
                        s = sqrt(max(1.0 - kd * kd, _EDGE_ON_FLOOR))
                        pen = rad * s + half_band * abs(kd) - dist
                        if pen <= 0.0:
                            continue
                        # the penetration falls off linearly across the band (by |kd| per metre of
                        # height): the force acts at the centroid of that pressure, which moves from the
                        # mid-plane (level: no roll moment from a level squeeze) towards the near rim
                        hb = _band_centroid_m(half_band, abs(kd), pen)
                        if kd < 0.0:
                            hb = -hb
                        Px = Gx - rad * (un - kd * R02) / s - hb * R02
                        Py = Gy - rad * (ue - kd * R12) / s - hb * R12
                        Pz = Gz + rad * kd * R22 / s - hb * R22
                    else:
                        pen = rad - dist
                        if pen <= 0.0:
                            continue
                        Px, Py, Pz = Gx - rad * un, Gy - rad * ue, Gz
                    if ob[9] <= Pz <= ob[10]:
                        found.append((part, ob[0], arm, Px, Py, Pz, un, ue, 0.0, pen, False))

            # arm links: capsules of radius r_link from the hinge axis to the guard's inner edge, in each
            # rotor's plane. A wall end or beam between a guard and the centre body slides along the
            # link (the closest point of segment and prism, so the normal is continuous round corners).
            if r_link > 0.0 and obstacles:
                for k in range(4):
                    if k == 0:
                        dbx, dby, zk, arm = 1.0, 0.0, 0.0, 0
                    elif k == 1:
                        dbx, dby, zk, arm = -cb1, -sb1, h, 1
                    elif k == 2:
                        dbx, dby, zk, arm = -1.0, 0.0, 0.0, 0
                    else:
                        dbx, dby, zk, arm = -cb2, sb2, h, 2
                    rbx, rby, rbz = -cx, -cy, zk - cz  # the hinge axis at this arm's height, from the CG
                    Ax = px + R00 * rbx + R01 * rby + R02 * rbz
                    Ay = py + R10 * rbx + R11 * rby + R12 * rbz
                    Az = pz + R20 * rbx + R21 * rby + R22 * rbz
                    sx = (R00 * dbx + R01 * dby) * link_len
                    sy = (R10 * dbx + R11 * dby) * link_len
                    sz = (R20 * dbx + R21 * dby) * link_len
                    Bx, By, Bz = Ax + sx, Ay + sy, Az + sz
                    lo_x, hi_x = (Ax, Bx) if Ax < Bx else (Bx, Ax)
                    lo_y, hi_y = (Ay, By) if Ay < By else (By, Ay)
                    lo_z, hi_z = (Az, Bz) if Az < Bz else (Bz, Az)
                    ss = sx * sx + sy * sy
                    for ob in obstacles:
                        if hi_z < ob[9] - r_link or lo_z > ob[10] + r_link:
                            continue
                        if hi_x < ob[2] - r_link or lo_x > ob[3] + r_link:
                            continue
                        if hi_y < ob[4] - r_link or lo_y > ob[5] + r_link:
                            continue
                        if ob[1]:
                            ts = ((ob[6] - Ax) * sx + (ob[7] - Ay) * sy) / ss if ss > 0.0 else 0.0
                            ts = 0.0 if ts < 0.0 else (1.0 if ts > 1.0 else ts)
                            Sx, Sy = Ax + ts * sx, Ay + ts * sy
                            dn, de = Sx - ob[6], Sy - ob[7]
                            dist = sqrt(dn * dn + de * de)
                            if dist <= ob[8]:
                                crashed = True  # the link's axis went into the post: tunnelled
                                continue
                            un, ue = dn / dist, de / dist
                            dist -= ob[8]
                        else:
                            # the closest pair is an endpoint with the box or a box corner with the segment
                            best = math.inf
                            Sx = Sy = un = ue = ts = 0.0
                            for c in range(6):
                                if c < 2:
                                    tc = float(c)
                                    Ex, Ey = Ax + tc * sx, Ay + tc * sy
                                    Qx = ob[2] if Ex < ob[2] else (ob[3] if Ex > ob[3] else Ex)
                                    Qy = ob[4] if Ey < ob[4] else (ob[5] if Ey > ob[5] else Ey)
                                else:
                                    Qx = ob[2] if c in (2, 3) else ob[3]
                                    Qy = ob[4] if c in (2, 4) else ob[5]
                                    tc = ((Qx - Ax) * sx + (Qy - Ay) * sy) / ss if ss > 0.0 else 0.0
                                    tc = 0.0 if tc < 0.0 else (1.0 if tc > 1.0 else tc)
                                    Ex, Ey = Ax + tc * sx, Ay + tc * sy
                                dn, de = Ex - Qx, Ey - Qy
                                dd = dn * dn + de * de
                                if dd < best:
                                    best, Sx, Sy, un, ue, ts = dd, Ex, Ey, dn, de, tc
                            dist = sqrt(best)
                            if dist <= 0.0 or _segment_crosses_box(Ax, Ay, sx, sy, *ob[2:6]):
                                crashed = True  # the link's axis went into the obstacle: tunnelled
                                continue
                            un, ue = un / dist, ue / dist
                        pen = r_link - dist
                        if pen <= 0.0:
                            continue
                        Pz = Az + ts * sz
                        if ob[9] <= Pz <= ob[10]:
                            found.append((ARM_NAMES[k], ob[0], arm, Sx - r_link * un, Sy - r_link * ue, Pz,
                                          un, ue, 0.0, pen, False))

            # landing feet and guard rims against the floor (z_ned = 0); its normal is up, -z
            if not clamped:
                for k in range(4):
                    gq = gear[k]
                    rbx, rby, rbz = gq[0] - cx, gq[1] - cy, gq[2] - cz
                    Gz = pz + R20 * rbx + R21 * rby + R22 * rbz
                    if Gz > 0.0:
                        on_ground = True
                        Px = px + R00 * rbx + R01 * rby + R02 * rbz
                        Py = py + R10 * rbx + R11 * rby + R12 * rbz
                        found.append((GEAR_NAMES[k], "ground", 0, Px, Py, Gz, 0.0, 0.0, -1.0, Gz, True))
                s = sqrt(max(1.0 - R22 * R22, _EDGE_ON_FLOOR))
                hb = half_band if R22 >= 0.0 else -half_band  # towards the band's lower edge
                for k in range(4):
                    if k == 0:
                        rbx, rby, rbz, arm = r1x, r1y, r1z, 0
                    elif k == 1:
                        rbx, rby, rbz, arm = r2x, r2y, r2z, 1
                    elif k == 2:
                        rbx, rby, rbz, arm = r3x, r3y, r3z, 0
                    else:
                        rbx, rby, rbz, arm = r4x, r4y, r4z, 2
                    Gz = pz + R20 * rbx + R21 * rby + R22 * rbz
                    # the ring's lowest point: its in-plane direction closest to down, on the band's
                    # lower edge
                    pen = Gz + r_g * s + hb * R22
                    if pen <= 0.0:
                        continue
                    Px = px + R00 * rbx + R01 * rby + R02 * rbz - r_g * R22 * R02 / s + hb * R02
                    Py = py + R10 * rbx + R11 * rby + R12 * rbz - r_g * R22 * R12 / s + hb * R12
                    found.append((GUARD_NAMES[k], "ground", arm, Px, Py, pen, 0.0, 0.0, -1.0, pen, True))
                    on_ground = True
                if on_ground and cos_crash_tilt > R22:
                    crashed = True  # tipped over

            # --- contact forces: penalty normal force (never pulling), regularised Coulomb friction
            for part, obstacle, arm, Px, Py, Pz, un, ue, uz, pen, floor in found:
                # the contact point relative to the CG (body), relative to the hinge axis, its velocity
                dPx, dPy, dPz = Px - px, Py - py, Pz - pz
                rPx = R00 * dPx + R10 * dPy + R20 * dPz
                rPy = R01 * dPx + R11 * dPy + R21 * dPz
                rPz = R02 * dPx + R12 * dPy + R22 * dPz
                qPx, qPy = rPx + cx, rPy + cy
                if arm == 1:
                    rdx, rdy = -bd1 * qPy - cdx, bd1 * qPx - cdy
                elif arm == 2:
                    rdx, rdy = bd2 * qPy - cdx, -bd2 * qPx - cdy
                else:
                    rdx, rdy = -cdx, -cdy
                ubx = wy * rPz - wz * rPy + rdx
                uby = wz * rPx - wx * rPz + rdy
                ubz = wx * rPy - wy * rPx
                vPx = vx + R00 * ubx + R01 * uby + R02 * ubz
                vPy = vy + R10 * ubx + R11 * uby + R12 * ubz
                vPz = vz + R20 * ubx + R21 * uby + R22 * ubz
                vn = vPx * un + vPy * ue + vPz * uz
                if floor:
                    if -vn > crash_speed and not was_on_ground:
                        crashed = True  # hit the floor too fast
                    fn = k_gr * pen - c_gr * vn
                    mu = mu_gr
                else:
                    # effective mass of the vehicle at the contact point along the normal: the rigid body's
                    # 1/m_t + (r x n)^T J^-1 (r x n), plus the folding arm's (t . n)^2 / B
                    nbx = R00 * un + R10 * ue + R20 * uz
                    nby = R01 * un + R11 * ue + R21 * uz
                    nbz = R02 * un + R12 * ue + R22 * uz
                    if clamped:
                        inv_m = 0.0
                    else:
                        cnx = rPy * nbz - rPz * nby
                        cny = rPz * nbx - rPx * nbz
                        cnz = rPx * nby - rPy * nbx
                        inv_m = inv_mt + (cnx * (i11 * cnx + i12 * cny + i13 * cnz)
                                          + cny * (i12 * cnx + i22 * cny + i23 * cnz)
                                          + cnz * (i13 * cnx + i23 * cny + i33 * cnz))
                    if arm and not rigid:
                        tn = nby * qPx - nbx * qPy
                        inv_m += tn * tn * (inv_arm_inertia if clamped else inv_B11)
                    if inv_m <= 0.0:
                        inv_m = inv_mt
                    fn = k_c * pen - (c_c + zeta_sqrt_k / sqrt(inv_m)) * vn
                    mu = mu_c
                if fn <= 0.0:
                    continue
                vtx, vty, vtz = vPx - vn * un, vPy - vn * ue, vPz - vn * uz
                fr = -mu * fn / sqrt(vtx * vtx + vty * vty + vtz * vtz + v_eps2)
                Fwx, Fwy, Fwz = fn * un + fr * vtx, fn * ue + fr * vty, fn * uz + fr * vtz
                Fx = R00 * Fwx + R10 * Fwy + R20 * Fwz
                Fy = R01 * Fwx + R11 * Fwy + R21 * Fwz
                Fz = R02 * Fwx + R12 * Fwy + R22 * Fwz
                Twx += Fwx
                Twy += Fwy
                Twz += Fwz
                tx += rPy * Fz - rPz * Fy
                ty += rPz * Fx - rPx * Fz
                tz += rPx * Fy - rPy * Fx
                # its moment about the hinge axis folds the arm (generalised force on beta)
                if arm == 1:
                    Q1 += qPx * Fy - qPy * Fx
                elif arm == 2:
                    Q2 -= qPx * Fy - qPy * Fx
                contacts.append((part, obstacle, (Px, Py, Pz), (Fwx, Fwy, Fwz), pen))
            was_on_ground = on_ground

            # thrust along body -z at each rotor, with the near-wall loss; yaw moment (-1)^i c_tau f_i
            e1, e2, e3, e4 = f1 * (1.0 - loss1), f2 * (1.0 - loss2), f3 * (1.0 - loss3), f4 * (1.0 - loss4)
            Fbz -= e1 + e2 + e3 + e4
            tx -= r1y * e1 + r2y * e2 + r3y * e3 + r4y * e4
            ty += r1x * e1 + r2x * e2 + r3x * e3 + r4x * e4
            tz += ky1 * e1 + ky2 * e2 + ky3 * e3 + ky4 * e4
            if torque_on_arm:
                Q1 += ky2 * e2
                Q2 -= ky4 * e4
            # external force and air drag (NED) join the contact forces; one rotation into the body
            speed = sqrt(vx * vx + vy * vy + vz * vz)
            Twx += efx - k_drag * speed * vx
            Twy += efy - k_drag * speed * vy
            Twz += efz - k_drag * speed * vz
            Fbx += R00 * Twx + R10 * Twy + R20 * Twz
            Fby += R01 * Twx + R11 * Twy + R21 * Twz
            Fbz += R02 * Twx + R12 * Twy + R22 * Twz
            tx -= k_wdrag * wx
            ty -= k_wdrag * wy
            tz -= k_wdrag * wz

            # --- hinges: spring to the rest angle, viscous friction, one-sided hard stops
            if not rigid:
                Q1 += -k_spring * (b1 - rest) - c_hinge * bd1
                Q2 += -k_spring * (b2 - rest) - c_hinge * bd2
                if stops:
                    if b1 > b_unf:
                        Q1 += min(-k_stop * (b1 - b_unf) - c_stop * bd1, 0.0)
                    elif b1 < b_fold:
                        Q1 += max(k_stop * (b_fold - b1) - c_stop * bd1, 0.0)
                    if b2 > b_unf:
                        Q2 += min(-k_stop * (b2 - b_unf) - c_stop * bd2, 0.0)
                    elif b2 < b_fold:
                        Q2 += max(k_stop * (b_fold - b2) - c_stop * bd2, 0.0)

            # specific force at the CG (body): what an accelerometer there reads
            sfx, sfy, sfz = Fbx / mt, Fby / mt, Fbz / mt

            if clamped:
                # test stand: the base is held, each arm is a pendulum of inertia m l^2 about its hinge
                gbx, gby = R20 * g, R21 * g
                bdd1 = (Q1 + m * (gbx * t2x + gby * t2y)) * inv_arm_inertia
                bdd2 = (Q2 + m * (gbx * t4x + gby * t4y)) * inv_arm_inertia
                wdx = wdy = wdz = 0.0
            else:
                # Euler's equation about the CG with the arms' reaction:
                # J w_dot + A beta_ddot = tau - w x H - J_dot w - sum m rho_k x (d2p_k/dbeta2) beta_dot^2
                n2x, n2y = -p2x, -p2y  # d2 p2 / d beta1^2
                n4x, n4y = -p4x, -p4y
                bd1s, bd2s = bd1 * bd1, bd2 * bd2
                # J_dot w = 2 tr(S) w - S w - S^T w with S = m (p2 t2^T bd1 + p4 t4^T bd2) - m_t c c_dot^T
                cdw = cdx * wx + cdy * wy
                cw = cx * wx + cy * wy + cz * wz
                t2w, t4w = t2x * wx + t2y * wy, t4x * wx + t4y * wy
                p2w = p2x * wx + p2y * wy + h * wz
                p4w = p4x * wx + p4y * wy + h * wz
                trS = -mt * (cx * cdx + cy * cdy)
                Swx = m * (p2x * t2w * bd1 + p4x * t4w * bd2) - mt * cx * cdw
                Swy = m * (p2y * t2w * bd1 + p4y * t4w * bd2) - mt * cy * cdw
                Swz = m * (h * t2w * bd1 + h * t4w * bd2) - mt * cz * cdw
                STwx = m * (t2x * p2w * bd1 + t4x * p4w * bd2) - mt * cdx * cw
                STwy = m * (t2y * p2w * bd1 + t4y * p4w * bd2) - mt * cdy * cw
                jdx = 2.0 * trS * wx - Swx - STwx
                jdy = 2.0 * trS * wy - Swy - STwy
                jdz = 2.0 * trS * wz - Swz
                rox = tx - (wy * Hz - wz * Hy) - jdx + m * (r2z * n2y * bd1s + r4z * n4y * bd2s)
                roy = ty - (wz * Hx - wx * Hz) - jdy - m * (r2z * n2x * bd1s + r4z * n4x * bd2s)
                roz = (tz - (wx * Hy - wy * Hx) - jdz
                       - m * ((r2x * n2y - r2y * n2x) * bd1s + (r4x * n4y - r4y * n4x) * bd2s))
                # J^-1 times the right-hand side: the body's angular acceleration were the arms locked
                wrx = i11 * rox + i12 * roy + i13 * roz
                wry = i12 * rox + i22 * roy + i23 * roz
                wrz = i13 * rox + i23 * roy + i33 * roz
                if rigid:
                    bdd1 = bdd2 = 0.0
                    wdx, wdy, wdz = wrx, wry, wrz
                else:
                    # hinge equations m t_k . a_k = Q_k, with a_k the arm mass's acceleration (body):
                    # a_k = a_cg + w_dot x rho_k + w x (w x rho_k) + 2 w x rho_k_dot + rho_k_ddot
                    ww = wx * wx + wy * wy + wz * wz
                    rd2x, rd2y = t2x * bd1 - cdx, t2y * bd1 - cdy
                    rd4x, rd4y = t4x * bd2 - cdx, t4y * bd2 - cdy
                    wr2 = wx * r2x + wy * r2y + wz * r2z
                    wr4 = wx * r4x + wy * r4y + wz * r4z
                    ak2x = (sfx + wx * wr2 - r2x * ww - 2.0 * wz * rd2y
                           + (1.0 - C) * n2x * bd1s - C * n4x * bd2s)
                    ak2y = (sfy + wy * wr2 - r2y * ww + 2.0 * wz * rd2x
                           + (1.0 - C) * n2y * bd1s - C * n4y * bd2s)
                    ak4x = (sfx + wx * wr4 - r4x * ww - 2.0 * wz * rd4y
                           + (1.0 - C) * n4x * bd2s - C * n2x * bd1s)
                    ak4y = (sfy + wy * wr4 - r4y * ww + 2.0 * wz * rd4x
                           + (1.0 - C) * n4y * bd2s - C * n2y * bd1s)
                    rb1 = Q1 - m * (t2x * ak2x + t2y * ak2y)
                    rb2 = Q2 - m * (t4x * ak4x + t4y * ak4y)
                    # Schur complement of J in [[J, A], [A^T, B]]
                    u1x = i11 * a1x + i12 * a1y + i13 * a1z
                    u1y = i12 * a1x + i22 * a1y + i23 * a1z
                    u1z = i13 * a1x + i23 * a1y + i33 * a1z
                    u4x = i11 * a4x + i12 * a4y + i13 * a4z
                    u4y = i12 * a4x + i22 * a4y + i23 * a4z
                    u4z = i13 * a4x + i23 * a4y + i33 * a4z
                    B12 = -m * C * (t2x * t4x + t2y * t4y)
                    K11 = B11 - (a1x * u1x + a1y * u1y + a1z * u1z)
                    K12 = B12 - (a1x * u4x + a1y * u4y + a1z * u4z)
                    K22 = B11 - (a4x * u4x + a4y * u4y + a4z * u4z)
                    g1 = rb1 - (u1x * rox + u1y * roy + u1z * roz)
                    g2 = rb2 - (u4x * rox + u4y * roy + u4z * roz)
                    inv_k = 1.0 / (K11 * K22 - K12 * K12)
                    bdd1 = (K22 * g1 - K12 * g2) * inv_k
                    bdd2 = (K11 * g2 - K12 * g1) * inv_k
                    wdx = wrx - u1x * bdd1 - u4x * bdd2
                    wdy = wry - u1y * bdd1 - u4y * bdd2
                    wdz = wrz - u1z * bdd1 - u4z * bdd2

            # --- semi-implicit Euler: momenta and rates first ...
            t += dt
            if not clamped:
                ax_ = R00 * Fbx + R01 * Fby + R02 * Fbz
                ay_ = R10 * Fbx + R11 * Fby + R12 * Fbz
                az_ = R20 * Fbx + R21 * Fby + R22 * Fbz
                vx += ax_ / mt * dt
                vy += ay_ / mt * dt
                vz += (az_ / mt + g) * dt
                Lx += (R00 * tx + R01 * ty + R02 * tz) * dt
                Ly += (R10 * tx + R11 * ty + R12 * tz) * dt
                Lz += (R20 * tx + R21 * ty + R22 * tz) * dt
            if not rigid:
                bd1 += bdd1 * dt
                bd2 += bdd2 * dt
            # ... then positions with the new rates
            if not clamped:
                px += vx * dt
                py += vy * dt
                pz += vz * dt
                # the body rate of the updated momenta (same map as at the step's start, inlined for
                # speed) turns the attitude: the semi-implicit half of the scheme
                Hx = R00 * Lx + R10 * Ly + R20 * Lz
                Hy = R01 * Lx + R11 * Ly + R21 * Lz
                Hz = R02 * Lx + R12 * Ly + R22 * Lz
                ux = Hx - a1x * bd1 - a4x * bd2
                uy = Hy - a1y * bd1 - a4y * bd2
                uz = Hz - a1z * bd1 - a4z * bd2
                wx = i11 * ux + i12 * uy + i13 * uz
                wy = i12 * ux + i22 * uy + i23 * uz
                wz = i13 * ux + i23 * uy + i33 * uz
                # exponential map of the body rate: q <- q (x) exp(w dt / 2)
                wn_ = sqrt(wx * wx + wy * wy + wz * wz)
                if wn_ > 0.0:
                    half = 0.5 * wn_ * dt
                    sc = sin(half) / wn_
                    dw, dx_, dy_, dz_ = cos(half), wx * sc, wy * sc, wz * sc
                    qw, qx, qy, qz = (
                        qw * dw - qx * dx_ - qy * dy_ - qz * dz_,
                        qw * dx_ + qx * dw + qy * dz_ - qz * dy_,
                        qw * dy_ - qx * dz_ + qy * dw + qz * dx_,
                        qw * dz_ + qx * dy_ - qy * dx_ + qz * dw,
                    )
                    qn_ = 1.0 / sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
                    qw, qx, qy, qz = qw * qn_, qx * qn_, qy * qn_, qz * qn_
            if not rigid:
                b1 += bd1 * dt
                b2 += bd2 * dt

        self._x = [px, py, pz]
        self._v = [vx, vy, vz]
        self._q = [qw, qx, qy, qz]
        self._L = [Lx, Ly, Lz]
        self._beta = [b1, b2]
        self._beta_rate = [bd1, bd2]
        self._f = [f1, f2, f3, f4]
        self._t = t
        self._steps += n
        self._crashed = crashed
        self._on_ground = on_ground
        self._contacts = contacts
        self._specific_force_frd = (sfx, sfy, sfz)
        self._omega_dot = (wdx, wdy, wdz)
        self._beta_acc = (bdd1, bdd2)
        self._omega = list(self._omega_from_momentum())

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


def _band_centroid_m(half_height_m: float, slope: float, depth_m: float) -> float:
    """Offset [m] from a guard band's mid-plane, towards its deeper rim, of the centroid of a penalty
    pressure that is ``depth_m`` at that rim and falls by ``slope`` per metre across the band's height."""
    if half_height_m <= 0.0 or slope <= 0.0:
        return 0.0
    height = 2.0 * half_height_m
    shallow = depth_m - slope * height
    if shallow >= 0.0:  # the whole band presses: a trapezoid
        return slope * height * height / (12.0 * (depth_m - 0.5 * slope * height))
    return half_height_m - depth_m / slope / 3.0  # only a strip at the rim: a triangle


def _segment_crosses_box(
    ax: float, ay: float, sx: float, sy: float, n0: float, n1: float, e0: float, e1: float
) -> bool:
    """Whether the 2-D segment A + t s, t in [0, 1], passes through the box's interior (Liang-Barsky)."""
    t0, t1 = 0.0, 1.0
    for p, q in ((-sx, ax - n0), (sx, n1 - ax), (-sy, ay - e0), (sy, e1 - ay)):
        if p == 0.0:
            if q <= 0.0:
                return False
            continue
        r = q / p
        if p < 0.0:
            if r > t1:
                return False
            t0 = max(t0, r)
        else:
            if r < t0:
                return False
            t1 = min(t1, r)
    return t1 - t0 > 0.0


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
