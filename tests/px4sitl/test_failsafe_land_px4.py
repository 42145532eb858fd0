"""Real PX4 SITL on our physics: what its offboard-loss Land does with a vehicle in motion. The mock
is judged by the same criteria (tests/mockpx4/test_braking.py); this is the reference it follows."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.px4sitl.airframe import hover_thrust
from squeeze_onboard.px4sitl.launcher import Px4Install
from squeeze_onboard.px4sitl.runner import Px4SimRunner
from tests.conformance.landing import CRUISE_NORTH_M_S, CRUISE_S, Sample, judge

from .offboard_client import OFFBOARD_MAIN_MODE, hover_in_offboard, px4_on_our_physics

SAMPLE_S = 0.02
NOAID_MIN_US = 500_000  # EKF2_NOAID_TOUT's minimum: what the app's blind stop sets
ATTITUDE_ONLY_MASK = 7  # SET_ATTITUDE_TARGET: body rates ignored


def _sample(runner: Px4SimRunner, t_s: float) -> Sample:
    s = runner.state
    p, v = s.position_ned_m, s.velocity_ned_m_s
    return Sample(
        t_s, float(p[0]), float(p[2]), float(v[0]), float(v[1]), float(v[2]), s.on_ground, s.crashed
    )


@pytest.mark.integration
@pytest.mark.slow
def test_real_px4_offboard_loss_land_brakes_overshoots_and_touches_down(px4_install: Px4Install) -> None:
    samples: list[Sample] = []
    with px4_on_our_physics(px4_install) as (runner, client, errors):
        hover_in_offboard(runner, client)
        t0 = time.monotonic()
        while time.monotonic() - t0 < CRUISE_S:
            client.poll()
            client.send_velocity(CRUISE_NORTH_M_S, 0.0, 0.0)
            time.sleep(SAMPLE_S)
            samples.append(_sample(runner, time.monotonic() - t0))
        loss_t = time.monotonic() - t0  # no setpoint from here: PX4 lands after COM_OF_LOSS_T
        while time.monotonic() - t0 < loss_t + 15.0 and (
            client.armed() or time.monotonic() - t0 < loss_t + 2.0
        ):
            client.run_for(SAMPLE_S, None)
            samples.append(_sample(runner, time.monotonic() - t0))
        assert not client.armed(), f"PX4 did not land and disarm; it said {client.statustext[-8:]}"
        assert not errors, errors
    cruise = [s.v_north_m_s for s in samples if s.t_s < loss_t]
    assert max(cruise) > 0.7 * CRUISE_NORTH_M_S, "the vehicle never reached cruise"
    verdict = judge(samples, loss_t)
    print(f"real PX4: {verdict}")  # the reference numbers in tests/conformance/landing.py (pytest -s)
    assert not verdict.problems(), (verdict.problems(), verdict)


@pytest.mark.integration
@pytest.mark.slow
def test_real_px4_flies_attitude_setpoints_without_a_position_and_then_descends(
    px4_install: Px4Install,
) -> None:
    """What the app's blind stop relies on: with vision gone and EKF2_NOAID_TOUT at its minimum, PX4
    stays in OFFBOARD as long as the setpoints are attitudes (they need no position); once they stop,
    its offboard-loss Land, without a position, is a descent to the floor and a disarm."""
    thrust = hover_thrust(VehicleParams())
    with px4_on_our_physics(px4_install) as (runner, client, errors):
        hover = hover_in_offboard(runner, client)
        client.set_int_param("EKF2_NOAID_TOUT", NOAID_MIN_US, hover)
        runner.stop_vision_relay()
        t0 = time.monotonic()
        modes = set()
        while time.monotonic() - t0 < 3.0:
            client.poll()
            client._send(
                mav.MAVLink_set_attitude_target_message(
                    0, 1, 1, ATTITUDE_ONLY_MASK, [1, 0, 0, 0], 0, 0, 0, thrust
                )
            )
            time.sleep(SAMPLE_S)
            modes.add(client.main_mode())
        assert modes == {OFFBOARD_MAIN_MODE}, f"left OFFBOARD without a position: modes {modes}"
        client.wait(lambda: not client.armed(), 30.0, None, "landed and disarmed after the setpoints stopped")
        assert runner.state.on_ground and not runner.state.crashed
        assert not errors, errors
