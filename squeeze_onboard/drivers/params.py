"""Configuration of the onboard app's sensor drivers: the ``mocap`` and ``arm_imu`` sections of
config/squeeze.yaml (drivers/natnet_source.py, drivers/arm_imu_serial.py, drivers/mock_sources.py)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from squeeze_onboard.protocol.arm_imu import ARM_COUNT, FRAME_LEN, line_load_fraction
from squeeze_onboard.settings.loader import field_spec


@dataclass(frozen=True, slots=True)
class MocapParams:
    """OptiTrack Motive over NatNet (docs/NATNET.md for the matching Motive settings)."""

    backend: Literal["natnet", "mock"] = field_spec(
        "natnet", doc="natnet: a Motive server (or the simulator's); mock: in-process poses (tests)")
    server_address: str = field_spec("127.0.0.1", doc="Motive's IP (the simulator runs on loopback)")
    local_address: str = field_spec("127.0.0.1", doc="this computer's IP on the mocap network "
                                                     "(multicast joins on it)")
    multicast: bool = field_spec(False, doc="must match Motive's Transmission Type; unicast "
                                            "survives Wi-Fi better")
    multicast_address: str = field_spec("239.255.42.99", doc="Motive's default group")
    command_port: int = field_spec(1510, min=1, max=65535, doc="Motive's default")
    data_port: int = field_spec(1511, min=1, max=65535, doc="Motive's default (used in multicast)")
    rigid_body_name: str = field_spec("squeeze", doc="the asset's name in Motive; resolved to its id from "
                                                     "the model definitions; empty = use rigid_body_id")
    rigid_body_id: int = field_spec(-1, min=-1, max=2**31 - 1,
                                    doc="streaming id; -1 = resolve from rigid_body_name")
    stale_timeout_s: float = field_spec(0.1, unit="s", min=0.001, max=10.0,
                                        doc="12 frames at 120 Hz; EKF2 resets vision fusion after 0.2 s")
    expected_rate_min_hz: float = field_spec(100.0, unit="Hz", min=0.0, doc="120 Hz nominal (paper V)")
    expected_rate_max_hz: float = field_spec(140.0, unit="Hz", min=0.0, doc="120 Hz nominal (paper V)")
    rate_window_s: float = field_spec(1.0, unit="s", min=0.05, max=60.0, doc="rate measured over this")
    connect_timeout_s: float = field_spec(2.0, unit="s", min=0.1, max=60.0,
                                          doc="one NAT_CONNECT attempt; retried until stop")
    reconnect_backoff_s: float = field_spec(1.0, unit="s", min=0.01, max=60.0,
                                            doc="pause between connect attempts")
    reconnect_after_stale_s: float = field_spec(2.0, unit="s", min=0.1, max=600.0,
                                                doc="no pose for this long: send NAT_CONNECT again (a "
                                                    "restarted Motive may forget unicast clients)")
    modeldef_retry_s: float = field_spec(0.5, unit="s", min=0.01, max=60.0,
                                         doc="re-request model definitions until the body is found")
    poll_interval_s: float = field_spec(0.05, unit="s", min=0.001, max=1.0,
                                        doc="longest wait for a datagram: bounds stop() and keep-alives")
    motive_clock_hz: float = field_spec(1.0e7, unit="Hz", min=1.0,
                                        doc="tick rate of Motive's hi-res stamps (10 MHz "
                                            "QueryPerformanceCounter); natnet 0.3.0 does not expose "
                                            "the server's value")
    mock_rate_hz: float = field_spec(120.0, unit="Hz", min=1.0, max=1000.0,
                                     doc="mock backend only: frame rate")
    mock_jitter_m: float = field_spec(1e-5, unit="m", min=0.0, max=0.01,
                                      doc="mock backend only: the position jitter every frame, as a tracked "
                                          "body has (a pose repeated bit for bit is a frozen solver: the "
                                          "app treats it as mocap loss); 0 = frozen")

    def __post_init__(self) -> None:
        if bool(self.rigid_body_name) == (self.rigid_body_id >= 0):
            raise ValueError("set exactly one of rigid_body_name (non-empty) and rigid_body_id (>= 0); "
                             f"got name {self.rigid_body_name!r}, id {self.rigid_body_id}")
        if self.expected_rate_min_hz > self.expected_rate_max_hz:
            raise ValueError("expected_rate_min_hz must not exceed expected_rate_max_hz")


@dataclass(frozen=True, slots=True)
class ArmImuParams:
    """The arm-IMU hub on one serial line (docs/arm_imu_protocol.md)."""

    backend: Literal["serial", "mock"] = field_spec(
        "serial", doc="serial: the hub (or the simulator's pty); mock: samples generated in-process (tests)")
    port: str = field_spec("/dev/ttyACM0", doc="serial device; prefer a /dev/serial/by-id/ path, or the "
                                               "path the simulator prints")
    baud: int = field_spec(460800, min=9600, max=4_000_000,
                           doc="2 x 200 Hz x 38-byte frames use 33 % of 460800 baud (8N1)")
    read_timeout_s: float = field_spec(0.02, unit="s", min=0.001, max=1.0,
                                       doc="longest blocking read: bounds stop() latency")
    stale_timeout_s: float = field_spec(0.05, unit="s", min=0.001, max=10.0,
                                        doc="10 samples at 200 Hz: an arm older than this is not valid")
    expected_rate_hz: float = field_spec(200.0, unit="Hz", min=1.0, max=2000.0, doc="per IMU")
    rate_tolerance: float = field_spec(0.2, min=0.0, max=1.0,
                                       doc="measured rate within expected_rate_hz x (1 +- this)")
    rate_window_s: float = field_spec(1.0, unit="s", min=0.05, max=60.0, doc="rate measured over this")
    reconnect_backoff_initial_s: float = field_spec(0.05, unit="s", min=0.001, max=10.0,
                                                    doc="first retry after the port vanished")
    reconnect_backoff_max_s: float = field_spec(1.0, unit="s", min=0.001, max=60.0,
                                                doc="the retry interval doubles up to this")
    max_line_load: float = field_spec(0.8, min=0.01, max=1.0,
                                      doc="reject a baud rate the stream would fill beyond this")

    def __post_init__(self) -> None:
        if self.reconnect_backoff_initial_s > self.reconnect_backoff_max_s:
            raise ValueError("reconnect_backoff_initial_s must not exceed reconnect_backoff_max_s")
        load = line_load_fraction(self.expected_rate_hz, ARM_COUNT, self.baud)
        if load > self.max_line_load:
            raise ValueError(
                f"baud {self.baud} is too slow for {ARM_COUNT} IMUs x {self.expected_rate_hz:g} Hz x "
                f"{FRAME_LEN}-byte frames: {load:.0%} of the line (limit {self.max_line_load:.0%})"
            )
