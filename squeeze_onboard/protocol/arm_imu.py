"""The arm-IMU serial protocol (docs/arm_imu_protocol.md): a pure codec, no I/O.

One frame carries one sample of one arm IMU. Both IMUs share one serial line through the hub board,
so the arm index is in every frame. Layout (little-endian, 38 bytes)::

    offset size field
    0      2    sync           0xA5 0x5A
    2      1    version        1
    3      1    payload_len    32 for version 1
    4      1    arm_index      0 = arm 2 (beta1), 1 = arm 4 (beta2)
    5      1    status         bit flags (STATUS_*)
    6      2    sequence       uint16, per IMU, wraps
    8      4    board_time_us  uint32, the hub's microsecond clock at sampling, wraps (71.6 min)
    12     12   gyro xyz       float32 [rad/s], arm frame
    24     12   accel xyz      float32 [m/s^2] specific force, arm frame
    36     2    crc            CRC-16/CCITT-FALSE over bytes 2..35 (version .. end of payload)

``ArmImuDecoder.feed`` is incremental: it accepts any chunking, resynchronises after garbage, and never
raises on bad input; it counts what it rejected instead.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass

SYNC = b"\xa5\x5a"
PROTOCOL_VERSION = 1
_HEADER = struct.Struct("<2sBB")  # sync, version, payload length
_PAYLOAD_V1 = struct.Struct("<BBHI3f3f")
_CRC = struct.Struct("<H")
PAYLOAD_LEN_V1 = _PAYLOAD_V1.size  # 32
HEADER_LEN = _HEADER.size  # 4
CRC_LEN = _CRC.size  # 2
FRAME_LEN = HEADER_LEN + PAYLOAD_LEN_V1 + CRC_LEN  # 38
ARM_COUNT = 2
UINT16_MOD = 1 << 16
UINT32_MOD = 1 << 32
_CRC_INIT = 0xFFFF  # CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, xorout 0
SERIAL_BITS_PER_BYTE = 10  # 8N1: start bit + 8 data bits + stop bit

# status flags (bit positions are part of the wire format)
STATUS_GYRO_SATURATED = 0x01
STATUS_ACCEL_SATURATED = 0x02
STATUS_SENSOR_FAULT = 0x04  # the IMU failed its self-test or stopped answering the hub; values are junk
STATUS_HUB_OVERRUN = 0x08  # the hub dropped at least one sample of this IMU before this one
STATUS_KNOWN_MASK = 0x0F


def crc16_ccitt_false(data: bytes | bytearray | memoryview) -> int:
    """CRC-16/CCITT-FALSE (check value 0x29B1 for b"123456789")."""
    return binascii.crc_hqx(data, _CRC_INIT)


@dataclass(frozen=True, slots=True)
class ArmImuFrame:
    """One decoded wire frame (board time first: the receive time is added by the driver)."""

    board_time_us: int  # the hub's clock at sampling, uint32, wraps
    arm_index: int  # 0 = arm 2 (beta1), 1 = arm 4 (beta2)
    sequence: int  # uint16 per IMU, wraps
    gyro_arm_rad_s: tuple[float, float, float]
    accel_arm_m_s2: tuple[float, float, float]
    status: int  # STATUS_* bit flags


def encode_frame(
    *,
    arm_index: int,
    sequence: int,
    board_time_us: int,
    gyro_arm_rad_s: tuple[float, float, float] | list[float],
    accel_arm_m_s2: tuple[float, float, float] | list[float],
    status: int = 0,
) -> bytes:
    """Encode one version-1 frame. ``sequence`` and ``board_time_us`` wrap (mod 2^16, 2^32).

    Raises ``ValueError`` for an arm index other than 0/1, a status outside one byte or non-3-vectors.
    """
    if arm_index not in range(ARM_COUNT):
        raise ValueError(f"arm_index must be 0 (arm 2) or 1 (arm 4), got {arm_index!r}")
    if not 0 <= status <= 0xFF:
        raise ValueError(f"status must fit one byte, got {status!r}")
    if len(gyro_arm_rad_s) != 3 or len(accel_arm_m_s2) != 3:
        raise ValueError("gyro_arm_rad_s and accel_arm_m_s2 must have 3 components each")
    payload = _PAYLOAD_V1.pack(
        arm_index,
        status,
        sequence % UINT16_MOD,
        board_time_us % UINT32_MOD,
        *(float(v) for v in gyro_arm_rad_s),
        *(float(v) for v in accel_arm_m_s2),
    )
    body = bytes((PROTOCOL_VERSION, PAYLOAD_LEN_V1)) + payload
    return SYNC + body + _CRC.pack(crc16_ccitt_false(body))


def line_load_fraction(rate_hz: float, imu_count: int, baud: int) -> float:
    """Fraction of an 8N1 serial line's capacity the IMU stream needs (must stay below 1)."""
    bytes_per_s = rate_hz * imu_count * FRAME_LEN
    return bytes_per_s * SERIAL_BITS_PER_BYTE / baud


