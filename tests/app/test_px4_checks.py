"""The app's checks made for real PX4 (issue 26): PX4's reasons, the airframe, the parameters PX4 must not
have written live, the estimate's validity, the arming sequence, the in-flight divergence and the verdict.

Pure parts are tested alone; the sequence runs the app against ``FakeAutopilot`` (which behaves like PX4
SITL where it matters: it arms only in OFFBOARD with setpoints, streams ESTIMATOR_STATUS and EVENTs).
"""

from __future__ import annotations

import asyncio
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.fake_autopilot import SIH_QUADX_AIRFRAME, FakeAutopilot
from app.test_app import CONDITION_TIMEOUT_S, LONG_MISSION, SHORT_MISSION, fly, until
from squeeze_onboard.runtime import preflight
from squeeze_onboard.runtime.app import OnboardApp
from squeeze_onboard.runtime.bridge import Topic
from squeeze_onboard.runtime.config import load_app_config
from squeeze_onboard.runtime.flight_checks import EntranceCrossing, EstimateMonitor, FlightRecord, verdict
from squeeze_onboard.runtime.latch import ExitCode
from squeeze_onboard.runtime.link import EstimatorStatus, GpsOrigin, LocalPosition
from squeeze_onboard.runtime.params import FailsafeParams, FlightCheckParams, MissionSegment
from squeeze_onboard.runtime.px4_reports import (
    ARMING_CHECK_SUMMARY,
    HEALTH_REPORT_SUMMARY,
    Px4Event,
    ReportLog,
    decode_event,
)
from squeeze_onboard.topics import BodyAttitude, MocapPose

CONFIG = Path(__file__).resolve().parents[2] / "config" / "squeeze.yaml"
NO_HEADING = 1 << 24 | 13426421
ARM_DENIED = 1 << 24 | 133277
ARM_DENIED_TEXT = "Arming denied: Resolve system health failures first"
FLAGS_NO_VISION = 229  # what PX4 SITL reported indoors (GPS off) before vision: attitude, vertical only


# ---------------------------------------------------------------------- PX4's reports
def test_an_event_frame_built_as_px4_sends_it_decodes_to_its_text() -> None:
    px4 = FakeAutopilot(0)
    sent: list[bytes] = []
    px4.send_raw = sent.append  # type: ignore[method-assign]
    try:
        px4.send_event(ARM_DENIED, 2)
    finally:
        px4.sock.close()
    event = decode_event(sent[0])
    assert event == Px4Event(ARM_DENIED, 2)
    assert event.text == "Arming denied: Resolve system health failures first"
    assert Px4Event(1 << 24 | 42, 3).text == "PX4 event 0x0100002a"


def test_the_health_report_keeps_its_failing_checks_and_the_refusal_reasons_name_them() -> None:
    log = ReportLog()
    for eid, level in ((ARMING_CHECK_SUMMARY, 8), (NO_HEADING, 3), (1 << 24 | 377561, 6)):
        assert log.add_event(Px4Event(eid, level), 1.0) is None
    assert log.health_failures == ()  # not before the report is complete
    log.add_event(Px4Event(HEALTH_REPORT_SUMMARY, 8), 1.0)
    assert log.health_failures == ("No heading reference",)  # the info-level "no mission" is no failure
    report = log.add_event(Px4Event(ARM_DENIED, 2), 2.0)
    assert report is not None and report.text.startswith("Arming denied")
    assert log.refusal_reasons(1.5) == [
        "Arming denied: Resolve system health failures first",
        "No heading reference",
    ]
    assert log.refusal_reasons(2.5) == ["No heading reference"]


def test_statustext_chunks_are_joined_as_px4_splits_them() -> None:
    log = ReportLog()
    first = "Arming denied: Resolve system health failures firs"  # 50 characters: more follows
    assert log.add_statustext(2, first, 7, 0, 1.0) is None
    report = log.add_statustext(2, "t\t", 7, 1, 1.0)
    assert report is not None and report.text == "Arming denied: Resolve system health failures first"


# ---------------------------------------------------------------------- airframe
def _layout(values: dict[str, tuple[float, int]]) -> list[preflight.RotorLayout]:
    return [
        preflight.RotorLayout(
            values[f"CA_ROTOR{i}_PX"][0], values[f"CA_ROTOR{i}_PY"][0], values[f"CA_ROTOR{i}_KM"][0]
        )
        for i in range(4)
    ]


