"""Preflight: the autopilot is there and flies the SQUEEZE airframe, its parameters are what an indoor,
mocap-fed flight needs (checked, or set where that is safe), mocap and both arm IMUs are live, and
PX4's own estimate is valid and agrees with mocap once PX4 has acted on the parameter writes.

What real PX4 (SITL, main 2026) showed and this module follows:

* PX4 keeps sending LOCAL_POSITION_NED while its horizontal estimate is invalid, so validity is read
  from ESTIMATOR_STATUS's flags (EKF2's solution status), not from the message's presence;
* a PARAM_VALUE echo comes before EKF2 has acted on the write, so the estimate counts only from the
  first ESTIMATOR_STATUS after the last write, and must agree with mocap for ``estimate_settle_s``;
* EKF2_HGT_REF takes effect at once: changed to vision while GNSS was the reference with a GPS origin,
  local z jumped by the site's altitude (+489 m). It is never written while PX4 has a GPS origin or
  fuses GPS; the user is told to set it and reboot;
* parameters PX4 reads only at boot (``reboot_required`` in its metadata, e.g. EKF2_EV_DELAY) are
  checked, never set: writing them would change nothing until a reboot;
* PX4 accepts any CA_ROTOR* geometry, also the app's on another airframe (SIH's X quad at +-1 m): the
  rotor count and layout are compared with the vehicle model before anything is pushed.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from squeeze_onboard.errors import CommandError, PreflightError
from squeeze_onboard.model.geometry import ROTOR_YAW_SIGNS_T, mass_properties
from squeeze_onboard.model.rotations import quat_to_euler_zyx

if TYPE_CHECKING:
    from squeeze_onboard.model.params import VehicleParams
    from squeeze_onboard.runtime.app import OnboardApp
    from squeeze_onboard.runtime.bridge import Topic
    from squeeze_onboard.runtime.config import AppConfig
    from squeeze_onboard.runtime.link import MavlinkLink
    from squeeze_onboard.topics import MocapPose

log = logging.getLogger(__name__)

PARAM_TYPE_INT32 = 6
US_PER_S = 1_000_000  # PX4 time parameters (EKF2_NOAID_TOUT) are in microseconds
PARAM_TYPE_REAL32 = 9
POLL_S = 0.02
MSG_ID_ATTITUDE_QUATERNION = 31
MSG_ID_HIGHRES_IMU = 105
MSG_ID_GPS_GLOBAL_ORIGIN = 49
MSG_ID_ESTIMATOR_STATUS = 230
IMU_STREAM_HZ = 50.0  # HIGHRES_IMU (the blind stop): PX4's onboard-link default, asked for all the same
BODY_RATE_STREAM_HZ = 200.0  # the arm-angle estimator subtracts body yaw rate at the IMUs' ~200 Hz
ESTIMATE_MAX_AGE_S = 0.5  # PX4 sends LOCAL_POSITION_NED at 30 Hz and ATTITUDE_QUATERNION at 50 Hz
ROTOR_COUNT = 4
# PX4 parameters read only at boot ("reboot_required" in PX4 main's parameter metadata), of those an
# indoor set-up may name. EKF2_HGT_REF is listed there too, but real PX4 applies it at once (see above).
REBOOT_REQUIRED_PARAMS = frozenset(
    {
        "EKF2_EV_DELAY",
        "EKF2_DELAY_MAX",
        "EKF2_MAG_TYPE",
        "EKF2_MAG_DELAY",
        "EKF2_BARO_DELAY",
        "EKF2_OF_DELAY",
        "EKF2_RNG_DELAY",
        "EKF2_ASP_DELAY",
        "EKF2_AVEL_DELAY",
        "EKF2_DECL_TYPE",
        "EKF2_MULTI_IMU",
        "EKF2_MULTI_MAG",
        "EKF2_ANGERR_INIT",
        "EKF2_ABIAS_INIT",
        "EKF2_GBIAS_INIT",
        "EKF2_REQ_GPS_H",
        "COM_ARM_ON_BOOT",
        "COM_HOME_EN",
        "SYS_AUTOSTART",
    }
)
HGT_REF_NAMES = {0: "barometer", 1: "GNSS", 2: "range sensor", 3: "vision"}
ESTIMATOR_FLAG_NAMES = {
    1: "attitude",
    2: "horizontal velocity",
    4: "vertical velocity",
    8: "horizontal position (relative)",
    16: "horizontal position (absolute)",
    32: "vertical position (absolute)",
    64: "vertical position (above ground)",
    128: "constant position mode",
    256: "predicted horizontal position (relative)",
    512: "predicted horizontal position (absolute)",
    1024: "GPS glitch",
    2048: "accelerometer error",
}
# PX4's arming checks that say its estimate is not ready yet (px4_reports.KNOWN_EVENTS' texts).
ESTIMATE_HEALTH_FAILURES = frozenset(
    {
        "No heading reference",
        "Heading estimate invalid",
        "Horizontal position unstable",
        "Horizontal velocity unstable",
        "Vertical velocity unstable",
        "Height estimate not stable",
        "Position estimate has low accuracy",
        "Waiting for estimator to initialize",
    }
)


@dataclass(frozen=True, slots=True)
class ExpectedParam:
    name: str
    value: float
    param_type: int | None  # None: the type the autopilot reports for it
    why: str


def expected_params(config: AppConfig) -> list[ExpectedParam]:
    """The PX4 parameters an indoor, mocap-fed, offboard-controlled flight depends on (PX4_FACTS)."""
    p = config.preflight
    return [
        ExpectedParam("EKF2_EV_CTRL", p.ev_ctrl, PARAM_TYPE_INT32, "fuse vision position, velocity, yaw"),
        ExpectedParam("EKF2_HGT_REF", p.hgt_ref, PARAM_TYPE_INT32, "vision as the height reference"),
        ExpectedParam("EKF2_EV_DELAY", p.ev_delay_ms, PARAM_TYPE_REAL32, "vision delay [ms]"),
        ExpectedParam("COM_OF_LOSS_T", p.offboard_loss_timeout_s, PARAM_TYPE_REAL32, "offboard-loss timeout"),
        ExpectedParam("COM_OBL_RC_ACT", p.offboard_loss_action, PARAM_TYPE_INT32, "offboard-loss action"),
        ExpectedParam("COM_RC_IN_MODE", p.rc_in_mode, PARAM_TYPE_INT32, "no RC indoors"),
        ExpectedParam(
            "EKF2_NOAID_TOUT",
            round(p.noaid_timeout_s * US_PER_S),
            PARAM_TYPE_INT32,
            "dead reckoning without vision",
        ),
        *(ExpectedParam(name, value, None, "preflight.px4_tuning") for name, value in p.px4_tuning_values()),
    ]


def _matches(actual: float, want: float, param_type: int) -> bool:
    if param_type == PARAM_TYPE_INT32:
        return int(actual) == int(want)
    return math.isclose(actual, want, rel_tol=1e-6, abs_tol=1e-6)


def _reboot_message(name: str, value: float) -> str:
    return f"set it on PX4 (param set {name} {value:g}; param save) and reboot PX4"


def _hgt_ref_name(value: float) -> str:
    return f"{int(value)} ({HGT_REF_NAMES.get(int(value), 'unknown')})"


@dataclass(slots=True)
class ParamOutcome:
    problems: list[str]
    written: list[str]


async def check_params(link: MavlinkLink, config: AppConfig, *, gps_origin_known: bool) -> ParamOutcome:
    """Read each expected parameter; set it (policy 'set', where that is safe) or report it."""
    policy = config.preflight.param_policy
    out = ParamOutcome([], [])
    if policy == "ignore":
        return out
    for exp in expected_params(config):
        try:
            actual, reported_type = await link.get_param(exp.name)
        except CommandError as exc:
            out.problems.append(str(exc))
            continue
        param_type = reported_type if exp.param_type is None else exp.param_type
        if _matches(actual, exp.value, param_type):
            continue
        if exp.name in REBOOT_REQUIRED_PARAMS:
            out.problems.append(
                f"{exp.name} is {actual:g}, expected {exp.value:g} ({exp.why}): PX4 reads it only at "
                f"boot, so the app does not set it; {_reboot_message(exp.name, exp.value)}"
            )
            continue
        if policy == "check":
            out.problems.append(f"{exp.name} is {actual:g}, expected {exp.value:g} ({exp.why})")
            continue
        if exp.name == "EKF2_HGT_REF":
            why_not = await _height_reference_unsafe(link, gps_origin_known)
            if why_not:
                out.problems.append(
                    f"EKF2_HGT_REF is {_hgt_ref_name(actual)}, expected {_hgt_ref_name(exp.value)}, and "
                    f"{why_not}: PX4 applies a new height reference at once and moves its local z by the "
                    "origin's altitude (+489 m seen on PX4 SITL), so the app does not set it; turn GPS "
                    f"fusion off (EKF2_GPS_CTRL 0), {_reboot_message(exp.name, exp.value)}"
                )
                continue
        try:
            await link.set_param(exp.name, exp.value, param_type)
        except CommandError as exc:
            out.problems.append(str(exc))
            continue
        out.written.append(exp.name)
        log.info("set %s = %g (was %g): %s", exp.name, exp.value, actual, exp.why)
    return out


async def _height_reference_unsafe(link: MavlinkLink, gps_origin_known: bool) -> str:
    """Why changing EKF2_HGT_REF now would move PX4's local z ('' if it would not)."""
    if gps_origin_known:
        return "PX4 has a GPS origin (GPS_GLOBAL_ORIGIN)"
    try:
        gps_ctrl, _ = await link.get_param("EKF2_GPS_CTRL")
    except CommandError as exc:
        return f"EKF2_GPS_CTRL could not be read ({exc})"
    if int(gps_ctrl) != 0:
        return f"PX4 fuses GPS (EKF2_GPS_CTRL {int(gps_ctrl)})"
    return ""


