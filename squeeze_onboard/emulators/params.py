"""Configuration of the simulator's sensor emulators: the ``sensors`` section of config/sim.yaml.

``sensors.natnet`` configures the OptiTrack Motive emulator (emulators/natnet_server.py),
``sensors.arm_imu`` the arm-IMU hub on a pseudo-terminal (emulators/arm_imu_pty.py). Noise values are
typical of the real parts (OptiTrack Prime cameras, a MEMS IMU such as the ICM-42688); the paper gives
only the 120 Hz mocap rate.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from squeeze_onboard.settings.loader import field_spec

Window = tuple[float, float]


def check_windows(name: str, windows: tuple[Window, ...]) -> None:
    """Each [start, end) window must end after it starts (``name`` is the key, for the message)."""
    for i, (start, end) in enumerate(windows):
        if not end > start:
            raise ValueError(f"{name}[{i}]: window end ({end} s) must be after its start ({start} s)")


def in_windows(t_s: float, windows: tuple[Window, ...]) -> bool:
    """True when ``t_s`` lies in one of the half-open [start, end) windows."""
    return any(start <= t_s < end for start, end in windows)


@dataclass(frozen=True, slots=True)
class NatNetEmulationParams:
    """What the emulated Motive streams, and how it fails."""

    rate_hz: float = field_spec(120.0, unit="Hz", min=1.0, max=1000.0,
                                doc="the paper's mocap rate (section V: 120 Hz)")
    command_port: int = field_spec(1510, min=0, max=65535, doc="Motive's default; 0 = any free port")
    data_port: int = field_spec(1511, min=0, max=65535, doc="Motive's default; 0 = any free port "
                                                           "(multicast needs a fixed port)")
    local_address: str = field_spec("127.0.0.1", doc="interface the server binds and multicasts on")
    multicast: bool = field_spec(False, doc="true: frames to the multicast group; false: unicast to each "
                                            "client that sent NAT_CONNECT")
    multicast_address: str = field_spec("239.255.42.99", doc="Motive's default group")
    client_timeout_s: float = field_spec(5.0, unit="s", min=0.1, max=600.0,
                                         doc="a unicast client that sent nothing for this long is dropped; "
                                             "the natnet client sends keep-alives many times a second")
    rigid_body_name: str = field_spec("squeeze", doc="the name of the rigid body asset in Motive")
    rigid_body_id: int = field_spec(1, min=0, max=2**31 - 1, doc="the streaming id of the rigid body")
    rigid_body_origin: Literal["cg", "unfolded_cg"] = field_spec(
        "cg", doc="cg: stream the true CG; unfolded_cg: stream a point fixed to the centre piece at the "
                  "unfolded CG, as a real marker set does (the CG moves when arms fold)")
    motive_clock_hz: float = field_spec(1.0e7, unit="Hz", min=1.0,
                                        doc="tick rate of the high-resolution stamps; Windows' "
                                            "QueryPerformanceCounter runs at 10 MHz")
    position_noise_std_m: float = field_spec(0.0003, unit="m", min=0.0, max=1.0,
                                             doc="per axis; OptiTrack quotes sub-millimetre rigid-body "
                                                 "precision")
    attitude_noise_std_rad: float = field_spec(0.001, unit="rad", min=0.0, max=1.0,
                                               doc="per axis, small-angle; about 0.06 deg")
    latency_s: float = field_spec(0.004, unit="s", min=0.0, max=1.0,
                                  doc="mid-exposure to transmit; Motive typically reports 3 to 6 ms")
    latency_jitter_s: float = field_spec(0.0005, unit="s", min=0.0, max=0.1,
                                         doc="uniform 0..jitter added to each frame's latency")
    dropout_probability: float = field_spec(0.0, min=0.0, max=1.0,
                                            doc="probability a frame is never sent (UDP loss)")
    outage_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) sim-time windows with no frames at all (Motive stopped)")
    untracked_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) windows where frames arrive with tracking_valid false (occlusion)")
    frozen_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) windows where frames keep coming, fresh stamps and frame numbers, "
                          "with the last pose before the window (a frozen solver)")
    still_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) windows where frames keep coming with the true pose of the window's "
                          "start plus fresh measurement noise (a solver locked onto a ghost: no frame "
                          "repeats, the body does not move)")
    jump_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) windows where the pose is offset by jump_offset_ned_m (a re-labelled "
                          "marker set or a bumped camera)")
    jump_offset_ned_m: tuple[float, float, float] = field_spec(
        (0.0, 0.3, 0.0), unit="m", doc="position offset (north, east, down) added in jump_windows_s")
    seed: int = field_spec(1, min=0, doc="noise and dropout generator seed")

    def __post_init__(self) -> None:
        for name in ("outage_windows_s", "untracked_windows_s", "frozen_windows_s", "still_windows_s",
                     "jump_windows_s"):
            check_windows(name, getattr(self, name))
        if self.multicast and self.data_port == 0:
            raise ValueError("multicast needs a fixed data_port (clients join group:port)")


@dataclass(frozen=True, slots=True)
class ArmImuEmulationParams:
    """The two arm IMUs and their hub, as they appear on one serial line (docs/arm_imu_protocol.md)."""

    rate_hz: float = field_spec(200.0, unit="Hz", min=1.0, max=2000.0,
                                doc="per IMU; fast enough to integrate fold rates of a few rad/s")
    link_path: str = field_spec("", doc="if set, a symlink to the pty kept pointing at the current "
                                        "device (like /dev/serial/by-id); empty = none")
    gyro_noise_std_rad_s: float = field_spec(0.003, unit="rad/s", min=0.0, max=1.0,
                                             doc="white noise per sample and axis; MEMS gyro at 200 Hz")
    accel_noise_std_m_s2: float = field_spec(0.02, unit="m/s^2", min=0.0, max=10.0,
                                             doc="white noise per sample and axis")
    gyro_bias_std_rad_s: float = field_spec(0.005, unit="rad/s", min=0.0, max=1.0,
                                            doc="turn-on bias drawn once per IMU and axis")
    accel_bias_std_m_s2: float = field_spec(0.05, unit="m/s^2", min=0.0, max=10.0,
                                            doc="turn-on bias drawn once per IMU and axis")
    gyro_bias_walk_rad_s_sqrt_s: float = field_spec(0.0002, unit="rad/s/sqrt(s)", min=0.0, max=1.0,
                                                    doc="bias random walk (drift)")
    accel_bias_walk_m_s2_sqrt_s: float = field_spec(0.001, unit="m/s^2/sqrt(s)", min=0.0, max=1.0,
                                                    doc="bias random walk (drift)")
    gyro_range_rad_s: float = field_spec(34.9, unit="rad/s", min=0.1,
                                         doc="2000 deg/s full scale: readings clip and flag saturation")
    accel_range_m_s2: float = field_spec(156.9, unit="m/s^2", min=1.0,
                                         doc="16 g full scale")
    latency_s: float = field_spec(0.001, unit="s", min=0.0, max=1.0,
                                  doc="sampling to the first byte on the line (hub processing)")
    dropout_probability: float = field_spec(0.0, min=0.0, max=1.0,
                                            doc="probability one frame is lost on the line")
    outage_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) sim-time windows where the hub sends nothing")
    board_clock_offset_s: float = field_spec(12.5, unit="s", min=0.0, max=4000.0,
                                             doc="hub clock at sim time 0: not zero, so nobody mistakes it "
                                                 "for the sim clock")
    board_clock_drift_ppm: float = field_spec(20.0, unit="ppm", min=-1000.0, max=1000.0,
                                              doc="hub crystal error; a cheap crystal is 10 to 50 ppm")
    garbage_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) windows where the hub sends random bytes instead of its frames "
                          "(a corrupted line: wrong baud, a broken ground)")
    stuck_windows_s: tuple[Window, ...] = field_spec(
        (), unit="s", doc="[start, end) windows where both IMUs repeat their last sample before the window "
                          "(a stuck sensor register), with fresh stamps and sequence numbers")
    seed: int = field_spec(2, min=0, doc="noise, bias and dropout generator seed")

    def __post_init__(self) -> None:
        for name in ("outage_windows_s", "garbage_windows_s", "stuck_windows_s"):
            check_windows(name, getattr(self, name))


@dataclass(frozen=True, slots=True)
class SensorEmulationParams:
    """The ``sensors`` section of config/sim.yaml."""

    natnet: NatNetEmulationParams = field(default_factory=NatNetEmulationParams)
    arm_imu: ArmImuEmulationParams = field(default_factory=ArmImuEmulationParams)
