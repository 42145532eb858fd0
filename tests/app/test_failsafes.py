"""Failsafes that hold (issue 22): supervised tasks, the abort latch across restarts, abort criteria.

Each test flies the app against the fake autopilot over loopback UDP (tests/app/test_app.py ``fly``) and
asserts on what the autopilot received, the exit status and the state directory.
"""

from __future__ import annotations

import asyncio
import configparser
import contextlib
import json
import logging
import math
import os
import socket
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.fake_autopilot import HEARTBEAT_PERIOD_S, FakeAutopilot
from app.test_app import CONDITION_TIMEOUT_S, LONG_MISSION, SHORT_MISSION, fly, until
from squeeze_onboard.cli import main as cli_main
from squeeze_onboard.drivers.mock_sources import MockMocapSource
from squeeze_onboard.model import VehicleParams
from squeeze_onboard.runtime.abort import AbortLimits, AbortMonitor, BackOut, CrashDetector, back_out_point
from squeeze_onboard.runtime.app import OnboardApp, push_params
from squeeze_onboard.runtime.encoder import NonFiniteError
from squeeze_onboard.runtime.latch import ABORT_EXIT_CODES, LATCH_FILE, RUN_MARKER_FILE, ExitCode
from squeeze_onboard.runtime.params import AbortParams

ROOT = Path(__file__).resolve().parents[2]
OFFBOARD = 6 << 16
AUTO_LOITER = (4.0, 3.0)  # DO_SET_MODE param2 (main mode AUTO), param3 (sub mode LOITER)


def _mode_commands(px4: FakeAutopilot) -> list[tuple[float, float, float]]:
    return [(r.time_s, r.msg.param2, r.msg.param3) for r in px4.commands(mavlink.MAV_CMD_DO_SET_MODE)]