# ---------------------------------------------------------------------- airframe
@dataclass(frozen=True, slots=True)
class RotorLayout:
    """One rotor as PX4's CA_ROTOR{i}_PX/PY [m, FRD, from the CG] and _KM [m, + for CCW]."""

    px_m: float
    py_m: float
    km_m: float


def expected_rotor_layout(vehicle: VehicleParams) -> list[RotorLayout]:
    """The unfolded SQUEEZE as PX4's rotors 0..3 (the paper's motors 1..4): positions from the CG and
    the yaw moment per newton, whose sign is the rotor's (-1)^i of eq. (torque)."""
    props = mass_properties(vehicle, vehicle.beta_unfolded_rad, vehicle.beta_unfolded_rad)
    return [
        RotorLayout(float(p[0]), float(p[1]), sign * vehicle.yaw_moment_coeff_m)
        for p, sign in zip(props.rotor_positions_cg_m, ROTOR_YAW_SIGNS_T, strict=True)
    ]


def airframe_problems(
    rotor_count: int,
    actual: Sequence[RotorLayout],
    expected: Sequence[RotorLayout],
    position_tolerance_m: float,
    km_tolerance_m: float,
) -> list[str]:
    """Pure: what differs between the autopilot's rotors and the vehicle's, rotor by rotor."""
    if rotor_count != len(expected):
        return [f"CA_ROTOR_COUNT is {rotor_count}, SQUEEZE has {len(expected)} rotors"]
    problems = []
    for i, (a, e) in enumerate(zip(actual, expected, strict=True)):
        off_m = math.hypot(a.px_m - e.px_m, a.py_m - e.py_m)
        if off_m > position_tolerance_m or abs(a.km_m - e.km_m) > km_tolerance_m:
            problems.append(
                f"rotor {i}: CA_ROTOR{i}_PX/PY = ({a.px_m:.3f}, {a.py_m:.3f}) m, KM {a.km_m:+.3f} m; "
                f"SQUEEZE's is ({e.px_m:.3f}, {e.py_m:.3f}) m, KM {e.km_m:+.3f} m "
                f"(tolerance {position_tolerance_m:.3f} m, {km_tolerance_m:.3f} m)"
            )
    return problems


