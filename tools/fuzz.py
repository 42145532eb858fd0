#!/usr/bin/env python3
"""Fuzz every parser and decoder the app feeds from outside; prints per target: cases, crashes, unique
exceptions, seconds (docs/APP.md, "Security").

Targets (each runs the app's own code path from the bytes or documents it receives):

* ``arm_imu``: bytes from the hub in random chunks -> ``protocol.arm_imu.ArmImuDecoder`` inside
  ``drivers.arm_imu_serial.SerialArmImuSource``'s read loop (a fake serial port) -> ``ArmImuSample`` ->
  the fold-angle stage (runtime/estimators.py);
* ``mavlink``: datagrams or a serial byte stream from the autopilot (valid frames of every message the
  link reads, then truncated, bit-flipped, oversized, re-CRC'd with a wrong CRC extra, signed, MAVLink 1,
  reordered, duplicated) -> ``runtime.link.MavlinkLink._on_bytes`` (pymavlink's parser, then the link's
  dispatch to its handlers) -> the topics it publishes -> the fold-angle stage; everything the link
  writes back is parsed again (the encoder's output);
* ``natnet``: datagrams as the ``natnet`` client library parses them (SERVERINFO, MODELDEF, FRAMEOFDATA)
  and hands them to ``drivers.natnet_source.NatNetMocapSource``'s callbacks;
* ``config``: config/squeeze.yaml mutated (values of every type, non-finite and huge numbers, deleted,
  unknown and misspelt keys, sections replaced) -> ``runtime.config.build_app_config`` or, one case in
  fifty, through a YAML file and ``--set`` overrides -> ``load_app_config``;
* ``mission``: config/missions/passageway.yaml mutated likewise -> ``runtime.mission.load_mission_file``
  -> ``MissionReference`` flown for a few seconds;
* ``cli``: argument vectors from the commands' own words and junk -> ``cli.main`` (the commands that
  fly, plot or evaluate are stubbed after their argument and config handling).

Oracles, for every case: no exception escapes our code (a library's parse error that the app catches and
counts is fine), no non-finite number reaches a setpoint (mission reference, fold angles), the encoder
(every byte the link sends parses back, finite) or a published sample, and every ``ConfigError`` names
the key path it is about and, for a wrong value, that value. A violated oracle counts as a crash.

Engines: ``atheris`` (coverage-guided libFuzzer, one subprocess per byte target; the default for the full
run when atheris is installed), ``mutate`` (seeded structure-aware random generation and byte mutation,
in-process: ``--quick`` and where atheris is missing) and Hypothesis for the structured targets (config,
mission, cli).

Usage: tools/fuzz.py [--cases 100000] [--targets arm_imu,mavlink] [--engine auto|atheris|mutate]
                     [--quick] [--seed 1] [--json]
Exit status 1 if any target had a crash.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import dataclasses
import io
import json
import logging
import math
import os
import random
import re
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

REPO_ROOT = Path(__file__).resolve().parent.parent
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

FULL_CASES = 100_000
QUICK_CASES = 300
BYTE_TARGETS = ("arm_imu", "mavlink", "natnet")
STRUCTURED_TARGETS = ("config", "mission", "cli")
ALL_TARGETS = BYTE_TARGETS + STRUCTURED_TARGETS
MAX_INPUT_BYTES = 4096  # libFuzzer -max_len: a few MAVLink datagrams, a NatNet frame, 100 IMU frames
ATHERIS_TIMEOUT_S = 10  # one input taking longer is a hang (libFuzzer -timeout)
EXAMPLES_KEPT = 3  # repro examples kept per unique exception


class OracleViolationError(AssertionError):
    """An invariant of the app broke on a fuzz case (not an exception the code raised by itself)."""


# ------------------------------------------------------------------------------------------ results
@dataclasses.dataclass(slots=True)
class TargetResult:
    target: str
    engine: str
    cases: int = 0
    crashes: int = 0
    unique: dict[str, list[str]] = dataclasses.field(default_factory=dict)  # signature -> examples
    seconds: float = 0.0

    def record(self, signature: str, example: str) -> None:
        self.crashes += 1
        kept = self.unique.setdefault(signature, [])
        if len(kept) < EXAMPLES_KEPT:
            kept.append(example[:400])

    def as_json(self) -> dict[str, Any]:
        return {
            "target": self.target,
            "engine": self.engine,
            "cases": self.cases,
            "crashes": self.crashes,
            "unique_exceptions": len(self.unique),
            "seconds": round(self.seconds, 2),
            "cases_per_s": round(self.cases / self.seconds, 1) if self.seconds > 0 else None,
            "exceptions": self.unique,
        }


def signature_of(exc: BaseException) -> str:
    """Exception type and the innermost frame inside this repository (where it was raised or violated)."""
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if str(REPO_ROOT) in f.filename and "tools/fuzz.py" not in f.filename]
    where = ours[-1] if ours else (frames[-1] if frames else None)
    loc = f"{Path(where.filename).name}:{where.lineno}" if where is not None else "?"
    return f"{type(exc).__name__} at {loc}"


def raised_in_natnet_callback(exc: BaseException) -> bool:
    """True if the exception came out of a handler the natnet library called (its ``Event.call``): the
    driver's own code, not the library's parsing."""
    return any(f.filename.endswith(os.path.join("natnet", "event.py"))
               for f in traceback.extract_tb(exc.__traceback__))


def run_case(result: TargetResult, fn: Callable[[], None], describe: Callable[[], str]) -> None:
    result.cases += 1
    try:
        fn()
    except Exception as exc:  # every escape is a finding; the fuzzer goes on
        result.record(signature_of(exc), f"{type(exc).__name__}: {exc} | input: {describe()}")


def finite(name: str, values: Any) -> None:
    items = values if isinstance(values, tuple | list) else (values,)
    for v in items:
        if isinstance(v, float) and not math.isfinite(v):
            raise OracleViolationError(f"non-finite {name}: {values!r}")


# ------------------------------------------------------------------------------- shared generators
INTERESTING_FLOATS = (0.0, -0.0, 1.0, -1.0, 0.5, 1e-45, -1e-38, 1e6, -1e9, 1e38, 3.4e38, -3.4e38,
                      math.inf, -math.inf, math.nan)
INTERESTING_INTS = (0, 1, -1, 2, 127, 128, 255, 256, 32767, 65535, 65536, 2**31 - 1, -(2**31), 2**32 - 1,
                    2**63 - 1, 2**64)


def rand_float(rng: random.Random) -> float:
    if rng.random() < 0.3:
        return rng.choice(INTERESTING_FLOATS)
    return rng.gauss(0.0, 10.0 ** rng.randint(-3, 4))


def mutate_bytes(rng: random.Random, data: bytes, others: list[bytes]) -> bytes:
    """1-4 format-agnostic mutations: flips, interesting bytes and floats, inserts, deletes, splices."""
    buf = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(9)
        n = len(buf)
        if op == 0 and n:
            buf[rng.randrange(n)] ^= 1 << rng.randrange(8)
        elif op == 1 and n:
            buf[rng.randrange(n)] = rng.choice((0, 1, 0x7F, 0x80, 0xFF, 0xFD, 0xFE, 0xA5, 0x5A))
        elif op == 2:
            at = rng.randint(0, n)
            buf[at:at] = rng.randbytes(rng.randint(1, 16))
        elif op == 3 and n:
            a = rng.randrange(n)
            del buf[a : a + rng.randint(1, 16)]
        elif op == 4 and n:
            del buf[rng.randint(0, n) :]  # truncate
        elif op == 5 and n >= 4:
            at = rng.randrange(n - 3)
            buf[at : at + 4] = struct.pack("<f", rng.choice(INTERESTING_FLOATS))
        elif op == 6 and others:
            other = rng.choice(others)
            at = rng.randint(0, n)
            buf[at:at] = other[: rng.randint(0, len(other))]  # splice
        elif op == 7 and n:
            a = rng.randrange(n)
            buf[a:a] = buf[a : a + rng.randint(1, 64)]  # duplicate a run
        elif op == 8 and n >= 2:
            at = rng.randrange(n - 1)
            buf[at : at + 2] = struct.pack("<H", rng.choice((0, 1, 255, 256, 0x7FFF, 0xFFFF)))
    return bytes(buf[:MAX_INPUT_BYTES])


def chunks(data: bytes, rng: random.Random) -> Iterator[bytes]:
    """``data`` cut at random points (a serial port returns whatever arrived)."""
    i = 0
    while i < len(data):
        n = rng.choice((1, 2, 3, 7, 38, 64, 200, 4096))
        yield data[i : i + n]
        i += n


# ------------------------------------------------------------------------------------ byte targets
class ByteTarget:
    """A target fed raw bytes: ``generate(rng)`` makes a structure-aware case, ``one_input`` runs one."""

    name = ""

    def generate(self, rng: random.Random) -> bytes:
        raise NotImplementedError

    def one_input(self, data: bytes) -> None:
        raise NotImplementedError


def _good_body_attitude(t_s: float) -> Any:
    from squeeze_onboard.topics import BodyAttitude

    return BodyAttitude(t_s, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.1))


def check_arm_angles(angles: Any) -> None:
    """Fold angles the control step may use (a valid arm) must be finite numbers."""
    if angles is None:
        return
    betas = ((angles.beta1_rad, angles.beta1_rate_rad_s), (angles.beta2_rad, angles.beta2_rate_rad_s))
    for i, (ok, (beta, rate)) in enumerate(zip(angles.valid, betas, strict=True)):
        if ok:
            finite(f"beta{i + 1}", beta)
            finite(f"beta{i + 1} rate", rate)


class ArmImuTarget(ByteTarget):
    name = "arm_imu"

    def __init__(self) -> None:
        from squeeze_onboard.runtime.config import AppConfig

        self._config = AppConfig()

    def generate(self, rng: random.Random) -> bytes:
        from squeeze_onboard.protocol import arm_imu

        out = bytearray([rng.randrange(256)])  # the first byte seeds the chunking
        seq = [rng.randrange(65536), rng.randrange(65536)]
        t_us = rng.randrange(2**32)
        for _ in range(rng.randint(1, 40)):
            arm = rng.randrange(2)
            kind = rng.random()
            values = [rand_float(rng) if kind < 0.3 else rng.gauss(0.0, 2.0) for _ in range(6)]
            status = rng.choice((0, 0, 0, 1, 2, 4, 8, rng.randrange(256)))
            try:
                frame = arm_imu.encode_frame(
                    arm_index=arm, sequence=seq[arm], board_time_us=t_us,
                    gyro_arm_rad_s=values[:3], accel_arm_m_s2=values[3:], status=status,
                )
            except (OverflowError, ValueError, struct.error):  # a huge float does not fit a float32
                frame = rng.randbytes(arm_imu.FRAME_LEN)
            # sequence gaps, repeats and clock jumps, like a hub that drops or resends
            seq[arm] = (seq[arm] + rng.choice((1, 1, 1, 0, 2, 1000, -1))) % 65536
            t_us = (t_us + rng.choice((2500, 2500, 0, 10**6, -2500, 2**31))) % 2**32
            if rng.random() < 0.1:
                frame = mutate_bytes(rng, frame, [])
            if rng.random() < 0.05:
                out += rng.randbytes(rng.randint(1, 20))  # line noise between frames
            out += frame
        return bytes(out[:MAX_INPUT_BYTES])

    def one_input(self, data: bytes) -> None:
        from squeeze_onboard.drivers.arm_imu_serial import SerialArmImuSource
        from squeeze_onboard.runtime.estimators import ArmAngleStage

        if not data:
            return
        rng = random.Random(data[0])
        pieces = list(chunks(data[1:], rng))
        clock = _StepClock(0.005)
        stage = ArmAngleStage(self._config)
        source = SerialArmImuSource(self._config.arm_imu, clock=clock)
        samples: list[Any] = []

        def on_sample(sample: Any) -> None:
            finite("arm IMU sample gyro", sample.gyro_arm_rad_s)
            finite("arm IMU sample accel", sample.accel_arm_m_s2)
            finite("arm IMU sensor time", sample.sensor_time_s)
            if sample.arm_index not in (0, 1):
                raise OracleViolationError(f"arm index {sample.arm_index}")
            samples.append(sample)
            check_arm_angles(stage.update(sample, _good_body_attitude(sample.timestamp_s), clock()))

        source._on_sample = on_sample  # the callback ``start`` would install, without the thread
        port = _FakeSerial(pieces, source)
        source._read_loop(port)
        if source.health(clock()).counter("callback_errors"):
            raise OracleViolationError("the sample callback raised (see the oracle above)")


class _StepClock:
    def __init__(self, step_s: float) -> None:
        self.t = 0.0
        self.step = step_s

    def __call__(self) -> float:
        self.t += self.step
        return self.t


class _FakeSerial:
    """pyserial's read interface over a list of chunks; stops the reader when they are used up."""

    def __init__(self, pieces: list[bytes], source: Any) -> None:
        self._pieces = pieces
        self._source = source

    @property
    def in_waiting(self) -> int:
        return len(self._pieces[0]) if self._pieces else 0

    def read(self, n: int) -> bytes:
        if not self._pieces:
            self._source._stop.set()
            return b""
        piece = self._pieces.pop(0)
        if len(piece) > n:
            self._pieces.insert(0, piece[n:])
            piece = piece[:n]
        return piece