def _latch(state: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((state / LATCH_FILE).read_text())
    return data


# ---------------------------------------------------------------------------- 1. every task supervised
@pytest.mark.integration

def app_flying(app: OnboardApp) -> bool:
    """The app armed the vehicle and its link shows it armed in OFFBOARD (its view, a heartbeat late)."""
    link = app.link
    status = link.status.latest if link is not None else None
    return app._armed_by_us and status is not None and status.value.armed and status.value.main_mode == 6

@pytest.mark.parametrize("global_origin", [True, False], ids=["with-origin", "indoors-vision-only"])
def test_a_supervisor_that_raises_holds_then_lands_stops_the_watchdog_and_exits_non_zero(
    global_origin: bool, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    """PX4 holds (AUTO_LOITER) only with a global position: with GPS_GLOBAL_ORIGIN the app asks for Hold,
    then Land; indoors on vision alone PX4 would refuse the Hold, so the app lands at once."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify"))
    sock.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    monkeypatch.setenv("WATCHDOG_USEC", "200000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    heard: list[tuple[float, bytes]] = []
    raised_at: list[float] = []

    def drain() -> None:
        with contextlib.suppress(BlockingIOError):
            while True:
                heard.append((time.monotonic(), sock.recv(4096)))

    def boom() -> None:
        raised_at.append(time.monotonic())
        raise ZeroDivisionError("injected")

    async def break_supervisor(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        deadline = time.monotonic() + CONDITION_TIMEOUT_S
        while not app_flying(app):  # drained meanwhile: a full queue would drop pets
            assert time.monotonic() < deadline, "no armed offboard flight"
            drain()
            await asyncio.sleep(0.01)
        if global_origin:
            px4.send(px4.mav.gps_global_origin_encode(473977420, 85455940, 488000))
            await until(lambda: app.link is not None and app.link.gps_origin.latest is not None,
                        CONDITION_TIMEOUT_S, "the origin heard")
        app._check_arm_imus = boom  # type: ignore[method-assign]
        deadline = time.monotonic() + CONDITION_TIMEOUT_S
        while app.task_failure is None or not app._failure_done.is_set():
            assert time.monotonic() < deadline, "the task failure's failsafe never finished"
            drain()
            await asyncio.sleep(0.01)
        drain()

    state = tmp_path / "state"
    with caplog.at_level(logging.ERROR, logger="squeeze_onboard"):
        try:
            f = fly(LONG_MISSION, scenario=break_supervisor, state_dir=state)
            drain()
        finally:
            sock.close()
    assert f.status == ExitCode.TASK_FAILED
    assert f.app.mission_result.startswith("aborted: task supervisor raised ZeroDivisionError: injected")
    logged = [r for r in caplog.records if "task supervisor raised" in r.getMessage()]
    assert logged and logged[0].exc_info is not None and logged[0].exc_info[0] is ZeroDivisionError
    t_fail = raised_at[0]
    holds = [t for t, main, sub in _mode_commands(f.px4) if (main, sub) == AUTO_LOITER and t > t_fail]
    lands = [r.time_s for r in f.px4.commands(mavlink.MAV_CMD_NAV_LAND) if r.time_s > t_fail]
    assert lands
    if global_origin:  # Hold (AUTO_LOITER) first, then land, both after the failure.
        assert holds and holds[0] < lands[0]
        assert lands[0] - holds[0] >= f.app.config.failsafe.task_failure_hold_s - 0.05
    else:  # no Hold PX4 cannot fly: Land at once
        assert not holds and lands[0] - t_fail < f.app.config.failsafe.task_failure_hold_s
    assert not f.px4.armed  # the run ended once PX4 had landed and disarmed
    pets = [t for t, m in heard if m == b"WATCHDOG=1"]
    assert pets and all(t < t_fail + 0.02 for t in pets), "the watchdog was petted after the task died"
    assert _latch(state)["reason"] == f.app.mission_result


@pytest.mark.integration
def test_a_control_step_that_raises_in_the_mocap_callback_is_a_task_failure(tmp_path: Path) -> None:
    async def break_step(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: app_flying(app), CONDITION_TIMEOUT_S, "armed offboard flight")

        def bad_step(*_args: object) -> None:
            raise KeyError("injected")

        app.control.step = bad_step  # type: ignore[method-assign,assignment]

    f = fly(LONG_MISSION, scenario=break_step, state_dir=tmp_path)
    assert f.status == ExitCode.TASK_FAILED
    assert "KeyError" in f.app.mission_result
    assert f.px4.commands(mavlink.MAV_CMD_NAV_LAND)
    assert (tmp_path / LATCH_FILE).exists()


@pytest.mark.integration
def test_a_mission_task_that_raises_is_a_task_failure_not_a_crash_of_run(tmp_path: Path) -> None:
    async def break_mission(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: app_flying(app), CONDITION_TIMEOUT_S, "armed offboard flight")
        assert app.reference is not None
        app.reference.update = None  # type: ignore[assignment,method-assign]  # the next step raises

    f = fly(LONG_MISSION, scenario=break_mission, state_dir=tmp_path)
    assert f.status == ExitCode.TASK_FAILED and "TypeError" in f.app.mission_result


class _Link:
    """set_param as the real link: NonFiniteError for a NaN (the encoder's), CommandError if refused."""

    def __init__(self) -> None:
        self.got: dict[str, float] = {}

    async def set_param(self, name: str, value: float, _ptype: int) -> None:
        if math.isnan(value):
            raise NonFiniteError(f"PARAM_SET {name}: NaN")
        self.got[name] = value


@pytest.mark.parametrize("burst", [False, True])
def test_push_params_survives_a_non_finite_value_and_sends_the_rest(burst: bool) -> None:
    link = _Link()
    values = {"CA_ROTOR0_PX": 0.1, "CA_ROTOR0_PY": math.nan, "CA_ROTOR1_PX": -0.1}
    done = asyncio.run(push_params(link, values, burst=burst))
    assert done == {"CA_ROTOR0_PX", "CA_ROTOR1_PX"}
    assert link.got == {"CA_ROTOR0_PX": 0.1, "CA_ROTOR1_PX": -0.1}


# ---------------------------------------------------------------------------- 2. no flight after an abort
def _lose_mocap(app: OnboardApp, _p: FakeAutopilot, mocap: MockMocapSource, _a: object) -> Any:
    async def run() -> None:
        await until(lambda: app.setpoints_sent > 30, CONDITION_TIMEOUT_S, "setpoints streaming")
        mocap.pause()

    return run()


def _supervise_for(seconds: float) -> Any:
    async def scenario(app: OnboardApp, _p: FakeAutopilot, _m: object, _a: object) -> None:
        await asyncio.sleep(seconds)
        app.stop()

    return scenario


# The flights of a test about what follows an abort: a host stall of a loaded test machine longer than the
# shipped COM_OF_LOSS_T (0.5 s) aborts a flight before its scenario ran ("no setpoint within the
# offboard-loss timeout"); preflight sets this on the fake PX4, so both sides agree on the longer one.
STALL_TOLERANT = "preflight.offboard_loss_timeout_s=3.0"


@pytest.mark.integration
def test_after_an_abort_a_restart_never_arms_until_clear_abort(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    first = fly(LONG_MISSION, STALL_TOLERANT, scenario=_lose_mocap, state_dir=tmp_path)
    assert first.px4.params["COM_OF_LOSS_T"][0] == pytest.approx(3.0)  # PX4 was told the same
    assert first.status == ExitCode.ABORTED and first.status in ABORT_EXIT_CODES
    assert _latch(tmp_path)["reason"] == "aborted: mocap lost"
    assert not (tmp_path / RUN_MARKER_FILE).exists()  # the run itself ended cleanly
    # systemd restarts it (as if RestartPreventExitStatus were missing): it must not fly.
    second = fly(SHORT_MISSION, STALL_TOLERANT, scenario=_supervise_for(2.0), state_dir=tmp_path)
    assert second.status == ExitCode.LATCHED
    assert "abort latch set" in second.app.mission_result and "mocap lost" in second.app.mission_result
    assert second.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []
    assert second.px4.commands(mavlink.MAV_CMD_DO_SET_MODE) == []
    assert second.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196) == []
    assert second.px4.messages("PARAM_SET") == []
    assert len(second.px4.messages("ODOMETRY", 196)) > 100  # vision for PX4's hold and land
    # A person clears it, and is told what was cleared.
    assert cli_main(["clear-abort", "--state-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "cleared abort latch" in out and "aborted: mocap lost" in out
    assert not (tmp_path / LATCH_FILE).exists()
    assert cli_main(["clear-abort", "--state-dir", str(tmp_path)]) == 0
    assert "nothing cleared" in capsys.readouterr().out
    third = fly(SHORT_MISSION, STALL_TOLERANT, state_dir=tmp_path)
    assert third.status == ExitCode.OK and third.app.mission_result == "done"


@pytest.mark.integration
def test_a_killed_run_leaves_its_marker_and_the_restart_refuses_to_fly(tmp_path: Path) -> None:
    # What SIGKILL or the watchdog leaves: the marker of a run that never reached its clean end.
    (tmp_path / RUN_MARKER_FILE).write_text(
        json.dumps({"reason": "running", "time_unix_s": 0.0, "pid": 4242, "boot_id": ""})
    )
    f = fly(SHORT_MISSION, scenario=_supervise_for(1.5), state_dir=tmp_path)
    assert f.status == ExitCode.LATCHED
    assert "pid 4242" in _latch(tmp_path)["reason"]
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []
    assert f.px4.commands(mavlink.MAV_CMD_DO_SET_MODE) == []


@pytest.mark.integration
def test_a_start_that_finds_the_vehicle_armed_never_arms_nor_switches_mode(tmp_path: Path) -> None:
    async def armed_already(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        px4.armed = True  # PX4 is flying its own failsafe landing after our predecessor died
        px4.custom_mode = 4 << 16 | 6 << 24
        await until(lambda: app.refusal is not None, CONDITION_TIMEOUT_S, "the refusal")
        await asyncio.sleep(1.0)
        app.stop()

    f = fly(SHORT_MISSION, scenario=armed_already, state_dir=tmp_path)
    assert f.status == ExitCode.LATCHED
    assert "the vehicle is armed at start" in f.app.mission_result
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []
    assert f.px4.commands(mavlink.MAV_CMD_DO_SET_MODE) == []
    assert f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196) == []
    assert "armed at start" in _latch(tmp_path)["reason"]


@pytest.mark.integration
def test_a_vehicle_in_the_air_by_extended_sys_state_is_never_taken_over(tmp_path: Path) -> None:
    async def in_air(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        px4.send(px4.mav.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_IN_AIR))
        await until(lambda: app.refusal is not None, CONDITION_TIMEOUT_S, "the refusal")
        app.stop()

    async def keep_telling(app: OnboardApp, px4: FakeAutopilot, m: object, a: object) -> None:
        task = asyncio.create_task(in_air(app, px4, m, a))
        while not task.done():
            px4.send(px4.mav.extended_sys_state_encode(0, mavlink.MAV_LANDED_STATE_IN_AIR))
            await asyncio.sleep(0.05)
        await task

    f = fly(SHORT_MISSION, scenario=keep_telling, state_dir=tmp_path)
    assert f.status == ExitCode.LATCHED and "in the air" in f.app.mission_result
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []


def test_the_unit_never_restarts_after_an_abort_exit_code() -> None:
    parser = configparser.ConfigParser(strict=False, interpolation=None)
    parser.optionxform = str  # type: ignore[assignment,method-assign]
    parser.read_string((ROOT / "systemd" / "squeeze-onboard.service").read_text())
    svc = parser["Service"]
    prevented = {int(code) for code in svc["RestartPreventExitStatus"].split()}
    assert prevented == {int(c) for c in ABORT_EXIT_CODES}
    assert ExitCode.PREFLIGHT_FAILED not in prevented  # nothing flew: a restart may try again
    assert svc["StateDirectory"] == "squeeze-onboard"


# ---------------------------------------------------------------------------- 5. abort criteria
def _limits(**kw: float) -> AbortLimits:
    return AbortLimits.from_params(replace(AbortParams(), **kw), VehicleParams())  # type: ignore[arg-type]


def test_abort_limits_are_derived_from_the_vehicle() -> None:
    v = VehicleParams()
    lim = _limits()
    assert math.cos(lim.max_tilt_rad) * 4 * v.motor_thrust_max_n == pytest.approx(v.total_mass_kg * 9.81)
    assert lim.clearance_m == v.full_width_m and lim.crash_height_m == v.full_width_m / 2
    assert lim.crash_tilt_rad == lim.max_tilt_rad


def test_abort_monitor_tilt_and_rate_need_their_hold_time_a_strike_does_not_abort() -> None:
    lim = _limits()
    m = AbortMonitor(lim)
    over = lim.max_tilt_rad + 0.1
    for k in range(5):  # 50 ms past the limit: a strike
        assert m.update(k * 0.01, over, 0.0, False, 0.0) is None
    assert m.update(0.06, 0.0, 0.0, False, 0.0) is None
    t = 1.0
    while m.update(t, over, 0.0, False, 0.0) is None:
        t += 0.01
    assert t - 1.0 == pytest.approx(lim.limit_time_s, abs=0.011) and "tilt" in (m.reason or "")
    r = AbortMonitor(lim)
    t = 0.0
    while r.update(t, 0.0, lim.max_body_rate_rad_s * 1.5, False, 0.0) is None:
        t += 0.01
    assert "rate" in (r.reason or "")


def test_abort_monitor_no_progress_while_folded_and_unknown_folds_keep_the_contact() -> None:
    lim = _limits(no_progress_s=2.0, no_progress_m=0.05, max_fold_held_s=100.0)
    m = AbortMonitor(lim)
    t, progress = 0.0, 0.0
    while t < 10.0:  # folded and creeping forward at 0.1 m/s: progress, no abort
        assert m.update(t, 0.0, 0.0, True, progress) is None
        t += 0.01
        progress += 0.001
    # Held still, the IMUs stale from here on: the contact state holds, so the budget runs out.
    t0 = t
    while m.update(t, 0.0, 0.0, None, progress) is None:
        t += 0.01
        assert t - t0 < 3.0
    # The budget runs from the last 0.05 m of progress, up to 0.5 s before the creep stopped.
    assert 1.5 - 0.02 <= t - t0 <= 2.0 + 0.02 and "no progress" in (m.reason or "")
    free = AbortMonitor(lim)
    assert all(free.update(k * 0.01, 0.0, 0.0, False, 0.0) is None for k in range(1000))  # no contact


def test_abort_monitor_fold_held_too_long() -> None:
    m = AbortMonitor(_limits(no_progress_s=1000.0, max_fold_held_s=3.0))
    t, progress = 0.0, 0.0
    while m.update(t, 0.0, 0.0, True, progress) is None:
        t += 0.01
        progress += 0.01
    assert t == pytest.approx(3.0, abs=0.02) and "folded" in (m.reason or "")


def test_crash_detector_on_the_ground_tilted_or_upside_down_not_tilted_in_the_air() -> None:
    lim = _limits()
    tilted = lim.crash_tilt_rad + 0.1
    air = CrashDetector(lim)
    assert not any(air.update(k * 0.01, tilted, 0.8) for k in range(100))
    ground = CrashDetector(lim)
    hits = [ground.update(k * 0.01, tilted, 0.05) for k in range(100)]
    assert hits.index(True) * 0.01 == pytest.approx(lim.crash_time_s, abs=0.011)
    flipped = CrashDetector(lim)
    assert any(flipped.update(k * 0.01, math.radians(150.0), 1.5) for k in range(100))


def _back_out(vehicle_at: Any, seconds: float, **kw: float) -> tuple[BackOut, list[float], list[float]]:
    """Fly a back-out 1 m south from the origin; ``vehicle_at(ref_north, t)`` is where the vehicle is."""
    back = BackOut(0.0, np.zeros(3), np.array([-1.0, 0.0, 0.0]), 0.0, 0, _limits(**kw))
    leads, speeds = [], []
    north = 0.0
    for k in range(1, int(seconds / 0.01) + 1):
        ref = back.update(k * 0.01, (north, 0.0, 0.0))
        leads.append(north - ref.position_ned_m[0])  # how far the reference is ahead (south) of the vehicle
        speeds.append(-ref.velocity_ned_m_s[0])
        north = vehicle_at(ref.position_ned_m[0], k * 0.01)
        if back.done(k * 0.01):
            break
    return back, leads, speeds


def test_a_back_out_followed_runs_at_its_speed_to_the_hover_point_hovers_and_is_done() -> None:
    lim = _limits()
    back, leads, speeds = _back_out(lambda ref_n, _t: ref_n, 20.0)  # a vehicle on its reference
    assert back.done(len(leads) * 0.01) and not back.gave_up
    assert max(speeds) == pytest.approx(lim.back_out_speed_m_s)
    flown_s = len(leads) * 0.01
    assert flown_s == pytest.approx(1.0 / lim.back_out_speed_m_s + lim.back_out_hover_s, abs=0.05)


def test_a_back_out_never_runs_ahead_of_a_held_vehicle_and_gives_up_when_held() -> None:
    """Tuning draw 25 (tools/why_fail.py): an arm caught on a wall end held the frame while the old
    reference ran 1.3 m ahead at 0.2 m/s; the frame broke free at 1.67 m/s and hit the floor at 95 deg."""
    lim = _limits()
    back, leads, speeds = _back_out(lambda _ref_n, _t: 0.0, 10.0, back_out_held_s=3.0)  # held at the start
    assert max(leads) <= lim.back_out_lead_m + 1e-9
    lead_s = lim.back_out_lead_m / lim.back_out_speed_m_s  # it runs free until it is that far ahead
    assert max(speeds[int(lead_s / 0.01) + 2 :]) == 0.0  # then held back: no feed-forward speed either
    assert back.gave_up and len(leads) * 0.01 == pytest.approx(3.0, abs=0.02)
    # held for 1 s, then it follows: the back-out resumes and gets there
    back, leads, _ = _back_out(lambda ref_n, t: 0.0 if t < 1.0 else ref_n, 20.0, back_out_held_s=3.0)
    assert not back.gave_up and max(leads) <= lim.back_out_lead_m + 1e-9


def test_the_back_out_point_is_a_clearance_before_the_first_fold_never_behind_the_leg_start() -> None:
    start, north = np.zeros(3), np.array([1.0, 0.0, 0.0])
    assert back_out_point(start, north, 2.0, 2.3, 0.41) == pytest.approx([2.0 - 0.41, 0.0, 0.0])
    assert back_out_point(start, north, None, 1.0, 0.41) == pytest.approx([1.0 - 0.41, 0.0, 0.0])
    assert back_out_point(start, north, 0.2, 0.3, 0.41) == pytest.approx([0.0, 0.0, 0.0])


def _tilted(deg: float) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
    half = math.radians(deg) / 2
    return (0.0, 0.0, -0.8), (math.cos(half), math.sin(half), 0.0, 0.0)  # rolled about body x


@pytest.mark.integration
def test_a_tilt_past_the_limit_backs_out_along_the_approach_and_lands_there(tmp_path: Path) -> None:
    tipped_at: list[float] = []

    async def tip(app: OnboardApp, px4: FakeAutopilot, mocap: MockMocapSource, _a: object) -> None:
        await until(lambda: app_flying(app), CONDITION_TIMEOUT_S, "armed offboard flight")
        await until(lambda: app._ref is not None and app._ref.phase == "leg", CONDITION_TIMEOUT_S, "a leg")
        tipped_at.append(time.monotonic())
        mocap._pose_fn = lambda _t: _tilted(70.0)

    f = fly(LONG_MISSION, "abort.crash_tilt_deg=85", scenario=tip, state_dir=tmp_path)
    assert f.status == ExitCode.ABORTED
    assert f.app.mission_result.startswith("aborted: tilt 70 deg beyond 64 deg"), f.app.mission_result
    assert f.app.back_out is not None
    lands = [r.time_s for r in f.px4.commands(mavlink.MAV_CMD_NAV_LAND) if r.time_s > tipped_at[0]]
    assert lands and lands[0] - tipped_at[0] >= f.app.config.abort.back_out_hover_s
    # The back-out's setpoints: to the hover point (here the leg's start: no fold, no progress), not on.
    setpoints = f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196)
    late = [r.msg for r in setpoints if r.time_s > tipped_at[0] + 0.3]
    assert late and all(abs(m.x) < 1e-6 and abs(m.y) < 1e-6 for m in late)
    assert _latch(tmp_path)["reason"] == f.app.mission_result
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)[-1].msg.param1 == 1.0  # no kill: in the air


@pytest.mark.integration
def test_a_crashed_vehicle_is_killed_at_once(tmp_path: Path) -> None:
    async def crash(app: OnboardApp, px4: FakeAutopilot, mocap: MockMocapSource, _a: object) -> None:
        await until(lambda: app_flying(app), CONDITION_TIMEOUT_S, "armed offboard flight")
        mocap._pose_fn = lambda _t: _tilted(80.0)  # at the take-off height: on the floor on its side

    f = fly(LONG_MISSION, scenario=crash, state_dir=tmp_path)
    assert f.status == ExitCode.ABORTED and f.app.killed
    assert f.app.mission_result.startswith("aborted: crashed"), f.app.mission_result
    kills = [r.msg for r in f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) if r.msg.param1 == 0.0]
    assert kills and kills[0].param2 == 21196.0
    assert not f.px4.armed


YIELD_MARGIN_S = 0.3


@pytest.mark.integration
@pytest.mark.parametrize(
    ("custom_mode", "system_status", "verdict"),
    [
        (3 << 16, mavlink.MAV_STATE_ACTIVE, "aborted: the pilot took over (mode POSCTL)"),
        (4 << 16 | 6 << 24, mavlink.MAV_STATE_CRITICAL, "aborted: PX4's failsafe took over (mode AUTO_LAND)"),
    ],
    ids=["pilot-posctl", "px4-failsafe-land"],
)
def test_the_app_yields_to_whoever_takes_the_vehicle_out_of_offboard(
    custom_mode: int, system_status: int, verdict: str, tmp_path: Path
) -> None:
    """No setpoint from one heartbeat after the change on, no mode request, no arm or disarm: the app
    never fights a pilot or PX4's failsafe; its exit status is an abort's and the verdict names who."""
    taken: list[float] = []

    async def take_over(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        flying = lambda: app_flying(app) and app.setpoints_sent > 30  # noqa: E731
        await until(flying, CONDITION_TIMEOUT_S, "offboard flight")
        px4.system_status = system_status
        px4.custom_mode = custom_mode
        taken.append(time.monotonic())
        await until(lambda: not app.streaming, CONDITION_TIMEOUT_S, "the app yielding")
        await asyncio.sleep(1.0)  # long enough for a fighting app to send setpoints and mode requests
        px4.armed = False  # the pilot (or PX4) has landed

    f = fly(LONG_MISSION, STALL_TOLERANT, scenario=take_over, state_dir=tmp_path)
    assert f.status == ExitCode.ABORTED
    assert f.app.mission_result == verdict
    assert _latch(tmp_path)["reason"] == verdict
    setpoints = [r.time_s for r in f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196)]
    assert any(t < taken[0] for t in setpoints), "no offboard flight before the takeover"
    late = [t - taken[0] for t in setpoints if t > taken[0] + HEARTBEAT_PERIOD_S + YIELD_MARGIN_S]
    assert not late, f"{len(late)} setpoints after the takeover, the last {max(late):.2f} s after"
    mode_and_arm = (
        mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_CMD_NAV_LAND, mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    )
    fights = [
        r.msg
        for command in mode_and_arm
        for r in f.px4.commands(command)
        if r.time_s > taken[0]
    ]
    assert not fights, fights
    assert not [r for r in f.px4.messages("SET_MODE") if r.time_s > taken[0]]


@pytest.mark.integration
def test_an_autopilot_that_disarms_in_flight_is_an_abort_never_re_armed(tmp_path: Path) -> None:
    """A reboot (or a kill switch) shows as a heartbeat disarmed out of OFFBOARD: the mission is aborted
    with that reason, latched, and the app neither arms again nor asks for a mode."""
    seen: dict[str, int] = {}

    async def reboot(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: app_flying(app), CONDITION_TIMEOUT_S, "armed offboard flight")
        seen["arms"] = len(px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM))
        seen["modes"] = len(_mode_commands(px4))
        px4.armed = False
        px4.custom_mode = 0  # a fresh boot: no mode chosen yet

    f = fly(LONG_MISSION, scenario=reboot, state_dir=tmp_path)
    assert f.status == ExitCode.ABORTED
    assert f.app.mission_result == "aborted: the autopilot disarmed in flight (rebooted or killed)"
    assert _latch(tmp_path)["reason"] == f.app.mission_result
    assert len(px4_arms := f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)) == seen["arms"], px4_arms
    assert len(_mode_commands(f.px4)) == seen["modes"]