def test_the_sih_x_quad_is_refused_rotor_by_rotor_and_squeeze_accepted() -> None:
    config = load_app_config(CONFIG)
    expected = preflight.expected_rotor_layout(config.vehicle)
    tol_m, km_tol_m = config.preflight.airframe_position_tolerance_m, config.preflight.airframe_km_tolerance_m
    problems = preflight.airframe_problems(4, _layout(SIH_QUADX_AIRFRAME), expected, tol_m, km_tol_m)
    assert len(problems) == 4
    assert problems[0].startswith(
        "rotor 0: CA_ROTOR0_PX/PY = (1.000, 1.000) m, KM +0.050 m; SQUEEZE's is (0.125"
    )
    assert preflight.airframe_problems(4, expected, expected, tol_m, km_tol_m) == []
    # A rotor spinning the wrong way (KM sign) is another airframe too, wherever it sits.
    flipped = [*expected[:3], replace(expected[3], km_m=-expected[3].km_m)]
    assert [p[:7] for p in preflight.airframe_problems(4, flipped, expected, tol_m, km_tol_m)] == ["rotor 3"]
    assert preflight.airframe_problems(6, [], expected, tol_m, km_tol_m) == [
        "CA_ROTOR_COUNT is 6, SQUEEZE has 4 rotors"
    ]


# ---------------------------------------------------------------------- parameters
@dataclass
class _ParamLink:
    """Just the parameter calls of MavlinkLink, over a dict (what was set is recorded)."""

    values: dict[str, tuple[float, int]]
    gps_origin: Topic[GpsOrigin] = field(default_factory=lambda: Topic("gps_origin"))
    sets: list[str] = field(default_factory=list)

    async def get_param(self, name: str) -> tuple[float, int]:
        return self.values.get(name, (0.0, mavlink.MAV_PARAM_TYPE_REAL32))

    async def set_param(self, name: str, value: float, param_type: int) -> None:
        self.sets.append(name)
        self.values[name] = (value, param_type)


def _indoor_values(**changes: float) -> dict[str, tuple[float, int]]:
    int32, real32 = mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32
    values = {
        "EKF2_EV_CTRL": (15.0, int32),
        "EKF2_HGT_REF": (3.0, int32),
        "EKF2_EV_DELAY": (0.0, real32),
        "COM_OF_LOSS_T": (0.5, real32),
        "COM_OBL_RC_ACT": (4.0, int32),
        "COM_RC_IN_MODE": (4.0, int32),
        "EKF2_GPS_CTRL": (0.0, int32),
        "EKF2_NOAID_TOUT": (5_000_000.0, int32),
        # the shipped config's px4_tuning, already in place
        "MC_RR_INT_LIM": (0.1, real32),
        "MC_PR_INT_LIM": (0.1, real32),
        "MPC_XY_VEL_P_ACC": (3.0, real32),
    }
    for name, value in changes.items():
        values[name] = (value, values[name][1])
    return values


@pytest.mark.parametrize(
    ("values", "origin", "why"),
    [
        (_indoor_values(EKF2_HGT_REF=1.0), True, "PX4 has a GPS origin (GPS_GLOBAL_ORIGIN)"),
        (_indoor_values(EKF2_HGT_REF=1.0, EKF2_GPS_CTRL=7.0), False, "PX4 fuses GPS (EKF2_GPS_CTRL 7)"),
    ],
)
def test_the_height_reference_is_never_changed_while_gps_gives_an_origin(
    values: dict[str, tuple[float, int]], origin: bool, why: str
) -> None:
    link = _ParamLink(values)
    out = asyncio.run(preflight.check_params(link, load_app_config(CONFIG), gps_origin_known=origin))  # type: ignore[arg-type]
    assert link.sets == []
    assert len(out.problems) == 1 and out.problems[0].startswith(
        "EKF2_HGT_REF is 1 (GNSS), expected 3 (vision)"
    )
    assert why in out.problems[0] and "reboot PX4" in out.problems[0]


def test_without_gps_the_height_reference_is_set_and_the_write_recorded() -> None:
    link = _ParamLink(_indoor_values(EKF2_HGT_REF=0.0))
    out = asyncio.run(preflight.check_params(link, load_app_config(CONFIG), gps_origin_known=False))  # type: ignore[arg-type]
    assert out.problems == [] and link.sets == ["EKF2_HGT_REF"] and out.written == ["EKF2_HGT_REF"]


def test_a_boot_only_parameter_is_refused_with_set_and_reboot_never_written() -> None:
    link = _ParamLink(_indoor_values())
    config = load_app_config(CONFIG, ("preflight.ev_delay_ms=12",))
    out = asyncio.run(preflight.check_params(link, config, gps_origin_known=False))  # type: ignore[arg-type]
    assert link.sets == []
    assert out.problems == [
        "EKF2_EV_DELAY is 0, expected 12 (vision delay [ms]): PX4 reads it only at boot, so the app does not "
        "set it; set it on PX4 (param set EKF2_EV_DELAY 12; param save) and reboot PX4"
    ]


