"""Configuration sections of the onboard application (``link``, ``preflight``, ``failsafe``,
``geometry_updates``, ``mission``, ``logging`` in config/squeeze.yaml).

Each section is a frozen dataclass whose fields declare default, unit, range and a one-line rationale
(``settings.loader.field_spec``). Fields marked ``live=True`` are re-read on SIGHUP.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from squeeze_onboard.protocol.px4_param import parse_assignment
from squeeze_onboard.settings.loader import field_spec

VisionMessage = Literal["odometry", "vision_position_estimate"]
MocapLossAction = Literal["hold", "land", "none"]
ParamPolicy = Literal["check", "set", "ignore"]
# The PX4 parameters preflight takes from its own keys (ev_ctrl .. ev_delay_ms; runtime/preflight.py):
# px4_tuning may not name them too.
PREFLIGHT_OWN_PX4_PARAMS = (
    "EKF2_EV_CTRL",
    "EKF2_HGT_REF",
    "EKF2_EV_DELAY",
    "COM_OF_LOSS_T",
    "COM_OBL_RC_ACT",
    "COM_RC_IN_MODE",
    "EKF2_NOAID_TOUT",
)
# ESTIMATOR_STATUS_FLAGS: attitude 1, horizontal velocity 2, vertical velocity 4, horizontal position
# (relative) 8, vertical position (absolute) 32. EKF2 main sets them from its control status (tilt aligned;
# local horizontal position valid; a vertical aiding source active); indoors with vision, SITL reported 495.
ESTIMATOR_FLAGS_FOR_OFFBOARD = 1 | 2 | 4 | 8 | 32
AdmittancePolicy = Literal["always", "segment", "contact", "off"]
MissionSetup = Literal["squeeze", "paper"]
TakeoffMethod = Literal["action", "offboard"]


@dataclass(frozen=True, slots=True)
class SigningParams:
    """MAVLink 2 signing of the autopilot link (docs/APP.md, "Security"; runtime/signing.py)."""

    enabled: bool = field_spec(
        False, doc="sign all we send; refuse (and count) unsigned, forged or replayed MAVLink"
    )
    key_file: str = field_spec(
        "", doc="the 32-byte secret, mode 0600, owned by the service user (squeeze-onboard keygen PATH)"
    )
    link_id: int = field_spec(
        1, min=0, max=255, doc="our signing link id: one stream per (link id, system, component)"
    )
    accept_unsigned: tuple[str, ...] = field_spec(
        (), doc="message names (or ids) taken unsigned; PX4 signs all it sends, so none on a wired link"
    )
    provision: bool = field_spec(
        False, doc="send the key to the autopilot (SETUP_SIGNING) at start, disarmed, until it signs with it"
    )
    provision_timeout_s: float = field_spec(
        10.0, unit="s", min=0.1, max=120.0, doc="wait for the autopilot's first frame signed with it"
    )

    def __post_init__(self) -> None:
        if self.enabled and not self.key_file:
            raise ValueError("key_file: required when signing is enabled")
        if self.provision and not self.enabled:
            raise ValueError("provision: needs enabled (a key sent but not used would lock the app out)")


@dataclass(frozen=True, slots=True)
class LinkParams:
    """The one MAVLink link to the autopilot, shared by MAVSDK (supervision) and pymavlink (streams)."""

    url: str = field_spec(
        "udpin://127.0.0.1:14540",
        doc="loopback: the simulator; on the vehicle serial:///dev/ttyS1:921600; udpin://HOST:PORT "
        "listens on HOST only (0.0.0.0: every network); udpout://HOST:PORT",
    )
    system_id: int = field_spec(1, min=1, max=255, doc="our MAVLink system id: the vehicle's (PX4 default 1)")
    app_component_id: int = field_spec(
        196, min=1, max=255, doc="pymavlink streams go out under this component id"
    )
    mavsdk_component_id: int = field_spec(
        195, min=1, max=255, doc="MAVSDK's component id (MAV_COMP_ID_ONBOARD_COMPUTER)"
    )
    target_system_id: int = field_spec(1, min=1, max=255, doc="the autopilot's system id")
    target_component_id: int = field_spec(1, min=1, max=255, doc="the autopilot is component 1 (PX4_FACTS)")
    gcs_forward_url: str = field_spec(
        "", doc="udpout://HOST:PORT to mirror the link to a ground station; empty = off"
    )
    heartbeat_timeout_s: float = field_spec(
        3.0,
        unit="s",
        min=0.1,
        max=60.0,
        doc="link counted lost without an autopilot heartbeat; MAVSDK uses 3 s too",
    )
    heartbeat_period_s: float = field_spec(
        1.0, unit="s", min=0.1, max=10.0, doc="our own heartbeat as the onboard app (PX4 sends 1 Hz)"
    )
    reconnect_period_s: float = field_spec(
        1.0, unit="s", min=0.05, max=60.0, doc="retry period for a serial port that failed or vanished"
    )
    answer_timesync: bool = field_spec(True, doc="answer PX4's TIMESYNC requests (tc1 = our time in ns)")
    vision_message: VisionMessage = field_spec(  # noqa: RUF009 - Literal aliases and Optional sections are immutable
        "odometry", doc="ODOMETRY (estimator VISION) or VISION_POSITION_ESTIMATE"
    )
    vision_position_std_m: float = field_spec(
        0.01, unit="m", min=0.0, min_exclusive=True, doc="reported mocap position noise; OptiTrack is ~mm"
    )
    vision_attitude_std_rad: float = field_spec(
        math.radians(1.0),
        unit="rad",
        degrees=True,
        min=0.0,
        min_exclusive=True,
        doc="reported mocap attitude noise",
    )
    command_timeout_s: float = field_spec(
        3.0, unit="s", min=0.1, max=30.0, doc="wait for a COMMAND_ACK / PARAM_VALUE echo (MAVSDK uses 2-3 s)"
    )
    signing: SigningParams = field(default_factory=SigningParams)


@dataclass(frozen=True, slots=True)
class PreflightParams:
    """What must be true before the app arms the vehicle."""

    autopilot_timeout_s: float = field_spec(
        30.0, unit="s", min=0.1, max=600.0, doc="wait for the autopilot's heartbeat"
    )
    sensors_timeout_s: float = field_spec(
        15.0, unit="s", min=0.1, max=600.0, doc="wait for live mocap and both arm IMUs"
    )
    param_policy: ParamPolicy = field_spec(  # noqa: RUF009 - Literal aliases and Optional sections are immutable
        "set", doc="check: refuse on mismatch; set: write the expected values; ignore: skip"
    )
    ev_ctrl: int = field_spec(15, min=0, max=15, doc="EKF2_EV_CTRL: hpos+vpos+vel+yaw from vision")
    hgt_ref: int = field_spec(
        3,
        min=0,
        max=3,
        doc="EKF2_HGT_REF: 3 = vision height (PX4 applies it live: never set with a GPS origin)",
    )
    offboard_loss_timeout_s: float = field_spec(
        0.5, unit="s", min=0.1, max=60.0, doc="COM_OF_LOSS_T: short indoors, so PX4 acts fast"
    )
    offboard_loss_action: int = field_spec(4, min=0, max=7, doc="COM_OBL_RC_ACT: 4 = Land (no RC indoors)")
    noaid_timeout_s: float = field_spec(
        5.0,
        unit="s",
        min=0.5,
        max=10.0,
        doc="EKF2_NOAID_TOUT: PX4 dead-reckons this long without vision before it gives up its position "
        "(PX4's default); a mocap dropout then still lands in place. The blind stop shortens it in "
        "flight (failsafe.blind_noaid_timeout_s), so every preflight sets it back",
    )
    rc_in_mode: int = field_spec(4, min=0, max=4, doc="COM_RC_IN_MODE: 4 = no RC checks")
    ev_delay_ms: float = field_spec(
        0.0,
        unit="ms",
        min=0.0,
        max=300.0,
        doc="EKF2_EV_DELAY: PX4 reads it only at boot, so it is checked, never set (0: PX4's default; the "
        "vision samples carry their own time through TIMESYNC)",
    )
    estimate_max_error_m: float = field_spec(
        0.10,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="PX4's local position must agree with mocap this well",
    )
    estimate_max_heading_error_rad: float = field_spec(
        math.radians(10.0),
        unit="rad",
        degrees=True,
        min=0.0,
        min_exclusive=True,
        max=180.0,
        doc="PX4's heading (ATTITUDE_QUATERNION) must agree with the mocap heading this well: the yaw is "
        "from vision, not a free gyro yaw",
    )
    require_estimate: bool = field_spec(
        True, doc="wait for PX4's estimate (ESTIMATOR_STATUS flags, position and heading) to agree with mocap"
    )
    estimator_flags_required: int = field_spec(
        ESTIMATOR_FLAGS_FOR_OFFBOARD,
        min=0,
        max=4095,
        doc="ESTIMATOR_STATUS flags that must all be set (47: attitude, horizontal and vertical velocity, "
        "horizontal position, vertical position); 0: an autopilot without ESTIMATOR_STATUS, checked by "
        "LOCAL_POSITION_NED alone (which PX4 sends while invalid)",
    )
    estimator_status_rate_hz: float = field_spec(
        5.0,
        unit="Hz",
        min=0.1,
        max=50.0,
        doc="ESTIMATOR_STATUS asked at this rate (PX4's onboard link sends it at 1 Hz)",
    )
    estimate_timeout_s: float = field_spec(
        30.0,
        unit="s",
        min=0.1,
        max=600.0,
        doc="wait for PX4's estimate after the parameters are applied (SITL reports 'horizontal position "
        "unstable' / 'no heading reference' for a while after vision starts)",
    )
    estimate_settle_s: float = field_spec(
        1.0,
        unit="s",
        min=0.0,
        max=60.0,
        doc="the estimate must agree with mocap this long, counted from the first ESTIMATOR_STATUS after "
        "the last parameter write (PX4 echoes a write before EKF2 has acted on it)",
    )
    airframe_check: bool = field_spec(
        True, doc="refuse an airframe whose CA_ROTOR* layout is not the vehicle's (before any geometry push)"
    )
    airframe_position_tolerance_m: float = field_spec(
        0.03,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="CA_ROTOR{i}_PX/PY within this of the unfolded geometry (a quarter of the 0.125 m arm): PX4 "
        "SIH's X quad at +-1 m, or a '+' of another size, is refused",
    )
    airframe_km_tolerance_m: float = field_spec(
        0.005,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="CA_ROTOR{i}_KM within this of +-vehicle.yaw_moment_coeff_m (sign: the rotor's spin)",
    )
    offboard_prestream_s: float = field_spec(
        0.5,
        unit="s",
        min=0.05,
        max=5.0,
        doc="setpoints stream this long before OFFBOARD is asked (PX4 wants them within COM_OF_LOSS_T)",
    )
    arm_attempts: int = field_spec(
        5, min=1, max=100, doc="OFFBOARD switch and arm requests, each tried this many times"
    )
    arm_retry_period_s: float = field_spec(
        2.0,
        unit="s",
        min=0.1,
        max=60.0,
        doc="between refused requests (PX4's checks clear within seconds of vision settling)",
    )
    px4_tuning: tuple[str, ...] = field_spec(
        (),
        doc="NAME=value PX4 parameters of the airframe's tuning, checked or set as param_policy says, with "
        "the type PX4 reports (docs/APP.md, 'PX4 tuning for contact')",
    )

    def __post_init__(self) -> None:
        names = [name for name, _ in self.px4_tuning_values()]
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ValueError(f"px4_tuning: {', '.join(repeated)} given more than once")
        own = [n for n in names if n in PREFLIGHT_OWN_PX4_PARAMS]
        if own:
            keys = "ev_ctrl .. ev_delay_ms"
            raise ValueError(f"px4_tuning: {', '.join(own)} comes from preflight's own keys ({keys})")

    def px4_tuning_values(self) -> list[tuple[str, float]]:
        """``px4_tuning`` as (name, value) pairs; ValueError names a malformed entry."""
        return [parse_assignment(item, "px4_tuning") for item in self.px4_tuning]


@dataclass(frozen=True, slots=True)
class FailsafeParams:
    """Input age limits and what the app does when one is exceeded."""

    mocap_timeout_s: float = field_spec(
        0.1, unit="s", min=0.005, max=5.0, doc="12 frames at 120 Hz: no setpoint from older mocap"
    )
    arm_imu_timeout_s: float = field_spec(
        0.1,
        unit="s",
        min=0.005,
        max=5.0,
        doc="older arm angles: that arm holds its last good angle, its contact unknown",
    )
    mocap_loss_action: MocapLossAction = field_spec(  # noqa: RUF009 - Literal aliases and Optional sections are immutable
        "land", doc="after mocap loss, ask PX4 for hold or land; PX4's offboard-loss action covers the rest"
    )
    mocap_loss_grace_s: float = field_spec(
        0.3, unit="s", min=0.0, max=10.0, doc="mocap must be gone this long before the action is sent"
    )
    mocap_frozen_s: float = field_spec(
        0.1,
        unit="s",
        min=0.0,
        max=5.0,
        doc="while armed, a pose repeated bit for bit this long is no mocap (Motive resending a lost body "
        "with fresh stamps; a tracked body always jitters): as mocap loss; 0 = off; also how long a "
        "still pose (mocap_still_*) must last",
    )
    mocap_jump_m: float = field_spec(
        0.05,
        unit="m",
        min=0.0,
        max=1.0,
        doc="while armed, a mocap position farther than this from the last one, beyond what its speed and "
        "the vehicle's full thrust and gravity move it in the frame interval, is a jump (a re-labelled "
        "marker set, a bumped camera): mocap lost for the rest of the flight; 0 = off",
    )
    mocap_still_window_s: float = field_spec(
        0.5,
        unit="s",
        min=0.0,
        max=5.0,
        doc="a still pose (frozen with noise on it): over this window PX4's IMU tilt turned "
        "mocap_still_turn while the mocap's tilt turned less than mocap_still_ratio of that; 0 = off",
    )
    mocap_still_turn_rad: float = field_spec(
        math.radians(3.0),
        unit="rad",
        degrees=True,
        min=0.0,
        min_exclusive=True,
        max=90.0,
        doc="PX4's tilt must turn this much within the window (a hover wobbles ~1 deg: says nothing)",
    )
    mocap_still_ratio: float = field_spec(
        0.25,
        min=0.0,
        max=1.0,
        doc="the mocap's tilt turned less than this fraction of PX4's: still (a live pose turns alike)",
    )
    # The blind stop (control/blind_stop.py): after a frozen or still pose was sent to PX4, neither PX4's
    # position nor the app's can stop the vehicle; its attitude can.
    blind_stop_tilt_max_rad: float = field_spec(
        math.radians(20.0),
        unit="rad",
        degrees=True,
        min=0.0,
        min_exclusive=True,
        max=45.0,
        doc="the blind brake's tilt limit (3.6 m/s^2 at 20 deg: 1 m/s stops in about 0.5 s)",
    )
    blind_stop_velocity_gain_1_s: float = field_spec(
        4.0, unit="1/s", min=0.0, min_exclusive=True, max=50.0, doc="blind brake: a = -k v (dead-reckoned v)"
    )
    blind_stop_vertical_gain_1_s: float = field_spec(
        2.0,
        unit="1/s",
        min=0.0,
        max=20.0,
        doc="blind brake: thrust change per m/s of PX4's vertical speed, in g",
    )
    blind_stop_stopped_m_s: float = field_spec(
        0.05,
        unit="m/s",
        min=0.0,
        min_exclusive=True,
        max=1.0,
        doc="below this dead-reckoned speed the brake ends",
    )
    blind_stop_max_s: float = field_spec(
        2.0, unit="s", min=0.1, max=10.0, doc="the brake ends after this, whatever the dead reckoning says"
    )
    blind_stop_still_radius_m: float = field_spec(
        0.01,
        unit="m",
        min=0.0,
        min_exclusive=True,
        max=0.2,
        doc="a bad pose began where the positions stopped leaving this ball about the last one (twice "
        "the 5 mm mocap noise the evaluation allows; a frame at 0.1 m/s leaves it in 0.1 s)",
    )
    blind_stop_min_error_m: float = field_spec(
        0.1,
        unit="m",
        min=0.0,
        max=1.0,
        doc="the blind stop flies only if PX4's estimate may be off by this much (the speed when the pose "
        "stood still times how long it was sent); less, PX4's own landing is used (a frozen pose is "
        "caught in 0.1 s, a still one in 0.5-1.1 s)",
    )
    blind_stop_history_s: float = field_spec(
        2.0,
        unit="s",
        min=0.1,
        max=10.0,
        doc="how far back the blind stop looks for where the pose went wrong (the still-pose check took "
        "1.1 s after a pose stopped in the passage)",
    )
    blind_noaid_timeout_s: float = field_spec(
        0.5,
        unit="s",
        min=0.5,
        max=10.0,
        doc="EKF2_NOAID_TOUT set when the blind stop begins (PX4's minimum): PX4 gives up the position it "
        "fused from the bad pose this long after the last vision, and the app holds level until then, "
        "so PX4's landing is a level descent, not a hold of a wrong point",
    )
    estimate_reset_m: float = field_spec(
        0.5,
        unit="m",
        min=0.0,
        max=5.0,
        doc="PX4's position estimate farther than this from the mocap for estimate_reset_hold_s: EKF2 is "
        "reset to the vision (ODOMETRY reset_counter). EKF2's own innovation gate (EKF2_EVP_GATE 5 x "
        "EKF2_EVP_NOISE 0.1 m, its floor on the vision's variance): nearer, EKF2 still fuses the vision "
        "and pulls itself back; beyond, it rejects every sample and dead-reckons, as after a hard "
        "touchdown on real PX4; 0 = off",
    )
    estimate_reset_hold_s: float = field_spec(
        0.1,
        unit="s",
        min=0.0,
        max=5.0,
        doc="how long the estimate must stay beyond estimate_reset_m before a reset, and between resets",
    )
    loop_overrun_warn_s: float = field_spec(
        0.02, unit="s", min=0.001, max=1.0, doc="warn when a control step starts this late"
    )
    state_directory: str = field_spec(
        "",
        doc="where the abort latch lives (runtime/latch.py); empty: systemd's $STATE_DIRECTORY "
        "(StateDirectory=), else ./state",
    )
    task_failure_hold_s: float = field_spec(
        0.5,
        unit="s",
        min=0.0,
        max=1.0,
        doc="after a task raised: PX4 holds (AUTO_LOITER) this long, then lands; below WatchdogSec/2 so "
        "the land command goes out before systemd's watchdog ends the process",
    )


@dataclass(frozen=True, slots=True)
class AbortParams:
    """When the app gives up on a mission in flight and how it gets clear (runtime/abort.py).

    A limit of 0 is derived from the vehicle (docs/SAFETY.md): the tilt from the thrust-to-weight ratio,
    the crash height from the unfolded frame's reach.
    """

    enabled: bool = field_spec(True, doc="watch the abort criteria while the mission flies")
    max_tilt_rad: float = field_spec(
        0.0,
        unit="rad",
        degrees=True,
        min=0.0,
        max=180.0,
        doc="0: acos(weight / full thrust), past which the motors cannot hold height (64 deg at TWR 2.2)",
    )
    max_body_rate_rad_s: float = field_spec(
        math.radians(220.0),
        unit="rad/s",
        degrees=True,
        min=0.0,
        min_exclusive=True,
        doc="roll/pitch rate beyond PX4's MC_ROLLRATE_MAX/MC_PITCHRATE_MAX default (220 deg/s): a tumble",
    )
    limit_time_s: float = field_spec(
        0.1, unit="s", min=0.0, max=5.0, doc="tilt or rate beyond its limit this long aborts"
    )
    no_progress_s: float = field_spec(
        15.0,
        unit="s",
        min=0.0,
        min_exclusive=True,
        doc="arms folded this long with less than no_progress_m along the leg: give up (tipped in ~15 s)",
    )
    no_progress_m: float = field_spec(
        0.05, unit="m", min=0.0, doc="progress along the leg that resets the no-progress budget"
    )
    max_fold_held_s: float = field_spec(
        30.0, unit="s", min=0.0, min_exclusive=True, doc="arms folded longer than this in one contact aborts"
    )
    clearance_m: float = field_spec(
        0.0,
        unit="m",
        min=0.0,
        doc="0: the unfolded frame's full width; how far before the first fold the back-out hovers",
    )
    back_out_speed_m_s: float = field_spec(
        0.2, unit="m/s", min=0.01, max=2.0, doc="speed of the back-out along the approach"
    )
    back_out_hover_s: float = field_spec(
        1.0, unit="s", min=0.0, max=60.0, doc="hover at the back-out point before landing there"
    )
    back_out_lead_m: float = field_spec(
        0.1,
        unit="m",
        min=0.01,
        max=1.0,
        doc="the back-out reference runs at most this far ahead of the vehicle: a frame held by a wall "
        "end is not pulled free (it broke free at 1.67 m/s into the floor)",
    )
    back_out_held_s: float = field_spec(
        3.0,
        unit="s",
        min=0.1,
        max=60.0,
        doc="a back-out that moves the vehicle less than no_progress_m in this long is held (wedged in "
        "the entrance at a 30-39 deg tilt, in the narrow-passage fault): the vehicle is lowered where it "
        "is on the back_out_lead_m leash to the floor, then lands (PX4's Land would take the held frame "
        "for landed in the air and disarm it); held that long on the way down too, it lands where it is",
    )
    crash_tilt_rad: float = field_spec(
        0.0, unit="rad", degrees=True, min=0.0, max=180.0, doc="0: max_tilt's value; tilt of a crashed frame"
    )
    crash_height_m: float = field_spec(
        0.0,
        unit="m",
        min=0.0,
        doc="0: the unfolded frame's half span: a CG this low over the take-off point at crash tilt is on "
        "the ground",
    )
    crash_time_s: float = field_spec(
        0.3, unit="s", min=0.0, max=5.0, doc="a crash posture held this long: the app kills the motors"
    )


@dataclass(frozen=True, slots=True)
class FlightCheckParams:
    """In-flight checks of PX4's estimate, and what makes the mission's verdict a failure."""

    estimate_divergence_m: float = field_spec(
        0.25,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="PX4's local position this far from mocap (an EKF2 reset, a height-reference jump) ...",
    )
    estimate_divergence_s: float = field_spec(
        0.3,
        unit="s",
        min=0.0,
        max=10.0,
        doc="... for this long stops the setpoints and asks PX4 to land (so do lost ESTIMATOR_STATUS flags)",
    )
    max_height_error_m: float = field_spec(
        0.5,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="the vehicle (mocap) further above or below its reference than this at any time fails the flight",
    )


@dataclass(frozen=True, slots=True)
class GeometryUpdateParams:
    """Geometry and inertia pushed to the autopilot (control.mode px4 and squeeze-firmware)."""

    enabled: bool = field_spec(True, live=True, doc="push CA_ROTOR*_PX/PY and MC_*RATE_K in px4 mode")
    min_period_s: float = field_spec(
        0.2,
        unit="s",
        min=0.01,
        max=60.0,
        live=True,
        doc="rate limit: one parameter batch per period (PARAM_SET is slow)",
    )
    px4_param_interval_s: float = field_spec(
        1.0,
        unit="s",
        min=0.0,
        max=10.0,
        live=True,
        doc="PX4's flight modules take a parameter change at most once per this (their parameter_update "
        "subscription; 1 s on PX4 main); after a quiet interval, twice at once",
    )
    settle_s: float = field_spec(
        0.1,
        unit="s",
        min=0.0,
        max=2.0,
        live=True,
        doc="a fold's geometry is pushed once it has held within the deadbands this long: PX4 takes one "
        "change a second, so each should be one that holds",
    )
    burst: bool = field_spec(
        False,
        live=True,
        doc="send a batch's PARAM_SETs at once and await their echoes together (false: one at a time, "
        "each after the previous echo), so PX4's allocator does not fly a half-updated geometry",
    )
    position_deadband_m: float = field_spec(
        0.002, unit="m", min=0.0, live=True, doc="rotor moves below this are not pushed (2 mm ~ 1 deg fold)"
    )
    gain_deadband: float = field_spec(
        0.01, min=0.0, live=True, doc="MC_*RATE_K changes below this ratio are not pushed"
    )
    sqzgeom_rate_hz: float = field_spec(
        120.0,
        unit="Hz",
        min=1.0,
        max=500.0,
        doc="SQZGEOM stream rate in squeeze-firmware mode: the mocap rate",
    )
    rate_gain_min: float = field_spec(0.01, min=0.01, max=5.0, doc="PX4's MC_*RATE_K lower limit")
    rate_gain_max: float = field_spec(5.0, min=0.01, max=5.0, doc="PX4's MC_*RATE_K upper limit")
    nominal_rate_k: tuple[float, float, float] = field_spec(
        (1.0, 1.0, 1.0), min=0.01, max=5.0, doc="MC_ROLL/PITCH/YAWRATE_K tuned for the unfolded vehicle"
    )


@dataclass(frozen=True, slots=True)
class MissionSegment:
    """One straight leg of a mission, in the paper's ENU arena coordinates."""

    to_enu_m: tuple[float, float, float] = field_spec(unit="m", doc="end point (x east, y north, z up)")
    speed_m_s: float = field_spec(0.5, unit="m/s", min=0.01, max=5.0, doc="reference speed along the leg")
    admittance: bool = field_spec(False, doc="engage the yaw admittance on this leg (policy 'segment')")
    hover_s: float = field_spec(0.0, unit="s", min=0.0, max=600.0, doc="hover at the end point")
    heading_offset_rad: float = field_spec(
        0.0,
        unit="rad",
        degrees=True,
        min=-180.0,
        max=180.0,
        doc="fly the leg with the nose this far from its direction (NED yaw, + clockwise seen from "
        "above): an approach at a yaw angle; 0 flies nose first",
    )
    entry_enu_m: tuple[float, float, float] | None = field_spec(
        None,
        unit="m",
        doc="where this leg enters an obstacle (x east, y north, z up), as the user measured it: kept "
        "for the record and the tools (the contact strategy finds the obstacle by the arm folds; none: "
        "no obstacle known on the leg)",
    )