class _FuzzTransport:
    """The link's Transport: records what the app writes; ``frames_align_with_reads`` as UDP or serial."""

    description = "fuzz://"

    def __init__(self, datagrams: bool) -> None:
        self.frames_align_with_reads = datagrams
        self.written: list[bytes] = []

    def read(self, timeout_s: float) -> bytes:
        return b""

    def write(self, data: bytes) -> None:
        self.written.append(data)

    def close(self) -> None:
        pass


AUTOPILOT = (1, 1)  # PX4's system and component id, the link's defaults


class MavlinkTarget(ByteTarget):
    """Input: byte 0 = transport mode (bit 0: datagrams vs serial stream) and chunking seed; then records
    ``u16 length, bytes`` (one datagram or one serial read each)."""

    name = "mavlink"

    def __init__(self) -> None:
        from pymavlink.dialects.v20 import common as mavlink

        from squeeze_onboard.runtime.config import AppConfig

        self._mavlink = mavlink
        self._config = AppConfig()
        self._ids = sorted(mavlink.mavlink_map)

    # -- generation: valid frames, then what a bad link or an intruder makes of them ---------------
    def _message(self, rng: random.Random, mav: Any) -> bytes:
        m = self._mavlink
        f = lambda: rand_float(rng)  # noqa: E731
        u = lambda bits: rng.choice((0, 1, 2**bits - 1, rng.randrange(2**bits)))  # noqa: E731
        kind = rng.randrange(9)
        if kind == 0:
            msg = m.MAVLink_heartbeat_message(u(8), u(8), u(8), u(32), u(8), 3)
        elif kind == 1:
            msg = m.MAVLink_timesync_message(rng.choice((0, u(63))), rng.randrange(-(2**63), 2**63))
        elif kind == 2:
            msg = m.MAVLink_command_ack_message(rng.choice((511, 176, 400, u(16))), u(8))
        elif kind == 3:
            name = rng.choice(("EKF2_EV_CTRL", "CA_ROTOR0_PX", "MC_ROLLRATE_K", "", "X" * 16,
                               "".join(chr(rng.randrange(1, 0x250)) for _ in range(rng.randint(0, 16)))))
            name_b = name.encode("utf-8")[:16]
            msg = m.MAVLink_param_value_message(name_b, f(), rng.randint(0, 12), u(16), u(16))
        elif kind == 4:
            msg = m.MAVLink_local_position_ned_message(u(32), f(), f(), f(), f(), f(), f())
        elif kind == 5:
            msg = m.MAVLink_attitude_quaternion_message(u(32), f(), f(), f(), f(), f(), f(), f())
        elif kind == 6:
            text = rng.choice(("Takeoff detected", "line one\nWARN forged second line", "\x1b[2J",
                               "".join(chr(rng.randrange(1, 0x7F)) for _ in range(50))))
            msg = m.MAVLink_statustext_message(u(8), text.encode()[:50])
        else:  # any other message of the dialect, with a random payload and a valid CRC
            msg_id = rng.choice(self._ids)
            cls = m.mavlink_map[msg_id]
            return frame_v2(msg_id, rng.randbytes(cls.unpacker.size), rng.randrange(256),
                            *self._source(rng), cls.crc_extra)
        sysid, compid = self._source(rng)
        mav.srcSystem, mav.srcComponent = sysid, compid
        try:
            return bytes(msg.pack(mav))
        except (struct.error, OverflowError, TypeError, ValueError):
            return rng.randbytes(rng.randint(1, 40))

    @staticmethod
    def _source(rng: random.Random) -> tuple[int, int]:
        return AUTOPILOT if rng.random() < 0.8 else (rng.randrange(256), rng.randrange(256))

    def _damage(self, rng: random.Random, frame: bytes) -> bytes:
        op = rng.randrange(10)
        if op == 0 and len(frame) > 12 and frame[0] == 0xFD:  # valid CRC with the wrong CRC extra
            return recrc_v2(frame, rng.randrange(256))
        if op == 1:
            return frame[: rng.randint(0, len(frame))]  # truncated
        if op == 2 and len(frame) > 2:  # oversized: the length byte says more than the message has
            return frame[:1] + bytes([255]) + frame[2:] + rng.randbytes(rng.randint(0, 300))
        if op == 3 and len(frame) > 12 and frame[0] == 0xFD:  # signed: incompat flag and 13 bytes
            body = bytearray(frame)
            body[2] |= 0x01
            return recrc_v2(bytes(body), None) + rng.randbytes(13)
        if op == 4 and len(frame) > 12 and frame[0] == 0xFD:  # as MAVLink 1 (0xFE framing)
            return frame_v1_from_v2(frame, self._mavlink)
        if op == 5:
            return mutate_bytes(rng, frame, [])
        return frame

    def generate(self, rng: random.Random) -> bytes:
        mav = self._mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        frames = [self._message(rng, mav) for _ in range(rng.randint(1, 8))]
        frames = [self._damage(rng, fr) if rng.random() < 0.4 else fr for fr in frames]
        if rng.random() < 0.3:
            frames += rng.sample(frames, k=rng.randint(1, len(frames)))  # duplicated
        if rng.random() < 0.3:
            rng.shuffle(frames)  # reordered
        records = bytearray([rng.randrange(256)])
        i = 0
        while i < len(frames):
            n = rng.randint(1, 3)
            blob = b"".join(frames[i : i + n])  # a datagram holds whole frames (PX4 never splits one)
            records += struct.pack("<H", len(blob)) + blob
            i += n
        return bytes(records[:MAX_INPUT_BYTES])

    # -- one case ------------------------------------------------------------------------------------
    def one_input(self, data: bytes) -> None:
        from squeeze_onboard.runtime.estimators import ArmAngleStage
        from squeeze_onboard.runtime.link import MavlinkLink
        from squeeze_onboard.topics import ArmImuSample

        if not data:
            return
        transport = _FuzzTransport(datagrams=bool(data[0] & 1))
        link = MavlinkLink(self._config.link, bridge=None, transport=transport,  # type: ignore[arg-type]
                           clock=_StepClock(0.001), use_mavsdk=False)
        records = split_records(data[1:])
        sender = ("127.0.0.1", 14580)
        for rec in records:
            link._on_bytes(rec, sender)
        # what the link published, as its consumers use it
        stage = ArmAngleStage(self._config)
        attitude = link.attitude.latest
        if attitude is not None:
            sample = ArmImuSample(attitude.value.timestamp_s, 0, 0, 0.0, (0.0, 0.0, 0.1), (0.0, 0.0, -9.8))
            check_arm_angles(stage.update(sample, attitude.value, attitude.value.timestamp_s))
        status = link.status.latest
        modes = (status.value.main_mode, status.value.sub_mode) if status is not None else (0, 0)
        if not all(0 <= m <= 255 for m in modes):
            raise OracleViolationError(f"autopilot mode out of range: {status.value}")
        # the encoder's output: every frame the link wrote parses back, finite
        check_written(self._mavlink, transport.written)