# ---------------------------------------------------------------------- estimate
@dataclass
class _EstimateLink:
    estimator_status: Topic[EstimatorStatus] = field(default_factory=lambda: Topic("est"))
    local_position: Topic[LocalPosition] = field(default_factory=lambda: Topic("lpn"))
    attitude: Topic[BodyAttitude] = field(default_factory=lambda: Topic("att"))
    reports: ReportLog = field(default_factory=ReportLog)


def _yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def _estimate_setup(
    now: float, flags: int, px4_position: tuple[float, float, float], px4_yaw_rad: float, status_s: float
) -> tuple[_EstimateLink, Topic[MocapPose]]:
    link = _EstimateLink()
    link.estimator_status.publish(EstimatorStatus(status_s, 1, flags, 0.01, 0.01), status_s)
    link.local_position.publish(LocalPosition(now, px4_position, (0.0, 0.0, 0.0)), now)
    link.attitude.publish(BodyAttitude(now, _yaw_quat(px4_yaw_rad), (0.0, 0.0, 0.0)), now)
    mocap: Topic[MocapPose] = Topic("mocap")
    mocap.publish(MocapPose(now, 1, math.nan, (0.0, 0.0, -0.8), _yaw_quat(0.0), True, 1), now)
    return link, mocap


def test_the_estimate_counts_only_after_the_writes_and_names_what_ekf2_lacks() -> None:
    config = load_app_config(CONFIG)
    now = 10.0
    good = ((0.0, 0.0, -0.8), 0.0)
    link, mocap = _estimate_setup(now, 495, *good, status_s=9.9)
    problems = preflight.estimate_problems(link, mocap, config, now, applied_after_s=9.95)  # type: ignore[arg-type]
    assert problems == ["no ESTIMATOR_STATUS from PX4 since the parameters were applied"]
    assert preflight.estimate_problems(link, mocap, config, now, applied_after_s=9.0) == []  # type: ignore[arg-type]
    link, mocap = _estimate_setup(now, FLAGS_NO_VISION, *good, status_s=now)
    assert preflight.estimate_problems(link, mocap, config, now, 9.0) == [  # type: ignore[arg-type]
        "EKF2 (ESTIMATOR_STATUS flags 229) lacks horizontal velocity, horizontal position (relative)"
    ]


def test_a_free_gyro_heading_or_an_offset_position_does_not_pass() -> None:
    config = load_app_config(CONFIG)
    now = 10.0
    link, mocap = _estimate_setup(now, 495, (0.0, 0.0, -0.8), math.radians(30.0), status_s=now)
    link.reports.add_event(Px4Event(ARMING_CHECK_SUMMARY, 8), now)
    link.reports.add_event(Px4Event(NO_HEADING, 3), now)
    link.reports.add_event(Px4Event(HEALTH_REPORT_SUMMARY, 8), now)
    assert preflight.estimate_problems(link, mocap, config, now, 9.0) == [  # type: ignore[arg-type]
        "PX4 reports No heading reference",
        "PX4's heading is 30.0 deg from mocap's (limit 10.0 deg)",
    ]
    link, mocap = _estimate_setup(now, 495, (0.0, 0.0, 488.2), 0.0, status_s=now)
    assert preflight.estimate_problems(link, mocap, config, now, 9.0) == [  # type: ignore[arg-type]
        "PX4's local position is 489.000 m from mocap (limit 0.100 m)"
    ]


# ---------------------------------------------------------------------- in flight, verdict
def test_the_divergence_must_last_its_time_and_a_good_sample_resets_it() -> None:
    params = FlightCheckParams(estimate_divergence_m=0.25, estimate_divergence_s=0.3)
    monitor = EstimateMonitor(params, 47)
    mocap = (0.0, 0.0, -0.8)
    assert monitor.update(0.0, (0.0, 0.0, 488.0), mocap, 495) is None
    assert monitor.update(0.2, (0.0, 0.0, 488.0), mocap, 495) is None
    assert monitor.update(0.25, mocap, mocap, 495) is None  # back: the clock restarts
    assert monitor.update(0.3, (0.3, 0.0, -0.8), mocap, 495) is None
    why = monitor.update(0.61, (0.3, 0.0, -0.8), mocap, 495)
    assert why == "PX4's local position is 0.30 m from mocap (limit 0.25 m) for 0.31 s"
    lost = EstimateMonitor(params, 47)
    assert lost.update(0.0, mocap, mocap, FLAGS_NO_VISION) is None
    assert (
        lost.update(0.4, mocap, mocap, FLAGS_NO_VISION)
        == "EKF2 lost ESTIMATOR_STATUS flags 10 (has 229) for 0.40 s"
    )