async def check_airframe(link: MavlinkLink, config: AppConfig) -> list[str]:
    """Read CA_ROTOR_COUNT and CA_ROTOR{i}_PX/PY/KM and compare them with the vehicle model."""
    p = config.preflight
    expected = expected_rotor_layout(config.vehicle)
    try:
        count, _ = await link.get_param("CA_ROTOR_COUNT")
        if int(count) != len(expected):
            return airframe_problems(int(count), [], expected, 0.0, 0.0)
        actual = []
        for i in range(len(expected)):
            px, _ = await link.get_param(f"CA_ROTOR{i}_PX")
            py, _ = await link.get_param(f"CA_ROTOR{i}_PY")
            km, _ = await link.get_param(f"CA_ROTOR{i}_KM")
            actual.append(RotorLayout(px, py, km))
    except CommandError as exc:
        return [f"the rotor layout could not be read: {exc}"]
    return airframe_problems(
        int(count), actual, expected, p.airframe_position_tolerance_m, p.airframe_km_tolerance_m
    )


# ---------------------------------------------------------------------- estimate
def _wrap_pi(angle_rad: float) -> float:
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def missing_flags(flags: int, required: int) -> list[str]:
    """Names of the ESTIMATOR_STATUS flags in ``required`` that ``flags`` lacks."""
    missing = required & ~flags
    return [name for bit, name in ESTIMATOR_FLAG_NAMES.items() if missing & bit]