def split_records(data: bytes) -> list[bytes]:
    out = []
    i = 0
    while i + 2 <= len(data):
        (n,) = struct.unpack_from("<H", data, i)
        i += 2
        out.append(data[i : i + n])
        i += n
    if i < len(data):
        out.append(data[i:])
    return [r for r in out if r]


def check_written(mavlink: Any, written: list[bytes]) -> None:
    parser = mavlink.MAVLink(None)
    for blob in written:
        for msg in parser.parse_buffer(blob) or []:
            if msg.get_type() == "BAD_DATA":
                raise OracleViolationError(f"the link sent bytes that do not parse: {blob.hex()}")
            for name in msg.get_fieldnames():
                value = getattr(msg, name)
                if isinstance(value, float) and not math.isfinite(value):
                    raise OracleViolationError(f"the link sent {msg.get_type()}.{name} = {value}")


def _x25(data: bytes) -> int:
    from pymavlink.dialects.v20 import common as mavlink

    return int(mavlink.x25crc(data).crc)


def frame_v2(msg_id: int, payload: bytes, seq: int, sysid: int, compid: int, crc_extra: int) -> bytes:
    """A MAVLink 2 frame with a correct checksum (trailing zero bytes of the payload trimmed, as sent)."""
    payload = payload.rstrip(b"\0") or payload[:1]
    hdr = bytes((len(payload), 0, 0, seq, sysid, compid)) + msg_id.to_bytes(3, "little")
    crc = _x25(hdr + payload + bytes((crc_extra,)))
    return b"\xfd" + hdr + payload + struct.pack("<H", crc)