def test_the_verdict_is_done_only_when_every_outcome_is_within_its_limit() -> None:
    params = FlightCheckParams(max_height_error_m=0.5)
    ok = FlightRecord((), 0.1, 0.05, True)
    assert verdict(ok, params, 0.15) == "done"
    assert verdict(replace(ok, largest_height_error_m=74.2), params, 0.15) == (
        "failed: flew 74.20 m above or below its reference (limit 0.50 m)"
    )
    bad = FlightRecord((1,), 0.1, 0.4, False)
    assert verdict(bad, params, 0.15) == (
        "failed: legs [1] ended on timeout, not within the goal tolerance; ended 0.40 m from the goal "
        "(tolerance 0.15 m); still armed after landing"
    )
    assert verdict(replace(ok, final_goal_error_m=math.nan), params, 0.15).startswith("failed: no mocap pose")
    around = replace(ok, widest_entrance_crossing_m=0.27, around_limit_m=0.205)
    assert verdict(around, params, 0.15) == (
        "failed: went around an obstacle: crossed its entrance 0.27 m beside it (more than half the "
        "unfolded frame, 0.205 m)"
    )
    assert verdict(replace(around, widest_entrance_crossing_m=0.2), params, 0.15) == "done"


def test_a_landing_that_climbs_or_drifts_away_is_a_failure() -> None:
    """Real PX4 SITL's passageway seed 1 (s9-px4B), the mocap from the land command to the disarm: down
    from 0.8 m, touched down, climbed to 2.05 m, fell, came to rest 1.4 m away. The app had called it
    done."""
    from squeeze_onboard.runtime.flight_checks import LandingWatch

    landing = LandingWatch((3.04, 0.06, -0.79))
    for n, e, d in (
        (3.05, 0.06, -0.48),
        (3.07, 0.09, -0.13),
        (3.27, 0.31, -0.61),
        (2.97, -0.15, -2.05),
        (3.29, 0.17, -0.2),
        (3.70, 1.32, -0.07),
    ):
        landing.update((n, e, d))
    assert landing.climb_m == pytest.approx(1.26) and landing.drift_m == pytest.approx(1.42, abs=0.01)
    params = FlightCheckParams(max_height_error_m=0.5)
    record = FlightRecord(
        (), 0.15, 0.07, True, landing_climb_m=landing.climb_m, landing_drift_m=landing.drift_m
    )
    assert verdict(record, params, 0.15) == (
        "failed: the landing climbed 1.26 m (tolerance 0.15 m); came to rest 1.42 m from where the landing "
        "began (tolerance 0.15 m)"
    )
    gentle = LandingWatch((3.02, 0.01, -0.80))  # straight down, a 2 cm bounce at the touchdown
    for d in (-0.6, -0.3, -0.07, -0.09, -0.07):
        gentle.update((3.03, 0.02, d))
    assert gentle.climb_m == 0.0 and gentle.drift_m == pytest.approx(0.014, abs=1e-3)
    record = FlightRecord((), 0.1, 0.03, True, landing_climb_m=gentle.climb_m, landing_drift_m=gentle.drift_m)
    assert verdict(record, params, 0.15) == "done"


def test_an_entrance_crossed_beside_the_opening_is_measured_where_the_plane_is_crossed() -> None:
    """Tuning draw 66 (ground truth, NED): the leg runs north from the origin, the entrance is 1.37 m
    north; the frame slid past the wall end and crossed 0.24-0.31 m east of it; later it came back
    across the line behind the entrance (that is no crossing)."""
    crossing = EntranceCrossing((0.0, 0.0), (3.34, 0.0), (1.37, 0.0))
    for n, e in ((0.0, 0.0), (1.0, 0.05), (1.27, 0.171), (1.417, 0.313), (2.0, 0.34), (2.6, -0.14)):
        crossing.update((n, e))
    assert crossing.largest_m == pytest.approx(0.268, abs=1e-3)  # between 1.27 and 1.417 m north
    through = EntranceCrossing((0.0, 0.0), (3.0, 0.0), (0.8, 0.0))
    for n, e in ((0.5, 0.02), (0.79, 0.06), (0.82, 0.07), (0.6, 0.05), (0.9, -0.04)):  # in, back, in again
        through.update((n, e))
    assert through.largest_m == pytest.approx(0.065, abs=0.01)
    turned = EntranceCrossing((0.0, 0.0), (0.0, 2.0), (0.0, 1.0))  # a leg flown east: "beside" is north
    turned.update((0.0, 0.9))
    turned.update((0.3, 1.1))
    assert turned.largest_m == pytest.approx(0.15)  # on the plane, halfway between the two positions


# ---------------------------------------------------------------------- the app against the fake PX4
FAST_RETRIES = (
    "preflight.arm_attempts=3",
    "preflight.arm_retry_period_s=0.1",
    "preflight.estimate_settle_s=0.3",
)