def estimate_problems(
    link: MavlinkLink,
    mocap: Topic[MocapPose],
    config: AppConfig,
    now_s: float,
    applied_after_s: float,
) -> list[str]:
    """Why PX4's estimate is not (yet) what the flight needs, now; [] when it is.

    Counts only ESTIMATOR_STATUS and LOCAL_POSITION_NED received after ``applied_after_s`` (the last
    parameter write's echo), so a write PX4 has not acted on cannot pass the check.
    """
    p = config.preflight
    problems: list[str] = []
    if p.estimator_flags_required:
        status = link.estimator_status.latest
        if status is None or status.timestamp_s <= applied_after_s:
            problems.append("no ESTIMATOR_STATUS from PX4 since the parameters were applied")
        else:
            lacks = missing_flags(status.value.flags, p.estimator_flags_required)
            if lacks:
                problems.append(
                    f"EKF2 (ESTIMATOR_STATUS flags {status.value.flags}) lacks {', '.join(lacks)}"
                )
    failing = [t for t in link.reports.health_failures if t in ESTIMATE_HEALTH_FAILURES]
    if failing:
        problems.append("PX4 reports " + ", ".join(failing))
    pose = mocap.fresh(now_s, config.failsafe.mocap_timeout_s)
    est = link.local_position.latest
    if pose is None:
        problems.append("no live mocap")
    elif est is None or est.timestamp_s <= applied_after_s or now_s - est.timestamp_s > ESTIMATE_MAX_AGE_S:
        problems.append("no fresh LOCAL_POSITION_NED from PX4")
    else:
        err = np.asarray(est.value.position_ned_m) - np.asarray(pose.position_ned_m)
        err_m = float(np.linalg.norm(err))
        if err_m > p.estimate_max_error_m:
            problems.append(
                f"PX4's local position is {err_m:.3f} m from mocap (limit {p.estimate_max_error_m:.3f} m)"
            )
    att = link.attitude.fresh(now_s, ESTIMATE_MAX_AGE_S)
    if pose is not None:
        if att is None:
            problems.append("no fresh ATTITUDE_QUATERNION from PX4")
        else:
            yaw_px4 = quat_to_euler_zyx(np.asarray(att.quat_ned_frd_wxyz))[2]
            yaw_mocap = quat_to_euler_zyx(np.asarray(pose.quat_ned_frd_wxyz))[2]
            err_rad = abs(_wrap_pi(yaw_px4 - yaw_mocap))
            if err_rad > p.estimate_max_heading_error_rad:
                problems.append(
                    f"PX4's heading is {math.degrees(err_rad):.1f} deg from mocap's (limit "
                    f"{math.degrees(p.estimate_max_heading_error_rad):.1f} deg)"
                )
    return problems