def recrc_v2(frame: bytes, crc_extra: int | None) -> bytes:
    """The frame with its checksum recomputed for ``crc_extra`` (None: the message's real one)."""
    from pymavlink.dialects.v20 import common as mavlink

    n = frame[1]
    end = 10 + n
    if len(frame) < end:
        return frame
    msg_id = int.from_bytes(frame[7:10], "little")
    if crc_extra is None:
        cls = mavlink.mavlink_map.get(msg_id)
        crc_extra = cls.crc_extra if cls is not None else 0
    crc = _x25(frame[1:end] + bytes((crc_extra,)))
    return frame[:end] + struct.pack("<H", crc)


def frame_v1_from_v2(frame: bytes, mavlink: Any) -> bytes:
    n = frame[1]
    msg_id = int.from_bytes(frame[7:10], "little")
    payload = frame[10 : 10 + n]
    cls = mavlink.mavlink_map.get(msg_id)
    if msg_id > 255 or cls is None:
        return frame
    payload = payload.ljust(cls.unpacker.size, b"\0")[: 255]
    hdr = bytes((len(payload), frame[4], frame[5], frame[6], msg_id))
    crc = _x25(hdr + payload + bytes((cls.crc_extra,)))
    return b"\xfe" + hdr + payload + struct.pack("<H", crc)


# NatNet 3.1 layout (docs/NATNET.md), written here from the documented format, not from the emulator
NAT_SERVERINFO = 1
NAT_MODELDEF = 5
NAT_FRAMEOFDATA = 7
BODY_ID = 1
BODY_NAME = "squeeze"


def natnet_packet(message_id: int, payload: bytes) -> bytes:
    return struct.pack("<HH", message_id, len(payload) & 0xFFFF) + payload


def natnet_server_info(version: tuple[int, int, int, int] = (3, 1, 0, 0)) -> bytes:
    payload = b"Motive".ljust(256, b"\0") + bytes((2, 3, 0, 0)) + bytes(version)
    payload += struct.pack("<QH?", 10_000_000, 1511, False) + bytes((239, 255, 42, 99))
    return natnet_packet(NAT_SERVERINFO, payload)


def natnet_modeldef(rng: random.Random) -> bytes:
    name = rng.choice((BODY_NAME, "other", "", "squeeze\xff".encode("latin-1").decode("latin-1")))
    rb = (struct.pack("<I", 1) + name.encode("utf-8", "replace") + b"\0"
          + struct.pack("<ii3f", rng.choice((BODY_ID, 2, -1)), -1, 0.0, 0.0, 0.0) + struct.pack("<I", 4)
          + b"".join(struct.pack("<3f", *(rand_float(rng) for _ in range(3))) for _ in range(4))
          + b"".join(struct.pack("<i", i) for i in range(4)))
    return natnet_packet(NAT_MODELDEF, struct.pack("<I", 1) + rb)


def natnet_frame(rng: random.Random, frame_number: int) -> bytes:
    def f32(v: float) -> bytes:
        try:
            return struct.pack("<f", v)
        except OverflowError:
            return struct.pack("<f", math.inf)

    markers = b"".join(f32(rand_float(rng) if rng.random() < 0.2 else rng.gauss(0, 1)) for _ in range(12))
    if rng.random() < 0.5:
        pos = [rng.gauss(0.0, 2.0) for _ in range(3)]
        quat = [rng.gauss(0.0, 1.0) for _ in range(4)]
    else:
        pos = [rand_float(rng) for _ in range(3)]
        quat = [rand_float(rng) for _ in range(4)]
    bodies = rng.choice((1, 1, 1, 0, 2))
    rbs = b"".join(
        struct.pack("<i", rng.choice((BODY_ID, BODY_ID, 7))) + b"".join(f32(v) for v in pos + quat)
        + f32(0.0002) + struct.pack("<H", rng.choice((1, 1, 0, 0xFFFF)))
        for _ in range(bodies)
    )
    mid = rng.randrange(2**64)
    stamps = (mid, mid + rng.randrange(10**6), rng.choice((mid + rng.randrange(10**6), 0, 2**64 - 1)))
    payload = (struct.pack("<I", frame_number % 2**32) + struct.pack("<I", 1) + BODY_NAME.encode() + b"\0"
               + struct.pack("<I", 4) + markers + struct.pack("<I", 0) + struct.pack("<I", bodies) + rbs
               + struct.pack("<IIII", 0, 0, 0, 0)
               + struct.pack("<IId3QHi", 0, 0, rand_float(rng), *stamps, 0, 0))
    return natnet_packet(NAT_FRAMEOFDATA, payload)


