"""Preflight: the autopilot is there, mocap and both arm IMUs are live, PX4's estimate agrees with mocap,
and the parameters external vision needs are what we expect (checked, or set, as configured).
"""

from __future__ import annotations

import asyncio
import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from squeeze_onboard.errors import CommandError

if TYPE_CHECKING:
    from squeeze_onboard.runtime.app import OnboardApp
    from squeeze_onboard.runtime.config import AppConfig
    from squeeze_onboard.runtime.link import MavlinkLink

log = logging.getLogger(__name__)

PARAM_TYPE_INT32 = 6
PARAM_TYPE_REAL32 = 9
POLL_S = 0.02
MSG_ID_ATTITUDE_QUATERNION = 31
BODY_RATE_STREAM_HZ = 200.0  # the arm-angle estimator subtracts body yaw rate at the IMUs' ~200 Hz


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
        ExpectedParam("COM_OF_LOSS_T", p.offboard_loss_timeout_s, PARAM_TYPE_REAL32, "offboard-loss timeout"),
        ExpectedParam("COM_OBL_RC_ACT", p.offboard_loss_action, PARAM_TYPE_INT32, "offboard-loss action"),
        ExpectedParam("COM_RC_IN_MODE", p.rc_in_mode, PARAM_TYPE_INT32, "no RC indoors"),
        *(ExpectedParam(name, value, None, "preflight.px4_tuning") for name, value in p.px4_tuning_values()),
    ]


def _matches(actual: float, want: float, param_type: int) -> bool:
    if param_type == PARAM_TYPE_INT32:
        return int(actual) == int(want)
    return math.isclose(actual, want, rel_tol=1e-6, abs_tol=1e-6)


async def check_params(link: MavlinkLink, config: AppConfig) -> list[str]:
    """Read each expected parameter; set it (policy 'set') or report it. Returns the problems left."""
    policy = config.preflight.param_policy
    problems: list[str] = []
    if policy == "ignore":
        return problems
    for exp in expected_params(config):
        try:
            actual, reported_type = await link.get_param(exp.name)
        except CommandError as exc:
            problems.append(str(exc))
            continue
        param_type = reported_type if exp.param_type is None else exp.param_type
        if _matches(actual, exp.value, param_type):
            continue
        if policy == "check":
            problems.append(f"{exp.name} is {actual:g}, expected {exp.value:g} ({exp.why})")
            continue
        try:
            await link.set_param(exp.name, exp.value, param_type)
            log.info("set %s = %g (was %g): %s", exp.name, exp.value, actual, exp.why)
        except CommandError as exc:
            problems.append(str(exc))
    return problems


async def run_preflight(app: OnboardApp, link: MavlinkLink, config: AppConfig) -> None:
    """Raise PreflightError naming the first condition that did not come true in time."""
    from squeeze_onboard.runtime.app import PreflightError

    pf = config.preflight
    fs = config.failsafe
    await app._wait(lambda: link.connected(app.clock()), pf.autopilot_timeout_s, "no autopilot heartbeat")
    log.info("preflight: autopilot found")
    system = await link.autopilot_system(pf.autopilot_timeout_s)
    if system is None:
        raise PreflightError("MAVSDK did not discover the autopilot")
    await link.request_message_rate(MSG_ID_ATTITUDE_QUATERNION, BODY_RATE_STREAM_HZ)
    problems = await check_params(link, config)
    if problems:
        raise PreflightError("PX4 parameters: " + "; ".join(problems))
    await app._wait(
        lambda: (m := app.mocap.fresh(app.clock(), fs.mocap_timeout_s)) is not None and m.tracking_valid,
        pf.sensors_timeout_s,
        "no live mocap",
    )
    await app._wait(lambda: all(app.health.arm_ok), pf.sensors_timeout_s, "arm IMUs not both live")
    if pf.require_estimate:

        def estimate_ok() -> bool:
            now = app.clock()
            est = link.local_position.fresh(now, 1.0)
            pose = app.mocap.fresh(now, fs.mocap_timeout_s)
            if est is None or pose is None:
                return False
            err = np.asarray(est.position_ned_m) - np.asarray(pose.position_ned_m)
            return float(np.linalg.norm(err)) <= pf.estimate_max_error_m

        await app._wait(estimate_ok, pf.sensors_timeout_s, "PX4's local position does not agree with mocap")
    log.info("preflight passed")
    await asyncio.sleep(0)
