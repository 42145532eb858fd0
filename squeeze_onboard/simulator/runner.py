"""The squeeze-sim process loop: physics, mock PX4, MAVLink I/O and sensor emulators in one thread.

Per autopilot period (1 / ``autopilot.loop_rate_hz``, 4 ms by default):

1. read every MAVLink endpoint (non-blocking) and hand the messages to the autopilot (in an
   ``autopilot.link_outage_windows_s`` window they are read and dropped, and step 5 sends nothing);
2. answer NatNet commands;
3. ``MockAutopilot.step`` on the latest ground truth -> motor thrusts -> ``Simulation.command_motors``;
4. advance the physics by its fixed step (1 kHz: 4 steps) and tick the emulators with sim time;
5. record the ground truth and send the autopilot's outgoing messages.

Pacing: ``speed`` = 1 keeps sim time on the monotonic clock (what the app needs), > 1 runs faster,
``lockstep`` drops the pacing entirely (see ``SimRunner.advance``). With a ``clock_port`` the app
takes its time from the simulator (docs/LOCKSTEP.md): the run holds at t = 0 until an app attaches,
then each period ends with a TICK to it and waits for its ACK; while no app is attached (it died,
or said BYE) the run follows the wall clock at ``speed``. Single-threaded on purpose: the
loop costs well under one core at 1x (``squeeze-sim`` prints its load on exit; a ``--lockstep
--duration`` run gives the speed-up).
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from squeeze_onboard.emulators.arm_imu_pty import ArmImuPty
from squeeze_onboard.emulators.natnet_server import NatNetServer
from squeeze_onboard.emulators.params import in_windows
from squeeze_onboard.mockpx4.autopilot import MockAutopilot
from squeeze_onboard.mockpx4.link import MavlinkEndpoint, SerialEndpoint, UdpEndpoint
from squeeze_onboard.mockpx4.signing import MockSigning, SigningCounters
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.protocol.lockstep import UNCOUNTED, Channels
from squeeze_onboard.px4sitl.airframe import airframe_text
from squeeze_onboard.sim.recorder import GroundTruthRecorder
from squeeze_onboard.sim.simulation import Simulation
from squeeze_onboard.sim.state import SimState
from squeeze_onboard.sim.world import World
from squeeze_onboard.sim_config import SimConfig
from squeeze_onboard.simulator.lockstep import LockstepServer

# Lockstep (docs/LOCKSTEP.md), wall-clock seconds: an attached app silent this long is given up on;
# how often the hold at t = 0 looks for a HELLO; how often the wait for an ACK (which returns the moment
# it comes) looks whether the app's process still lives (a read of /proc: once per tick when it was
# 2 ms, as often as a tick took longer); how often a hold reports itself.
LOCKSTEP_ACK_TIMEOUT_S = 30.0
LOCKSTEP_POLL_S = 0.002
LOCKSTEP_ALIVE_POLL_S = 0.05
LOCKSTEP_HOLD_REPORT_S = 10.0
# Behind the wall clock by more than this, the loop stops trying to catch up and re-anchors its clock
# (the overrun is counted and reported) instead of running a burst of fast-forward physics.
MAX_LAG_S = 0.1
GROUND_TRUTH_FILE = "ground_truth.csv"

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class RunStats:
    sim_time_s: float
    wall_time_s: float
    ticks: int
    overruns: int
    busy_fraction: float  # loop work time / wall time
    signing: SigningCounters | None = None  # the links' signing verdicts (None: signing never on)
    cpu_s: float = 0.0  # the process's CPU time over the run (all threads; time.process_time)


class SimRunner:
    """Owns the simulation and every endpoint; see the module doc. Call ``close()`` (or use ``with``)."""

    def __init__(
        self,
        config: SimConfig,
        vehicle: VehicleParams,
        world: World,
        *,
        rigid: bool = False,
        seed: int = 0,
        speed: float = 1.0,
        lockstep: bool = False,
        log_dir: str | Path | None = None,
        enable_sensors: bool = True,
        clock_port: int | None = None,
        after_detach_s: float | None = None,
    ) -> None:
        if not speed > 0.0 or not math.isfinite(speed):
            raise ValueError(f"speed must be a positive factor, got {speed!r}")
        if after_detach_s is not None and (clock_port is None or not after_detach_s >= 0.0):
            raise ValueError(f"after_detach_s {after_detach_s!r}: needs a clock_port and a value >= 0")
        self.config = config
        self.speed = speed
        self.lockstep = lockstep
        self.after_detach_s = after_detach_s
        self.sim = Simulation(vehicle, config.physics, world, rigid=rigid, seed=seed)
        ap_cfg = config.autopilot
        # the SQUEEZE airframe real PX4 boots (px4sitl/airframe.py), generated from the vehicle: one source
        self._seed = seed
        self._airframe = airframe_text(vehicle, config.px4_sitl)
        self.autopilot = MockAutopilot(ap_cfg, seed=seed, airframe=self._airframe)
        self.reboots = 0  # autopilot.reboot_windows_s windows entered
        self._rebooting = False
        # One signing state for every link, as PX4 keeps one key (mockpx4/signing.py); each link signs
        # with its own link id, PX4's mavlink instance number.
        self.signing = MockSigning(
            key_file=Path(ap_cfg.signing_key_file) if ap_cfg.signing_key_file else None,
            armed=lambda: self.autopilot.armed,
        )
        self.steps_per_tick = max(1, round(self.sim.dt_s**-1 / ap_cfg.loop_rate_hz))
        self.tick_s = self.steps_per_tick * self.sim.dt_s
        self.endpoints: list[tuple[int, MavlinkEndpoint]] = []
        self.natnet: NatNetServer | None = None
        self.arm_imu: ArmImuPty | None = None
        self.recorder: GroundTruthRecorder | None = None
        self.log_dir = Path(log_dir) if log_dir is not None else None
        # The CSV row period: physics.record_every_n_steps rounded to whole autopilot periods.
        self.record_every_ticks = max(1, round(config.physics.record_every_n_steps / self.steps_per_tick))
        self.ticks = 0
        self.overruns = 0
        self.link_dropped_rx = 0  # MAVLink messages lost in autopilot.link_outage_windows_s, each way
        self.link_dropped_tx = 0
        self._busy_s = 0.0
        self._closed = False
        self.clock: LockstepServer | None = None
        try:
            if clock_port is not None:
                self.clock = LockstepServer(
                    config.autopilot.bind_host, clock_port,
                    ack_timeout_s=LOCKSTEP_ACK_TIMEOUT_S, poll_s=LOCKSTEP_ALIVE_POLL_S,
                )
            self._open_endpoints(enable_sensors, vehicle)
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                self.recorder = GroundTruthRecorder(self.log_dir / GROUND_TRUTH_FILE)
        except BaseException:
            self.close()
            raise

    def _open_endpoints(self, enable_sensors: bool, vehicle: VehicleParams) -> None:
        p = self.config.autopilot
        api = UdpEndpoint(
            "api",
            (p.bind_host, p.api_bind_port),
            (p.remote_host, p.api_remote_port),
            p.system_id,
            p.component_id,
            self.signing,
            link_id=len(self.endpoints),
        )
        self._add_endpoint(api)
        if p.gcs_enabled:
            gcs = UdpEndpoint(
                "gcs",
                (p.bind_host, p.gcs_bind_port),
                (p.remote_host, p.gcs_remote_port),
                p.system_id,
                p.component_id,
                self.signing,
                link_id=len(self.endpoints),
            )
            self._add_endpoint(gcs)
        if p.serial_device:
            self._add_endpoint(
                SerialEndpoint(
                    "serial",
                    p.serial_device,
                    p.serial_baud,
                    p.system_id,
                    p.component_id,
                    self.signing,
                    link_id=len(self.endpoints),
                )
            )
        if enable_sensors:
            self.natnet = NatNetServer(self.config.sensors.natnet, vehicle=vehicle)
            self.arm_imu = ArmImuPty(self.config.sensors.arm_imu)

    def _add_endpoint(self, endpoint: MavlinkEndpoint) -> None:
        self.endpoints.append((self.autopilot.add_link(endpoint.name), endpoint))

    # -------------------------------------------------------------- info
    def info(self) -> dict[str, Any]:
        """The endpoints this process serves (the --info-file content)."""
        mavlink = {ep.name: ep.describe() for _, ep in self.endpoints}
        info: dict[str, Any] = {
            "pid": os.getpid(),
            "firmware": self.autopilot.firmware,
            "world": self.sim.world.name,
            "system_id": self.config.autopilot.system_id,
            "mavlink": mavlink,
            "natnet": None,
            "arm_imu_pty": None,
            "ground_truth_csv": str(self.log_dir / GROUND_TRUTH_FILE) if self.log_dir is not None else None,
            "lockstep": self.lockstep,
            "speed": self.speed,
            "clock_port": self.clock.port if self.clock is not None else None,
            "signing": {
                "active": self.signing.active,
                "key_file": str(self.signing.key_file) if self.signing.key_file is not None else None,
            },
        }
        if self.natnet is not None:
            n = self.config.sensors.natnet
            info["natnet"] = {
                "server_address": n.local_address,
                "command_port": self.natnet.command_port,
                "data_port": self.natnet.data_port,
                "multicast": n.multicast,
                "multicast_address": n.multicast_address,
                "rigid_body_id": n.rigid_body_id,
                "rigid_body_name": n.rigid_body_name,
                "rate_hz": n.rate_hz,
            }
        if self.arm_imu is not None:
            info["arm_imu_pty"] = self.arm_imu.port
        return info

    def write_info_file(self, path: str | Path) -> None:
        """Write ``info()`` as JSON atomically (a reader never sees half a file)."""
        target = Path(path)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(json.dumps(self.info(), indent=2) + "\n", encoding="utf-8")
        tmp.replace(target)

    # -------------------------------------------------------------- loop
    @property
    def sim_time_s(self) -> float:
        return self.sim.time_s

    @property
    def state(self) -> SimState:
        return self.sim.state

    def tick(self) -> SimState:
        """One autopilot period (see the module doc); returns the ground truth after it."""
        started = time.perf_counter()
        now = self.sim.time_s
        self._follow_reboot(now)
        ap = self.autopilot
        cut = self._rebooting or in_windows(now, self.config.autopilot.link_outage_windows_s)
        for link_id, ep in self.endpoints:
            for msg in ep.receive():  # read even when cut: what arrives in an outage is lost, not queued
                if not cut:
                    ap.handle_message(link_id, msg, now)
                else:
                    self.link_dropped_rx += 1
        if self.natnet is not None:
            self.natnet.poll()
        state = self.sim.state
        thrusts = ap.step(now, state)
        self.sim.command_motors(thrusts * 0.0 if self._rebooting else thrusts)
        state = self.sim.step(self.steps_per_tick)
        t = self.sim.time_s
        if self.natnet is not None:
            self.natnet.tick(t, state)
        if self.arm_imu is not None and self.arm_imu.plugged:
            self.arm_imu.tick(t, state)
        if self.recorder is not None and self.ticks % self.record_every_ticks == 0:
            self.recorder.record(state)
        for link_id, ep in self.endpoints:
            out = ap.drain(link_id)
            if out and cut:
                self.link_dropped_tx += len(out)
            elif out:
                ep.send(out)
        self.ticks += 1
        self._busy_s += time.perf_counter() - started
        return state

    def _follow_reboot(self, now: float) -> None:
        """Enter or leave an ``autopilot.reboot_windows_s`` window: down (silent, motors stopped), then a
        fresh boot at ``now`` with the saved parameters and the same links (their signing keys kept)."""
        down = in_windows(now, self.config.autopilot.reboot_windows_s)
        if down and not self._rebooting:
            log.warning("t=%.3f s: the autopilot reboots (motors stop, links silent)", now)
            self._rebooting = True
            self.reboots += 1
        elif self._rebooting and not down:
            old = self.autopilot
            new = MockAutopilot(
                self.config.autopilot, seed=self._seed, start_time_s=now, airframe=self._airframe
            )
            for name in old.params.names:
                if new.params.get(name) != old.params.get(name):
                    new.params.set(name, old.params.get(name))
            self.endpoints = [(new.add_link(ep.name), ep) for _, ep in self.endpoints]
            self.autopilot = new
            self._rebooting = False
            log.warning("t=%.3f s: the autopilot has booted again (disarmed)", now)

    def advance(self, duration_s: float) -> SimState:
        """Run ``duration_s`` of sim time as fast as possible (the lockstep / in-process API)."""
        end = self.sim.time_s + duration_s - 1e-9
        state = self.sim.state
        while self.sim.time_s < end:
            state = self.tick()
        return state

    def run(
        self, duration_s: float | None = None, should_stop: Callable[[], bool] = lambda: False
    ) -> RunStats:
        """Run until ``duration_s`` of sim time has passed (None = forever) or ``should_stop()``."""
        wall0 = time.monotonic()
        cpu0 = time.process_time()
        if self.clock is not None:
            self._hold_for_app(should_stop)
        sim0 = self.sim.time_s
        anchor_wall, anchor_sim = time.monotonic(), sim0
        ticks0, busy0 = self.ticks, self._busy_s
        end = math.inf if duration_s is None else sim0 + duration_s - 1e-9
        clock = self.clock
        while self.sim.time_s < end and not should_stop():
            in_step = clock is not None and clock.attached
            if clock is not None and not in_step:
                clock.poll(self.sent_to_app())  # a (restarted) app may attach
                in_step = clock.attached
            if not self.lockstep and not in_step:
                due = anchor_wall + (self.sim.time_s - anchor_sim) / self.speed
                wait = due - time.monotonic()
                if wait > 0.0:
                    time.sleep(wait)
                elif wait < -MAX_LAG_S:
                    self.overruns += 1
                    anchor_wall, anchor_sim = time.monotonic(), self.sim.time_s
            self.tick()
            if in_step and clock is not None:
                t = self.sim.time_s
                if clock.exchange(self.ticks, t, t + self.tick_s, self.sent_to_app()):
                    continue
                if self.after_detach_s is not None:  # the app's run is over: a fixed tail, then stop
                    end = min(end, t + self.after_detach_s - 1e-9)
                    clock = None
                    self.lockstep = True
                anchor_wall, anchor_sim = time.monotonic(), self.sim.time_s  # back on the wall clock
        wall = time.monotonic() - wall0
        return RunStats(
            self.sim.time_s - sim0,
            wall,
            self.ticks - ticks0,
            self.overruns,
            (self._busy_s - busy0) / wall if wall > 0.0 else 0.0,
            replace(self.signing.counters) if self.signing.active or self._signing_refused() else None,
            time.process_time() - cpu0,
        )

    def _signing_refused(self) -> bool:
        c = self.signing.counters
        return c.unsigned + c.bad_signature + c.replayed + c.setup_refused > 0

    def sent_to_app(self) -> Channels:
        """What went to the app so far on each channel the lockstep clock counts (cumulative)."""
        natnet = UNCOUNTED
        if self.natnet is not None:
            natnet = self.natnet.counters.frames_sent + self.natnet.counters.replies_sent
        arm = self.arm_imu.counters.bytes_written if self.arm_imu is not None else UNCOUNTED
        api = next((ep for _, ep in self.endpoints if ep.name == "api"), None)
        mavlink = getattr(api, "sent_datagrams", UNCOUNTED)
        return Channels(natnet, arm, mavlink)

    def _hold_for_app(self, should_stop: Callable[[], bool]) -> None:
        """Stay at t = 0, answering NatNet's handshake, until an app attaches to the clock."""
        assert self.clock is not None
        waited_since = time.monotonic()
        while not self.clock.attached and not should_stop():
            if self.natnet is not None:
                self.natnet.poll()
            self.clock.poll(self.sent_to_app())
            time.sleep(LOCKSTEP_POLL_S)
            if time.monotonic() - waited_since > LOCKSTEP_HOLD_REPORT_S:
                log.info("lockstep: holding at t = 0 for an app on UDP port %d", self.clock.port)
                waited_since = time.monotonic()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self.clock is not None:
            self.clock.close()
        for _, ep in self.endpoints:
            ep.close()
        for closable in (self.natnet, self.arm_imu, self.recorder):
            if closable is not None:
                with contextlib.suppress(Exception):
                    closable.close()

    def __enter__(self) -> SimRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