class NatNetTarget(ByteTarget):
    """Input: byte 0 (bit 0: body configured by name, so a MODELDEF must resolve it), then records
    ``u16 length, datagram``; a SERVERINFO for NatNet 3.1 always comes first (the connect)."""

    name = "natnet"

    def __init__(self) -> None:
        from squeeze_onboard.drivers.params import MocapParams

        self._by_id = MocapParams(rigid_body_name="", rigid_body_id=BODY_ID)
        self._by_name = MocapParams(rigid_body_name=BODY_NAME, rigid_body_id=-1)

    def generate(self, rng: random.Random) -> bytes:
        by_name = rng.random() < 0.3
        grams: list[bytes] = []
        if by_name:
            grams.append(natnet_modeldef(rng))
        number = rng.randrange(2**32)
        for _ in range(rng.randint(1, 6)):
            kind = rng.random()
            if kind < 0.8:
                number += rng.choice((1, 1, 1, 0, -1, 2, -5000, 2**31))
                grams.append(natnet_frame(rng, number))
            elif kind < 0.9:
                grams.append(natnet_modeldef(rng))
            else:
                grams.append(natnet_server_info(rng.choice(((3, 1, 0, 0), (4, 1, 0, 0), (2, 5, 0, 0),
                                                           (0, 0, 0, 0)))))
            if rng.random() < 0.25:
                grams[-1] = mutate_bytes(rng, grams[-1], [])
        out = bytearray([1 if by_name else 0])
        for g in grams:
            out += struct.pack("<H", len(g)) + g
        return bytes(out[:MAX_INPUT_BYTES])

    def one_input(self, data: bytes) -> None:
        from natnet.packet_buffer import PacketBuffer

        from squeeze_onboard.drivers.natnet_source import NatNetMocapSource

        if not data:
            return
        clock = _StepClock(1.0 / 120.0)
        source = NatNetMocapSource(self._by_name if data[0] & 1 else self._by_id, clock=clock)
        poses: list[Any] = []
        source._on_pose = poses.append
        client = source._make_client()  # the app's guarded client, with the driver's callbacks
        process = client._NatNetClient__process_message  # type: ignore[attr-defined]
        process(PacketBuffer(natnet_server_info()))
        for gram in split_records(data[1:]):
            try:
                process(PacketBuffer(gram))
            except Exception as exc:
                # _serve catches what the library raises on a malformed datagram (parse_errors); a raise
                # from our callbacks would be hidden the same way, so that one is a finding
                if raised_in_natnet_callback(exc):
                    raise
        for pose in poses:
            if pose.tracking_valid:
                finite("mocap position", pose.position_ned_m)
                finite("mocap quaternion", pose.quat_ned_frd_wxyz)
                norm = math.sqrt(sum(c * c for c in pose.quat_ned_frd_wxyz))
                if abs(norm - 1.0) > 1e-6:
                    raise OracleViolationError(f"tracked pose with a non-unit quaternion (norm {norm})")
            finite("mocap timestamp", pose.timestamp_s)
        if source.health(clock()).counter("callback_errors"):
            raise OracleViolationError("the pose callback raised")


# ------------------------------------------------------------------------------ structured targets
def yaml_values() -> Any:
    from hypothesis import strategies as st

    scalars = st.one_of(
        st.none(), st.booleans(), st.integers(min_value=-(2**70), max_value=2**70),
        st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(INTERESTING_FLOATS),
        st.text(max_size=12), st.sampled_from(("", "nan", ".inf", "1e400", "0x10", "yes", "udpin://", "~")),
    )
    return st.recursive(scalars, lambda kids: st.lists(kids, max_size=4)
                        | st.dictionaries(st.text(max_size=6), kids, max_size=3), max_leaves=8)


def key_paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    if isinstance(data, dict):
        for k, v in data.items():
            out.append((*prefix, k))
            out.extend(key_paths(v, (*prefix, k)))
    elif isinstance(data, list):
        for i, v in enumerate(data):
            out.append((*prefix, i))
            out.extend(key_paths(v, (*prefix, i)))
    return out


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*\Z")


def dotted(path: tuple[Any, ...]) -> str:
    """A key path as the loader writes it: ``a.b[0].c``, odd keys quoted (``a['x: y']``)."""
    text = ""
    for p in path:
        if isinstance(p, int) and not isinstance(p, bool):
            text += f"[{p}]"
        elif isinstance(p, str) and _PLAIN_KEY.match(p):
            text += f".{p}" if text else p
        else:
            text += f"[{p!r}]"
    return text


def apply_mutation(data: Any, path: tuple[Any, ...], op: str, value: Any) -> None:
    node = data
    for p in path[:-1]:
        node = node[p]
    last = path[-1]
    if op == "set":
        node[last] = value
    elif op == "delete":
        del node[last]
    elif op == "unknown" and isinstance(node, dict):
        node[f"{last}_typo"] = value
    elif op == "misspell" and isinstance(node, dict) and isinstance(last, str):
        node[last[:-1] or "x"] = node.pop(last)
    elif op == "append" and isinstance(node[last], list):
        node[last].append(value)


def reported_path(message: str) -> str:
    """The key path a ConfigError is about: after the file name, up to the first ``: `` outside quotes."""
    rest = message
    for prefix in ("squeeze.yaml: ", "mission.yaml: ", "mission.yaml.", "mission.yaml"):
        if rest.startswith(prefix):
            rest = rest[len(prefix) :]
            break
    else:
        path_end = rest.find(": ")  # a file path before the key path (load_app_config names the file)
        if path_end > 0 and "/" in rest[:path_end]:
            rest = rest[path_end + 2 :]
    quote = ""
    escaped = False  # the character after a backslash inside a quoted key (repr: ``'a\\'`` ends at its quote)
    for i, ch in enumerate(rest):
        if quote:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == quote:
                quote = ""
        elif ch in "'\"":
            quote = ch
        elif rest.startswith(": ", i):
            return rest[:i]
    return ""


def _related(reported: str, expected: str) -> bool:
    """The same key, one of its parents (a section-level rule) or one of its children."""
    return (reported == expected or expected.startswith(reported + ".") or expected.startswith(reported + "[")
            or reported.startswith(expected + ".") or reported.startswith(expected + "["))


def changed_key(path: tuple[Any, ...], op: str, value: Any) -> str:
    """The dotted key a mutation changes (an added unknown key, a misspelt key's new name, or the key)."""
    if op == "unknown":
        return dotted((*path[:-1], f"{path[-1]}_typo"))
    if op == "misspell" and isinstance(path[-1], str):
        return dotted((*path[:-1], path[-1][:-1] or "x"))
    return dotted(path)


def check_config_error(message: str, mutations: list[tuple[tuple[Any, ...], str, Any]]) -> None:
    """A ConfigError must name the key path of one of the changed keys (or its section, or a key inside
    it) and, when it names exactly a key whose value was changed, that value."""
    reported = reported_path(message)
    if reported == "schema_version" or "schema_version must be" in message:
        return
    for path, op, value in mutations:
        expected = changed_key(path, op, value)
        if not reported or not _related(reported, expected):
            continue
        if reported == expected and op == "set" and not isinstance(value, dict | list) \
                and "missing" not in message:
            shown = [repr(value), type(value).__name__]
            if isinstance(value, int | float) and not isinstance(value, bool):
                with contextlib.suppress(OverflowError):
                    shown.append(repr(float(value)))
            if not any(s in message for s in shown):
                raise OracleViolationError(f"error names {expected} but not the value {value!r}: {message}")
        return
    raise OracleViolationError(f"error names {reported!r}, none of the changed keys "
                          f"{[dotted(m[0]) for m in mutations]}: {message}")