async def wait_for_estimate(
    link: MavlinkLink,
    mocap: Topic[MocapPose],
    config: AppConfig,
    clock: Callable[[], float],
    applied_after_s: float,
) -> None:
    """Until ``estimate_problems`` has been empty for ``estimate_settle_s``; PreflightError naming what
    was still missing after ``estimate_timeout_s``."""
    p = config.preflight
    deadline = clock() + p.estimate_timeout_s
    good_since: float | None = None
    problems: list[str] = []
    while True:
        now = clock()
        problems = estimate_problems(link, mocap, config, now, applied_after_s)
        if problems:
            good_since = None
        elif good_since is None:
            good_since = now
        elif now - good_since >= p.estimate_settle_s:
            return
        if now > deadline:
            what = "; ".join(problems) or "it did not stay settled"
            raise PreflightError(f"PX4's estimate not ready after {p.estimate_timeout_s:.1f} s: {what}")
        await asyncio.sleep(POLL_S)


# ---------------------------------------------------------------------- the sequence
async def wait_until(
    condition: Callable[[], bool], timeout_s: float, clock: Callable[[], float], what: str
) -> None:
    deadline = clock() + timeout_s
    while not condition():
        if clock() > deadline:
            raise PreflightError(f"{what} (waited {timeout_s:.1f} s)")
        await asyncio.sleep(POLL_S)


async def _gps_origin_known(link: MavlinkLink) -> bool:
    """Ask PX4 for GPS_GLOBAL_ORIGIN (it answers DENIED without one, as SITL does with GPS off)."""
    try:
        await link.request_message(MSG_ID_GPS_GLOBAL_ORIGIN)
    except CommandError as exc:
        log.warning("GPS_GLOBAL_ORIGIN not answered: %s", exc)
    return link.gps_origin.latest is not None


async def run_preflight(app: OnboardApp, link: MavlinkLink, config: AppConfig) -> None:
    """Raise PreflightError naming the first condition that did not come true in time."""
    pf = config.preflight
    fs = config.failsafe
    clock = app.clock
    await wait_until(lambda: link.connected(clock()), pf.autopilot_timeout_s, clock, "no autopilot heartbeat")
    log.info("preflight: autopilot found")
    system = await link.autopilot_system(pf.autopilot_timeout_s)
    if system is None:
        raise PreflightError("MAVSDK did not discover the autopilot")
    await link.request_message_rate(MSG_ID_ATTITUDE_QUATERNION, BODY_RATE_STREAM_HZ)
    await link.request_message_rate(MSG_ID_HIGHRES_IMU, IMU_STREAM_HZ)
    if pf.estimator_flags_required:
        await link.request_message_rate(MSG_ID_ESTIMATOR_STATUS, pf.estimator_status_rate_hz)
    if pf.airframe_check:
        problems = await check_airframe(link, config)
        if problems:
            raise PreflightError(
                "not the SQUEEZE airframe, so no geometry is pushed and the app does not arm: "
                + "; ".join(problems)
                + "; load the SQUEEZE airframe (its CA_ROTOR* parameters) and reboot PX4"
            )
        log.info("preflight: airframe has the SQUEEZE rotor layout")
    app.airframe_verified = True
    gps_origin = await _gps_origin_known(link)
    outcome = await check_params(link, config, gps_origin_known=gps_origin)
    if outcome.problems:
        raise PreflightError("PX4 parameters: " + "; ".join(outcome.problems))
    applied_after_s = clock()
    await wait_until(
        lambda: (m := app.mocap.fresh(clock(), fs.mocap_timeout_s)) is not None and m.tracking_valid,
        pf.sensors_timeout_s,
        clock,
        "no live mocap",
    )
    await wait_until(lambda: all(app.health.arm_ok), pf.sensors_timeout_s, clock, "arm IMUs not both live")
    if pf.require_estimate:
        await wait_for_estimate(link, app.mocap, config, clock, applied_after_s)
        log.info("preflight: PX4's estimate is valid and agrees with mocap")
    log.info("preflight passed")