@dataclass(slots=True)
class DecoderCounters:
    """What the decoder accepted and rejected since it was created (monotonic counts)."""

    frames_ok: int = 0
    crc_errors: int = 0
    resyncs: int = 0  # times the decoder had to hunt for the next sync word
    bytes_discarded: int = 0
    length_errors: int = 0  # a known version with a payload length it does not have
    unknown_version: int = 0
    field_errors: int = 0  # CRC good but a field is impossible (arm index, non-finite value)


class ArmImuDecoder:
    """Incremental frame decoder: ``feed(bytes) -> list[ArmImuFrame]``; never raises on bad bytes.

    A rejected candidate frame costs only its first byte, so a real frame hidden behind a false sync
    word inside garbage is still found.
    """

    def __init__(self, max_buffer_bytes: int = 4 * FRAME_LEN) -> None:
        self._buf = bytearray()
        self._max_buffer = max(max_buffer_bytes, FRAME_LEN)
        self.counters = DecoderCounters()
        self._hunting = False  # inside a run of discarded bytes: counts one resync per run

    @property
    def buffered_bytes(self) -> int:
        return len(self._buf)

    def reset(self) -> None:
        """Forget a partial frame (after a reconnect); the counters keep counting."""
        self._buf.clear()
        self._hunting = False

    def _discard(self, n: int) -> None:
        if n <= 0:
            return
        del self._buf[:n]
        self.counters.bytes_discarded += n
        if not self._hunting:
            self.counters.resyncs += 1
            self._hunting = True

    def feed(self, data: bytes | bytearray | memoryview) -> list[ArmImuFrame]:
        """Append ``data`` and return every complete, valid frame now available, in order."""
        self._buf += data
        out: list[ArmImuFrame] = []
        buf = self._buf
        while True:
            start = buf.find(SYNC)
            if start < 0:
                # keep a trailing first sync byte: the second may arrive in the next chunk
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                self._discard(len(buf) - keep)
                break
            self._discard(start)
            if len(buf) < HEADER_LEN:
                break
            version, length = buf[2], buf[3]
            if version != PROTOCOL_VERSION:
                self.counters.unknown_version += 1
                self._discard(1)
                continue
            if length != PAYLOAD_LEN_V1:
                self.counters.length_errors += 1
                self._discard(1)
                continue
            if len(buf) < FRAME_LEN:
                break
            body = memoryview(buf)[2 : HEADER_LEN + PAYLOAD_LEN_V1]
            (crc_rx,) = _CRC.unpack_from(buf, HEADER_LEN + PAYLOAD_LEN_V1)
            crc_ok = crc16_ccitt_false(body) == crc_rx
            body.release()
            if not crc_ok:
                self.counters.crc_errors += 1
                self._discard(1)
                continue
            frame = _decode_payload(buf)
            if frame is None:
                self.counters.field_errors += 1
                self._discard(1)
                continue
            del buf[:FRAME_LEN]
            self._hunting = False
            self.counters.frames_ok += 1
            out.append(frame)
        if len(buf) > self._max_buffer:  # cannot happen with a valid header; bounded all the same
            self._discard(len(buf) - self._max_buffer)
        return out


def _decode_payload(buf: bytearray) -> ArmImuFrame | None:
    arm, status, seq, t_us, gx, gy, gz, ax, ay, az = _PAYLOAD_V1.unpack_from(buf, HEADER_LEN)
    if arm >= ARM_COUNT:
        return None
    values = (gx, gy, gz, ax, ay, az)
    if not all(math.isfinite(v) for v in values):
        return None
    return ArmImuFrame(
        board_time_us=t_us,
        arm_index=arm,
        sequence=seq,
        gyro_arm_rad_s=(gx, gy, gz),
        accel_arm_m_s2=(ax, ay, az),
        status=status,
    )


class WrapUnwrapper:
    """Unwraps a wrapping unsigned counter (sequence, board clock) into a monotonically growing int.

    A step backwards of more than half the range counts as a wrap; a smaller backwards step (a reset
    or reorder) is returned as is so the caller can see it.
    """

    def __init__(self, modulus: int) -> None:
        self._mod = modulus
        self._last: int | None = None
        self._offset = 0

    def reset(self) -> None:
        self._last = None
        self._offset = 0

    def update(self, raw: int) -> int:
        if self._last is not None and raw < self._last and self._last - raw > self._mod // 2:
            self._offset += self._mod
        self._last = raw
        return raw + self._offset