def walk_floats(obj: Any, path: str = "") -> Iterator[tuple[str, float]]:
    if dataclasses.is_dataclass(obj):
        for f in dataclasses.fields(obj):
            yield from walk_floats(getattr(obj, f.name), f"{path}.{f.name}" if path else f.name)
    elif isinstance(obj, tuple):
        for i, v in enumerate(obj):
            yield from walk_floats(v, f"{path}[{i}]")
    elif isinstance(obj, float):
        yield path, obj


def scratch_dir(prefix: str) -> Path:
    """A temporary directory for a target's files, removed when the run ends (a full run left them)."""
    path = Path(tempfile.mkdtemp(prefix=prefix))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


class StructuredTarget:
    name = ""

    def strategy(self) -> Any:
        raise NotImplementedError

    def check(self, value: Any) -> None:
        raise NotImplementedError

    def random_case(self, rng: random.Random) -> Any:
        """A case for the ``mutate`` engine (Hypothesis is the default for these targets)."""
        raise NotImplementedError


def _mutations_strategy(base: Any, max_mutations: int = 3) -> Any:
    from hypothesis import strategies as st

    paths = key_paths(base)
    one = st.tuples(st.sampled_from(paths), st.sampled_from(("set", "set", "set", "delete", "unknown",
                                                             "misspell", "append")), yaml_values())
    return st.lists(one, min_size=1, max_size=max_mutations)


def _random_value(rng: random.Random) -> Any:
    kind = rng.randrange(7)
    return (None, rng.choice(INTERESTING_FLOATS), rng.choice(INTERESTING_INTS), "x" * rng.randint(0, 5),
            [rng.random()], {"k": 1}, rng.random() < 0.5)[kind]


Mutation = tuple[tuple[Any, ...], str, Any]  # key path, operation, value


def _random_mutations(paths: list[tuple[Any, ...]], rng: random.Random) -> list[Mutation]:
    return [(rng.choice(paths), rng.choice(("set", "delete", "unknown", "misspell")), _random_value(rng))
            for _ in range(rng.randint(1, 3))]


def _mutated(base: Any, mutations: list[tuple[tuple[Any, ...], str, Any]]) -> tuple[Any, list[Any]]:
    """``base`` with the mutations applied; only the top-level sections they touch are copied (the base is
    parsed once and shared by every case, never changed)."""
    import copy

    data = dict(base)
    for top in {path[0] for path, _, _ in mutations}:
        if top in data:
            data[top] = copy.deepcopy(base[top])
    applied = []
    for path, op, value in mutations:
        try:
            apply_mutation(data, path, op, copy.deepcopy(value))
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced the parent
        # the last change of a key is the one that counts
        applied = [m for m in applied if changed_key(*m) != changed_key(path, op, value)]
        applied.append((path, op, value))
    return data, applied


class ConfigTarget(StructuredTarget):
    name = "config"
    # One case in this many goes through a YAML file and --set (pure-Python YAML is slow); counted, not
    # drawn: Hypothesis draws the bounds of a range far more often than its share (0 was 37 % of cases).
    FILE_EVERY = 50

    def __init__(self) -> None:
        import yaml

        self._yaml = yaml
        self._base = yaml.safe_load((REPO_ROOT / "config" / "squeeze.yaml").read_text())
        self._paths = key_paths(self._base)
        self._tmp = scratch_dir("fuzz-config-")
        self._count = 0

    def strategy(self) -> Any:
        return _mutations_strategy(self._base)

    def random_case(self, rng: random.Random) -> Any:
        return _random_mutations(self._paths, rng)

    def check(self, value: Any) -> None:
        from squeeze_onboard.errors import ConfigError
        from squeeze_onboard.runtime.config import AppConfig, build_app_config, live_update, load_app_config

        mutations = value
        self._count += 1
        data, applied = _mutated(self._base, mutations)
        if not applied:
            return
        try:
            if self._count % self.FILE_EVERY == 0:  # through a file and --set overrides, as ``run`` loads it
                path = self._tmp / "squeeze.yaml"
                first, rest = applied[0], applied[1:]
                base, _ = _mutated(self._base, [first])
                path.write_text(self._yaml.safe_dump(base))
                overrides = [f"{dotted(p)}={json.dumps(v)}" for p, op, v in rest
                             if op == "set" and all(isinstance(k, str) for k in p) and _json_ok(v)]
                config = load_app_config(path, overrides)
            else:
                # sections are validated independently: build only the changed ones (10x faster)
                touched = {p[0] for p, _, _ in applied} | {"schema_version"}
                config = build_app_config({k: v for k, v in data.items() if k in touched}, "squeeze.yaml")
        except ConfigError as exc:
            check_config_error(str(exc), applied)
            return
        for where, v in walk_floats(config):
            if not math.isfinite(v) and not where.startswith("mission.inline"):
                raise OracleViolationError(f"config accepted a non-finite {where} = {v}")
        live_update(AppConfig(), config)


def _json_ok(v: Any) -> bool:
    try:
        json.dumps(v, allow_nan=False)
    except (TypeError, ValueError):
        return False
    return True


class MissionTarget(StructuredTarget):
    name = "mission"
    FLY_S = 2.0  # [s] of the mission flown per case (take-off and the first leg)
    DT_S = 0.05  # [s] reference step (coarser than the app's 1/120 s: the profile is what is fuzzed)
    FILE_EVERY = 50  # one case in this many through a YAML file and load_mission_file, the rest in-process

    def __init__(self) -> None:
        import yaml

        self._yaml = yaml
        self._base = yaml.safe_load((REPO_ROOT / "config" / "missions" / "passageway.yaml").read_text())
        self._paths = key_paths(self._base)
        self._tmp = scratch_dir("fuzz-mission-")
        self._count = 0

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        return st.tuples(_mutations_strategy(self._base), st.floats(-3.0, 3.0), st.booleans())

    def random_case(self, rng: random.Random) -> Any:
        return (_random_mutations(self._paths, rng), rng.uniform(-3.0, 3.0), rng.random() < 0.5)

    def check(self, value: Any) -> None:
        import numpy as np

        from squeeze_onboard.errors import ConfigError
        from squeeze_onboard.runtime.mission import MissionReference, build_mission, load_mission_file

        mutations, lag_m, folded = value
        self._count += 1
        data, applied = _mutated(self._base, mutations)
        if not applied:
            return
        try:
            if self._count % self.FILE_EVERY == 0:  # the whole path: YAML text, file, loader
                path = self._tmp / "mission.yaml"
                try:
                    path.write_text(self._yaml.safe_dump(data))
                except (self._yaml.YAMLError, ValueError):
                    return
                spec = load_mission_file(path)
            else:  # the validation layer on the parsed mapping, as load_mission_file hands it on
                spec = build_mission(data, "mission.yaml")
        except ConfigError as exc:
            check_config_error(str(exc), applied)
            return
        ref = MissionReference(spec)
        pos = np.zeros(3)
        ref.start(0.0, pos, 0.0)
        t = 0.0
        while t < self.FLY_S:
            t += self.DT_S
            fold = (0.3, 0.1) if folded and t > 1.0 else (0.0, 0.0)
            r = ref.update(t, pos, fold)
            finite("reference position", tuple(r.position_ned_m))
            finite("reference velocity", tuple(r.velocity_ned_m_s))
            finite("reference acceleration", tuple(r.acceleration_ned_m_s2))
            finite("reference heading", r.heading_rad)
            pos = np.asarray(r.position_ned_m) + lag_m * 0.01  # a vehicle following with a small offset


