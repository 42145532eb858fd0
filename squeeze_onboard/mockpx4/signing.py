"""MAVLink 2 signing as PX4's mavlink module does it (mavlink_sign_control.cpp, docs "MAVLink Message
Signing", and what PX4 SITL main 2026-05 did; written from those, not from the app's runtime/signing.py).

- No key: everything is accepted and nothing is signed.
- SETUP_SIGNING (256) sets the key and the timestamp: the first key unsigned on any link; once a key
  is active only a SETUP_SIGNING signed with it (a blank key then turns signing off); never while armed.
  PX4 stores the 32-byte key and the 8-byte timestamp (little-endian) in
  ``mavlink/mavlink-signing-key.bin``, mode 0600: ``key_file`` here, optional.
- With a key, every outgoing frame is signed (link id = the link's instance) and an incoming one is
  accepted only if its signature matches and its timestamp is newer than its stream's last one
  (stream = link id, system id, component id; a new stream at most one minute behind ours), as the
  MAVLink C library checks it: signature first, then the timestamp. HEARTBEAT, RADIO_STATUS,
  ADSB_VEHICLE and COLLISION are always accepted unsigned.
"""

from __future__ import annotations

import hashlib
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

KEY_LEN = 32
SIG_BLOCK_LEN = 13
HEADER_LEN = 10
MAGIC_V2 = 0xFD
FLAG_SIGNED = 0x01
ONE_MINUTE = 6000 * 1000  # the C library's new-stream window, in 10 us units
SETUP_SIGNING_ID = 256
# PX4's accept_unsigned allow-list: HEARTBEAT, RADIO_STATUS, ADSB_VEHICLE, COLLISION.
ALWAYS_UNSIGNED_IDS = frozenset({0, 109, 246, 247})


@dataclass
class SigningCounters:
    accepted: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replayed: int = 0
    setup_refused: int = 0
    setup_accepted: int = 0


@dataclass
class MockSigning:
    """One autopilot's signing state, shared by its links (PX4 keeps one key for all of them)."""

    key: bytes | None = None
    timestamp: int = 0
    key_file: Path | None = None
    armed: Callable[[], bool] = lambda: False
    counters: SigningCounters = field(default_factory=SigningCounters)
    _streams: dict[tuple[int, int, int], int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.key is None and self.key_file is not None and self.key_file.exists():
            blob = self.key_file.read_bytes()
            if len(blob) >= KEY_LEN + 8:
                self._set(blob[:KEY_LEN], struct.unpack_from("<Q", blob, KEY_LEN)[0])

    @property
    def active(self) -> bool:
        return self.key is not None

    def _set(self, key: bytes, timestamp: int) -> None:
        blank = key == bytes(KEY_LEN) and timestamp == 0
        self.key = None if blank else bytes(key)
        self.timestamp = timestamp
        self._streams.clear()

    # ------------------------------------------------------------------ in
    def _signature_ok(self, frame: bytes) -> bool:
        assert self.key is not None
        digest = hashlib.sha256(self.key + frame[:-6]).digest()
        return digest[:6] == frame[-6:]

    def judge(self, frame: bytes) -> bool:
        """Accept (True) or refuse one whole incoming frame; refusals are counted by kind."""
        if self.key is None:
            self.counters.accepted += 1
            return True
        signed = (
            frame[0] == MAGIC_V2
            and frame[2] & FLAG_SIGNED
            and len(frame) == HEADER_LEN + frame[1] + 2 + SIG_BLOCK_LEN
        )
        msg_id = frame[7] | frame[8] << 8 | frame[9] << 16 if frame[0] == MAGIC_V2 else frame[5]
        if not signed:
            if msg_id in ALWAYS_UNSIGNED_IDS:
                self.counters.accepted += 1
                return True
            self.counters.unsigned += 1
            return False
        if not self._signature_ok(frame):
            self.counters.bad_signature += 1
            return False
        link_id = frame[-SIG_BLOCK_LEN]
        stamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, frame[5], frame[6])
        last = self._streams.get(stream)
        if (last is not None and stamp <= last) or (last is None and stamp + ONE_MINUTE < self.timestamp):
            self.counters.replayed += 1
            return False
        self._streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        self.counters.accepted += 1
        return True

    def setup_signing(self, frame: bytes, secret_key: bytes, initial_timestamp: int) -> bool:
        """A SETUP_SIGNING that ``judge`` accepted: take the key, or refuse as PX4 does (counted)."""
        signed = bool(frame[0] == MAGIC_V2 and frame[2] & FLAG_SIGNED)
        if self.armed() or (self.key is not None and not signed):
            self.counters.setup_refused += 1
            return False
        if self.key is None and secret_key == bytes(KEY_LEN) and initial_timestamp == 0:
            self.counters.setup_refused += 1  # "blank key rejected": nothing to turn off
            return False
        self._set(secret_key, initial_timestamp)
        self.counters.setup_accepted += 1
        if self.key_file is not None:
            self.key_file.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            fd = os.open(self.key_file, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
            try:
                os.write(fd, bytes(secret_key) + struct.pack("<Q", initial_timestamp))
            finally:
                os.close(fd)
        return True

    # ------------------------------------------------------------------ out
    def next_timestamp(self) -> int:
        """The C library's mavlink_sign_packet: each signed frame takes the next tick."""
        self.timestamp += 1
        return self.timestamp
