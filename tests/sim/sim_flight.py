"""A deliberately simple pilot for flying the simulator in tests (physics only, in-process).

``SimpleFlightController``: PD on position (acceleration clipped), geometric attitude PD on SO(3)
(``stiff=True``: stiffer, with integrals on position and attitude) with J(beta) from the model library,
allocation by solving eq. (cam) at the
measured fold angles with PX4-like desaturation (yaw dropped first, then roll/pitch scaled down).
``fly_through``: hover at the world's start (offset and yawed as asked), then follow a reference that
accelerates north to a cruise speed but never runs more than ``REFERENCE_LEAD_M`` ahead of the vehicle
(a pilot who pushes, not one who yanks), with the paper's yaw admittance (eq. admittance,
``control.YawAdmittance``, section V-A gains) engaged at the first obstacle contact, so contacts may turn
the vehicle as in the paper. Not the project's controller: just enough to push the vehicle through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from squeeze_onboard.control import YawAdmittance
from squeeze_onboard.model import VehicleParams, allocation_matrix, mass_properties
from squeeze_onboard.model.rotations import quat_to_euler_zyx, quat_to_rotation, vee
from squeeze_onboard.sim import SimState, Simulation

POSITION_KP_1_S2 = 6.0
POSITION_KD_1_S = 4.5
POSITION_KI_1_S3 = 4.0  # along track and height only: pushes through rubbing, holds no lateral offset
POSITION_I_LIMIT_M_S2 = 2.0
ACCEL_LIMIT_M_S2 = 3.0
STIFF_ACCEL_LIMIT_M_S2 = 4.0  # ~22 deg tilt (thrust-to-weight 2.2): the push that folds both arms at once
ATTITUDE_KR_1_S2 = 80.0  # the soft pilot: ~9 rad/s
ATTITUDE_KW_1_S = 14.0
STIFF_ATTITUDE_KR_1_S2 = 250.0  # the stiff pilot: ~16 rad/s, enough for the guards' contact torques
STIFF_ATTITUDE_KW_1_S = 28.0
ATTITUDE_I_RATE_1_S = 400.0  # integral of e_R (roll/pitch): a PX4 rate loop's integrator does the same job
ATTITUDE_I_GAIN_1_S2 = 40.0
ATTITUDE_I_LIMIT_RAD_S = 0.3  # bounds the integral's torque to 12 J [N m]: a few degrees of tilt's worth
YAW_GAIN_SCALE = 0.3  # soft yaw: contacts may turn the vehicle, as in the paper
DESATURATION_STEPS = 12
DESATURATION_FACTOR = 0.7

CONTROL_PERIOD_STEPS = 4  # 250 Hz control at 1 kHz physics, as the mock autopilot
REFERENCE_ACCEL_M_S2 = 1.0
REFERENCE_LEAD_M = 0.4  # the reference waits when the vehicle is this far behind
PAST_OBSTACLE_M = 0.3  # "through": the CG this far beyond the obstacle's far end
ARMS_BACK_TOLERANCE_RAD = math.radians(1.0)
EXTRA_TIME_S = 8.0  # beyond the nominal flight time before a flight counts as stuck
STUCK_WINDOW_S = 4.0  # no progress north over this long: stuck (an entry may grind for ~4 s)
STUCK_PROGRESS_M = 0.01
ADMITTANCE_M_D_K = (0.01, 0.2, 1.0)  # paper section V-A
LATERAL_YIELD_TIME_S = 0.5  # in contact, the lateral set-point follows the vehicle with this lag


@dataclass
class SimpleFlightController:
    vehicle: VehicleParams
    gravity_m_s2: float = 9.81
    dt_s: float = CONTROL_PERIOD_STEPS * 1e-3
    stiff: bool = False  # stiffer attitude, integrals on position (along track, height) and attitude
    _pos_i: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _att_i: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def motors(self, state: SimState, position_sp_ned_m: np.ndarray, velocity_sp_ned_m_s: np.ndarray,
               yaw_sp_rad: float = 0.0) -> np.ndarray:
        vp = self.vehicle
        mt = vp.total_mass_kg
        error = position_sp_ned_m - state.position_ned_m
        acc = POSITION_KP_1_S2 * error + POSITION_KD_1_S * (velocity_sp_ned_m_s - state.velocity_ned_m_s)
        if self.stiff:
            self._pos_i = np.clip(self._pos_i + POSITION_KI_1_S3 * error * self.dt_s,
                                  -POSITION_I_LIMIT_M_S2, POSITION_I_LIMIT_M_S2)
            self._pos_i[1] = 0.0
        acc = acc + self._pos_i
        horiz = np.hypot(acc[0], acc[1])
        limit = STIFF_ACCEL_LIMIT_M_S2 if self.stiff else ACCEL_LIMIT_M_S2
        if horiz > limit:
            acc[:2] *= limit / horiz
        force = mt * (self.gravity_m_s2 * np.array([0.0, 0.0, 1.0]) - acc)  # = T b3
        R = quat_to_rotation(state.quat_wxyz)
        thrust = float(force @ R[:, 2])
        b3d = force / np.linalg.norm(force)
        b1c = np.array([np.cos(yaw_sp_rad), np.sin(yaw_sp_rad), 0.0])
        b2d = np.cross(b3d, b1c)
        b2d /= np.linalg.norm(b2d)
        Rd = np.column_stack([np.cross(b2d, b3d), b2d, b3d])
        e_r = 0.5 * vee(Rd.T @ R - R.T @ Rd)
        e_r[2] *= YAW_GAIN_SCALE
        if self.stiff:
            self._att_i[:2] = np.clip(self._att_i[:2] + ATTITUDE_I_RATE_1_S * e_r[:2] * self.dt_s,
                                      -ATTITUDE_I_LIMIT_RAD_S, ATTITUDE_I_LIMIT_RAD_S)
        w = state.omega_frd_rad_s
        b1, b2 = state.beta_rad
        J = mass_properties(vp, b1, b2).inertia_kg_m2
        kr, kw = ((STIFF_ATTITUDE_KR_1_S2, STIFF_ATTITUDE_KW_1_S) if self.stiff
                  else (ATTITUDE_KR_1_S2, ATTITUDE_KW_1_S))
        tau = (J @ (-kr * e_r - kw * w - ATTITUDE_I_GAIN_1_S2 * self._att_i)
               + np.cross(w, J @ w))
        # thrust along -b3: the wrench rows of eq. (cam) are (f, tau1, tau2, tau3) with f = T
        cam = allocation_matrix(vp, b1, b2)
        lo, hi = vp.motor_thrust_min_n, vp.motor_thrust_max_n
        f = np.linalg.solve(cam, np.array([thrust, *tau]))
        if f.min() < lo or f.max() > hi:
            base = np.linalg.solve(cam, np.array([thrust, 0.0, 0.0, 0.0]))
            tilt = np.linalg.solve(cam, np.array([0.0, tau[0], tau[1], 0.0]))
            scale = 1.0
            for _ in range(DESATURATION_STEPS):
                f = base + scale * tilt
                if f.min() >= lo and f.max() <= hi:
                    break
                scale *= DESATURATION_FACTOR
        return np.clip(f, lo, hi)


@dataclass(frozen=True)
class FlightResult:
    passed: bool  # beyond the obstacle, no crash, arms back at 90 deg
    past_obstacle_m: float  # farthest CG north minus the obstacles' far end
    crashed: bool
    arms_back: bool
    min_beta_rad: float
    max_yaw_change_rad: float
    touched: bool  # any obstacle contact
    states: tuple[SimState, ...]  # one per control period


def fly_through(sim: Simulation, *, lateral_offset_m: float = 0.0, yaw_rad: float = 0.0,
                speed_m_s: float = 0.5, admittance: bool = True,
                stuck_window_s: float = STUCK_WINDOW_S) -> FlightResult:
    """Fly north from the world's start (shifted east by ``lateral_offset_m``, heading ``yaw_rad``) past
    its obstacles at ``speed_m_s``; stop once through with the arms back, stuck (no progress north over
    ``stuck_window_s``), or crashed."""
    vp, world = sim.vehicle, sim.world
    dt = CONTROL_PERIOD_STEPS * sim.dt_s
    controller = SimpleFlightController(vp, sim.physics.gravity_m_s2, dt, stiff=True)
    start = np.array(world.start_ned_m) + np.array([0.0, lateral_offset_m, 0.0])
    far_n = max(o.max_ned_m[0] for o in world.obstacles)
    end_n = far_n + PAST_OBSTACLE_M + 0.1
    hover = [vp.total_mass_kg * sim.physics.gravity_m_s2 / 4.0] * 4
    s = sim.reset(start, yaw_rad, motor_thrust_n=hover)
    yaw_filter = YawAdmittance(*ADMITTANCE_M_D_K)
    engaged = False
    yaw_sp = yaw_rad
    ref_n, ref_v, ref_e = float(start[0]), 0.0, float(start[1])
    states: list[SimState] = []
    max_yaw_change = 0.0
    window = round(stuck_window_s / dt)
    for _ in range(round(((end_n - start[0]) / speed_m_s + EXTRA_TIME_S) / dt)):
        stopping = ref_n + ref_v**2 / (2.0 * REFERENCE_ACCEL_M_S2) >= end_n
        ref_v += min(max((0.0 if stopping else speed_m_s) - ref_v, -REFERENCE_ACCEL_M_S2 * dt),
                     REFERENCE_ACCEL_M_S2 * dt)
        if ref_n - s.position_ned_m[0] > REFERENCE_LEAD_M:
            ref_v = 0.0
        ref_n += ref_v * dt
        yaw = quat_to_euler_zyx(s.quat_wxyz)[2]
        if admittance and not engaged and any(c.obstacle != "ground" for c in s.contacts):
            engaged = True
            yaw_filter.reset(yaw)
        if engaged:
            yaw_sp = yaw_filter.update(yaw, dt)
            # the same compliance sideways: let the walls centre the vehicle instead of fighting them
            ref_e += (s.position_ned_m[1] - ref_e) * dt / LATERAL_YIELD_TIME_S
        setpoint = np.array([ref_n, ref_e, start[2]])
        sim.command_motors(controller.motors(s, setpoint, np.array([ref_v, 0.0, 0.0]), yaw_sp))
        s = sim.step(CONTROL_PERIOD_STEPS)
        states.append(s)
        max_yaw_change = max(max_yaw_change, abs(math.remainder(yaw - yaw_rad, math.tau)))
        if s.crashed:
            break
        arms_back = bool(np.all(np.abs(s.beta_rad - vp.beta_unfolded_rad) < ARMS_BACK_TOLERANCE_RAD))
        if s.position_ned_m[0] > far_n + PAST_OBSTACLE_M and arms_back and not s.contacts:
            break
        if len(states) > window and (s.position_ned_m[0] - states[-1 - window].position_ned_m[0]
                                     < STUCK_PROGRESS_M):
            break
    end = states[-1]
    past = max(st.position_ned_m[0] for st in states) - far_n
    arms_back = bool(np.all(np.abs(end.beta_rad - vp.beta_unfolded_rad) < ARMS_BACK_TOLERANCE_RAD))
    return FlightResult(
        passed=past > PAST_OBSTACLE_M and not end.crashed and arms_back,
        past_obstacle_m=float(past),
        crashed=end.crashed,
        arms_back=arms_back,
        min_beta_rad=min(float(st.beta_rad.min()) for st in states),
        max_yaw_change_rad=max_yaw_change,
        touched=any(c.obstacle != "ground" for st in states for c in st.contacts),
        states=tuple(states),
    )