def test_a_held_back_out_lowers_the_vehicle_on_its_leash_to_the_floor_before_the_landing() -> None:
    """Tuning draw 134 of the wide envelope: held at an entrance 0.7 m up, PX4's Land took the frame for
    landed (commanded down, not moving) and disarmed it in the air. Held, the back-out lowers it itself."""
    lim = _limits(back_out_held_s=1.0)
    floor = -0.065  # NED down of the take-off pose
    dt = 0.01

    def fly(sticks: bool) -> tuple[BackOut, list[tuple[float, float, float]]]:
        back = BackOut(0.0, np.array([0.0, 0.0, -0.8]), np.array([-1.0, 0.0, -0.8]), 0.0, 0, lim, floor)
        down, rows = -0.8, []
        for k in range(1, 3000):
            ref = back.update(k * dt, (0.0, 0.0, down))  # held along the line: never moves north or south
            rows.append((down, ref.position_ned_m[2], ref.velocity_ned_m_s[2]))
            if not sticks and back.held:
                down = min(ref.position_ned_m[2], down + 0.1 * dt)  # slides down the walls, slower
            if back.done(k * dt):
                break
        return back, rows

    back, rows = fly(sticks=False)
    assert back.held and back.done(0.0) and not back.gave_up
    lowering = [(d, ref_d, v) for d, ref_d, v in rows if ref_d > -0.8 + 1e-12]
    assert lowering, "never lowered"
    # never more than the leash below the vehicle, never below the floor, no descent fed forward to PX4
    assert all(ref_d - d <= lim.back_out_lead_m + 1e-9 for d, ref_d, _ in lowering)
    assert all(ref_d <= floor and v == 0.0 for _, ref_d, v in lowering)
    assert rows[-1][0] >= floor - lim.back_out_lead_m  # done once within a leash of the floor
    # held by the walls on the way down too: PX4's Land where it is, the last resort
    stuck, rows = fly(sticks=True)
    assert stuck.held and stuck.gave_up
    assert max(ref_d for _, ref_d, _ in rows) <= -0.8 + lim.back_out_lead_m + 1e-9
