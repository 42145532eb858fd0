"""A recorded input sequence through the app's per-frame path, and what came out of it, bit for bit.

The sequence is scripted and seeded (no clock, no sockets): 250 Hz mocap frames of a vehicle that
follows the passageway mission's reference with a small seeded error and a yaw wobble, a contact that
folds both arms (the arm IMUs' z gyros at 2 x 200 Hz, PX4's body rate at 50 Hz), an arm IMU dropout, a
tracking-invalid frame, a late (repeated) frame and a short mocap gap. It drives ``OnboardApp`` the way
``run()`` wires it (the mocap topic triggers ``_on_mocap`` and so the step; arm samples go through
``_on_arm_sample``) with the clock injected, and records per step: the ``StepOutput`` (every float
as its exact bits), whether a setpoint went out, the flight-log row (but its measured step duration),
and every MAVLink byte the link wrote (vision, setpoint, SQZGEOM).

``python -m tests.app.step_replay --write`` records ``data/step_replay.json`` from the code as it is;
``tests/app/test_step_replay.py`` checks that the code still produces the same bytes. Making the step
cheaper must leave this file unchanged: a change that moves a result by round-off has to say why and
rewrite it in its own commit.
"""

from __future__ import annotations

import argparse
import asyncio
import hashlib
import json
import math
import struct
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from squeeze_onboard.runtime.app import OnboardApp
from squeeze_onboard.runtime.bridge import ThreadBridge
from squeeze_onboard.runtime.config import load_app_config
from squeeze_onboard.runtime.control_step import StepOutput
from squeeze_onboard.runtime.link import MavlinkLink
from squeeze_onboard.runtime.mission import MissionReference
from squeeze_onboard.runtime.sources import CallbackSource
from squeeze_onboard.topics import ArmImuSample, BodyAttitude, MocapPose

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / "config" / "squeeze.yaml"
GOLDEN = Path(__file__).with_name("data") / "step_replay.json"
MODES = ("px4", "attitude", "squeeze-firmware")
SEED = 23
RATE_HZ = 250.0  # mocap frames and control steps
ARM_IMU_RATE_HZ = 200.0
BODY_RATE_HZ = 50.0  # PX4's ATTITUDE stream
DURATION_S = 6.0
DELIVERY_S = 0.0003  # [s] frame arrival to its processing on the loop
FOLD_START_S, FOLD_END_S = 3.0, 4.2  # [s] both arms fold to FOLD_DEPTH_RAD and back (a contact)
FOLD_DEPTH_RAD = 0.35
ARM_DROPOUT_S = (4.6, 4.75)  # [s] arm IMU 1 silent
INVALID_FRAME_S = 2.0  # [s] Motive loses the body for one frame
LATE_FRAME_S = 2.5  # [s] a frame arrives twice (the second one repeats the first's stamp)
MOCAP_GAP_S = (5.2, 5.3)  # [s] no frames: steps run from the timer backstop and send nothing
POSITION_ERROR_M = 0.01  # [m] std of the seeded error about the reference
FULL_RECORD_EVERY = 250  # the golden file keeps every 250th step in full, the others as a digest