class CliTarget(StructuredTarget):
    """``squeeze-onboard`` argument vectors; what would fly, plot or evaluate is stubbed."""

    name = "cli"
    WORDS = ("run", "demo", "check-config", "plot", "evaluate", "--config", "--set", "--log-dir", "--world",
             "--mode", "--autopilot", "--px4-dir", "--out", "--timeout", "--no-plots", "--json", "--truth",
             "-h", "--help", "passageway", "gap", "px4", "attitude", "mock", "px4-sitl", "nan", "-1", "1e400",
             "--", "-", "")

    def __init__(self) -> None:
        self._tmp = scratch_dir("fuzz-cli-")
        good = REPO_ROOT / "config" / "squeeze.yaml"
        (self._tmp / "bad.yaml").write_text("schema_version: 1\nlink: [1, 2\n")
        (self._tmp / "list.yaml").write_text("- 1\n- 2\n")
        (self._tmp / "log.csv").write_text("time_s,phase\n1,nan\n")
        (self._tmp / "binary.yaml").write_bytes(b"\xff\xfe\x00garbage")
        self._paths = (str(good), str(self._tmp / "bad.yaml"), str(self._tmp / "list.yaml"),
                       str(self._tmp / "binary.yaml"), str(self._tmp / "log.csv"), str(self._tmp),
                       str(self._tmp / "missing.yaml"), "/dev/null")
        self._sets = ("control.mode=attitude", "link.url=udpin://127.0.0.1:0", "mission.file=nope.yaml",
                      "vehicle.arm_mass_kg=.nan", "a.b.c=1", "=", "x", "link=1", "control.mode.x=1",
                      "offboard.rate_hz=[1", "logging.level=TRACE")

    def strategy(self) -> Any:
        from hypothesis import strategies as st

        token = st.one_of(st.sampled_from(self.WORDS), st.sampled_from(self._paths),
                          st.sampled_from(self._sets), st.text(max_size=10))
        return st.lists(token, max_size=8)

    def random_case(self, rng: random.Random) -> Any:
        pool = self.WORDS + self._paths + self._sets
        return [rng.choice(pool) for _ in range(rng.randint(0, 8))]

    def check(self, value: Any) -> None:
        from squeeze_onboard import cli

        argv = list(value)
        try:
            code = cli.main(argv)
        except SystemExit as exc:  # argparse: --help (0) or a usage error (2)
            if exc.code not in (0, 2):
                raise OracleViolationError(f"exit status {exc.code!r} for {argv}") from exc
            return
        if not isinstance(code, int):
            raise OracleViolationError(f"main returned {code!r} for {argv}")


@contextlib.contextmanager
def cli_stubs() -> Iterator[None]:
    """Stub what would fly, plot or evaluate, after the CLI's own argument and config handling."""
    import asyncio

    from squeeze_onboard import cli
    from squeeze_onboard.demo import launcher as demo
    from squeeze_onboard.demo import plots
    from squeeze_onboard.runtime.flightlog import read_flight_log

    def fake_asyncio_run(coro: Any) -> int:
        coro.close()
        return 0

    def fake_plot(log_path: Path, out: Path, **_: Any) -> list[Path]:
        read_flight_log(log_path)
        return []

    def fake_demo(**kwargs: Any) -> dict[str, Any]:
        from squeeze_onboard.runtime.config import load_app_config

        load_app_config(kwargs["config_path"], kwargs["overrides"])
        return {"success": True}

    def fake_evaluate(args: argparse.Namespace) -> int:
        from squeeze_onboard.evaluation.cli import build_parser

        build_parser().parse_args(args.args)  # the suite's own argument handling, not the suite
        return 0

    saved = (asyncio.run, demo.run_demo, plots.plot_flight, cli.cmd_evaluate)
    saved_parser = cli.build_parser
    parser = cli.build_parser()  # built once: argparse's gettext look-ups were 70 % of a case's time

    def reused_parser() -> argparse.ArgumentParser:
        return parser

    cli.build_parser = reused_parser  # type: ignore[assignment]
    cli.asyncio.run = fake_asyncio_run  # type: ignore[assignment]
    demo.run_demo = fake_demo  # type: ignore[assignment]
    plots.plot_flight = fake_plot  # type: ignore[assignment]
    cli.cmd_evaluate = fake_evaluate  # type: ignore[assignment]
    cli.COMMANDS["evaluate"] = fake_evaluate
    try:
        yield
    finally:
        cli.asyncio.run, demo.run_demo, plots.plot_flight, cli.cmd_evaluate = saved  # type: ignore[assignment]
        cli.COMMANDS["evaluate"] = saved[3]
        cli.build_parser = saved_parser  # type: ignore[assignment]


# ------------------------------------------------------------------------------------------ engines
def make_target(name: str) -> ByteTarget | StructuredTarget:
    return {"arm_imu": ArmImuTarget, "mavlink": MavlinkTarget, "natnet": NatNetTarget,
            "config": ConfigTarget, "mission": MissionTarget, "cli": CliTarget}[name]()


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """The app logs every rejected input and the natnet library prints warnings: keep the report clean."""
    logging.disable(logging.CRITICAL)
    sink = io.StringIO()
    with contextlib.redirect_stdout(sink), contextlib.redirect_stderr(sink):
        try:
            yield
        finally:
            logging.disable(logging.NOTSET)


def run_mutate(target: ByteTarget, cases: int, seed: int) -> TargetResult:
    """Half the cases generated from the format, half a generated case mutated at the byte level."""
    result = TargetResult(target.name, "mutate")
    rng = random.Random(seed)
    pool: list[bytes] = [target.generate(rng) for _ in range(64)]
    t0 = time.perf_counter()
    with quiet():
        for _ in range(cases):
            data = target.generate(rng) if rng.random() < 0.5 else mutate_bytes(rng, rng.choice(pool), pool)
            if rng.random() < 0.02:
                pool[rng.randrange(len(pool))] = data
            run_case(result, lambda d=data: target.one_input(d), lambda d=data: d.hex()[:200])
    result.seconds = time.perf_counter() - t0
    return result


