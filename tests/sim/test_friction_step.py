"""Friction within one physics step (sim/dynamics/contact_force.py, the module doc): a light folding arm
pressed on a wall end must not chatter at half the step rate."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.model import VehicleParams
from squeeze_onboard.sim import PhysicsParams, Simulation, load_world
from squeeze_onboard.sim.dynamics.contact_force import penalty_force
from squeeze_onboard.sim.dynamics.params import kernel_params

# Tuning draw 3 of the wide envelope (issue 25) at 9.0 s, from its ground truth: arm 2 open on its stop
# with its guard on the passage's wall end, arm 4 folded 50 deg on the other, the motors torque-saturated.
PASSAGE = ["passageway.width_m=0.315884", "passageway.length_m=0.341396", "passageway.start_y_m=1.20206",
           "passageway.center_x_m=-0.026793", "passageway.axis_yaw_deg=0.506496"]
HELD = {
    "position_ned_m": (1.237445, 0.00942, -0.796994),
    "velocity_ned_m_s": (-8.1e-05, -0.00054, -0.003282),
    "quat_wxyz": (0.986542, -0.012876, -0.040484, 0.157894),
    "omega_frd_rad_s": (0.015856, -0.067309, 0.008816),
    "beta_rad": (1.573485, 0.872594),
    "beta_rate_rad_s": (-0.130551, -0.019257),
    "motor_thrust_n": (3.513417, 1.899604, 2.549865, 2.976277),
}


def test_an_arm_held_on_its_stop_by_a_wall_end_does_not_chatter() -> None:
    """Before the step bound the fold rate of arm 2 flipped between +0.13 and -0.13 rad/s every step while
    its angle stood still, and the arm IMU (sampled on the 4-step tick) read a fold of 7.5 deg/s."""
    physics = PhysicsParams(contact_friction=0.556294)
    sim = Simulation(VehicleParams(), physics, load_world("passageway", PASSAGE))
    sim.reset(HELD["position_ned_m"], 0.0, **{k: v for k, v in HELD.items() if k != "position_ned_m"})
    rates, angles = [], []
    for _ in range(200):
        state = sim.step(1)
        assert state.contacts, "the held frame left the wall: the scenario no longer tests the contact"
        rates.append(state.beta_rate_rad_s[0])
        angles.append(state.beta_rad[0])
    rates_after = np.array(rates[20:])  # the initial rate is the old chatter's; it settles at once
    alternating = float(np.mean(rates_after * (-1.0) ** np.arange(len(rates_after))))
    assert abs(alternating) < 0.01, f"arm 2's fold rate alternates by {alternating:+.3f} rad/s step to step"
    # what an IMU sampled every 4th step integrates is what the angle did
    sampled = float(rates_after[::4].sum()) * 4 * sim.dt_s
    moved = angles[-1] - angles[20]
    assert abs(sampled - moved) < math.radians(0.1), (math.degrees(sampled), math.degrees(moved))


@settings(max_examples=80, deadline=None)
@given(st.floats(1e-5, 2e-3), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(1.0, 2000.0))
def test_one_step_of_friction_never_reverses_the_slip(depth: float, vx: float, vz: float,
                                                        inv_m_slip: float) -> None:
    """Whatever the contact's load and the part's lightness, one step of its friction alone brings the
    slip at most to rest, and never past it (the explicit step of a stiff damper would)."""
    p = kernel_params(VehicleParams(), PhysicsParams(contact_friction=0.6), rigid=False, clamped=False)
    normal = (0.0, 1.0, 0.0)
    for floor in (False, True):
        _, f = penalty_force(p, depth, (vx, 0.0, vz), 0.0, normal, floor, 1.0, inv_m_slip)
        after = np.array([vx, vz]) + inv_m_slip * p.dt * np.array([f[0], f[2]])
        assert after @ np.array([vx, vz]) >= -1e-12
        assert np.linalg.norm(after) <= math.hypot(vx, vz) + 1e-12
