"""Conformance scenarios: each drives an autopilot under test (tests/conformance/harness.py) and returns
what it observed as short strings, so that the mock and real PX4 SITL are compared cell by cell.

``EXPECTED`` holds what real PX4 SITL (main, SIH quadrotor) showed; both backends are asserted against
it (test_conformance.py), and ``python -m tests.conformance.report`` writes the table into
docs/SIMULATOR.md. Every scenario boots a fresh autopilot with the parameters it names (PX4_PARAM_* on
SITL, ``autopilot.px4_params`` on the mock), on top of the airframe (SIH quad X; the mock's SQUEEZE).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mav

from tests.conformance.harness import INDOOR_PARAMS, MODE_HOLD, MODE_OFFBOARD, Harness

Observations = dict[str, str]

BOOT_PARAMS = (
    "EKF2_EV_CTRL",
    "EKF2_HGT_REF",
    "EKF2_GPS_CTRL",
    "COM_RC_IN_MODE",
    "COM_OF_LOSS_T",
    "COM_OBL_RC_ACT",
    "COM_DISARM_LAND",
    "COM_DISARM_PRFLT",
    "FD_FAIL_R",
    "FD_FAIL_P",
    "FD_FAIL_R_TTRI",
    "CBRK_FLIGHTTERM",
)
VISION_SETTLE_S = 4.0  # after vision starts: past EKF2's start-up on both
# The mocap frame's origin is not where the estimator started: vision begins away from the estimate (PX4
# then reports the start-up; from its own resting estimate it said nothing).
VISION_OFFSET_NED_M = (1.0, 2.0, -0.3)


def _offset_vision(h: Harness) -> None:
    x, y, z = h.vision_position_ned_m
    dx, dy, dz = VISION_OFFSET_NED_M
    h.vision_position_ned_m = (x + dx, y + dy, z + dz)


LOSS_WAIT_S = 2.5
DISARM_WAIT_S = 12.0


def _fmt(value: tuple[float, int] | None) -> str:
    if value is None:
        return "no answer"
    v, t = value
    return f"{round(v, 3):g} ({'INT32' if t == mav.MAV_PARAM_TYPE_INT32 else 'REAL32'})"


def _said(texts: list[str], fragment: str) -> str:
    return "yes" if any(fragment.lower() in t.lower() for t in texts) else "no"


def boot_defaults(h: Harness) -> Observations:
    return {name: _fmt(h.param(name)) for name in BOOT_PARAMS}


def parameter_semantics(h: Harness) -> Observations:
    out: Observations = {}
    echo = h.param_set("MIS_TAKEOFF_ALT", 3.0, mav.MAV_PARAM_TYPE_REAL32)
    out["REAL32 set echoed"] = "no echo" if echo is None else f"{echo.param_value:g} type {echo.param_type}"
    echo = h.param_set("COM_OBL_RC_ACT", 4, mav.MAV_PARAM_TYPE_INT32)
    out["INT32 set echoed (bytewise)"] = "no echo" if echo is None else _fmt(h.param("COM_OBL_RC_ACT"))
    # judged by the value, not by an echo: real PX4 may still be sending the PARAM_VALUE of the set above
    h.param_set("COM_OBL_RC_ACT", 3, mav.MAV_PARAM_TYPE_REAL32)
    out["INT32 param set as REAL32"] = f"ignored, still {_fmt(h.param('COM_OBL_RC_ACT'))}"
    out["unknown name"] = (
        "no echo" if h.param_set("NOPE_PARAM", 1.0, mav.MAV_PARAM_TYPE_REAL32) is None else "echo"
    )
    h.param_set("MIS_TAKEOFF_ALT", 4.0, mav.MAV_PARAM_TYPE_REAL32, target_system=7)
    out["other target_system"] = f"ignored, still {_fmt(h.param('MIS_TAKEOFF_ALT'))}"
    return out


def indoor_ekf_and_arming(h: Harness) -> Observations:
    out: Observations = {}
    h.run(1.0)
    out["LOCAL_POSITION_NED before vision"] = "streamed" if h.messages("LOCAL_POSITION_NED") else "not sent"
    out["GLOBAL_POSITION_INT indoors"] = "streamed" if h.messages("GLOBAL_POSITION_INT") else "not sent"
    out["arm in Hold, no vision"] = h.arm().result
    t_vision = h.now_s()
    _offset_vision(h)
    h.start_vision()
    h.run(VISION_SETTLE_S)
    hold = h.arm()
    out["arm in Hold, vision fused"] = hold.result
    out["Hold refusal says 'Resolve system health failures first'"] = _said(
        list(hold.texts), "Resolve system health failures"
    )
    flags = [m.flags for m in h.messages("ESTIMATOR_STATUS", t_vision)]
    out["ESTIMATOR_STATUS on the ground"] = f"flags {flags[-1]}" if flags else "not sent"
    return out


def offboard_and_failsafe(h: Harness) -> Observations:
    out: Observations = {}
    _offset_vision(h)
    h.start_vision()
    h.run(VISION_SETTLE_S)
    sel = h.set_mode(MODE_OFFBOARD)
    out["select OFFBOARD disarmed, no setpoint"] = f"{sel.result}, mode {h.mode()}"
    out["arm in OFFBOARD, no setpoint"] = h.arm().result
    h.start_setpoints(h.vision_position_ned_m)
    h.run(1.0)
    out["arm in OFFBOARD, setpoints streaming"] = h.arm().result
    hold = h.set_mode(MODE_HOLD)
    out["armed: switch to Hold (no global position)"] = f"{hold.result}, mode {h.mode()}"
    echo = h.param_set("CA_ROTOR0_PX", 0.9, mav.MAV_PARAM_TYPE_REAL32)
    out["CA_ROTOR0_PX set while armed"] = "no echo" if echo is None else f"echo {echo.param_value:.3g}"
    h.stop_setpoints()
    t_loss = h.now_s()
    h.run(LOSS_WAIT_S)
    out["setpoints stop (COM_OBL_RC_ACT 0, no RC)"] = f"mode {h.mode()}"
    disarmed = h.wait(lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & 128, DISARM_WAIT_S)
    out["auto-disarm on the ground"] = "yes" if disarmed is not None else f"no, within {DISARM_WAIT_S:g} s"
    del t_loss  # the disarm's reason depends on whether the vehicle hopped (PX4 SIH: sometimes)
    out["mode after the disarm"] = h.mode()
    return out


@dataclass(frozen=True, slots=True)
class Scenario:
    name: str
    params: dict[str, float | int]
    run: Callable[[Harness], Observations]


SCENARIOS = (
    Scenario("boot defaults", {}, boot_defaults),
    Scenario("parameter semantics and echoes", {}, parameter_semantics),
    Scenario("indoor EKF2 start-up and arming refusals", dict(INDOOR_PARAMS), indoor_ekf_and_arming),
    Scenario(
        "mode rules, geometry while armed, offboard-loss failsafe", dict(INDOOR_PARAMS), offboard_and_failsafe
    ),
)

# Where the mock still differs from real PX4, and why (the test asserts these on the mock; the table
# shows both). cell -> (the mock's value, the reason).
KNOWN_DIFFERENCES: dict[str, dict[str, tuple[str, str]]] = {}

# What real PX4 SITL (main 2b79738, sihsim_quadx) showed, 2026-12-18.
EXPECTED: dict[str, Observations] = {
    "boot defaults": {
        "EKF2_EV_CTRL": "0 (INT32)",
        "EKF2_HGT_REF": "1 (INT32)",
        "EKF2_GPS_CTRL": "7 (INT32)",
        "COM_RC_IN_MODE": "1 (INT32)",
        "COM_OF_LOSS_T": "1 (REAL32)",
        "COM_OBL_RC_ACT": "0 (INT32)",
        "COM_DISARM_LAND": "2 (REAL32)",
        "COM_DISARM_PRFLT": "10 (REAL32)",
        "FD_FAIL_R": "60 (INT32)",
        "FD_FAIL_P": "60 (INT32)",
        "FD_FAIL_R_TTRI": "0.3 (REAL32)",
        "CBRK_FLIGHTTERM": "121212 (INT32)",
    },
    "parameter semantics and echoes": {
        "REAL32 set echoed": "3 type 9",
        "INT32 set echoed (bytewise)": "4 (INT32)",
        "INT32 param set as REAL32": "ignored, still 4 (INT32)",
        "unknown name": "no echo",
        "other target_system": "ignored, still 3 (REAL32)",
    },
    "indoor EKF2 start-up and arming refusals": {
        "LOCAL_POSITION_NED before vision": "streamed",
        "GLOBAL_POSITION_INT indoors": "not sent",
        "arm in Hold, no vision": "TEMPORARILY_REJECTED",
        "arm in Hold, vision fused": "TEMPORARILY_REJECTED",
        "Hold refusal says 'Resolve system health failures first'": "yes",
        "ESTIMATOR_STATUS on the ground": "flags 495",
    },
    "mode rules, geometry while armed, offboard-loss failsafe": {
        "select OFFBOARD disarmed, no setpoint": "ACCEPTED, mode OFFBOARD",
        "arm in OFFBOARD, no setpoint": "TEMPORARILY_REJECTED",
        "arm in OFFBOARD, setpoints streaming": "ACCEPTED",
        "armed: switch to Hold (no global position)": "ACCEPTED, mode OFFBOARD",
        "CA_ROTOR0_PX set while armed": "echo 0.9",
        "setpoints stop (COM_OBL_RC_ACT 0, no RC)": "mode LAND",
        "auto-disarm on the ground": "yes",
        "mode after the disarm": "OFFBOARD",
    },
}
