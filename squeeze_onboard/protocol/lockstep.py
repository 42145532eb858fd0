"""The lockstep clock channel between squeeze-sim and the app (docs/LOCKSTEP.md): wire format only.

In lockstep the simulator owns time. Over one UDP socket pair on loopback, beside the real protocols
(MAVLink, NatNet, the arm-IMU serial bytes), the app attaches with HELLO; after each autopilot period
the simulator sends TICK, which says what sim time it is, when the next tick will be, and how much it
has sent the app on each channel since the start (cumulative, so a lost TICK costs nothing); the app
delivers exactly that much to its loop, runs until it is idle at that time, and answers ACK. Only then
does the simulator run the next period. BYE detaches (the app is exiting).

A channel the simulator cannot count (MAVLink from real PX4 SITL goes to the app directly) is sent as
``UNCOUNTED``: the app delivers it as it arrives, which keeps lockstep's pace but not bit-reproducibility.

Little-endian, fixed size, a magic and a version first. Pure: no sockets here.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

MAGIC = b"SQLK"
VERSION = 1
UNCOUNTED = 0xFFFFFFFFFFFFFFFF  # a channel the simulator does not count


class Kind(IntEnum):
    HELLO = 1  # app -> sim: attach (payload: the app's pid)
    TICK = 2  # sim -> app
    ACK = 3  # app -> sim: done with the tick numbered in it
    BYE = 4  # app -> sim: detach


# magic, version, kind
_HEADER = struct.Struct("<4sBB")
# tick, time_ns, next_time_ns, natnet datagrams, arm-IMU bytes, MAVLink datagrams
_TICK = struct.Struct("<QQQQQQ")
# pid (HELLO) or tick (ACK, BYE: 0)
_WORD = struct.Struct("<Q")


class LockstepProtocolError(ValueError):
    """A datagram that is not a lockstep message of this version; names what was wrong."""


@dataclass(frozen=True, slots=True)
class Channels:
    """What the simulator sent the app since the start on each channel (cumulative; UNCOUNTED if not)."""

    natnet_datagrams: int = 0
    arm_imu_bytes: int = 0
    mavlink_datagrams: int = 0

    def as_tuple(self) -> tuple[int, int, int]:
        return (self.natnet_datagrams, self.arm_imu_bytes, self.mavlink_datagrams)


@dataclass(frozen=True, slots=True)
class Tick:
    number: int
    time_ns: int  # sim time at the end of this period [ns]
    next_time_ns: int  # sim time at the end of the next period [ns]: what the app stamps data with next
    sent: Channels


@dataclass(frozen=True, slots=True)
class Control:
    """HELLO (value: pid), ACK (value: tick number) or BYE (value: 0)."""

    kind: Kind
    value: int


def encode_tick(tick: Tick) -> bytes:
    return _HEADER.pack(MAGIC, VERSION, Kind.TICK) + _TICK.pack(
        tick.number, tick.time_ns, tick.next_time_ns, *tick.sent.as_tuple()
    )


def encode_control(kind: Kind, value: int = 0) -> bytes:
    if kind is Kind.TICK:
        raise ValueError("a TICK is encoded with encode_tick")
    return _HEADER.pack(MAGIC, VERSION, kind) + _WORD.pack(value)


def decode(data: bytes) -> Tick | Control:
    """One datagram -> Tick or Control; LockstepProtocolError naming the fault otherwise."""
    if len(data) < _HEADER.size:
        raise LockstepProtocolError(f"lockstep datagram of {len(data)} bytes is shorter than its header")
    magic, version, kind_value = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise LockstepProtocolError(f"not a lockstep datagram (magic {magic!r}, expected {MAGIC!r})")
    if version != VERSION:
        raise LockstepProtocolError(f"lockstep version {version}, this side speaks {VERSION}")
    try:
        kind = Kind(kind_value)
    except ValueError:
        raise LockstepProtocolError(f"unknown lockstep message kind {kind_value}") from None
    body = data[_HEADER.size:]
    expected = _TICK.size if kind is Kind.TICK else _WORD.size
    if len(body) != expected:
        raise LockstepProtocolError(f"lockstep {kind.name} of {len(body)} payload bytes, expected {expected}")
    if kind is Kind.TICK:
        number, t_ns, next_ns, natnet, arm, mav = _TICK.unpack(body)
        if next_ns < t_ns:
            raise LockstepProtocolError(f"lockstep TICK {number}: next time {next_ns} ns before {t_ns} ns")
        return Tick(number, t_ns, next_ns, Channels(natnet, arm, mav))
    (value,) = _WORD.unpack(body)
    return Control(kind, value)