def run_structured(target: StructuredTarget, cases: int, seed: int, engine: str) -> TargetResult:
    result = TargetResult(target.name, engine)
    t0 = time.perf_counter()
    with quiet(), (cli_stubs() if target.name == "cli" else contextlib.nullcontext()):
        if engine == "hypothesis":
            from hypothesis import HealthCheck, Phase, given, settings
            from hypothesis import seed as hypothesis_seed

            strategy = target.strategy()

            def one_round(n: int, round_seed: int) -> None:
                @hypothesis_seed(round_seed)
                @settings(max_examples=n, database=None, deadline=None, phases=[Phase.generate],
                          suppress_health_check=list(HealthCheck))
                @given(strategy)
                def run(value: Any) -> None:
                    run_case(result, lambda: target.check(value), lambda: repr(value)[:300])

                run()

            # Hypothesis stops a little short of max_examples when it meets duplicates: top up, each
            # round with the next seed, so the run is the same every time
            for round_no in range(100):
                before = result.cases
                one_round(cases - result.cases, seed * 1000 + round_no)
                if result.cases >= cases or result.cases == before:
                    break
        else:
            rng = random.Random(seed)
            for _ in range(cases):
                value = target.random_case(rng)
                run_case(result, lambda v=value: target.check(v), lambda v=value: repr(v)[:300])
    result.seconds = time.perf_counter() - t0
    return result


def run_atheris_parent(name: str, cases: int, seed: int) -> TargetResult:
    """Run the target under atheris in a subprocess (libFuzzer owns the process and exits it)."""
    with tempfile.TemporaryDirectory(prefix=f"fuzz-{name}-") as tmp:
        corpus = Path(tmp) / "corpus"
        corpus.mkdir()
        target = make_target(name)
        assert isinstance(target, ByteTarget)
        rng = random.Random(seed)
        for i in range(256):
            (corpus / f"seed-{i:03d}").write_bytes(target.generate(rng))
        stats = Path(tmp) / "stats.json"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--atheris-worker", name, "--cases", str(cases),
               "--seed", str(seed), "--stats", str(stats), "--corpus", str(corpus)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, check=False)
        seconds = time.perf_counter() - t0
        if not stats.exists():
            result = TargetResult(name, "atheris")
            result.record("worker died", proc.stderr[-2000:])
            result.seconds = seconds
            return result
        data = json.loads(stats.read_text())
    result = TargetResult(name, "atheris", cases=data["cases"], crashes=data["crashes"],
                          unique=data["unique"])
    result.seconds = seconds
    return result


def atheris_worker(name: str, cases: int, seed: int, stats_path: Path, corpus: Path) -> None:
    import atheris

    with atheris.instrument_imports(include=["squeeze_onboard", "pymavlink", "natnet"]):
        import natnet  # noqa: F401
        import pymavlink.dialects.v20.common  # noqa: F401

        import squeeze_onboard.drivers.arm_imu_serial
        import squeeze_onboard.drivers.natnet_source
        import squeeze_onboard.protocol.arm_imu
        import squeeze_onboard.runtime.estimators
        import squeeze_onboard.runtime.link  # noqa: F401
    target = make_target(name)
    assert isinstance(target, ByteTarget)
    result = TargetResult(name, "atheris")
    logging.disable(logging.CRITICAL)
    devnull = open(os.devnull, "w")  # noqa: SIM115 - lives until os._exit
    sys.stdout = devnull
    t0 = time.perf_counter()

    def one(data: bytes) -> None:
        run_case(result, lambda: target.one_input(data), lambda: data.hex()[:200])
        if result.cases >= cases:
            result.seconds = time.perf_counter() - t0
            stats_path.write_text(json.dumps({"cases": result.cases, "crashes": result.crashes,
                                              "unique": result.unique}))
            os._exit(0)

    atheris.Setup([sys.argv[0], f"-runs={cases * 10}", f"-seed={seed}", f"-max_len={MAX_INPUT_BYTES}",
                   f"-timeout={ATHERIS_TIMEOUT_S}", "-rss_limit_mb=2048", str(corpus)], one)
    atheris.Fuzz()


def atheris_available() -> bool:
    try:
        import atheris  # noqa: F401
    except ImportError:
        return False
    return True


def run_target(name: str, cases: int, seed: int, engine: str) -> TargetResult:
    if name in STRUCTURED_TARGETS:
        target = make_target(name)
        assert isinstance(target, StructuredTarget)
        return run_structured(target, cases, seed, "mutate" if engine == "mutate" else "hypothesis")
    if engine == "atheris" or (engine == "auto" and atheris_available()):
        return run_atheris_parent(name, cases, seed)
    target = make_target(name)
    assert isinstance(target, ByteTarget)
    return run_mutate(target, cases, seed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", type=int, default=None, help=f"per target (default {FULL_CASES:,})")
    ap.add_argument("--targets", default=",".join(ALL_TARGETS), help="comma-separated subset")
    ap.add_argument("--engine", choices=("auto", "atheris", "mutate", "hypothesis"), default="auto")
    ap.add_argument("--quick", action="store_true", help=f"{QUICK_CASES} cases per target, in-process (CI)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--atheris-worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--stats", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--corpus", type=Path, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.atheris_worker:
        assert args.stats is not None and args.corpus is not None
        atheris_worker(args.atheris_worker, args.cases or FULL_CASES, args.seed, args.stats, args.corpus)
        return 0
    cases = args.cases or (QUICK_CASES if args.quick else FULL_CASES)
    engine = "mutate" if args.quick and args.engine == "auto" else args.engine
    names = [n.strip() for n in args.targets.split(",") if n.strip()]
    unknown = [n for n in names if n not in ALL_TARGETS]
    if unknown:
        ap.error(f"unknown target(s) {unknown}; choose from {', '.join(ALL_TARGETS)}")
    results = []
    for name in names:
        result = run_target(name, cases, args.seed, engine)
        results.append(result)
        if not args.json:
            print(f"{name:8s} {result.engine:10s} cases {result.cases:8d}  crashes {result.crashes:6d}  "
                  f"unique exceptions {len(result.unique):3d}  {result.seconds:8.1f} s", flush=True)
            for sig, examples in result.unique.items():
                print(f"    {sig}: {examples[0]}")
    if args.json:
        print(json.dumps({"cases_per_target": cases, "seed": args.seed,
                          "targets": [r.as_json() for r in results]}, indent=2))
    return 1 if any(r.crashes for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