@dataclass(frozen=True, slots=True)
class MissionSpec:
    """A mission file (config/missions/*.yaml)."""

    name: str = field_spec("mission", doc="shown in logs and summaries")
    world: str = field_spec("open", doc="the world this mission is written for (config/worlds)")
    start_enu_m: tuple[float, float, float] = field_spec(
        (0.0, 0.0, 0.8), unit="m", doc="hover point after take-off (paper: (0, 0, 0.8))"
    )
    takeoff_method: TakeoffMethod = field_spec(  # noqa: RUF009 - Literal aliases and Optional sections are immutable
        "offboard",
        doc="action: MAVSDK takeoff to MIS_TAKEOFF_ALT, then offboard; offboard: climb on our own setpoints",
    )
    takeoff_speed_m_s: float = field_spec(
        0.4, unit="m/s", min=0.05, max=3.0, doc="climb rate of the take-off"
    )
    setup: MissionSetup = field_spec(  # noqa: RUF009 - Literal aliases and Optional sections are immutable
        "squeeze",
        doc="squeeze: the contact strategy (docs/APP.md); paper: the paper's set-up for comparison, every "
        "contact key the file leaves out taken from runtime/mission.PAPER_SETUP (the admittance always on "
        "and unbounded, no push, release or exit re-anchoring)",
    )
    admittance: AdmittancePolicy = field_spec(  # noqa: RUF009 - Literal aliases and Optional sections are immutable
        "contact",
        doc="always, per segment, on contact (arm fold: the strategy's), or off (always: the paper)",
    )
    contact_fold_rad: float = field_spec(
        math.radians(8.0),
        unit="rad",
        degrees=True,
        min=0.0,
        max=90.0,
        doc="a fold this far from 90 deg counts as contact",
    )
    contact_hold_s: float = field_spec(
        1.0, unit="s", min=0.0, max=60.0, doc="admittance stays engaged this long after the contact ends"
    )
    max_yaw_deviation_rad: float = field_spec(
        math.radians(25.0),
        unit="rad",
        degrees=True,
        min=1.0,
        max=180.0,
        doc="the admittance's yaw set-point stays within this of the leg's heading (180: unbounded, the "
        "paper): a folded frame turned further across a passage's walls jams diagonally",
    )
    yaw_return_rate_rad_s: float = field_spec(
        math.radians(20.0),
        unit="rad/s",
        degrees=True,
        min=0.0,
        max=360.0,
        doc="once the admittance disengages, the yaw set-point turns back to the leg's heading at this "
        "rate (0: it holds the last admittance yaw until the next leg, the paper)",
    )
    segments: tuple[MissionSegment, ...] = field_spec((), doc="legs flown in order after take-off")
    hover_s: float = field_spec(2.0, unit="s", min=0.0, max=600.0, doc="hover at the goal before landing")
    goal_tolerance_m: float = field_spec(
        0.15, unit="m", min=0.01, max=5.0, doc="a leg ends within this distance of its end point"
    )
    leg_timeout_margin_s: float = field_spec(
        10.0, unit="s", min=0.0, max=600.0, doc="a leg may take this much longer than distance/speed"
    )
    accel_limit_m_s2: float = field_spec(
        0.5,
        unit="m/s^2",
        min=0.01,
        max=10.0,
        doc="trapezoidal reference: speed-up and slow-down rate (0.5: 0.25 m to stop from 0.5 m/s)",
    )
    max_lead_m: float = field_spec(
        1.0,
        unit="m",
        min=0.01,
        max=5.0,
        doc="the reference never runs further than this ahead of the vehicle along the leg; the gate "
        "starts slowing it at half of it (1.0: 0.5 m of lead, PX4's MPC_XY_P 0.95 asking ~0.5 m/s "
        "more than the feed-forward, is the push a wedged vehicle needs to fold its arms; less stalls "
        "it in the passageway)",
    )
    max_overrun_m: float = field_spec(
        0.15,
        unit="m",
        min=0.01,
        max=5.0,
        doc="the reference stops while the vehicle is this far ahead of it along the leg (0.15: the surge "
        "after an obstacle exit is braked by the position loop, not by the goal)",
    )
    contact_speed_m_s: float = field_spec(
        0.8,
        unit="m/s",
        min=0.0,
        max=5.0,
        doc="the push: while the arms are folded the reference runs at least this fast (and leads by up to "
        "max_lead_m): a slow entry's momentum cannot fold the arms (at 0.33 m/s it has a quarter of the "
        "springs' 0.24 J), so the push must come at once, before the springs throw the vehicle back "
        "off-centre (0: the leg's speed, the paper)",
    )
    release_hold_s: float = field_spec(
        1.0,
        unit="s",
        min=0.0,
        max=60.0,
        doc="the release: once the folded frame has been held this long (less than release_progress_m "
        "gained along the leg) and then moves again, the reference comes back to release_lead_m ahead of "
        "it and runs at most release_speed_m_s until the arms open or the frame is held again: a held "
        "frame pops in all at once with the push stored in PX4's loops, and a reference running on at "
        "contact_speed_m_s a lead ahead asks PX4 for a tilt that leaves the mixer nothing for yaw while "
        "the walls turn the frame (0: off, the paper)",
    )
    release_speed_m_s: float = field_spec(
        0.3,
        unit="m/s",
        min=0.0,
        max=5.0,
        doc="the release's reference speed (instead of contact_speed_m_s and the leg's)",
    )
    release_lead_m: float = field_spec(
        0.1,
        unit="m",
        min=0.0,
        max=5.0,
        doc="the release's lead over the vehicle (instead of max_lead_m)",
    )
    exit_lead_m: float = field_spec(
        0.2,
        unit="m",
        min=0.0,
        max=5.0,
        doc="when the arms open after a contact, a reference further ahead than this comes back to it: "
        "the lead the obstacle held back would otherwise throw the vehicle past its goal (0: off, the "
        "reference keeps its lead, the paper)",
    )
    hover_settled: bool = field_spec(
        True,
        doc="hover_s counts only while the vehicle is within goal_tolerance_m of the goal (at most "
        "leg_timeout_margin_s longer), so it does not land mid-surge: a mission ends at its goal, as the "
        "verdict requires (false: the fixed hover of the first evaluations, which landed 0.4 m past the "
        "gap's goal in squeeze-firmware mode)",
    )
    centring_rate_m_s_rad: float = field_spec(
        0.15,
        unit="m/s/rad",
        min=0.0,
        max=10.0,
        doc="the fold centring: at an entrance the leg's line walks sideways, away from the arm that folds "
        "more, at this rate per radian of fold asymmetry beyond centring_asymmetry_deg, at most the "
        "vehicle's side lead beside it and its guard radius beside the leg (model.entrance_geometry); "
        "0: off (the paper)",
    )
    centring_asymmetry_rad: float = field_spec(
        math.radians(15.0),
        unit="rad",
        degrees=True,
        min=0.0,
        max=90.0,
        doc="the centring's dead band: folds this alike are a centred frame",
    )
    centring_max_lead_m: float = field_spec(
        -0.02,
        unit="m",
        min=-1.0,
        max=5.0,
        doc="while the centring walks the line the reference leads the vehicle by at most this (negative: "
        "behind it): pressed on, the near guard's friction on its wall end holds the frame against any "
        "sideways pull of PX4's position loop",
    )
    centring_release_s: float = field_spec(
        1.0,
        unit="s",
        min=0.01,
        max=60.0,
        doc="once past the entrance with the arms open for contact_hold_s, the line's shift fades back to "
        "the leg with this time constant",
    )
    release_progress_m: float = field_spec(
        0.05,
        unit="m",
        min=0.001,
        max=1.0,
        doc="the release's test of a held frame: less than this gained along the leg in release_hold_s",
    )
    land: bool = field_spec(True, doc="land (MAVSDK action) at the end")