class Clock:
    """The injected clock: the replay sets it, the app and the link read it."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


class CaptureTransport:
    """Where the link writes: every datagram kept (one step's worth at a time)."""

    description = "capture"
    frames_align_with_reads = True

    def __init__(self) -> None:
        self.written: list[bytes] = []

    def read(self, timeout_s: float) -> bytes:
        return b""

    def write(self, data: bytes) -> None:
        self.written.append(bytes(data))

    def close(self) -> None:
        pass


class CaptureLog:
    """Stands in for the flight log: keeps each row, less its measured duration (the last column)."""

    def __init__(self) -> None:
        self.rows: list[tuple[Any, ...]] = []

    def row(self, values: Any) -> None:
        self.rows.append(tuple(values)[:-1])

    def close(self) -> None:
        pass


def _bits(value: Any) -> Any:
    """A JSON-able form that keeps every float's exact bits (float.hex), nested through tuples/arrays."""
    if isinstance(value, np.ndarray):
        return [_bits(v) for v in value.tolist()]
    if isinstance(value, (tuple, list)):
        return [_bits(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value).hex()
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"cannot record {type(value).__name__}")


def _output_record(out: StepOutput | None) -> Any:
    if out is None:
        return None
    sp = out.setpoint
    setpoint = None
    if sp is not None:
        setpoint = [
            sp.timestamp_s, sp.position_ned_m, sp.velocity_ned_m_s, sp.yaw_rad, sp.quat_ned_frd_wxyz,
            sp.thrust_normalised, sp.input_time_s, sp.acceleration_ned_m_s2,
        ]
    props = out.props
    return _bits([
        out.timestamp_s, setpoint, out.yaw_rad, out.yaw_d_rad, out.admittance_on, out.beta_rad,
        props.cg_m, props.inertia_kg_m2,
    ])


def _fold_rad(t: float) -> float:
    """The contact's fold of both arms [rad] at scripted time ``t`` (a smooth bump)."""
    if not FOLD_START_S <= t <= FOLD_END_S:
        return 0.0
    phase = (t - FOLD_START_S) / (FOLD_END_S - FOLD_START_S)
    return FOLD_DEPTH_RAD * math.sin(math.pi * phase) ** 2


def _events(rng: np.random.Generator) -> Iterator[tuple[float, str, int]]:
    """(scripted time, kind, index) of every input, in time order (ties: body, arm, mocap)."""
    events: list[tuple[float, int, str, int]] = []
    order = {"body": 0, "arm": 1, "mocap": 2}
    for kind, rate in (("mocap", RATE_HZ), ("arm", ARM_IMU_RATE_HZ), ("body", BODY_RATE_HZ)):
        for i in range(int(DURATION_S * rate)):
            t = (i + 1) / rate + (0.0007 if kind == "arm" else 0.0)
            events.append((t, order[kind], kind, i))
    events.sort()
    for t, _, kind, i in events:
        yield t, kind, i


def replay(mode: str) -> list[dict[str, Any]]:
    """Run the sequence in ``mode``; one record per step (see the module doc)."""
    with tempfile.TemporaryDirectory(prefix="squeeze-replay-") as tmp:
        return _replay(mode, Path(tmp))


def _replay(mode: str, tmp: Path) -> list[dict[str, Any]]:
    clock = Clock()
    t0 = clock.now_s
    config = load_app_config(
        CONFIG,
        [
            f"offboard.rate_hz={RATE_HZ}",
            "offboard.trigger=mocap",
            f"control.mode={mode}",
            "mission.autostart=false",
            f"failsafe.state_directory={tmp / 'state'}",
            "geometry_updates.enabled=false",
            "mocap.backend=mock",
            "arm_imu.backend=mock",
        ],
    )
    transport = CaptureTransport()
    records: list[dict[str, Any]] = []

    async def main() -> None:
        bridge = ThreadBridge(asyncio.get_running_loop())
        app = OnboardApp(
            config,
            config_path=CONFIG,
            mocap=CallbackSource(),
            arm_imu=CallbackSource(),
            link_factory=lambda b: MavlinkLink(config.link, b, clock=clock, transport=transport,
                                               use_mavsdk=False),
            clock=clock,
            log_dir=tmp / "logs",
        )
        link = app.link = app._link_factory(bridge)
        app.mocap.on_publish(app._on_mocap)  # as run() wires it
        app.arm_samples.on_publish(app._on_arm_sample)
        flight_log = CaptureLog()
        app.flight_log = flight_log  # type: ignore[assignment]
        steps: list[tuple[StepOutput, bool]] = []
        app.on_step = lambda out, sent: steps.append((out, sent))
        rng = np.random.default_rng(SEED)
        start_ned = np.array([0.0, 0.0, -0.8])
        app.reference = MissionReference(app.mission_spec, app.config.vehicle)
        app.reference.begin_legs(t0, start_ned)
        app.streaming = True
        app._armed_by_us = True  # the crash detector and the abort criteria run too
        app._ground_down_m = 0.0
        position = start_ned.copy()
        yaw = 0.0
        last_frame: MocapPose | None = None
        backstop_s = 1.5 / RATE_HZ
        frame_number = 0
        for t, kind, i in _events(rng):
            now = t0 + t
            fold = _fold_rad(t)
            if kind == "body":
                rate_z = 0.2 * math.cos(2.0 * t)
                body_quat = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
                link.attitude.publish(BodyAttitude(now, body_quat, (0.01, -0.02, rate_z)), now)
                continue
            if kind == "arm":
                for index in (0, 1):
                    if index == 1 and ARM_DROPOUT_S[0] <= t <= ARM_DROPOUT_S[1]:
                        continue
                    dt = 1e-4
                    fold_rate = (_fold_rad(t + dt) - _fold_rad(t - dt)) / (2 * dt)
                    body_z = 0.2 * math.cos(2.0 * t)
                    sign = 1.0 if index == 0 else -1.0
                    # beta1 = pi/2 - fold (arm 2), beta2 = pi/2 - fold (arm 4): z gyro = Omega_z + sign*beta'
                    gyro_z = body_z + sign * -fold_rate + float(rng.normal(0.0, 0.002))
                    clock.now_s = now + DELIVERY_S
                    app.arm_samples.publish(
                        ArmImuSample(now, index, (i + 1) & 0xFFFF, t, (0.0, 0.0, gyro_z), (0.0, 0.0, -9.81)),
                        now,
                    )
                continue
            # mocap
            if MOCAP_GAP_S[0] <= t <= MOCAP_GAP_S[1]:
                clock.now_s = now + DELIVERY_S
                if clock.now_s - app._last_step_s >= backstop_s:
                    app.step(clock.now_s)  # the timer backstop, as _control_loop runs it
                _collect(records, steps, flight_log, transport)
                continue
            ref = app._ref
            if ref is not None:
                position = np.asarray(ref.position_ned_m) + rng.normal(0.0, POSITION_ERROR_M, 3)
            yaw = 0.05 * math.sin(1.3 * t) + 0.5 * fold
            quat = (math.cos(yaw / 2), 0.004 * math.sin(3 * t), -0.003, math.sin(yaw / 2))
            norm = math.sqrt(sum(c * c for c in quat))
            quat = (quat[0] / norm, quat[1] / norm, quat[2] / norm, quat[3] / norm)
            frame_number += 1
            valid = abs(t - INVALID_FRAME_S) > 0.5 / RATE_HZ
            pose = MocapPose(now, frame_number, 0.004, (float(position[0]), float(position[1]),
                             float(position[2])), quat, valid, 1)
            clock.now_s = now + DELIVERY_S
            app.mocap.publish(pose, pose.timestamp_s)
            _collect(records, steps, flight_log, transport)
            if abs(t - LATE_FRAME_S) < 0.5 / RATE_HZ and last_frame is not None:
                app.mocap.publish(last_frame, last_frame.timestamp_s)  # a late duplicate of the last frame
                _collect(records, steps, flight_log, transport)
            last_frame = pose
        app.latch.mark_clean_end()

    asyncio.run(main())
    return records


def _collect(
    records: list[dict[str, Any]],
    steps: list[tuple[StepOutput, bool]],
    flight_log: CaptureLog,
    transport: CaptureTransport,
) -> None:
    """One record per step that ran since the last call (a step that produced no output has no
    on_step call: its log row and bytes are recorded with a null output)."""
    rows = flight_log.rows
    if not rows and not transport.written:
        return
    out, sent = steps[-1] if steps else (None, False)
    records.append({
        "output": _output_record(out),
        "sent": sent,
        "log": [_bits(r) for r in rows],
        "wire": [d.hex() for d in transport.written],
    })
    steps.clear()
    rows.clear()
    transport.written.clear()


def digest(record: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(record, sort_keys=True).encode()).hexdigest()[:16]


def summary(mode_records: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """What the golden file holds: every step's digest, every FULL_RECORD_EVERY-th step in full."""
    return {
        mode: {
            "steps": len(records),
            "digests": [digest(r) for r in records],
            "full": {str(i): r for i, r in enumerate(records) if i % FULL_RECORD_EVERY == 0},
        }
        for mode, records in mode_records.items()
    }


def _float_struct_check() -> None:
    # float.hex round-trips exactly on IEEE-754 doubles; this replay relies on it.
    assert struct.calcsize("d") == 8


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--write", action="store_true", help=f"record {GOLDEN.relative_to(ROOT)}")
    args = parser.parse_args(argv)
    _float_struct_check()
    result = summary({mode: replay(mode) for mode in MODES})
    if args.write:
        GOLDEN.parent.mkdir(exist_ok=True)
        GOLDEN.write_text(json.dumps(result, indent=0, sort_keys=True) + "\n")
        counts = ", ".join(f"{mode}: {r['steps']} steps" for mode, r in result.items())
        print(f"wrote {GOLDEN} ({counts})")
    else:
        print(json.dumps({m: r["steps"] for m, r in result.items()}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
