"""The PX4 parameters the mock implements: names, types, PX4 defaults, units and ranges.

Defaults are what PX4 SITL (main) boots with before an airframe: PX4's own defaults plus the
``param set-default`` lines of the posix rcS (COM_RC_IN_MODE 1). The airframe layer on top (rotor
geometry, hover thrust, THR_MDL_FAC) is an airframe file (mockpx4/airframe.py, ``autopilot.airframe_file``),
then ``autopilot.px4_params`` (PX4_PARAM_* on SITL). Everything here can be changed over MAVLink while
running; PX4 1.16 semantics: CA_* and MC_*RATE_K take effect while armed too. Checked against PX4 SITL
(sihsim_quadx) by tests/conformance.
"""

from __future__ import annotations

import math

from squeeze_onboard.mockpx4.airframe import AirframeParam
from squeeze_onboard.mockpx4.parameters import PARAM_TYPE_INT32, PARAM_TYPE_REAL32, ParamDef, ParamStore
from squeeze_onboard.protocol.px4_param import parse_assignment

ROTOR_COUNT = 4


def _f(
    name: str, default: float, unit: str = "", lo: float = -math.inf, hi: float = math.inf, doc: str = ""
) -> ParamDef:
    return ParamDef(name, PARAM_TYPE_REAL32, default, unit, lo, hi, doc)


def _i(name: str, default: int, lo: float = -math.inf, hi: float = math.inf, doc: str = "") -> ParamDef:
    return ParamDef(name, PARAM_TYPE_INT32, float(default), "", lo, hi, doc)


FLIGHTTERM_DISABLED = 121212  # CBRK_FLIGHTTERM: this value disables flight termination (PX4 default)