@dataclass(frozen=True, slots=True)
class MissionParams:
    """Which mission ``run`` flies: a file (relative paths from the config file's folder) or inline."""

    file: str = field_spec("missions/passageway.yaml", doc="mission YAML; empty to use 'inline'")
    inline: MissionSpec | None = field_spec(None, doc="a mission written in place (used when file is empty)")  # noqa: RUF009 - Literal aliases and Optional sections are immutable
    autostart: bool = field_spec(True, doc="fly the mission once preflight passes; false: supervise only")


@dataclass(frozen=True, slots=True)
class LoggingParams:
    """Flight log (CSV) and console logging."""

    level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = field_spec(
        "INFO", live=True, doc="python logging level"
    )
    directory: str = field_spec("logs", doc="flight logs go here (relative to the working directory)")
    flight_log: bool = field_spec(True, doc="write one CSV row per control step")
    flush_rows: int = field_spec(
        240, min=1, max=100000, doc="rows per hand-over to the writer thread (2 s at 120 Hz)"
    )


@dataclass(frozen=True, slots=True)
class OffboardParams:
    """The control step's schedule and the thrust model of control.mode attitude."""

    rate_hz: float = field_spec(
        120.0,
        unit="Hz",
        min=10.0,
        max=500.0,
        doc="control step rate: the paper's mocap rate (120 Hz); up to 500 Hz",
    )
    trigger: Literal["mocap", "timer"] = field_spec(
        "mocap", doc="mocap: one step per mocap frame (timer as backstop at 1.5 periods); timer: fixed rate"
    )
    thr_mdl_fac: float = field_spec(
        0.3, min=0.0, max=1.0, doc="PX4's THR_MDL_FAC, as set on the autopilot (model/thrust_model.py)"
    )
    motor_curve_factor: float = field_spec(
        0.3, min=0.0, max=1.0, doc="the motors' real thrust curve; equal to THR_MDL_FAC when tuned"
    )
