"""squeeze-sim with real PX4 SITL as the autopilot: our physics and sensors, PX4's firmware (issue 26).

Like jMAVSim or Gazebo for PX4: PX4 (model ``none_squeeze``, our airframe) connects to us on TCP
4560 + instance; each step of 1 / ``px4_sitl.imu_rate_hz`` (4 ms):

1. send HIL_SENSOR for the ground truth at the step's time (PX4's clock follows it: lockstep);
2. wait for PX4's HIL_ACTUATOR_CONTROLS of that step (once PX4 has answered at all; during its boot
   it sends none, and the physics steps on with the motors stopped);
3. turn the outputs into motor thrust, advance the physics, tick the NatNet and arm-IMU emulators.

The app talks to PX4 directly (MAVLink UDP 14580 + N -> 14540 + N), not to us: the vision pose it
forwards comes from our NatNet server, so the loop app -> PX4 -> physics -> mocap -> app is closed
through real firmware. Pacing as squeeze-sim's: real time by default (the app runs on the wall clock),
``speed`` > 1 faster, ``lockstep`` as fast as PX4 answers.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.emulators.arm_imu_pty import ArmImuPty
from squeeze_onboard.emulators.natnet_server import NatNetServer
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.px4sitl import hil
from squeeze_onboard.px4sitl.airframe import AIRFRAME_FILE_NAME, AIRFRAME_MODEL, airframe_text
from squeeze_onboard.px4sitl.launcher import Px4Install, Px4Sitl, Px4SitlError
from squeeze_onboard.px4sitl.params import Px4SitlParams
from squeeze_onboard.sim.recorder import GroundTruthRecorder
from squeeze_onboard.sim.simulation import Simulation
from squeeze_onboard.sim.state import SimState
from squeeze_onboard.sim.world import World
from squeeze_onboard.sim_config import SimConfig

GROUND_TRUTH_FILE = "ground_truth.csv"
PX4_WORK_DIR = "px4"  # under the log folder: PX4's console log px4.log, its ULogs and parameters
MAX_LAG_S = 0.1  # behind the wall clock by more than this: re-anchor (counted as an overrun)
SIM_SYSTEM_ID = 1  # the simulator's MAVLink ids on the HIL link (PX4 ignores them)
SIM_COMPONENT_ID = 51


@dataclass(frozen=True, slots=True)
class Px4RunStats:
    sim_time_s: float
    wall_time_s: float
    ticks: int
    overruns: int
    actuator_timeouts: int  # steps PX4 did not answer in time (after its first answer)


class Px4SimRunner:
    """Owns the physics, the emulators, the PX4 process and the HIL connection; ``close()`` ends all."""

    def __init__(
        self,
        config: SimConfig,
        px4_config: Px4SitlParams,
        vehicle: VehicleParams,
        world: World,
        install: Px4Install,
        *,
        rigid: bool = False,
        seed: int = 0,
        speed: float = 1.0,
        lockstep: bool = False,
        log_dir: str | Path | None = None,
        enable_sensors: bool = True,
        instance: int | None = None,
        px4_params: dict[str, float | int] | None = None,
    ) -> None:
        if not speed > 0.0 or not math.isfinite(speed):
            raise ValueError(f"speed must be a positive factor, got {speed!r}")
        self.config, self.p, self.vehicle = config, px4_config, vehicle
        self.speed, self.lockstep = speed, lockstep
        self.sim = Simulation(vehicle, config.physics, world, rigid=rigid, seed=seed)
        self.rng = np.random.default_rng(seed)
        self.steps_per_tick = max(1, round(1.0 / (self.sim.dt_s * px4_config.imu_rate_hz)))
        self.tick_s = self.steps_per_tick * self.sim.dt_s
        self.schedule = hil.SensorSchedule.from_params(px4_config)
        self.params = dict(SIM_BAT_MIN_PCT=px4_config.battery_min_percent, **(px4_params or {}))
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.px4 = Px4Sitl(
            install,
            AIRFRAME_MODEL,
            instance=instance,
            # PX4's own logs (console, ULog, parameters) beside the ground truth; else a temporary folder
            work_dir=self.log_dir / PX4_WORK_DIR if self.log_dir is not None else None,
            airframes={AIRFRAME_FILE_NAME: airframe_text(vehicle, px4_config)},
            params=self.params,
        )
        self.record_every_ticks = max(1, round(config.physics.record_every_n_steps / self.steps_per_tick))
        self.natnet: NatNetServer | None = None
        self.arm_imu: ArmImuPty | None = None
        self.recorder: GroundTruthRecorder | None = None
        self._relay: socket.socket | None = None
        self._relay_every = (
            max(1, round(px4_config.imu_rate_hz / px4_config.vision_relay_hz))
            if px4_config.vision_relay_hz
            else 0
        )
        self._server: socket.socket | None = None
        self._conn: socket.socket | None = None
        self._mav = mav.MAVLink(None, srcSystem=SIM_SYSTEM_ID, srcComponent=SIM_COMPONENT_ID)
        self._mav.robust_parsing = True
        self._controls: tuple[float, ...] = (0.0,) * 16
        self._armed = False
        self._answered = False
        self.ticks = self.overruns = self.actuator_timeouts = 0
        self.actuator_messages = 0
        self._closed = False
        try:
            self._server = socket.create_server(("127.0.0.1", self.px4.ports["simulator_tcp"]))
            if self._relay_every:
                self._relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            if enable_sensors:
                self.natnet = NatNetServer(config.sensors.natnet, vehicle=vehicle)
                self.arm_imu = ArmImuPty(config.sensors.arm_imu)
            if self.log_dir is not None:
                self.log_dir.mkdir(parents=True, exist_ok=True)
                self.recorder = GroundTruthRecorder(self.log_dir / GROUND_TRUTH_FILE)
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------ info
    def info(self) -> dict[str, Any]:
        """The endpoints this process serves (the --info-file content), as squeeze-sim's."""
        ports = self.px4.ports
        info: dict[str, Any] = {
            "pid": os.getpid(),
            "autopilot": "px4-sitl",
            "firmware": f"PX4 SITL ({self.px4.install.root})",
            "px4_instance": self.px4.instance,
            "px4_log": str(self.px4.log_path),
            "px4_work_dir": str(self.px4.work_dir),
            "world": self.sim.world.name,
            "system_id": int(self.params.get("MAV_SYS_ID", 1)),
            "mavlink": {
                "api": {
                    "type": "udp",
                    "bind_host": "127.0.0.1",
                    "bind_port": ports["api_bind"],
                    "remote_host": "127.0.0.1",
                    "remote_port": ports["api_remote"],
                }
            },
            "natnet": None,
            "arm_imu_pty": None,
            "ground_truth_csv": str(self.log_dir / GROUND_TRUTH_FILE) if self.log_dir is not None else None,
            "lockstep": self.lockstep,
            "speed": self.speed,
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
        target = Path(path)
        tmp = target.with_name(target.name + ".tmp")
        tmp.write_text(json.dumps(self.info(), indent=2) + "\n", encoding="utf-8")
        tmp.replace(target)

    # ------------------------------------------------------------ PX4 connection
    def start(self, should_stop: Callable[[], bool] = lambda: False) -> None:
        """Start PX4 and accept its simulator connection (``Px4SitlError`` if it does not come)."""
        assert self._server is not None
        self.px4.start()
        deadline = time.monotonic() + self.p.connect_timeout_s
        while self._conn is None:
            if not self.px4.running():
                raise Px4SitlError(f"PX4 exited before connecting to the simulator:\n{self.px4.tail()}")
            if time.monotonic() > deadline or should_stop():
                raise Px4SitlError(
                    f"PX4 did not connect to TCP {self.px4.ports['simulator_tcp']} within "
                    f"{self.p.connect_timeout_s:g} s:\n{self.px4.tail()}"
                )
            ready, _, _ = select.select([self._server], [], [], 0.1)
            if ready:
                conn, _ = self._server.accept()
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._conn = conn

    def _receive(self, timeout_s: float) -> bool:
        """Read what PX4 sent within ``timeout_s``; True once a HIL_ACTUATOR_CONTROLS arrived."""
        assert self._conn is not None
        deadline = time.monotonic() + timeout_s
        got = False
        while True:
            wait = 0.0 if got else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._conn], [], [], wait)
            if not ready:
                return got
            data = self._conn.recv(65536)
            if not data:
                raise Px4SitlError(f"PX4 closed the simulator connection:\n{self.px4.tail()}")
            for msg in self._mav.parse_buffer(data) or []:
                if msg.get_type() == "HIL_ACTUATOR_CONTROLS":
                    self._controls = tuple(msg.controls)
                    self._armed = bool(msg.mode & hil.ARMED_MODE_FLAG)
                    self.actuator_messages += 1
                    got = True
            if got or time.monotonic() >= deadline:
                return got

    # ------------------------------------------------------------ loop
    @property
    def state(self) -> SimState:
        return self.sim.state

    def tick(self) -> SimState:
        """One sensor step (see the module doc)."""
        assert self._conn is not None
        state = self.sim.state
        time_us = round((state.time_s + self.tick_s) * 1e6)
        msg = hil.hil_sensor(state, time_us, self.schedule.fields(self.ticks), self.p, self.rng)
        self._conn.sendall(msg.pack(self._mav))
        self._mav.seq = (self._mav.seq + 1) % 256
        if self._answered:
            if not self._receive(self.p.actuator_timeout_s):
                self.actuator_timeouts += 1
        else:
            self._answered = self._receive(0.0)
        v = self.vehicle
        thrust = hil.motor_thrusts_n(
            self._controls, self._armed, v.motor_thrust_min_n, v.motor_thrust_max_n, self.p.motor_curve_factor
        )
        self.sim.command_motors(thrust)
        state = self.sim.step(self.steps_per_tick)
        t = self.sim.time_s
        if self.natnet is not None:
            self.natnet.poll()
            self.natnet.tick(t, state)
        if self.arm_imu is not None and self.arm_imu.plugged:
            self.arm_imu.tick(t, state)
        if self.recorder is not None and self.ticks % self.record_every_ticks == 0:
            self.recorder.record(state)
        if self._relay is not None and self._relay_every and self.ticks % self._relay_every == 0:
            odometry = hil.vision_odometry(
                state, round(t * 1e6), self.p.vision_position_std_m, self.p.vision_attitude_std_rad
            )
            self._relay.sendto(odometry.pack(self._mav), ("127.0.0.1", self.px4.ports["gcs_bind"]))
        self.ticks += 1
        return state

    def run(
        self, duration_s: float | None = None, should_stop: Callable[[], bool] = lambda: False
    ) -> Px4RunStats:
        """Run until ``duration_s`` of sim time (None = forever), ``should_stop()`` or PX4 exits."""
        wall0 = time.monotonic()
        sim0 = self.sim.time_s
        anchor_wall, anchor_sim = wall0, sim0
        end = math.inf if duration_s is None else sim0 + duration_s - 1e-9
        ticks0 = self.ticks
        while self.sim.time_s < end and not should_stop():
            if not self.lockstep:
                due = anchor_wall + (self.sim.time_s - anchor_sim) / self.speed
                wait = due - time.monotonic()
                if wait > 0.0:
                    time.sleep(wait)
                elif wait < -MAX_LAG_S:
                    self.overruns += 1
                    anchor_wall, anchor_sim = time.monotonic(), self.sim.time_s
            self.tick()
            if self.ticks % 250 == 0 and not self.px4.running():
                raise Px4SitlError(f"PX4 exited:\n{self.px4.tail()}")
        return Px4RunStats(
            self.sim.time_s - sim0,
            time.monotonic() - wall0,
            self.ticks - ticks0,
            self.overruns,
            self.actuator_timeouts,
        )

    def stop_vision_relay(self) -> None:
        """The mocap relay falls silent (a lost vision source, for tests of PX4's own failsafes)."""
        self._relay_every = 0

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        for sock in (self._conn, self._server, self._relay):
            if sock is not None:
                with contextlib.suppress(OSError):
                    sock.close()
        self.px4.cleanup()  # stops PX4; removes its folder only if it was a temporary one
        for closable in (self.natnet, self.arm_imu, self.recorder):
            if closable is not None:
                with contextlib.suppress(Exception):
                    closable.close()

    def __enter__(self) -> Px4SimRunner:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