def px4_param_defs() -> list[ParamDef]:
    """The full table with PX4 SITL's boot defaults (see the module doc)."""
    defs = [
        _i("MAV_SYS_ID", 1, 1, 255, "system id"),
        _i("MAV_TYPE", 2, 0, 40, "quadrotor"),
        _i("SYS_AUTOSTART", 1100, 0, 9999999, "the SIH quadcopter airframe"),
        _i("SYS_HITL", 0, -1, 2),
        _f("MIS_TAKEOFF_ALT", 2.5, "m", 0.0, 100.0, "takeoff altitude above home"),
        _f("COM_OF_LOSS_T", 1.0, "s", 0.0, 60.0, "offboard setpoint timeout"),
        _i(
            "COM_OBL_RC_ACT",
            0,
            0,
            7,
            "offboard loss action: 0 Position, 1 Altitude, 2 Stabilized, "
            "3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm",
        ),
        _i("COM_RC_IN_MODE", 1, 0, 4, "1 on SITL (rcS set-default); 4 = stick input disabled"),
        _f("COM_DISARM_LAND", 2.0, "s", -1.0, 20.0, "auto-disarm after landing (<= 0 off)"),
        _f("COM_DISARM_PRFLT", 10.0, "s", -1.0, 20.0, "auto-disarm if no takeoff (<= 0 off)"),
        _i("COM_ARM_WO_GPS", 1, 0, 2, "allow arming without GPS"),
        _i("SYS_HAS_GPS", 1, 0, 1, "a GPS is expected (the mock simulates none)"),
        _i("SYS_HAS_MAG", 1, 0, 1, "a magnetometer is expected (the mock simulates one)"),
        _i("EKF2_GPS_CTRL", 7, 0, 15, "GNSS aiding bits (the mock has no GNSS to fuse)"),
        _i("EKF2_EV_CTRL", 0, 0, 15, "vision aiding bits: 1 hpos, 2 vpos, 4 vel, 8 yaw"),
        _i("EKF2_NOAID_TOUT", 5_000_000, 500_000, 10_000_000, "[us] dead reckoning limit; live"),
        _i("EKF2_HGT_REF", 1, 0, 3, "height reference: 0 baro... 1 GNSS, 3 vision; applied live"),
        _i("FD_FAIL_R", 60, 0, 180, "failure detector: roll limit [deg]"),
        _i("FD_FAIL_P", 60, 0, 180, "failure detector: pitch limit [deg]"),
        _f("FD_FAIL_R_TTRI", 0.3, "s", 0.02, 5.0, "roll beyond FD_FAIL_R this long is a failure"),
        _f("FD_FAIL_P_TTRI", 0.3, "s", 0.02, 5.0, "pitch beyond FD_FAIL_P this long is a failure"),
        _i(
            "CBRK_FLIGHTTERM",
            FLIGHTTERM_DISABLED,
            0,
            FLIGHTTERM_DISABLED,
            "121212 disables flight termination on a detected failure",
        ),
        _f("LNDMC_Z_VEL_MAX", 0.25, "m/s", 0.1, 10.0, "land detector: vertical speed below this"),
        _f("LNDMC_XY_VEL_MAX", 1.5, "m/s", 0.0, 10.0, "land detector: horizontal speed below this"),
        _f("EKF2_EV_DELAY", 0.0, "ms", 0.0, 300.0, "accepted, not modelled"),
        _i("EKF2_EV_NOISE_MD", 0, 0, 1, "accepted, not modelled"),
        _f("EKF2_EVP_NOISE", 0.1, "m", 0.01, 10.0, "accepted, not modelled"),
        _f("EKF2_EVA_NOISE", 0.1, "rad", 0.05, 10.0, "accepted, not modelled"),
        _f("MPC_XY_P", 0.95, "1/s", 0.0, 2.0),
        _f("MPC_Z_P", 1.0, "1/s", 0.0, 1.5),
        _f("MPC_XY_VEL_P_ACC", 1.8, "1/s", 1.2, 5.0),
        _f("MPC_XY_VEL_I_ACC", 0.4, "1/s^2", 0.0, 60.0),
        _f("MPC_XY_VEL_D_ACC", 0.2, "", 0.1, 2.0),
        _f("MPC_Z_VEL_P_ACC", 4.0, "1/s", 2.0, 15.0),
        _f("MPC_Z_VEL_I_ACC", 2.0, "1/s^2", 0.2, 3.0),
        _f("MPC_Z_VEL_D_ACC", 0.0, "", 0.0, 2.0),
        _f("MPC_XY_VEL_MAX", 12.0, "m/s", 0.0, 20.0),
        _f(
            "MPC_ACC_HOR",
            3.0,
            "m/s^2",
            2.0,
            15.0,
            "auto modes' horizontal acceleration (Land, Hold smoothing)",
        ),
        _f("MPC_JERK_AUTO", 4.0, "m/s^3", 1.0, 80.0, "auto modes' jerk limit (Land, Hold smoothing)"),
        _f("MPC_Z_VEL_MAX_UP", 3.0, "m/s", 0.5, 8.0),
        _f("MPC_Z_VEL_MAX_DN", 1.5, "m/s", 0.5, 4.0),
        _f("MPC_TKO_SPEED", 1.5, "m/s", 1.0, 5.0),
        _f("MPC_LAND_SPEED", 0.7, "m/s", 0.6, 4.0),
        _f("MPC_TILTMAX_AIR", 45.0, "deg", 20.0, 89.0),
        _f("MPC_THR_HOVER", 0.5, "", 0.1, 0.8, "hover thrust; the airframe sets its own"),
        _f("MPC_THR_MIN", 0.12, "", 0.05, 1.0),
        _f("MPC_THR_MAX", 1.0, "", 0.0, 1.0),
        _f("MC_ROLL_P", 6.5, "1/s", 0.0, 12.0),
        _f("MC_PITCH_P", 6.5, "1/s", 0.0, 12.0),
        _f("MC_YAW_P", 2.8, "1/s", 0.0, 5.0),
        _f("MC_YAW_WEIGHT", 0.4, "", 0.0, 1.0),
        _f("MC_ROLLRATE_MAX", 220.0, "deg/s", 0.0, 1800.0),
        _f("MC_PITCHRATE_MAX", 220.0, "deg/s", 0.0, 1800.0),
        _f("MC_YAWRATE_MAX", 200.0, "deg/s", 0.0, 1800.0),
    ]
    for axis, p, i, d, lim in (
        ("ROLL", 0.15, 0.2, 0.003, "RR"),
        ("PITCH", 0.15, 0.2, 0.003, "PR"),
        ("YAW", 0.2, 0.1, 0.0, "YR"),
    ):
        defs += [
            _f(f"MC_{axis}RATE_P", p, "", 0.01, 0.6),
            _f(f"MC_{axis}RATE_I", i, "", 0.0, 3.0 if axis == "YAW" else 0.5),
            _f(f"MC_{axis}RATE_D", d, "", 0.0, 0.01 if axis != "YAW" else 0.1),
            _f(f"MC_{axis}RATE_FF", 0.0, "", 0.0, 1.0),
            _f(f"MC_{axis}RATE_K", 1.0, "", 0.01, 5.0, "scales P, I and D: the stock way to follow J"),
            _f(f"MC_{lim}_INT_LIM", 0.3, "", 0.0, 1.0),
        ]
    defs += [
        _i("CA_AIRFRAME", 0, 0, 20, "multirotor"),
        _i("CA_ROTOR_COUNT", 0, 0, ROTOR_COUNT, "the mock flies 4 motors; PX4's default is 0"),
        _f("THR_MDL_FAC", 0.0, "", 0.0, 1.0, "PX4's motor model factor; the airframe matches its motors"),
    ]
    for i in range(ROTOR_COUNT):
        defs += [
            _f(f"CA_ROTOR{i}_PX", 0.0, "m", -100.0, 100.0, f"motor {i + 1} from the CG, FRD"),
            _f(f"CA_ROTOR{i}_PY", 0.0, "m", -100.0, 100.0),
            _f(f"CA_ROTOR{i}_PZ", 0.0, "m", -100.0, 100.0),
            _f(f"CA_ROTOR{i}_AX", 0.0, "", -100.0, 100.0),
            _f(f"CA_ROTOR{i}_AY", 0.0, "", -100.0, 100.0),
            _f(f"CA_ROTOR{i}_AZ", -1.0, "", -100.0, 100.0),
            _f(f"CA_ROTOR{i}_CT", 6.5, "", 0.0, 100.0),
            _f(f"CA_ROTOR{i}_KM", 0.05, "m", -1.0, 1.0, "yaw moment per thrust; positive for a CCW rotor"),
        ]
    return defs


def apply_airframe(store: ParamStore, items: list[AirframeParam], source: str) -> list[str]:
    """Apply an airframe file's assignments; returns the names PX4 would report "not found"."""
    missing = []
    for item in items:
        if item.name not in store:
            missing.append(f"{source}:{item.line}: parameter {item.name} not found")
            continue
        store.set(item.name, item.value)
    return missing


def apply_boot_params(store: ParamStore, items: tuple[str, ...]) -> None:
    """Apply ``NAME=value`` strings (AutopilotParams.px4_params); ValueError names a bad entry."""
    for item in items:
        name, value = parse_assignment(item, "px4_params")
        if name not in store:
            raise ValueError(f"px4_params: unknown PX4 parameter {name!r} in {item!r}")
        store.set(name, value)