@pytest.mark.integration
def test_arming_is_retried_after_px4_refuses_and_its_reason_is_logged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    def refuse_twice(px4: FakeAutopilot) -> None:
        px4.arm_refusals = 2

    with caplog.at_level(logging.WARNING):
        f = fly(SHORT_MISSION, *FAST_RETRIES, px4_setup=refuse_twice)
    assert f.status == 0 and f.app.mission_result == "done"
    arms = f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(arms) == 3
    offboard = [r for r in f.px4.commands(mavlink.MAV_CMD_DO_SET_MODE) if r.msg.param2 == 6]
    assert offboard[0].time_s < arms[0].time_s  # OFFBOARD first, then arm
    refusals = [r.message for r in caplog.records if "arm refused" in r.message]
    assert refusals == [
        f"arm refused (attempt {i} of 3): TEMPORARILY_REJECTED: {ARM_DENIED_TEXT}" for i in (1, 2)
    ]


@pytest.mark.integration
def test_a_vehicle_that_never_arms_ends_with_px4s_reason_and_exit_status_2() -> None:
    def refuse_always(px4: FakeAutopilot) -> None:
        px4.arm_refusals = 1000

    f = fly(SHORT_MISSION, *FAST_RETRIES, px4_setup=refuse_always)
    assert f.status == 2
    assert f.app.mission_result == (
        "preflight failed: PX4 refused to arm 3 times; last: TEMPORARILY_REJECTED: "
        "Arming denied: Resolve system health failures first"
    )
    assert f.app.streaming is False


@pytest.mark.integration
def test_an_x_quad_airframe_is_refused_and_gets_no_geometry() -> None:
    f = fly(SHORT_MISSION, px4_params=dict(SIH_QUADX_AIRFRAME))
    assert f.status == 2 and "not the SQUEEZE airframe" in f.app.mission_result
    assert "rotor 0: CA_ROTOR0_PX/PY = (1.000, 1.000) m" in f.app.mission_result
    assert [r for r in f.px4.messages("PARAM_SET") if r.msg.param_id.startswith("CA_")] == []
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []


@pytest.mark.integration
def test_an_estimate_without_vision_fused_is_waited_for_then_refused() -> None:
    def no_vision(px4: FakeAutopilot) -> None:
        px4.estimator_flags = FLAGS_NO_VISION

    f = fly(SHORT_MISSION, "preflight.estimate_timeout_s=1.0", px4_setup=no_vision)
    assert f.status == 2
    assert f.app.mission_result == (
        "preflight failed: PX4's estimate not ready after 1.0 s: EKF2 (ESTIMATOR_STATUS flags 229) lacks "
        "horizontal velocity, horizontal position (relative)"
    )
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []


@pytest.mark.integration
def test_a_leg_that_never_reaches_its_goal_is_a_failure_not_done() -> None:
    # The mock mocap never moves: the reference reaches the end of this short leg, the vehicle does not.
    short_leg = replace(
        SHORT_MISSION,
        segments=(MissionSegment(to_enu_m=(0.0, 0.4, 0.8), speed_m_s=0.5),),
        leg_timeout_margin_s=0.0,
    )
    f = fly(short_leg)
    assert f.status == 1
    assert f.app.mission_result == (
        "failed: legs [0] ended on timeout, not within the goal tolerance; "
        "ended 0.40 m from the goal (tolerance 0.15 m)"
    )
    assert f.px4.commands(mavlink.MAV_CMD_NAV_LAND)  # it still lands


@pytest.mark.integration
def test_a_jump_of_px4s_local_z_mid_flight_stops_the_setpoints_and_lands() -> None:
    async def jump(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: px4.armed and app.setpoints_sent > 30, CONDITION_TIMEOUT_S, "flying")
        px4.local_position_ned_m = (0.0, 0.0, 488.2)  # EKF2_HGT_REF switched live with a GPS origin
        await until(lambda: not app.streaming, CONDITION_TIMEOUT_S, "streaming stopped")

    f = fly(LONG_MISSION, scenario=jump)
    assert f.status == ExitCode.ABORTED
    assert f.app.mission_result.startswith(
        "aborted: PX4's estimate diverged from mocap: PX4's local position is 489.00 m from mocap"
    )
    assert f.px4.commands(mavlink.MAV_CMD_NAV_LAND)
    # before the abort the app told EKF2 to reset to the vision (ODOMETRY reset_counter), which this
    # autopilot ignored
    assert max(r.msg.reset_counter for r in f.px4.messages("ODOMETRY")) >= 1


def _reset_counters(px4: FakeAutopilot) -> list[int]:
    return [r.msg.reset_counter for r in px4.messages("ODOMETRY")]


