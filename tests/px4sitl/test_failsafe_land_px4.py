"""Real PX4 SITL on our physics: what its offboard-loss Land does with a vehicle in motion. The mock
is judged by the same criteria (tests/mockpx4/test_braking.py); this is the reference it follows."""

from __future__ import annotations

import threading
import time

import pytest

from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.px4sitl.launcher import Px4Install
from squeeze_onboard.px4sitl.params import Px4SitlParams
from squeeze_onboard.px4sitl.runner import Px4SimRunner
from squeeze_onboard.sim.world import load_world
from squeeze_onboard.sim_config import SimConfig
from tests.conformance.landing import CRUISE_NORTH_M_S, CRUISE_S, Sample, judge

from .offboard_client import (
    CUSTOM_MODE_FLAG,
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    OFFBOARD_MAIN_MODE,
    OffboardClient,
)

SAMPLE_S = 0.02


def _sample(runner: Px4SimRunner, t_s: float) -> Sample:
    s = runner.state
    p, v = s.position_ned_m, s.velocity_ned_m_s
    return Sample(
        t_s, float(p[0]), float(p[2]), float(v[0]), float(v[1]), float(v[2]), s.on_ground, s.crashed
    )


@pytest.mark.integration
@pytest.mark.slow
def test_real_px4_offboard_loss_land_brakes_and_lands_ahead(px4_install: Px4Install) -> None:
    runner = Px4SimRunner(
        SimConfig(), Px4SitlParams(vision_relay_hz=50.0), VehicleParams(), load_world("open"), px4_install,
        enable_sensors=False,
    )  # fmt: skip
    stop = threading.Event()
    thread = threading.Thread(target=lambda: runner.run(None, stop.is_set), name="sim", daemon=True)
    client = OffboardClient(runner.px4.ports["api_remote"])
    samples: list[Sample] = []
    try:
        runner.start()
        thread.start()
        runner.px4.wait_for_boot(Px4SitlParams().boot_timeout_s)
        g = runner.state.position_ned_m.copy()
        hover = (float(g[0]), float(g[1]), float(g[2]) - 0.8)
        client.wait(lambda: client.heartbeat is not None, 20.0, None, "PX4 heartbeat on the onboard link")
        client.run_for(3.0, hover)

        def offboard() -> bool:
            client.command(MAV_CMD_DO_SET_MODE, CUSTOM_MODE_FLAG, OFFBOARD_MAIN_MODE)
            return client.main_mode() == OFFBOARD_MAIN_MODE

        def arm() -> bool:
            client.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
            return client.armed()

        client.wait(offboard, 30.0, hover, "OFFBOARD accepted")
        client.wait(arm, 30.0, hover, "armed in OFFBOARD")
        client.run_for(6.0, hover)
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
    finally:
        stop.set()
        if thread.is_alive():
            thread.join(10.0)
        client.close()
        runner.close()
    cruise = [s.v_north_m_s for s in samples if s.t_s < loss_t]
    assert max(cruise) > 0.7 * CRUISE_NORTH_M_S, "the vehicle never reached cruise"
    verdict = judge(samples, loss_t)
    print(f"real PX4: {verdict}")  # the reference numbers in tests/conformance/landing.py (pytest -s)
    assert not verdict.problems(), (verdict.problems(), verdict)
