"""The onboard application: sensors in, MAVLink out, the mission and the failsafes in between.

Threads (NatNet, arm-IMU serial, MAVLink reader) publish through ``ThreadBridge`` into latest-value
topics; everything else runs on one asyncio loop:

* the control loop (one step per mocap frame, or per timer tick; a timer backstop keeps it alive
  without mocap): reads the topics with their age limits, runs ``ControlStep``, sends the setpoint, logs
  one row, pets the systemd watchdog. A setpoint is sent only from inputs within their limits, and only
  by this loop: nothing resends an old one, so a stalled loop or lost mocap lets PX4's offboard-loss
  action (COM_OF_LOSS_T, COM_OBL_RC_ACT) take over;
* vision to PX4 (ODOMETRY / VISION_POSITION_ESTIMATE) on every mocap frame;
* the supervisor (10 Hz): link health, mocap-loss action, arm-IMU fallback warnings, heartbeat;
* the mission task: preflight, arm, offboard, legs, hover, land (MAVSDK for arm/land/hold);
* the geometry task (px4 mode): CA_ROTOR*_PX/PY and MC_*RATE_K with echo check, rate-limited.

Every task is supervised (``_spawn``), and so are the loop's callbacks (the mocap-triggered step runs in
one): an exception is logged with its traceback, latches an abort, stops the watchdog pets, flies the
failsafe (PX4 holds, then lands) and ends the run with ``ExitCode.TASK_FAILED``. An abort of any kind is
written to the abort latch (runtime/latch.py) before anything else; a start that finds the latch set, the
last run's marker left behind, or the vehicle armed or in the air, never arms and never switches mode.

SIGHUP reloads the live keys (admittance gains, ...) after validating the whole file.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from squeeze_onboard.control.blind_stop import (
    BlindStop,
    BlindStopParams,
    MotionHistory,
    measured_acceleration_ne,
    tilt_acceleration_ne,
)
from squeeze_onboard.errors import ArmingError, CommandError, ConfigError, PreflightError, SqueezeError
from squeeze_onboard.frames.optitrack import enu_position_to_ned
from squeeze_onboard.model import GRAVITY_M_S2, MassProperties
from squeeze_onboard.model.rotations import quat_to_euler_zyx, yaw_of_quat
from squeeze_onboard.runtime import arming as arming_mod
from squeeze_onboard.runtime import preflight as preflight_mod
from squeeze_onboard.runtime.abort import (
    MOTOR_COUNT,
    AbortLimits,
    AbortMonitor,
    BackOut,
    CrashDetector,
    back_out_point,
    tilt_rad,
)
from squeeze_onboard.runtime.bridge import Stamped, ThreadBridge, Topic
from squeeze_onboard.runtime.config import AppConfig, live_update, load_app_config
from squeeze_onboard.runtime.control_step import ControlStep, Setpoint, StepOutput, arm_folds_rad
from squeeze_onboard.runtime.estimators import ArmAngleStage, VelocityStage
from squeeze_onboard.runtime.flight_checks import (
    DONE,
    EntranceCrossing,
    EstimateMonitor,
    EstimateWatch,
    FlightRecord,
    FrozenPoseDetector,
    LandingWatch,
    PoseJumpDetector,
    StillPoseDetector,
    height_error_m,
    verdict,
)
from squeeze_onboard.runtime.flightlog import FlightLog
from squeeze_onboard.runtime.geometry_push import GeometryPushPolicy
from squeeze_onboard.runtime.latch import ABORT_EXIT_CODES, AbortLatch, ExitCode, state_directory
from squeeze_onboard.runtime.link import (
    PX4_AUTO_SUB_LOITER,
    PX4_FAILSAFE_STATES,
    PX4_MAIN_MODE_AUTO,
    PX4_MAIN_MODE_OFFBOARD,
    AutopilotStatus,
    MavlinkLink,
    px4_mode_name,
)
from squeeze_onboard.runtime.lockstep import Channel, Pacer
from squeeze_onboard.runtime.mission import MissionReference, Reference, load_mission
from squeeze_onboard.runtime.params import MissionSpec
from squeeze_onboard.runtime.sdnotify import SdNotifier, watchdog_period_s
from squeeze_onboard.runtime.sources import SampleSource
from squeeze_onboard.topics import ArmAngles, ArmImuSample, MocapPose

log = logging.getLogger(__name__)

SUPERVISOR_PERIOD_S = 0.1
TIMER_BACKSTOP_PERIODS = 1.5  # in mocap-trigger mode a step also runs after 1.5 periods without a frame
MISSION_POLL_S = 0.02
ESTIMATOR_STATUS_MAX_AGE_S = 2.0  # PX4 sends it at 1 Hz unless asked for more (preflight asks for 5 Hz)
LAND_TIMEOUT_S = 30.0
TASK_CANCEL_TIMEOUT_S = 3.0
# Python hands the GIL between threads every 5 ms by default: a busy worker (flight-log writer, NatNet
# parser) could then delay the control step by up to 5 ms. 0.5 ms bounds that at a few % of overhead.
GIL_SWITCH_INTERVAL_S = 0.0005
LATE_WARN_PERIOD_S = 1.0  # a loaded machine makes many late steps: say so once a second, with a count
MAV_CMD_COMPONENT_ARM_DISARM = 400
PX4_FORCE_DISARM_MAGIC = 21196.0  # param2 of ARM_DISARM: disarm even in the air (PX4 Commander)
MAV_LANDED_STATE_ON_GROUND = 1  # EXTENDED_SYS_STATE.landed_state; 0 is undefined, 2..4 are in the air
MAV_LANDED_STATE_UNDEFINED = 0
LANDED_STATE_WAIT_S = 1.5  # PX4 sends EXTENDED_SYS_STATE at >= 1 Hz on every link
# After EKF2_NOAID_TOUT, PX4's failsafe still takes a moment to drop the position (real SITL,
# tools/px4_vision_loss.py: the descent began 0.68 s after the vision stopped with a 0.5 s timeout):
# the blind stop holds level this much longer.
BLIND_HOLD_MARGIN_S = 0.3
BLIND_ATTITUDE_MAX_AGE_S = 0.1  # PX4 sends ATTITUDE_QUATERNION at 50 Hz: older, the blind stop ends
BLIND_VERTICAL_MAX_AGE_S = 0.2  # LOCAL_POSITION_NED at 30 Hz: older, no vertical damping


async def push_params(link: Any, values: dict[str, float], *, burst: bool) -> set[str]:
    """PARAM_SET each of ``values`` (REAL32) through ``link.set_param``; the names the autopilot echoed.

    PX4 rebuilds its allocation after every CA_ROTOR* change, so while a batch goes out one set at a
    time it flies a geometry that is part old and part new. A burst sends them all before waiting for
    any echo, which shrinks that to the time the sets take on the wire. A failed set is logged and left
    out of the result, so the next batch sends it again.
    """

    async def one(name: str, value: float) -> str | None:
        try:
            await link.set_param(name, value, preflight_mod.PARAM_TYPE_REAL32)
        except CommandError as exc:
            log.warning("geometry update: %s", exc)
            return None
        except Exception as exc:  # e.g. NonFiniteError: this set fails, the next batch sends it again
            log.error("geometry update: %s = %r not sent: %s: %s", name, value, type(exc).__name__, exc)
            return None
        return name

    if burst:
        results = await asyncio.gather(*(one(name, value) for name, value in values.items()))
    else:
        results = [await one(name, value) for name, value in values.items()]
    return {name for name in results if name is not None}


@dataclass(slots=True)
class Health:
    """What the supervisor and the log report."""

    mocap_ok: bool = False
    arm_ok: tuple[bool, bool] = (False, False)
    link_up: bool = False
    armed: bool = False
    mocap_lost_since_s: float = math.inf
    mocap_loss_handled: bool = False
    warnings: list[str] = field(default_factory=list)


class OnboardApp:
    """One run of the app. ``run()`` returns the exit status (0: mission done or stopped cleanly)."""

    def __init__(
        self,
        config: AppConfig,
        *,
        config_path: Path | None,
        mocap: SampleSource,
        arm_imu: SampleSource,
        link_factory: Callable[[ThreadBridge], MavlinkLink],
        clock: Callable[[], float] = time.monotonic,
        notifier: SdNotifier | None = None,
        log_dir: Path | None = None,
        mission: MissionSpec | None = None,
        pacer: Pacer | None = None,
    ) -> None:
        """``clock`` is the app's time (``cmd_run`` passes the loop's ``time``); ``pacer`` paces the
        readers' hand-overs (None: at once, wall clock; runtime/lockstep.py: the simulator's clock)."""
        self.config = config
        self._pacer = pacer
        self._bridge: ThreadBridge | None = None
        self.config_path = config_path
        self._mocap_source = mocap
        self._arm_source = arm_imu
        self._link_factory = link_factory
        self.clock = clock
        self.notifier = notifier or SdNotifier()
        base_dir = config_path.parent if config_path is not None else Path.cwd()
        self.mission_spec = mission if mission is not None else load_mission(config.mission, base_dir)
        self.log_dir = log_dir if log_dir is not None else Path(config.logging.directory)
        self.mocap: Topic[MocapPose] = Topic("mocap")
        self.arm_samples: Topic[ArmImuSample] = Topic("arm_imu")
        self.arm_angles: Topic[ArmAngles] = Topic("arm_angles")
        self.step_out: Topic[StepOutput] = Topic("step")
        self.health = Health()
        self.link: MavlinkLink | None = None
        self.control = ControlStep(config.vehicle, config.control, config.offboard, self.mission_spec)
        self.arm_stage = ArmAngleStage(config)
        self.velocity_stage = VelocityStage(config)
        self.reference: MissionReference | None = None
        self.streaming = False
        self.setpoints_sent = 0
        self.vision_sent = 0
        self.rejected_steps = 0
        self.mission_result: str = "not started"
        self.flight_log: FlightLog | None = None
        self._ref: Reference | None = None
        self._stop_event = asyncio.Event()
        self._tasks: list[asyncio.Task[Any]] = []
        self._armed_by_us = False
        self.frozen_pose = FrozenPoseDetector(config.failsafe.mocap_frozen_s)
        fs = config.failsafe
        self.still_pose = StillPoseDetector(
            fs.mocap_still_window_s, fs.mocap_still_turn_rad, fs.mocap_still_ratio, fs.mocap_frozen_s
        )
        vehicle = config.vehicle
        self.pose_jump = PoseJumpDetector(
            fs.mocap_jump_m, MOTOR_COUNT * vehicle.motor_thrust_max_n / vehicle.total_mass_kg + GRAVITY_M_S2
        )
        self._mocap_frozen = False  # frozen, still or jumped while armed: no mocap for the flight
        # PX4's estimate against the mocap on every frame while armed: EKF2 reset to the vision when it
        # stays beyond EKF2's own innovation gate (ODOMETRY reset_counter)
        self.estimate_watch = EstimateWatch(fs.estimate_reset_m, fs.estimate_reset_hold_s)
        self.vision_resets = 0
        # good velocities and PX4's attitudes, to stop blind from where a bad pose began (blind_stop.py)
        self.motion = MotionHistory(fs.blind_stop_history_s)
        self.blind: BlindStop | None = None
        self._blind_land_at_s = math.inf
        self._last_vision_s = -math.inf
        self._never_arm_again = False
        # Geometry goes to PX4 only once preflight found the SQUEEZE rotor layout there (never to an
        # airframe that is not ours: PX4 accepts any CA_ROTOR* values).
        self.airframe_verified = False
        self._geometry_beta: tuple[float, float] | None = None  # the arms' fold angles of the last step
        self._geometry_policy = GeometryPushPolicy(config.geometry_updates, config.vehicle)
        self._crossings: list[EntranceCrossing] = []  # the mission's entrances, for its verdict
        self._last_sqzgeom_s = -math.inf
        self._last_watchdog_s = -math.inf
        self._watchdog_period_s = watchdog_period_s()
        self._last_step_s = -math.inf
        # mocap trigger: the timer backstop's delay [s] while the control loop runs, and its timer
        self._backstop_s: float | None = None
        self._backstop: asyncio.TimerHandle | None = None
        self._last_sent_frame = -1
        self._usable_checked: tuple[MocapPose, bool] | None = None  # the last pose _usable judged
        # the flight log's CG and inertia diagonal of the last mass properties logged, as floats
        self._logged_props: tuple[MassProperties, tuple[float, ...], tuple[float, ...]] | None = None
        self._late_steps = 0
        self._late_warned_s = -math.inf
        self._arm_sample_s = [math.nan, math.nan]
        self._warned_arm = [False, False]
        self.latch = AbortLatch(state_directory(config.failsafe.state_directory))
        self.refusal: str | None = None  # why this run may not fly (latch, unclean end, vehicle flying)
        self.task_failure: str | None = None
        self._also_failed: set[str] = set()  # tasks that raised after the first failure (logged once)
        self._failure_done = asyncio.Event()
        self._pets_stopped = False
        self._landed_state = MAV_LANDED_STATE_UNDEFINED
        self.abort_limits = AbortLimits.from_params(config.abort, config.vehicle)
        self.abort_monitor = AbortMonitor(self.abort_limits)
        self.crash = CrashDetector(self.abort_limits)
        self.back_out: BackOut | None = None
        self.killed = False
        self._ground_down_m: float | None = None  # NED down of the take-off point (the crash height)
        self._leg_start: tuple[int, np.ndarray] | None = None  # (leg, NED start) of the leg flown
        self._first_fold_progress_m: float | None = None
        # (start, end, end - start, its length) of the leg _leg_progress measures along
        self._leg_line: tuple[np.ndarray, list[float], np.ndarray, float] | None = None
        self._last_setpoint_s = -math.inf
        self.on_step: Callable[[StepOutput, bool], None] | None = None  # tests and the bench observe steps

    # ------------------------------------------------------------------ lifecycle
    async def run(self) -> int:
        sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
        loop = asyncio.get_running_loop()
        loop.set_exception_handler(self._loop_exception)
        self.refusal = self._startup_refusal()
        self.latch.mark_running()
        bridge = ThreadBridge(loop, self._pacer)
        self._bridge = bridge
        self.link = self._link_factory(bridge)
        self.link.on_connection_change = self._on_link_change
        self.link.on_message("EXTENDED_SYS_STATE", self._on_extended_state)
        self.mocap.on_publish(self._on_mocap)
        self.arm_samples.on_publish(self._on_arm_sample)
        if self.config.logging.flight_log:
            stamp = time.strftime("%Y%m%d-%H%M%S")
            self.flight_log = FlightLog(
                self.log_dir / f"flight-{stamp}.csv", self.config.logging.flush_rows, config=self.config
            )
            log.info("flight log: %s", self.flight_log.path)
        self.link.start()
        self._mocap_source.start(
            bridge.publisher(self.mocap, lambda m: m.timestamp_s, Channel.MOCAP),
            lambda n: bridge.consumed(Channel.MOCAP, n),
        )
        self._arm_source.start(
            bridge.publisher(self.arm_samples, lambda s: s.timestamp_s, Channel.ARM_IMU),
            lambda n: bridge.consumed(Channel.ARM_IMU, n),
        )
        bridge.pacer.start(self._inputs_open)
        with contextlib.suppress(NotImplementedError, RuntimeError, ValueError):
            loop.add_signal_handler(signal.SIGHUP, self.reload)
            loop.add_signal_handler(signal.SIGTERM, self.stop)
            loop.add_signal_handler(signal.SIGINT, self.stop)
        self._spawn(self._control_loop(), "control-loop")
        self._spawn(self._supervisor(), "supervisor")
        if self.config.control.mode == "px4":
            self._spawn(self._geometry_task(), "geometry")
        mission_task: asyncio.Task[str] | None = None
        if self.refusal is not None:
            log.error(
                "not flying: %s. Streaming vision and heartbeats only; never arming, never switching "
                "mode. A person checks the vehicle, then runs `squeeze-onboard clear-abort`.",
                self.refusal,
            )
            self.mission_result = f"refused: {self.refusal}"
        elif self.config.mission.autostart:
            mission_task = asyncio.create_task(self._guarded_mission(), name="mission")
            mission_task.add_done_callback(self._on_mission_done)
        self.notifier.ready(f"mission {self.mission_spec.name}: waiting for preflight")
        status = ExitCode.OK
        stop = asyncio.create_task(self._stop_event.wait(), name="stop-request")
        failed = asyncio.create_task(self._failure_done.wait(), name="task-failure")
        try:
            waiting: set[asyncio.Task[Any]] = {stop, failed}
            if mission_task is not None:
                waiting.add(mission_task)
            await asyncio.wait(waiting, return_when=asyncio.FIRST_COMPLETED)
            if self.task_failure is not None:  # let the failsafe (hold, land) go out before shutting down
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(self._failure_done.wait(), self._failsafe_budget_s())
                await self._land_after_task_failure()
            status = self._exit_status(mission_task)
        finally:
            stop.cancel()
            failed.cancel()
            await self._shutdown(mission_task)
        status = self._final_status(status)
        log.info(
            "mission %s: %s (exit %d, %s)", self.mission_spec.name, self.mission_result, status, status.name
        )
        self.latch.mark_clean_end()
        return int(status)

    def _exit_status(self, mission_task: asyncio.Task[str] | None) -> ExitCode:
        """The exit status from how the run ended: a task failure, the mission's result, or a stop."""
        if self.task_failure is not None:
            return ExitCode.TASK_FAILED
        if mission_task is not None and mission_task.done() and not mission_task.cancelled():
            exc = mission_task.exception()
            if isinstance(exc, PreflightError):
                log.error("preflight failed: %s", exc)
                self.mission_result = f"preflight failed: {exc}"
                return ExitCode.PREFLIGHT_FAILED
            if exc is None:
                self.mission_result = mission_task.result()
        if self.refusal is not None:
            return ExitCode.LATCHED
        if self.mission_result == "done":
            return ExitCode.OK
        if self.mission_result.startswith("aborted"):
            return ExitCode.ABORTED
        if mission_task is not None and mission_task.done():
            return ExitCode.MISSION_FAILED
        return ExitCode.OK  # stopped (SIGTERM) before or without a flight

    async def _land_after_task_failure(self) -> None:
        """Until PX4 has landed and disarmed (at most LAND_TIMEOUT_S) the parts still alive go on: vision
        from every mocap frame, which PX4's landing needs indoors (without it EKF2 loses its position and
        PX4 can only descend blind), and the link. The watchdog is no longer petted: under systemd it
        ends the process WatchdogSec after the failure, and the restart finds the latch and streams
        vision only (docs/SAFETY.md)."""
        status = self.link.status.latest if self.link is not None else None
        if self._armed_by_us and status is not None and status.value.armed:
            log.error("task failure: vision goes on until PX4 has landed and disarmed")
            await self._wait_disarmed(LAND_TIMEOUT_S)

    def _failsafe_budget_s(self) -> float:
        """Time the task-failure failsafe may take: the hold plus two commands."""
        return self.config.failsafe.task_failure_hold_s + 2.0 * self.config.link.command_timeout_s

    def _final_status(self, status: ExitCode) -> ExitCode:
        """Latch every abort; a stop while the vehicle is still armed by us is one."""
        status_msg = self.link.status.latest if self.link is not None else None
        still_armed = self._armed_by_us and status_msg is not None and status_msg.value.armed
        if status == ExitCode.OK and still_armed:
            self.mission_result = "aborted: stopped while the vehicle was armed"
            status = ExitCode.ABORTED
        flown_and_failed = status == ExitCode.MISSION_FAILED and self._armed_by_us
        if (status in ABORT_EXIT_CODES and status != ExitCode.LATCHED) or flown_and_failed:
            self.latch.set(self.mission_result)
        return status

    # ------------------------------------------------------------------ supervision and the latch
    def _spawn(self, coro: Any, name: str) -> asyncio.Task[Any]:
        """A supervised task: kept, awaited on shutdown, its exception a task failure."""
        task = asyncio.create_task(coro, name=name)
        task.add_done_callback(self._on_task_done)
        self._tasks.append(task)
        return task

    def _on_task_done(self, task: asyncio.Task[Any]) -> None:
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None:
            self._task_failed(task.get_name(), exc)
        elif task.get_name() in ("control-loop", "supervisor", "geometry"):
            self._task_failed(task.get_name(), RuntimeError("returned while the app runs"))

    def _on_mission_done(self, task: asyncio.Task[str]) -> None:
        if task.cancelled():
            return
        exc = task.exception()
        if exc is not None and not isinstance(exc, PreflightError):
            self._task_failed(task.get_name(), exc)

    def _loop_exception(self, loop: asyncio.AbstractEventLoop, context: dict[str, Any]) -> None:
        """An exception in a loop callback (the mocap-triggered step runs in one) is a task failure."""
        exc = context.get("exception")
        if isinstance(exc, Exception):
            self._task_failed(str(context.get("message", "callback")), exc)
        else:
            loop.default_exception_handler(context)

    def _task_failed(self, name: str, exc: BaseException) -> None:
        """Log with the traceback, latch, stop petting the watchdog, fly the failsafe, then end the run."""
        if self.task_failure is not None:
            if name not in self._also_failed:  # once per task: a step raising on every frame floods no log
                self._also_failed.add(name)
                log.error(
                    "%s also raised: %s: %s",
                    name,
                    type(exc).__name__,
                    exc,
                    exc_info=(type(exc), exc, exc.__traceback__),
                )
            return
        self.task_failure = f"task {name} raised {type(exc).__name__}: {exc}"
        log.critical("%s", self.task_failure, exc_info=(type(exc), exc, exc.__traceback__))
        self._pets_stopped = True
        was_streaming = self.streaming
        self.streaming = False
        self.mission_result = f"aborted: {self.task_failure}"
        self.latch.set(self.mission_result)
        task = asyncio.create_task(self._task_failure_failsafe(was_streaming), name="task-failure-failsafe")
        self._tasks.append(task)

    async def _task_failure_failsafe(self, was_streaming: bool) -> None:
        """Hold, then land, if we are flying the vehicle; never raises (it is the last resort).

        PX4 runs Hold (AUTO_LOITER) only with a global position: indoors on vision alone (no
        GPS_GLOBAL_ORIGIN) it answers the switch ACCEPTED, stays in OFFBOARD and tells "Switching to mode
        'HOLD' is currently not possible" (mockpx4/mode_requirements.py, as SITL did). So without an
        origin the app lands at once rather than ask for a hold that cannot happen.
        """
        try:
            link = self.link
            status = link.status.latest if link is not None else None
            if link is not None and self._armed_by_us and status is not None and status.value.armed:
                hold_s = self.config.failsafe.task_failure_hold_s
                if link.gps_origin.latest is not None:
                    log.error("failsafe: PX4 holds for %.1f s, then lands", hold_s)
                    try:
                        await link.set_mode(PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_LOITER)
                    except Exception as exc:  # PX4's offboard-loss action remains
                        log.error("hold not confirmed: %s", exc)
                    await asyncio.sleep(hold_s)
                else:
                    log.error(
                        "failsafe: PX4 cannot hold without a global position (no GPS_GLOBAL_ORIGIN): "
                        "landing at once"
                    )
                try:
                    await self._mavsdk_action("land")
                except Exception as exc:
                    log.error("land not confirmed: %s (PX4's offboard-loss action lands it)", exc)
            elif was_streaming:
                log.error("failsafe: not armed by this run; PX4's own failsafe has the vehicle")
        finally:
            self._failure_done.set()

    def _startup_refusal(self) -> str | None:
        """Why this start may not fly: the latch, or a marker left by a run that did not end cleanly."""
        record = self.latch.read()
        if record is not None:
            return f"abort latch set ({self.latch.latch_path}): {record.reason}"
        marker = self.latch.leftover_marker()
        if marker is not None:
            reason = f"the previous run (pid {marker.pid}) ended without a clean shutdown (killed or crashed)"
            self.latch.set(reason)
            return f"abort latch set ({self.latch.latch_path}): {reason}"
        return None

    def _on_extended_state(self, msg: Any) -> None:
        self._landed_state = int(msg.landed_state)

    def vehicle_flying(self) -> str | None:
        """Why the autopilot looks armed or in the air (heartbeat, EXTENDED_SYS_STATE), None if not."""
        status = self.link.status.latest if self.link is not None else None
        if status is not None and status.value.armed:
            return "the vehicle is armed"
        if self._landed_state not in (MAV_LANDED_STATE_UNDEFINED, MAV_LANDED_STATE_ON_GROUND):
            return f"the vehicle is in the air (landed_state {self._landed_state})"
        return None

    async def _guarded_mission(self) -> str:
        """Autostart only on a fresh start: the autopilot heard, disarmed and on the ground."""
        link = self.link
        assert link is not None
        if self.config.link.signing.provision:
            # Before the heartbeat wait: an autopilot without our key sends unsigned frames, all refused.
            try:
                await link.provision_signing()
            except CommandError as exc:
                raise PreflightError(f"signing not provisioned: {exc}") from exc
        await self._wait(
            lambda: link.connected(self.clock()),
            self.config.preflight.autopilot_timeout_s,
            "no autopilot heartbeat",
        )
        # PX4 streams EXTENDED_SYS_STATE (the landed state) more slowly than it first heartbeats: give it
        # a moment; an autopilot that never sends it is judged by its armed flag alone.
        deadline = self.clock() + LANDED_STATE_WAIT_S
        while self._landed_state == MAV_LANDED_STATE_UNDEFINED and self.clock() < deadline:
            if self.vehicle_flying() is not None:
                break
            await asyncio.sleep(MISSION_POLL_S)
        flying = self.vehicle_flying()
        if flying is not None:
            self.refusal = f"{flying} at start: a restart never takes over a flying vehicle"
            self.latch.set(self.refusal)
            log.error("not flying: %s; streaming vision and heartbeats only", self.refusal)
            await self._stop_event.wait()
            return f"refused: {self.refusal}"
        return await self._mission()

    def stop(self) -> None:
        log.info("stop requested")
        self._stop_event.set()

    async def _shutdown(self, mission_task: asyncio.Task[str] | None) -> None:
        if self._bridge is not None:  # lockstep: the run is over; what follows runs on the wall clock
            self._bridge.pacer.detach()
        self.notifier.stopping()
        self.streaming = False
        tasks = [*self._tasks, *([mission_task] if mission_task is not None else [])]
        for t in tasks:
            t.remove_done_callback(self._on_task_done)  # a cancelled task's end is not a failure
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(t, TASK_CANCEL_TIMEOUT_S)
        self._mocap_source.stop()
        self._arm_source.stop()
        if self.link is not None:
            self.link.close()
        if self.flight_log is not None:
            self.flight_log.close()
        if self._bridge is not None:
            self._bridge.pacer.close()

    # ------------------------------------------------------------------ inputs
    def _inputs_open(self) -> bool:
        """Both sensor transports are up (called from the pacer's thread: reads snapshots only)."""
        for source in (self._mocap_source, self._arm_source):
            health = getattr(source, "health", None)
            if health is not None and not health().connected:
                return False
        return getattr(self._mocap_source, "rigid_body_id", 0) is not None

    def _on_mocap(self, pose: MocapPose) -> None:
        """Every mocap frame: vision to PX4 (at the mocap rate), wake the control loop."""
        now = self.clock()
        usable = self._usable(pose)
        repeated = self.frozen_pose.update(pose.timestamp_s, pose.position_ned_m, pose.quat_ned_frd_wxyz)
        still = self._pose_still(now, pose, usable)
        if not self._armed_by_us:
            self.pose_jump.reset()  # a jump is judged from the first frame of the flight on
        jumped = usable and self.pose_jump.update(pose.timestamp_s, pose.position_ned_m)
        # On the ground a still body in a noiseless simulator repeats: only while armed. Once seen, a
        # frozen solver is not trusted again this flight (a still pose comes and goes with the frame's
        # motion: each new turn of PX4's IMU would re-arm a loss it had just let go of).
        frozen = (repeated or still or jumped or self._mocap_frozen) and self._armed_by_us
        if frozen and not self._mocap_frozen:
            fs = self.config.failsafe
            if jumped:
                why = f"it jumped {self.pose_jump.jump_m:.2f} m off its prediction"
            elif repeated:
                why = f"no change for {fs.mocap_frozen_s:.2f} s (fresh stamps)"
            else:
                turns = self.still_pose.turns_rad or (math.nan, math.nan)
                why = (
                    f"its tilt turned {math.degrees(turns[0]):.1f} deg in {fs.mocap_still_window_s:.2f} s, "
                    f"PX4's IMU {math.degrees(turns[1]):.1f} deg"
                )
            log.error("mocap pose not trusted (%s): no mocap for the rest of this flight", why)
            if not jumped:  # a jumped frame is never sent; a frozen or still one was
                self._start_blind_stop(now)
        self._mocap_frozen = frozen
        if usable and not frozen and now - pose.timestamp_s <= self.config.failsafe.mocap_timeout_s:
            self._watch_estimate(now, pose)
            self.velocity_stage.update(pose)
            velocity = self.velocity_stage.velocity(now)
            if velocity is not None:
                self.motion.add_pose(now, pose.position_ned_m, velocity)
            self._send_vision(pose)
        if self.config.offboard.trigger == "mocap":
            self.step(now)

    def _watch_estimate(self, now: float, pose: MocapPose) -> None:
        """While armed, a vision reset when PX4's estimate stayed beyond EKF2's innovation gate: EKF2 sets
        its position to the vision's when ODOMETRY's reset_counter changes (flight_checks.EstimateWatch)."""
        link = self.link
        if link is None or not self._armed_by_us:
            return
        est = link.local_position.fresh(now, preflight_mod.ESTIMATE_MAX_AGE_S)
        if est is None or not self.estimate_watch.update(now, est.position_ned_m, pose.position_ned_m):
            return
        self.vision_resets += 1
        log.warning(
            "PX4's estimate %.2f m from the mocap for %.2f s: EKF2 reset to the vision (reset %d)",
            self.estimate_watch.error_m,
            self.config.failsafe.estimate_reset_hold_s,
            self.vision_resets,
        )

    def _send_vision(self, pose: MocapPose) -> None:
        link = self.link
        if link is None:
            return
        lp = self.config.link
        usec = int(pose.timestamp_s * 1e6)
        if lp.vision_message == "odometry":
            ok = link.send_built(
                lambda: link.encoder.odometry(
                    usec,
                    pose.position_ned_m,
                    pose.quat_ned_frd_wxyz,
                    lp.vision_position_std_m,
                    lp.vision_attitude_std_rad,
                    self.vision_resets % 256,
                ),
                "vision odometry",
            )
        else:
            rpy = quat_to_euler_zyx(np.asarray(pose.quat_ned_frd_wxyz))
            ok = link.send_built(
                lambda: link.encoder.vision_position_estimate(
                    usec, pose.position_ned_m, rpy, reset_counter=self.vision_resets % 256
                ),
                "vision position estimate",
            )
        self.vision_sent += ok
        if ok:
            self._last_vision_s = self.clock()

    def _on_arm_sample(self, sample: ArmImuSample) -> None:
        if sample.arm_index in (0, 1):
            self._arm_sample_s[sample.arm_index] = sample.timestamp_s
        body = self.link.attitude.latest if self.link is not None else None
        angles = self.arm_stage.update(sample, body.value if body is not None else None, self.clock())
        if angles is not None:
            self.arm_angles.publish(angles, angles.timestamp_s)

    # ------------------------------------------------------------------ control loop
    async def _control_loop(self) -> None:
        """Timer trigger: a step per tick. Mocap trigger: steps run in ``_on_mocap``; this is the backstop
        that keeps failsafes, the log and the watchdog going when frames stop."""
        period = 1.0 / self.config.offboard.rate_hz
        loop = asyncio.get_running_loop()
        if self.config.offboard.trigger == "mocap":
            # One timer that every step moves on (``_arm_backstop``): it fires only when frames stop. A
            # wake-up every backstop period to find them still coming cost the loop more than a step.
            self._backstop_s = period * TIMER_BACKSTOP_PERIODS
            self._arm_backstop()
            try:
                await loop.create_future()  # never done: the timer runs the steps until cancelled
            finally:
                self._backstop_s = None
                if self._backstop is not None:
                    self._backstop.cancel()
                    self._backstop = None
        next_tick = loop.time()
        while True:
            next_tick += period
            delay = next_tick - loop.time()
            if delay < -period:  # fell behind (stall): restart the schedule, never burst old steps
                next_tick = loop.time()
                delay = 0.0
            await asyncio.sleep(max(0.0, delay))
            self.step(self.clock())

    def _arm_backstop(self) -> None:
        """(Re)start the mocap trigger's backstop: a step ``_backstop_s`` after this moment, unless a step
        runs before then (each one calls this again)."""
        assert self._backstop_s is not None
        if self._backstop is not None:
            self._backstop.cancel()
        self._backstop = asyncio.get_running_loop().call_later(self._backstop_s, self._backstop_step)

    def _backstop_step(self) -> None:
        """No step for TIMER_BACKSTOP_PERIODS (no frames): one from the timer, which keeps the failsafes,
        the log and the watchdog going."""
        self._backstop = None
        self.step(self.clock())

    def step(self, now: float) -> StepOutput | None:
        """One control step at ``now`` (monotonic s). Public for the bench and the tests."""
        fs = self.config.failsafe
        late = now - self._last_step_s
        if (
            self._last_step_s > -math.inf
            and late > fs.loop_overrun_warn_s + 1.0 / self.config.offboard.rate_hz
        ):
            self._late_steps += 1
            if now - self._late_warned_s >= LATE_WARN_PERIOD_S:
                log.warning(
                    "control step %.1f ms late (%d late steps so far)",
                    1e3 * (late - 1.0 / self.config.offboard.rate_hz),
                    self._late_steps,
                )
                self._late_warned_s = now
        if (
            self.streaming
            and self._last_step_s > -math.inf
            and late > self.config.preflight.offboard_loss_timeout_s
        ):
            # PX4 has had no setpoint for longer than COM_OF_LOSS_T and flies its failsafe now: a loop
            # that wakes up must not take the vehicle back with setpoints from before its stall.
            log.error("control loop stalled for %.2f s: streaming stops, the mission is aborted", late)
            self._abort("aborted: control loop stalled")
        self._last_step_s = now
        if self._backstop_s is not None:
            self._arm_backstop()
        t0 = time.perf_counter()
        pose = self.mocap.fresh(now, fs.mocap_timeout_s)
        mocap_ok = pose is not None and self._usable(pose) and not self._mocap_frozen
        angles = self.arm_angles.latest
        arm_valid = (False, False)
        if angles is not None and now - angles.timestamp_s <= fs.arm_imu_timeout_s:
            arm_valid = angles.value.valid
        self.health.mocap_ok = mocap_ok
        self.health.arm_ok = arm_valid
        out: StepOutput | None = None
        sent = False
        folds = self._arm_folds(angles, arm_valid)
        fold_unknown = not all(arm_valid)
        if mocap_ok:
            assert pose is not None
            velocity = self.velocity_stage.velocity(now)
            ref = self._update_reference(now, pose, folds, fold_unknown)
            try:
                out = self.control.step(
                    now,
                    pose,
                    angles.value if angles is not None else None,
                    arm_valid,
                    ref,
                    velocity,
                )
            except ValueError as exc:  # a bad sample is rejected; the loop keeps running and says why
                self.rejected_steps += 1
                log.error("control step rejected its inputs: %s", exc)
                out = None
        if mocap_ok:
            assert pose is not None
            self._watch_for_abort(now, pose, folds, fold_unknown)
        elif self._armed_by_us and not self.killed:
            self._watch_for_crash_without_mocap(now)
        if self.blind is not None:
            self._blind_step(now)
        # At the step's resolution, not only the supervisor's 10 Hz: the mocap-loss action (timeout +
        # grace, 0.4 s) must go out before PX4's offboard-loss timeout (0.5 s) takes the vehicle.
        self._check_mocap_loss(now)
        self._check_setpoint_gap(now)
        if out is not None:
            self.step_out.publish(out, now)
            self._geometry_beta = out.beta_rad
            assert pose is not None
            # Mocap trigger: one setpoint per frame; a backstop step on the same frame resends nothing.
            new_input = self.config.offboard.trigger == "timer" or pose.frame_number != self._last_sent_frame
            if self.streaming and out.setpoint is not None and new_input:
                sent = self._send_setpoint(out.setpoint, now)
                if sent:
                    self._last_sent_frame = pose.frame_number
            if self.streaming and self.config.control.mode == "squeeze-firmware":
                self._send_sqzgeom(out, now)
        self._pet_watchdog(now)
        if self.flight_log is not None:
            self._log_row(now, pose if mocap_ok else None, out, sent, time.perf_counter() - t0)
        if self.on_step is not None and out is not None:
            self.on_step(out, sent)
        return out

    def _usable(self, pose: MocapPose) -> bool:
        """Tracked and finite; the answer kept for the frame it was asked of (the frame's callbacks and
        its step ask it of the same pose, whose fields are immutable)."""
        checked = self._usable_checked
        if checked is not None and checked[0] is pose:
            return checked[1]
        usable = pose.tracking_valid and _pose_finite(pose)
        self._usable_checked = (pose, usable)
        return usable

    def _pose_still(self, now: float, pose: MocapPose, usable: bool) -> bool:
        """The mocap's tilt against PX4's own (ATTITUDE_QUATERNION, from its IMU): a frozen pose with
        noise on it (flight_checks.StillPoseDetector)."""
        attitude = self.link.attitude.latest if self.link is not None else None
        if attitude is not None:
            self.still_pose.update_autopilot(attitude.timestamp_s, attitude.value.quat_ned_frd_wxyz)
            self.motion.add_attitude(attitude.timestamp_s, attitude.value.quat_ned_frd_wxyz)
            imu = self.link.imu.latest if self.link is not None else None
            if imu is not None:
                q = attitude.value.quat_ned_frd_wxyz
                self.motion.add_imu(imu.timestamp_s, imu.value.accel_frd_m_s2, q)
        if not usable:
            return False
        return self.still_pose.update(now, pose.quat_ned_frd_wxyz)

    def _start_blind_stop(self, now: float) -> None:
        """The pose sent since it stood still was wrong, so PX4's estimate is too: stop on PX4's attitude
        alone (control/blind_stop.py), hold level until PX4 has given up the position it fused, then
        land: PX4's landing without a position is a level descent."""
        attitude = self.link.attitude.latest if self.link is not None else None
        fs = self.config.failsafe
        bad_since_s = self.motion.still_since(fs.blind_stop_still_radius_m)
        start = None if bad_since_s is None else self.motion.velocity_before(bad_since_s)
        if (
            not (self.streaming and self._armed_by_us)
            or attitude is None
            or start is None
            or bad_since_s is None
        ):
            return  # not flying, or nothing to start from: the mocap-loss landing as for any loss
        if float(np.linalg.norm(start)) * (now - bad_since_s) < fs.blind_stop_min_error_m:
            # Found before the frame got far from the pose PX4 fused (it hovered, or the pose was caught
            # in 0.1 s): PX4's landing on its estimate is the better one. Dead reckoning on the attitude
            # is not: walls that hold a tilted frame in a passage make a speed out of the tilt.
            return
        velocity = self.motion.carried(start, bad_since_s, now)
        params = BlindStopParams(
            fs.blind_stop_tilt_max_rad,
            fs.blind_stop_velocity_gain_1_s,
            fs.blind_stop_vertical_gain_1_s,
            fs.blind_stop_stopped_m_s,
            fs.blind_stop_max_s,
        )
        self.blind = BlindStop(params, velocity, now, yaw_of_quat(attitude.value.quat_ned_frd_wxyz))
        self._blind_land_at_s = self._last_vision_s + fs.blind_noaid_timeout_s + BLIND_HOLD_MARGIN_S
        self.health.mocap_loss_handled = True  # the blind stop is this loss's action
        self._abort("aborted: mocap lost")
        log.error(
            "blind stop: %.2f m/s dead-reckoned on PX4's attitude since the pose went wrong; braking, then "
            "PX4 lands once it has dropped that position (EKF2_NOAID_TOUT %.1f s)",
            float(np.linalg.norm(velocity)), fs.blind_noaid_timeout_s,
        )  # fmt: skip
        self._spawn(self._shorten_dead_reckoning(), "blind-stop-noaid")

    async def _shorten_dead_reckoning(self) -> None:
        link = self.link
        assert link is not None
        value = round(self.config.failsafe.blind_noaid_timeout_s * preflight_mod.US_PER_S)
        try:
            await link.set_param("EKF2_NOAID_TOUT", value, preflight_mod.PARAM_TYPE_INT32)
        except CommandError as exc:
            log.error("blind stop: EKF2_NOAID_TOUT not set (%s): PX4 keeps the fused position longer", exc)

    def _blind_step(self, now: float) -> None:
        """One blind-stop setpoint (attitude and thrust), or its end: PX4 lands."""
        blind, link = self.blind, self.link
        assert blind is not None
        attitude = link.attitude.latest if link is not None else None
        if link is None or attitude is None or now - attitude.timestamp_s > BLIND_ATTITUDE_MAX_AGE_S:
            self.blind = None
            log.error("blind stop: no fresh attitude from PX4; PX4's offboard-loss failsafe lands")
            return
        imu = link.imu.fresh(now, BLIND_ATTITUDE_MAX_AGE_S)
        q = attitude.value.quat_ned_frd_wxyz
        accel = tilt_acceleration_ne(q) if imu is None else measured_acceleration_ne(imu.accel_frd_m_s2, q)
        blind.propagate(now, accel)
        if blind.stopped_s is not None and now >= self._blind_land_at_s:
            self.blind = None
            log.error("blind stop: stopped, PX4's position dropped; asking PX4 to land (a level descent)")
            self._spawn(self._land_after_blind_stop(), "blind-stop-land")
            return
        lp = link.local_position.latest
        vz = (
            lp.value.velocity_ned_m_s[2]
            if lp is not None and now - lp.timestamp_s <= BLIND_VERTICAL_MAX_AGE_S
            else None
        )
        cmd = blind.command(now, vz)
        thrust = self.control.thrust_model.normalized(
            cmd.specific_thrust_m_s2 * self.config.vehicle.total_mass_kg
        )
        ms = link.time_boot_ms()
        if link.send_built(
            lambda: link.encoder.attitude_target(ms, cmd.quat_ned_frd_wxyz, thrust), "blind stop"
        ):
            self.setpoints_sent += 1
            self._last_setpoint_s = now

    async def _land_after_blind_stop(self) -> None:
        try:
            await self._mavsdk_action("land")
        except (CommandError, SqueezeError) as exc:  # PX4's offboard-loss action (Land) remains
            log.error("blind stop: land not confirmed: %s", exc)

    def _arm_folds(
        self, angles: Stamped[ArmAngles] | None, arm_valid: tuple[bool, bool]
    ) -> tuple[float, float] | None:
        """(left, right) arm fold from the unfolded angle (arm 2 is the left one, beta1); None unless both
        IMUs are fresh: a retry must not steer on a stale arm."""
        if angles is None or not all(arm_valid):
            return None
        beta = (angles.value.beta1_rad, angles.value.beta2_rad)
        return arm_folds_rad(beta, self.config.vehicle.beta_unfolded_rad)

    def _update_reference(
        self,
        now: float,
        pose: MocapPose,
        fold_rad: tuple[float, float] | None,
        fold_unknown: bool = False,
    ) -> Reference | None:
        if self.back_out is not None:  # a safe abort flies its own reference
            if not self.streaming:
                return None
            self._ref = self.back_out.update(now, pose.position_ned_m)
            return self._ref
        if self.reference is None or not self.streaming:
            return self._ref if self._ref is not None and self.streaming else None
        self._ref = self.reference.update(now, pose.position_ned_m, fold_rad, fold_unknown=fold_unknown)
        return self._ref

    def _send_setpoint(self, sp: Setpoint, now: float) -> bool:
        """Send one setpoint, only if every input it came from is within its age limit right now."""
        link = self.link
        if link is None or now - sp.input_time_s > self.config.failsafe.mocap_timeout_s:
            return False
        ms = link.time_boot_ms()
        if self.config.control.mode == "attitude":
            q, thrust = sp.quat_ned_frd_wxyz, sp.thrust_normalised
            if q is None or thrust is None:
                return False
            ok = link.send_built(lambda: link.encoder.attitude_target(ms, q, thrust), "attitude setpoint")
        else:
            ok = link.send_built(
                lambda: link.encoder.position_target(
                    ms, sp.position_ned_m, sp.velocity_ned_m_s, sp.yaw_rad, sp.acceleration_ned_m_s2
                ),
                "position setpoint",
            )
        self.setpoints_sent += ok
        if ok:
            self._last_setpoint_s = now
        return ok

    def _check_setpoint_gap(self, now: float) -> None:
        """No setpoint for longer than COM_OF_LOSS_T while streaming (an input missing, a step refused):
        PX4 flies its offboard-loss failsafe now, and the app must not take the vehicle back."""
        gap = now - self._last_setpoint_s
        limit = self.config.preflight.offboard_loss_timeout_s
        if self.streaming and self._last_setpoint_s > -math.inf and gap > limit:
            log.error("no setpoint sent for %.2f s: PX4's offboard-loss failsafe has the vehicle", gap)
            self._abort("aborted: no setpoint within the offboard-loss timeout")

    # ------------------------------------------------------------------ abort criteria and the safe abort
    def _watch_for_abort(
        self, now: float, pose: MocapPose, folds: tuple[float, float] | None, fold_unknown: bool
    ) -> None:
        """The crash detector (kill) whenever this run armed the vehicle; the abort criteria while the
        mission streams (then the back-out)."""
        tilt = tilt_rad(pose.quat_ned_frd_wxyz)
        if not self._armed_by_us:
            self._ground_down_m = pose.position_ned_m[2]  # on the ground until armed: the crash height's zero
            return
        if self._ground_down_m is not None and not self.killed:
            height = self._ground_down_m - pose.position_ned_m[2]
            if self.crash.update(now, tilt, height):
                self._kill(f"crashed: tilt {math.degrees(tilt):.0f} deg at {height:.2f} m over the take-off")
                return
        if not self.streaming or self.back_out is not None or not self.config.abort.enabled:
            return
        body_timeout_s = self.config.estimation.arm_angles.body_rate_timeout_s
        body = self.link.attitude.fresh(now, body_timeout_s) if self.link is not None else None
        rate = math.hypot(body.omega_frd_rad_s[0], body.omega_frd_rad_s[1]) if body is not None else None
        folded = None if fold_unknown or folds is None else max(folds) > self.mission_spec.contact_fold_rad
        progress = self._leg_progress(pose, folded)
        reason = self.abort_monitor.update(now, tilt, rate, folded, progress)
        if reason is not None:
            self._begin_safe_abort(now, pose, reason)

    def _watch_for_crash_without_mocap(self, now: float) -> None:
        """Without mocap the crash detector reads PX4's attitude (from its IMU). With no height to tell
        the floor from the air, a tilt past the crash tilt counts wherever the frame is: held that long,
        the motors cannot hold it up anyway (seen: a frame tipped in the passage and pushed along the
        floor at full thrust until it flew away)."""
        body = self.link.attitude.fresh(now, BLIND_ATTITUDE_MAX_AGE_S) if self.link is not None else None
        if body is None:
            return
        tilt = tilt_rad(body.quat_ned_frd_wxyz)
        if self.crash.update(now, tilt, 0.0):
            self._kill(f"crashed: tilt {math.degrees(tilt):.0f} deg (PX4's attitude; no mocap)")

    def _leg_progress(self, pose: MocapPose, folded: bool | None) -> float | None:
        """Progress along the leg flown [m] (None off a leg); notes where the arms first folded on it."""
        ref = self._ref
        if self.reference is None or ref is None or ref.phase != "leg":
            return None
        start, end = self.reference.leg_line_ned_m
        if self._leg_start is None or self._leg_start[0] != ref.leg_index:
            self._leg_start = (ref.leg_index, start)
            self._first_fold_progress_m = None
        start = self._leg_start[1]
        line = self._leg_line
        if line is None or line[0] is not start or line[1] != end.tolist():  # a new leg: its line
            along = end - start
            line = self._leg_line = (start, end.tolist(), along, float(np.linalg.norm(along)))
        _, _, along, length = line
        if length <= 0.0:
            return None
        progress = float(along @ (np.asarray(pose.position_ned_m) - start)) / length
        if folded and self._first_fold_progress_m is None:
            self._first_fold_progress_m = progress
        return progress

    def _begin_safe_abort(self, now: float, pose: MocapPose, reason: str) -> None:
        """Back out along the approach to a hover point clear of the obstacle and land there; land in
        place off a leg (take-off, hover), where there is no approach to back out along."""
        self.mission_result = f"aborted: {reason}"
        self.latch.set(self.mission_result)
        position = np.asarray(pose.position_ned_m, dtype=float)
        ref = self._ref
        if self._leg_start is None or ref is None or ref.phase != "leg" or self.reference is None:
            log.error("abort: %s; landing in place (no approach to back out along)", reason)
            self._spawn(self._land_after_abort(), "safe-abort")
            return
        start = self._leg_start[1]
        _, end = self.reference.leg_line_ned_m
        direction = (end - start) / float(np.linalg.norm(end - start))
        progress = float(direction @ (position - start))
        clearance = self.abort_limits.clearance_m
        to = back_out_point(start, direction, self._first_fold_progress_m, progress, clearance)
        to[2] = position[2]  # back out at the height flown
        self.back_out = BackOut(
            now, position, to, ref.heading_rad, ref.leg_index, self.abort_limits, self._ground_down_m
        )
        log.error(
            "abort: %s; backing out %.2f m along the approach to hover at (%.2f, %.2f, %.2f) NED, then land",
            reason,
            float(np.linalg.norm(to - position)),
            *to,
        )
        self._spawn(self._land_after_abort(), "safe-abort")

    async def _land_after_abort(self) -> None:
        """Wait for the back-out (if any) to reach its hover point and hover, then land there."""
        told = False
        while self.back_out is not None and self.streaming and not self.back_out.done(self.clock()):
            if self.back_out.held and not told:
                told = True
                lim = self.abort_limits
                log.error(
                    "abort: the back-out made no progress for %.0f s (held): lowering the vehicle "
                    "where it is on a %.2f m leash to the floor, then land",
                    lim.back_out_held_s,
                    lim.back_out_lead_m,
                )
            await asyncio.sleep(MISSION_POLL_S)
        if not self.streaming:
            return  # another failsafe took over meanwhile
        if self.back_out is not None and self.back_out.gave_up:
            log.error(
                "abort: the back-out made no progress for %.0f s (held%s); landing where it is",
                self.abort_limits.back_out_held_s,
                ", also while lowered" if told else "",
            )
        self.streaming = False
        try:
            await self._mavsdk_action("land")
        except CommandError as exc:  # PX4's offboard-loss action (COM_OBL_RC_ACT: land) remains
            log.error("abort: land not confirmed: %s", exc)

    def _kill(self, reason: str) -> None:
        """Disarm at once, in the air or not (MAV_CMD_COMPONENT_ARM_DISARM, PX4's force magic)."""
        self.killed = True
        self.streaming = False
        self.mission_result = f"aborted: {reason}"
        self.latch.set(self.mission_result)
        log.critical("%s: killing the motors", reason)
        link = self.link
        if link is not None:
            self._spawn(self._send_kill(link), "kill")

    async def _send_kill(self, link: MavlinkLink) -> None:
        try:
            await link.command(MAV_CMD_COMPONENT_ARM_DISARM, [0.0, PX4_FORCE_DISARM_MAGIC, 0, 0, 0, 0, 0])
        except CommandError as exc:
            log.critical("kill not acknowledged: %s", exc)

    def _send_sqzgeom(self, out: StepOutput, now: float) -> None:
        if now - self._last_sqzgeom_s < 1.0 / self.config.geometry_updates.sqzgeom_rate_hz:
            return
        link = self.link
        if link is None:
            return
        self._last_sqzgeom_s = now
        props = out.props
        link.send_built(
            lambda: link.encoder.sqzgeom(
                int(now * 1e6), out.beta_rad, props.cg_m.tolist(), props.inertia_kg_m2.tolist()
            ),
            "SQZGEOM",
        )

    def _pet_watchdog(self, now: float) -> None:
        if self._pets_stopped:  # a task died: the watchdog must see it even if this loop lives on
            return
        period = self._watchdog_period_s
        if period is not None and now - self._last_watchdog_s >= period:
            self._last_watchdog_s = now
            self.notifier.watchdog()

    def _log_row(
        self, now: float, pose: MocapPose | None, out: StepOutput | None, sent: bool, duration_s: float
    ) -> None:
        assert self.flight_log is not None
        nan = math.nan
        p = pose.position_ned_m if pose is not None else (nan, nan, nan)
        q = pose.quat_ned_frd_wxyz if pose is not None else (nan, nan, nan, nan)
        ref = self._ref
        rp = ref.position_ned_m if ref is not None else (nan, nan, nan)
        rv = ref.velocity_ned_m_s if ref is not None else (nan, nan, nan)
        if out is not None:
            beta = out.beta_rad
            logged = self._logged_props
            if logged is None or logged[0] is not out.props:  # a new fold (the step caches per fold)
                cg, J = out.props.cg_m, out.props.inertia_kg_m2
                cg_floats = (float(cg[0]), float(cg[1]), float(cg[2]))
                logged = (out.props, cg_floats, (float(J[0, 0]), float(J[1, 1]), float(J[2, 2])))
                self._logged_props = logged
            _, cgt, jd = logged
            yaw, yaw_d, adm = out.yaw_rad, out.yaw_d_rad, out.admittance_on
            sp = out.setpoint
        else:
            beta, cgt, jd, yaw, yaw_d, adm, sp = (nan, nan), (nan,) * 3, (nan,) * 3, nan, nan, False, None
        sq = sp.quat_ned_frd_wxyz if sp is not None and sp.quat_ned_frd_wxyz is not None else (nan,) * 4
        thrust = sp.thrust_normalised if sp is not None and sp.thrust_normalised is not None else nan
        arm0_age, arm1_age = now - self._arm_sample_s[0], now - self._arm_sample_s[1]
        status = self.link.status.latest if self.link is not None else None
        self.flight_log.row(
            (
                now,
                ref.phase if ref is not None else "idle",
                self.config.control.mode,
                sent,
                *p,
                *q,
                yaw,
                yaw_d,
                ref.heading_rad if ref is not None else nan,
                adm,
                *rp,
                *rv,
                *beta,
                *cgt,
                *jd,
                *sq,
                thrust,
                self.mocap.age_s(now),
                arm0_age,
                arm1_age,
                self.health.mocap_ok,
                self.health.arm_ok[0],
                self.health.arm_ok[1],
                self.health.link_up,
                status.value.armed if status is not None else False,
                duration_s,
            )
        )

    # ------------------------------------------------------------------ supervisor and failsafes
    async def _supervisor(self) -> None:
        next_heartbeat = 0.0
        while True:
            await asyncio.sleep(SUPERVISOR_PERIOD_S)
            now = self.clock()
            link = self.link
            assert link is not None
            self.health.link_up = link.check_connection(now)
            status = link.status.latest
            self.health.armed = bool(status is not None and status.value.armed)
            if now >= next_heartbeat:
                link.send_heartbeat()
                next_heartbeat = now + self.config.link.heartbeat_period_s
            self._check_mocap_loss(now)
            self._check_arm_imus()

    def _check_mocap_loss(self, now: float) -> None:
        fs = self.config.failsafe
        if self.health.mocap_ok:
            if self.health.mocap_lost_since_s < math.inf and self.health.mocap_loss_handled:
                log.warning(
                    "mocap back after %.2f s; the mission stays aborted", now - self.health.mocap_lost_since_s
                )
            self.health.mocap_lost_since_s = math.inf
            return
        if self.health.mocap_lost_since_s == math.inf:
            self.health.mocap_lost_since_s = now
            if self.streaming:
                log.error("mocap stale (> %.3f s): setpoint streaming stops", fs.mocap_timeout_s)
        if (
            self.streaming
            and not self.health.mocap_loss_handled
            and now - self.health.mocap_lost_since_s >= fs.mocap_loss_grace_s
        ):
            self.health.mocap_loss_handled = True
            self._abort("aborted: mocap lost")
            if fs.mocap_loss_action != "none":
                self._spawn(self._failsafe_action(fs.mocap_loss_action), "mocap-loss-failsafe")

    async def _failsafe_action(self, action: str) -> None:
        link = self.link
        assert link is not None
        log.error("mocap lost: asking the autopilot to %s", action)
        try:
            if action == "land":
                await self._mavsdk_action("land")
            else:
                await link.set_mode(PX4_MAIN_MODE_AUTO, PX4_AUTO_SUB_LOITER)
        except (CommandError, SqueezeError, Exception) as exc:  # PX4's own offboard-loss action remains
            log.error("failsafe %s not confirmed: %s", action, exc)

    def _abort(self, result: str) -> None:
        """Stop streaming (PX4's failsafe or the app's action takes over) and latch ``result``."""
        self.streaming = False
        self.mission_result = result
        self.latch.set(result)

    def _check_arm_imus(self) -> None:
        for i, ok in enumerate(self.health.arm_ok):
            if not ok and not self._warned_arm[i] and self.streaming:
                log.warning("arm IMU %d stale: holding its last good angle, its contact state unknown", i)
                self._warned_arm[i] = True
            elif ok and self._warned_arm[i]:
                log.info("arm IMU %d back", i)
                self._warned_arm[i] = False

    def _on_link_change(self, up: bool) -> None:
        self.health.link_up = up
        if not up and self._armed_by_us:
            # PX4 flies its own failsafe now; we keep running and reconnecting, but never arm again.
            self._never_arm_again = True
            self.latch.set("autopilot link lost while armed by this run")
            if self.streaming:
                self.mission_result = "aborted: autopilot link lost"

    # ------------------------------------------------------------------ live reload
    def reload(self) -> bool:
        """SIGHUP: validate the whole file, then apply only the live keys. False if refused."""
        if self.config_path is None:
            log.warning("reload: no config file to reload")
            return False
        self.notifier.reloading()
        try:
            new = load_app_config(self.config_path, self._overrides)
        except ConfigError as exc:
            log.error("reload refused, old values kept: %s", exc)
            self.notifier.ready("reload refused")
            return False
        merged, applied, ignored = live_update(self.config, new)
        adm = merged.control.admittance
        try:
            self.control.set_admittance_gains(adm.m_psi_s2, adm.d_psi_s, adm.k_psi)
        except ValueError as exc:
            log.error("reload refused, old values kept: %s", exc)
            self.notifier.ready("reload refused")
            return False
        self.config = merged
        self._geometry_policy.params = merged.geometry_updates
        logging.getLogger("squeeze_onboard").setLevel(merged.logging.level)
        if ignored:
            log.warning("reload: these keys change only on restart: %s", ", ".join(ignored))
        log.info("reload applied: %s", ", ".join(applied) or "nothing changed")
        self.notifier.ready("reloaded")
        return True

    _overrides: tuple[str, ...] = ()

    def set_overrides(self, overrides: tuple[str, ...]) -> None:
        """The ``--set`` overrides of the command line, re-applied on every reload."""
        self._overrides = overrides

    # ------------------------------------------------------------------ geometry (px4 mode)
    async def _geometry_task(self) -> None:
        while True:
            await asyncio.sleep(self.config.geometry_updates.min_period_s)
            beta = self._geometry_beta
            link = self.link
            if (
                beta is None
                or link is None
                or not self.health.link_up
                or not self.airframe_verified
                or self.refusal is not None
            ):
                continue  # a refused run sends the autopilot nothing a pilot's recovery does not need
            now = self.clock()
            due = self._geometry_policy.due(beta, now)
            if not due:
                continue
            done = await push_params(link, due, burst=self.config.geometry_updates.burst)
            self._geometry_policy.sent(due, done, now)

    # ------------------------------------------------------------------ mission
    async def _mavsdk_action(self, what: str) -> None:
        link = self.link
        assert link is not None
        system = await link.autopilot_system(self.config.preflight.autopilot_timeout_s)
        if system is None:
            raise CommandError(f"{what}: MAVSDK found no autopilot")
        from mavsdk.asyncio.plugins.action import ActionAsync

        action = ActionAsync(system)
        try:
            await getattr(action, what)()
        except Exception as exc:  # MAVSDK's ActionError carries the reason
            raise CommandError(f"{what}: {exc}") from exc

    async def _wait(self, condition: Callable[[], bool], timeout_s: float, what: str) -> None:
        deadline = self.clock() + timeout_s
        while not condition():
            if self.clock() > deadline:
                raise PreflightError(f"{what} (waited {timeout_s:.1f} s)")
            await asyncio.sleep(MISSION_POLL_S)

    async def _mission(self) -> str:
        link = self.link
        assert link is not None
        cfg = self.config
        await preflight_mod.run_preflight(self, link, cfg)
        if self._never_arm_again:
            return "aborted: autopilot link lost before arming"
        pose = self.mocap.fresh(self.clock(), cfg.failsafe.mocap_timeout_s)
        if pose is None or not pose.tracking_valid:
            raise PreflightError("no live mocap at take-off: refusing to arm")
        self.reference = MissionReference(self.mission_spec, self.config.vehicle)
        yaw = quat_to_euler_zyx(np.asarray(pose.quat_ned_frd_wxyz))[2]
        self.mission_result = "flying"
        self.notifier.status(f"mission {self.mission_spec.name}: arming")
        try:
            if self.mission_spec.takeoff_method == "action":
                await self._takeoff_with_action(pose)
                await self._enter_offboard()
            else:
                # PX4 indoors (no global position) refuses to arm in Hold and arms in OFFBOARD once
                # setpoints stream: stream, switch, then arm, each request retried (runtime/arming.py).
                self.reference.start(self.clock(), np.asarray(pose.position_ned_m), yaw)
                self._ref = self.reference.update(self.clock(), np.asarray(pose.position_ned_m))
                self.streaming = True
                await self._prestream()
                await self._enter_offboard()
                await self._arm()
        except CommandError as exc:  # a clear error and exit status, never a traceback
            self.streaming = False
            raise ArmingError(f"arming sequence: {exc}") from exc
        except PreflightError as exc:
            self.streaming = False
            if self._armed_by_us:  # PX4 accepted an arm: it may be armed, so it is a flight's abort now
                self._never_arm_again = True
                lost = isinstance(exc, arming_mod.LinkLostError)
                self.mission_result = "aborted: autopilot link lost" if lost else f"aborted: {exc}"
                return await self._after_abort()
            raise
        # The climb (or the first leg) starts now, from where the vehicle is: a ramp that ran while arming
        # would have wound up the position loop's integrators against the ground.
        pose = self.mocap.fresh(self.clock(), cfg.failsafe.mocap_timeout_s)
        if pose is not None:
            self.reference.start(self.clock(), np.asarray(pose.position_ned_m), yaw)
        self.control.reset()
        log.info("offboard: flying mission %s", self.mission_spec.name)
        self.notifier.status(f"mission {self.mission_spec.name}: flying")
        monitor = EstimateMonitor(cfg.flight_checks, cfg.preflight.estimator_flags_required)
        largest_height_error_m = 0.0
        self._crossings = self._entrance_crossings()
        while self.reference.phase != "done":
            self._yield_if_taken_over(link)
            pose = self.mocap.fresh(self.clock(), cfg.failsafe.mocap_timeout_s)
            largest_height_error_m = max(largest_height_error_m, self._height_error_m(pose))
            self._watch_entrances(pose)
            diverged = self._estimate_diverged(monitor)
            if diverged is not None and self.streaming:
                await self._abort_on_divergence(diverged)
            if not self.streaming or self._never_arm_again:
                self.streaming = False
                if self._never_arm_again:
                    self.mission_result = "aborted: autopilot link lost"
                return await self._after_abort()
            await asyncio.sleep(MISSION_POLL_S)
        return await self._finish(largest_height_error_m)

    def _yield_if_taken_over(self, link: MavlinkLink) -> None:
        """A pilot or PX4's own failsafe took the vehicle out of OFFBOARD, or the autopilot disarmed in
        flight (rebooted or killed): never fight it. No setpoint and no mode request from here on
        (``streaming`` off; ``_after_abort`` only waits for the landing). The arming sequence returned
        only once PX4's heartbeat showed the vehicle armed in OFFBOARD (runtime/arming.py), so the latest
        heartbeat showing it disarmed or in another mode is a change made since, by someone else."""
        status = link.status.latest
        if not self.streaming or status is None or not link.connected(self.clock()):
            return
        if not status.value.armed:
            self.streaming = False
            self.mission_result = "aborted: the autopilot disarmed in flight (rebooted or killed)"
        elif status.value.main_mode != PX4_MAIN_MODE_OFFBOARD:
            self.streaming = False
            self.mission_result = _takeover_verdict(status.value)
            log.warning("%s: yielding, no more setpoints", self.mission_result)

    async def _prestream(self) -> None:
        """Let setpoints stream for ``offboard_prestream_s`` (PX4 grants OFFBOARD only on a fresh one)."""
        sent = self.setpoints_sent
        await asyncio.sleep(self.config.preflight.offboard_prestream_s)
        if self.setpoints_sent == sent:
            raise PreflightError("no setpoint could be streamed before OFFBOARD (mocap or arm IMUs stale?)")

    async def _enter_offboard(self) -> None:
        link = self.link
        assert link is not None
        await arming_mod.enter_offboard(link, self.clock, self.config.preflight)

    async def _arm(self) -> None:
        link = self.link
        assert link is not None
        await arming_mod.arm(link, self.clock, self.config.preflight, on_accepted=self._on_arm_accepted)

    def _on_arm_accepted(self) -> None:
        self._armed_by_us = True

    def _entrance_crossings(self) -> list[EntranceCrossing]:
        """One EntranceCrossing per leg that names its obstacle's entrance (NED)."""
        out = []
        start = self.mission_spec.start_enu_m
        for seg in self.mission_spec.segments:
            if seg.entry_enu_m is not None:
                points = (start, seg.to_enu_m, seg.entry_enu_m)
                a, b, e = (enu_position_to_ned(np.asarray(p))[:2].tolist() for p in points)
                out.append(EntranceCrossing(a, b, e))
            start = seg.to_enu_m
        return out

    def _watch_entrances(self, pose: MocapPose | None) -> None:
        """The mission's entrances from a fresh mocap pose (none, or not usable: nothing to place)."""
        if pose is not None and self._usable(pose):
            for crossing in self._crossings:
                crossing.update(pose.position_ned_m[:2])

    def _height_error_m(self, pose: MocapPose | None) -> float:
        """The height error of a fresh mocap ``pose`` (flight_checks.height_error_m; 0 without mocap or
        reference)."""
        ref = self._ref
        if pose is None or ref is None:
            return 0.0
        climbing = self.reference is not None and self.reference.phase == "takeoff"
        return height_error_m(float(pose.position_ned_m[2]), float(ref.position_ned_m[2]), climbing=climbing)

    def _estimate_diverged(self, monitor: EstimateMonitor) -> str | None:
        link = self.link
        assert link is not None
        now = self.clock()
        est = link.local_position.fresh(now, preflight_mod.ESTIMATE_MAX_AGE_S)
        pose = self.mocap.fresh(now, self.config.failsafe.mocap_timeout_s)
        status = link.estimator_status.fresh(now, ESTIMATOR_STATUS_MAX_AGE_S)
        return monitor.update(
            now,
            est.position_ned_m if est is not None else None,
            pose.position_ned_m if pose is not None else None,
            status.flags if status is not None else None,
        )

    async def _abort_on_divergence(self, why: str) -> None:
        """Stop the setpoints (PX4's offboard-loss action takes over) and ask PX4 to land."""
        log.error("PX4's estimate diverged from mocap: %s; setpoints stop, landing", why)
        self.streaming = False
        self.mission_result = f"aborted: PX4's estimate diverged from mocap: {why}"
        try:
            await self._mavsdk_action("land")
        except (CommandError, SqueezeError) as exc:  # PX4's own offboard-loss action remains
            log.error("land after the divergence not confirmed: %s", exc)

    async def _finish(self, largest_height_error_m: float) -> str:
        """Land (if the mission does), then the verdict from what was measured; logged when not done."""
        spec = self.mission_spec
        assert self.reference is not None
        pose = self.mocap.fresh(self.clock(), self.config.failsafe.mocap_timeout_s)
        goal = (
            self.reference.goal_ned_m if spec.segments else enu_position_to_ned(np.asarray(spec.start_enu_m))
        )
        final_error_m = (
            float(np.linalg.norm(np.asarray(pose.position_ned_m) - goal)) if pose is not None else math.nan
        )
        landed: bool | None = None
        landing = None
        if spec.land:
            self.notifier.status(f"mission {spec.name}: landing")
            try:
                await self._mavsdk_action("land")
            except CommandError as exc:
                log.error("land refused: %s", exc)
            self.streaming = False
            if pose is not None:
                landing = LandingWatch(pose.position_ned_m)
            landed = await self._wait_disarmed(LAND_TIMEOUT_S, landing)
        record = FlightRecord(
            tuple(self.reference.timed_out_legs),
            largest_height_error_m,
            final_error_m,
            landed,
            max((c.largest_m for c in self._crossings), default=0.0),
            self.config.vehicle.full_width_m / 2.0,
            landing.climb_m if landing is not None else 0.0,
            landing.drift_m if landing is not None else 0.0,
        )
        result = verdict(record, self.config.flight_checks, spec.goal_tolerance_m)
        if result != DONE:
            log.error("mission %s %s", spec.name, result)
        else:
            log.info(
                "mission %s: goal reached within %.3f m, largest height error %.3f m",
                spec.name,
                final_error_m,
                largest_height_error_m,
            )
        return result

    async def _takeoff_with_action(self, pose: MocapPose) -> None:
        """PX4's own take-off to the mission's start height (MIS_TAKEOFF_ALT above the ground here)."""
        link = self.link
        assert link is not None
        spec = self.mission_spec
        start_up_m = spec.start_enu_m[2]
        await link.set_param(
            "MIS_TAKEOFF_ALT", start_up_m + pose.position_ned_m[2], preflight_mod.PARAM_TYPE_REAL32
        )
        await self._arm()
        try:
            await self._mavsdk_action("takeoff")
        except CommandError as exc:
            raise ArmingError(f"PX4 refused the take-off: {exc}") from exc

        def at_height() -> bool:
            p = self.mocap.fresh(self.clock(), self.config.failsafe.mocap_timeout_s)
            return p is not None and abs(-p.position_ned_m[2] - start_up_m) <= spec.goal_tolerance_m

        climb_s = start_up_m / spec.takeoff_speed_m_s + spec.leg_timeout_margin_s
        await self._wait(at_height, climb_s, "take-off height")
        now_pose = self.mocap.fresh(self.clock(), self.config.failsafe.mocap_timeout_s)
        assert self.reference is not None and now_pose is not None
        # Hold here (the take-off "ramp" from the start height to itself) while PX4 switches to offboard.
        yaw = quat_to_euler_zyx(np.asarray(now_pose.quat_ned_frd_wxyz))[2]
        self.reference.start(self.clock(), np.asarray(now_pose.position_ned_m), yaw)
        self._ref = self.reference.update(self.clock(), np.asarray(now_pose.position_ned_m))
        self.streaming = True
        await self._prestream()

    async def _after_abort(self) -> str:
        """Keep running (vision still streams, the link reconnects) until PX4 reports disarmed."""
        result = self.mission_result
        self.latch.set(result)
        log.error(
            "mission %s: %s; waiting for the autopilot to land and disarm", self.mission_spec.name, result
        )
        self.notifier.status(result)
        link = self.link
        assert link is not None
        while True:
            status = link.status.latest
            if status is not None and link.connected(self.clock()) and not status.value.armed:
                return result
            await asyncio.sleep(SUPERVISOR_PERIOD_S)

    async def _wait_disarmed(self, timeout_s: float, landing: LandingWatch | None = None) -> bool:
        """True once PX4 reports disarmed within ``timeout_s``; ``landing`` sees each fresh pose till then."""
        link = self.link
        assert link is not None
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            pose = self.mocap.fresh(self.clock(), self.config.failsafe.mocap_timeout_s)
            if landing is not None and pose is not None and self._usable(pose):
                landing.update(pose.position_ned_m)
            status = link.status.latest
            if status is not None and not status.value.armed:
                return True
            await asyncio.sleep(MISSION_POLL_S)
        log.error("still armed %.0f s after landing", timeout_s)
        return False


def _takeover_verdict(status: AutopilotStatus) -> str:
    """Who took the vehicle out of OFFBOARD: PX4 flags its own failsafe in the heartbeat's system status
    (MAV_STATE_CRITICAL, mavlink HEARTBEAT.hpp); any other mode change is a pilot's (RC or GCS)."""
    mode = px4_mode_name(status.main_mode, status.sub_mode)
    if status.system_status in PX4_FAILSAFE_STATES:
        return f"aborted: PX4's failsafe took over (mode {mode})"
    return f"aborted: the pilot took over (mode {mode})"


def _pose_finite(pose: MocapPose) -> bool:
    return all(map(math.isfinite, pose.position_ned_m)) and all(map(math.isfinite, pose.quat_ned_frd_wxyz))