@pytest.mark.integration
def test_an_estimate_beyond_the_divergence_limit_gets_a_vision_reset_and_the_flight_goes_on(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """Real PX4 SITL's EKF2, after a hard touchdown, rejected every vision sample (beyond its innovation
    gate) and flew its own sinking estimate up 2 m into a crash. PX4's estimate 0.6 m off the mocap: the
    app changes ODOMETRY's reset_counter within estimate_reset_hold_s; an EKF2 that resets to the vision
    then (as PX4's does) agrees again, and the flight is not aborted."""
    offset_at: list[float] = []

    async def diverge_then_reset(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: px4.armed and app.setpoints_sent > 30, CONDITION_TIMEOUT_S, "flying")
        good = px4.local_position_ned_m
        px4.local_position_ned_m = (good[0], good[1], good[2] + 0.6)
        offset_at.append(time.monotonic())
        await until(lambda: any(_reset_counters(px4)), CONDITION_TIMEOUT_S, "a vision reset")
        px4.local_position_ned_m = good  # EKF2 set its position to the vision's

    with caplog.at_level(logging.WARNING, logger="squeeze_onboard"):
        f = fly(replace(SHORT_MISSION, hover_s=3.0), scenario=diverge_then_reset)
    assert f.status == 0 and f.app.mission_result == "done"
    resets = [r.getMessage() for r in caplog.records if "EKF2 reset to the vision" in r.getMessage()]
    assert len(resets) == 1 and resets[0].startswith("PX4's estimate 0.60 m from the mocap"), resets
    first = next(r for r in f.px4.messages("ODOMETRY") if r.msg.reset_counter == 1)
    hold_s = f.app.config.failsafe.estimate_reset_hold_s
    assert first.time_s - offset_at[0] < hold_s + 0.1  # both time.monotonic()
    assert set(_reset_counters(f.px4)) == {0, 1}


def test_a_vehicle_lagging_its_climb_is_not_off_its_reference_but_one_above_it_is() -> None:
    from squeeze_onboard.runtime.flight_checks import height_error_m

    # reference at 0.8 m up, vehicle still at 0.1 m (PX4 spooling up): no error while climbing
    assert height_error_m(-0.1, -0.8, climbing=True) == 0.0
    assert height_error_m(-0.1, -0.8, climbing=False) == pytest.approx(0.7)
    # 75 m up against a 0.8 m reference counts in every phase
    assert height_error_m(-75.0, -0.8, climbing=True) == pytest.approx(74.2)
    assert height_error_m(-75.0, -0.8, climbing=False) == pytest.approx(74.2)


def test_a_pose_repeated_bit_for_bit_is_frozen_but_a_jittering_one_is_not() -> None:
    from squeeze_onboard.runtime.flight_checks import FrozenPoseDetector

    frozen = FrozenPoseDetector(0.1)
    q = (1.0, 0.0, 0.0, 0.0)
    t = 0.0
    for k in range(30):  # a tracked body: sub-millimetre jitter on every frame, never frozen
        t = k / 120.0
        assert not frozen.update(t, (0.5 + 1e-5 * (k % 3), 0.0, -0.8), q)
    seen = [frozen.update(t + k / 120.0, (0.5, 0.0, -0.8), q) for k in range(1, 30)]
    assert not any(seen[:11]) and all(seen[13:])  # frozen once 0.1 s (12 frames) passed unchanged
    assert not frozen.update(t + 0.3, (0.5001, 0.0, -0.8), q)  # it moved: live again
    assert not any(FrozenPoseDetector(0.0).update(k / 120.0, (0.0, 0.0, 0.0), q) for k in range(50))


# ---------------------------------------------------------------------------- a frozen pose that jitters
MOCAP_HZ, PX4_ATTITUDE_HZ = 120.0, 50.0


def _rolled(deg: float) -> tuple[float, float, float, float]:
    half = math.radians(deg) / 2.0
    return (math.cos(half), math.sin(half), 0.0, 0.0)


def _still_pose_flags(
    tilt_deg: Callable[[float], float],
    duration_s: float,
    *,
    frozen_from_s: float = math.inf,
    mocap_lead_s: float = 0.0,
    noise_deg: float = 0.05,
    px4_gap_s: tuple[float, float] = (math.inf, math.inf),
) -> list[tuple[float, bool]]:
    """(time, still) per mocap frame: the frame rolls by ``tilt_deg(t)``; PX4 reports it at 50 Hz, the
    mocap at 120 Hz ``mocap_lead_s`` earlier (the streams' latency difference) with ``noise_deg`` of
    attitude noise; from ``frozen_from_s`` on the mocap repeats its last pose plus fresh noise; no PX4
    attitude arrives within ``px4_gap_s`` (the link lost)."""
    from squeeze_onboard.runtime.flight_checks import StillPoseDetector

    fs = FailsafeParams()
    detector = StillPoseDetector(
        fs.mocap_still_window_s, fs.mocap_still_turn_rad, fs.mocap_still_ratio, fs.mocap_frozen_s
    )
    rng = np.random.default_rng(7)
    out: list[tuple[float, bool]] = []
    next_px4 = 0.0
    held = tilt_deg(0.0)
    for k in range(round(duration_s * MOCAP_HZ)):
        t = k / MOCAP_HZ
        while next_px4 <= t:
            if not px4_gap_s[0] <= next_px4 < px4_gap_s[1]:
                detector.update_autopilot(next_px4, _rolled(tilt_deg(next_px4)))
            next_px4 += 1.0 / PX4_ATTITUDE_HZ
        if t < frozen_from_s:
            held = tilt_deg(t + mocap_lead_s)
        out.append((t, detector.update(t, _rolled(held + rng.normal(0.0, noise_deg)))))
    return out


@pytest.mark.parametrize("lead_s", [-0.03, 0.0, 0.03])
def test_a_live_pose_is_never_still_in_hover_nor_in_fast_swings_whatever_the_latency_difference(
    lead_s: float,
) -> None:
    def hover(t: float) -> float:  # a 1 deg wobble at 2 Hz
        return math.sin(2 * math.pi * 2.0 * t)

    def strikes(t: float) -> float:  # 20 deg swings at 3 Hz: up to 380 deg/s, as wall strikes give
        return 20.0 * math.sin(2 * math.pi * 3.0 * t)

    for tilt in (hover, strikes):
        assert not any(still for _, still in _still_pose_flags(tilt, 10.0, mocap_lead_s=lead_s))


@pytest.mark.parametrize("gap_s", [0.6, 1.5, 5.0])
def test_a_live_pose_is_not_still_when_px4s_attitude_comes_back_after_a_link_outage(gap_s: float) -> None:
    """The frame leans over slowly (0.8 deg/s, as a landing drifts) while PX4's attitude is lost for
    ``gap_s``: the first samples after the gap span the outage, and the live mocap, which turned alike over
    that span, is not called still (the 5 s link loss of the fault matrix once was)."""

    def drift(t: float) -> float:
        return 0.8 * t + 0.3 * math.sin(2 * math.pi * 2.0 * t)

    frames = _still_pose_flags(drift, 12.0, px4_gap_s=(3.0, 3.0 + gap_s))
    assert not any(still for _, still in frames)


def test_a_frozen_pose_with_noise_on_it_is_still_once_the_frame_turns() -> None:
    fs = FailsafeParams()

    def manoeuvre(t: float) -> float:  # hover, then from 3 s a 10 deg/s roll
        return 0.3 * math.sin(2 * math.pi * 2.0 * t) + (10.0 * (t - 3.0) if t > 3.0 else 0.0)

    frames = _still_pose_flags(manoeuvre, 6.0, frozen_from_s=1.0)
    flagged = [t for t, still in frames if still]
    # Frozen in a hover (0.6 deg of wobble): nothing to compare with, nothing said ...
    assert not [t for t in flagged if t < 3.0]
    # ... until the frame has turned mocap_still_turn_deg within a window, then held mocap_frozen_s.
    turned_s = 3.0 + math.degrees(fs.mocap_still_turn_rad) / 10.0
    assert flagged and turned_s <= flagged[0] <= turned_s + fs.mocap_frozen_s + 0.1
    assert all(still for t, still in frames if t > flagged[0])
    # The same manoeuvre with the mocap live: never still.
    assert not any(still for _, still in _still_pose_flags(manoeuvre, 6.0))


@pytest.mark.integration
def test_a_still_mocap_pose_while_px4_rolls_is_frozen_mocap_loss(caplog: pytest.LogCaptureFixture) -> None:
    """The mock mocap stands still with 1e-5 m of jitter on every frame (never repeated bit for bit)
    while PX4's attitude rolls at 10 deg/s: the pose is frozen, vision stops, the mission is aborted."""
    rolled: list[float] = []

    async def roll(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: app._armed_by_us and app.streaming, CONDITION_TIMEOUT_S, "offboard flight")
        assert app.config.mocap.mock_jitter_m > 0.0
        t0 = asyncio.get_running_loop().time()
        while app.streaming:
            deg = 10.0 * (asyncio.get_running_loop().time() - t0)
            assert deg < 30.0, "the still pose was never found"
            px4.attitude_wxyz = _rolled(deg)
            rolled.append(deg)
            await asyncio.sleep(0.01)

    with caplog.at_level(logging.ERROR, logger="squeeze_onboard"):
        f = fly(LONG_MISSION, "preflight.offboard_loss_timeout_s=3.0", scenario=roll)
    assert f.app.mission_result == "aborted: mocap lost"
    logged = [r.getMessage() for r in caplog.records if "mocap pose not trusted" in r.getMessage()]
    assert logged and "PX4's IMU" in logged[0]
    turn_deg = math.degrees(f.app.config.failsafe.mocap_still_turn_rad)
    assert turn_deg <= rolled[-1] <= turn_deg + 10.0 * 1.0  # found within ~1 s of having turned enough


@pytest.mark.integration
def test_a_still_pose_once_found_stays_mocap_loss_when_the_frame_stops_turning() -> None:
    """PX4 rolls until the still pose is found, then holds still: the loss must not lapse (a still pose
    comes and goes with the frame's motion), so the mocap-loss grace (1 s here, longer than the
    detector's window) runs out and the mission is aborted."""
    held: list[bool] = []

    async def roll_then_hold(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: app._armed_by_us and app.streaming, CONDITION_TIMEOUT_S, "offboard flight")
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while not app._mocap_frozen:
            deg = 10.0 * (loop.time() - t0)
            assert deg < 30.0, "the still pose was never found"
            px4.attitude_wxyz = _rolled(deg)
            await asyncio.sleep(0.01)
        while app.streaming and loop.time() - t0 < 10.0:  # the attitude now stays where it is
            held.append(app._mocap_frozen)
            await asyncio.sleep(0.01)

    f = fly(
        LONG_MISSION,
        "preflight.offboard_loss_timeout_s=3.0",
        "failsafe.mocap_loss_grace_s=1.0",
        scenario=roll_then_hold,
    )
    assert f.app.mission_result == "aborted: mocap lost"
    assert held and all(held)


# ---------------------------------------------------------------------------- a pose that jumps
FULL_THRUST_ACCEL_M_S2 = 4 * 6.0 / 1.09 + 9.81  # the shipped vehicle's full thrust and gravity


def test_a_pose_jump_is_found_but_hover_noise_swings_strikes_and_dropouts_are_not() -> None:
    from squeeze_onboard.runtime.flight_checks import PoseJumpDetector

    rng = np.random.default_rng(3)
    det = PoseJumpDetector(0.05, FULL_THRUST_ACCEL_M_S2)
    t, x, v = 0.0, 0.0, 1.0
    for k in range(600):  # 1 m/s forward with 0.3 mm noise, a wall strike at k = 200 (1 m/s -> 0.2 m/s)
        # within one frame), a 0.2 s dropout at k = 400, stamps jittered by 2 ms
        dt = 0.2 if k == 400 else 1.0 / 120.0
        t += dt
        v = 0.2 if k == 200 else v
        x += v * dt
        stamp = t + rng.uniform(-0.002, 0.002)
        assert not det.update(stamp, (x + rng.normal(0, 3e-4), rng.normal(0, 3e-4), -0.8)), k
    assert det.update(t + 1 / 120.0, (x + 0.2 / 120.0, 0.3, -0.8))  # the marker set re-labelled 0.3 m east
    assert det.jump_m == pytest.approx(0.3, abs=0.01)  # from the last accepted frame
    assert det.update(t + 2 / 120.0, (x + 0.4 / 120.0, 0.3, -0.8))  # and it stays off
    off = PoseJumpDetector(0.0, FULL_THRUST_ACCEL_M_S2)
    assert not any(off.update(k / 120.0, (0.0, 0.3 * (k % 2), 0.0)) for k in range(10))


@pytest.mark.integration
def test_a_mocap_jump_in_flight_is_mocap_loss_for_the_rest_of_the_flight(
    caplog: pytest.LogCaptureFixture,
) -> None:
    """The mock mocap's pose moves 0.3 m east between two frames while flying: no setpoint chases it,
    the mission is aborted for mocap loss (and the pose is not trusted again)."""

    async def jump(app: OnboardApp, _px4: FakeAutopilot, mocap: object, _a: object) -> None:
        await until(lambda: app._armed_by_us and app.streaming, CONDITION_TIMEOUT_S, "offboard flight")
        hover = mocap._pose_fn  # type: ignore[attr-defined]

        def jumped(t: float) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
            (n, e, d), q = hover(t)
            return (n, e + 0.3, d), q

        mocap.set_pose_function(jumped)  # type: ignore[attr-defined]

    with caplog.at_level(logging.ERROR, logger="squeeze_onboard"):
        f = fly(LONG_MISSION, "preflight.offboard_loss_timeout_s=3.0", scenario=jump)
    assert f.app.mission_result == "aborted: mocap lost"
    logged = [r.getMessage() for r in caplog.records if "mocap pose not trusted" in r.getMessage()]
    assert logged and "jumped 0.30 m" in logged[0], logged
