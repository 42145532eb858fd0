"""MAVLink 2 message signing on the autopilot link (https://mavlink.io/en/guide/message_signing.html).

A signed frame is the unsigned one with incompat flag 0x01 set (and its CRC recomputed, the CRC covers
the flags), then a 13-byte signature block: link id (1 byte), timestamp (6 bytes, little-endian, units
of 10 us since 2015-01-01T00:00:00Z) and the first 6 bytes of SHA-256(secret key + frame + link id +
timestamp). A receiver keeps the last timestamp per stream (link id, system id, component id) and
refuses one that does not increase (a replay); a new stream must be at most one minute behind the
receiver's own timestamp.

Everything the app sends is signed here, after encoding: pymavlink's and MAVSDK's bytes alike
(``MavlinkSigner.sign_frames``), so MAVSDK, which has no signing of its own, is signed too. What comes in
is judged by ``MavlinkSigner.verify``: signature first, then the stream's timestamp, in that order (as
the MAVLink C library PX4 uses does: a forged frame must not move a stream's timestamp forward).

The key file is the 32-byte secret, mode 0600 (or 0400), owned by the user running the app.
"""

from __future__ import annotations

import enum
import hashlib
import os
import secrets
import stat
import struct
import threading
from pathlib import Path

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

from squeeze_onboard.errors import ConfigError

SECRET_KEY_BYTES = 32
SIGNATURE_BLOCK_BYTES = 13  # link id 1, timestamp 6, signature 6
SIGNATURE_BYTES = 6
MAVLINK_V2_MAGIC = 0xFD
MAVLINK_V1_MAGIC = 0xFE
V2_HEADER_BYTES = 10
V1_HEADER_BYTES = 6
CRC_BYTES = 2
IFLAG_SIGNED = 0x01
SIGNING_EPOCH_UNIX_S = 1420070400  # 2015-01-01T00:00:00Z
TIMESTAMP_UNITS_PER_S = 100_000  # 10 us
NEW_STREAM_MAX_LAG = 60 * TIMESTAMP_UNITS_PER_S  # a new stream may start up to one minute behind us
SETUP_SIGNING_MSG_ID = 256
# A key file may be readable and writable by its owner only.
KEY_FILE_FORBIDDEN_BITS = stat.S_IRWXG | stat.S_IRWXO | stat.S_IXUSR


class SigningKeyError(ConfigError):
    """The key file is missing, the wrong size, too open or not ours: the message names file and mode."""


class Verdict(enum.Enum):
    ACCEPTED = "accepted"
    UNSIGNED = "unsigned"  # no signature (or a MAVLink 1 frame, which cannot carry one)
    BAD_SIGNATURE = "bad_signature"  # signed with another key, or altered on the way
    REPLAYED = "replayed"  # right key, timestamp not after the stream's last one


def timestamp_now(unix_s: float) -> int:
    """MAVLink signing time [10 us since 2015-01-01] of a Unix time [s]."""
    return max(0, int((unix_s - SIGNING_EPOCH_UNIX_S) * TIMESTAMP_UNITS_PER_S))


def load_key(path: Path) -> bytes:
    """The 32-byte secret in ``path``; SigningKeyError unless it is a regular file of ours, mode 0600."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise SigningKeyError(f"link.signing.key_file {str(path)!r}: {exc.strerror}") from exc
    mode = stat.S_IMODE(st.st_mode)
    if not stat.S_ISREG(st.st_mode):
        raise SigningKeyError(f"link.signing.key_file {str(path)!r}: not a regular file")
    if st.st_uid != os.geteuid():
        raise SigningKeyError(
            f"link.signing.key_file {str(path)!r}: owned by uid {st.st_uid}, not by this user "
            f"(uid {os.geteuid()}); chown it to the service user"
        )
    if mode & KEY_FILE_FORBIDDEN_BITS:
        raise SigningKeyError(
            f"link.signing.key_file {str(path)!r}: mode {mode:04o}, expected 0600 (chmod 600 {path})"
        )
    key = path.read_bytes()
    if len(key) != SECRET_KEY_BYTES:
        raise SigningKeyError(
            f"link.signing.key_file {str(path)!r}: {len(key)} bytes, expected {SECRET_KEY_BYTES} "
            "(squeeze-onboard keygen PATH writes one)"
        )
    if key == bytes(SECRET_KEY_BYTES):
        raise SigningKeyError(f"link.signing.key_file {str(path)!r}: all zeros (PX4 reads that as 'no key')")
    return key


def write_key(path: Path, overwrite: bool = False) -> None:
    """Write a fresh random 32-byte secret to ``path``, created with mode 0600 (never world-readable)."""
    flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
    fd = os.open(path, flags, 0o600)
    try:
        os.fchmod(fd, 0o600)  # an existing file keeps its mode on O_TRUNC
        os.write(fd, secrets.token_bytes(SECRET_KEY_BYTES))
        os.fsync(fd)
    finally:
        os.close(fd)


def frame_length(buf: bytes | bytearray, start: int = 0) -> int:
    """Length of the MAVLink frame starting at ``buf[start]`` (0 if it is not a frame start or is cut)."""
    if len(buf) - start < 2:
        return 0
    magic = buf[start]
    if magic == MAVLINK_V2_MAGIC:
        if len(buf) - start < 3:
            return 0
        signed = buf[start + 2] & IFLAG_SIGNED
        n = V2_HEADER_BYTES + buf[start + 1] + CRC_BYTES + (SIGNATURE_BLOCK_BYTES if signed else 0)
    elif magic == MAVLINK_V1_MAGIC:
        n = V1_HEADER_BYTES + buf[start + 1] + CRC_BYTES
    else:
        return 0
    return n if len(buf) - start >= n else 0


def frame_sender(frame: bytes | bytearray) -> tuple[int, int]:
    """(system id, component id) from a MAVLink 1 or 2 frame's header."""
    if frame[0] == MAVLINK_V2_MAGIC:
        return frame[5], frame[6]
    return frame[3], frame[4]


def is_signed(frame: bytes | bytearray) -> bool:
    return (
        frame[0] == MAVLINK_V2_MAGIC
        and bool(frame[2] & IFLAG_SIGNED)
        and len(frame) == V2_HEADER_BYTES + frame[1] + CRC_BYTES + SIGNATURE_BLOCK_BYTES
    )


def frame_msg_id(frame: bytes | bytearray) -> int:
    if frame[0] == MAVLINK_V2_MAGIC:
        return int(frame[7] | frame[8] << 8 | frame[9] << 16)
    return int(frame[5])


def signature_of(key: bytes, signed_part: bytes | bytearray) -> bytes:
    """The 6-byte signature of everything before it (header .. CRC, link id, timestamp)."""
    return hashlib.sha256(key + bytes(signed_part)).digest()[:SIGNATURE_BYTES]


class MavlinkSigner:
    """Signs outgoing frames and verifies incoming ones with one key; thread-safe (MAVSDK writes from its
    own thread). ``wall_clock`` [s since the Unix epoch] seeds the timestamp, which then only grows."""

    def __init__(
        self, key: bytes, link_id: int, wall_clock_s: float, accept_unsigned: frozenset[int]
    ) -> None:
        if len(key) != SECRET_KEY_BYTES:
            raise ValueError(f"signing key: {len(key)} bytes, expected {SECRET_KEY_BYTES}")
        self.key = key
        self.link_id = link_id
        self.accept_unsigned = accept_unsigned
        self._timestamp = timestamp_now(wall_clock_s)
        self._streams: dict[tuple[int, int, int], int] = {}
        self._lock = threading.Lock()
        self.unsignable = 0  # outgoing frames that could not be signed (MAVLink 1, unknown id, bad CRC)

    @property
    def timestamp(self) -> int:
        return self._timestamp

    def _next_timestamp(self) -> int:
        with self._lock:
            self._timestamp += 1
            return self._timestamp

    def sign_frame(self, frame: bytes) -> bytes | None:
        """The signed form of one whole unsigned MAVLink 2 frame; a signed one is returned as it is (a
        ground station's, forwarded); None if it cannot be signed (MAVLink 1, unknown message, bad CRC)."""
        if frame[0] != MAVLINK_V2_MAGIC:
            return None
        if frame[2] & IFLAG_SIGNED:
            return frame
        entry = mavlink.mavlink_map.get(frame_msg_id(frame))
        if entry is None:
            return None
        crc_extra = bytes((entry.crc_extra,))
        body = bytearray(frame[: -CRC_BYTES])
        if x25crc(bytes(body[1:]) + crc_extra).crc != struct.unpack_from("<H", frame, len(body))[0]:
            return None
        body[2] |= IFLAG_SIGNED
        out = body + struct.pack("<H", x25crc(bytes(body[1:]) + crc_extra).crc)
        out += struct.pack("<BQ", self.link_id, self._next_timestamp())[:7]
        return bytes(out + signature_of(self.key, out))

    def sign_frames(self, data: bytes) -> bytes:
        """Sign every whole frame in ``data`` (one MAVSDK or encoder write); drop what cannot be signed."""
        out = bytearray()
        i = 0
        while i < len(data):
            n = frame_length(data, i)
            if n == 0:
                self.unsignable += 1
                break  # not frames: nothing after a broken start can be trusted to be one
            signed = self.sign_frame(data[i : i + n])
            if signed is None:
                self.unsignable += 1
            else:
                out += signed
            i += n
        return bytes(out)

    def verify(self, frame: bytes | bytearray) -> Verdict:
        """Judge one whole incoming frame: signature, then its stream's timestamp (replay)."""
        if not is_signed(frame):
            return Verdict.ACCEPTED if frame_msg_id(frame) in self.accept_unsigned else Verdict.UNSIGNED
        if signature_of(self.key, frame[:-SIGNATURE_BYTES]) != bytes(frame[-SIGNATURE_BYTES:]):
            return Verdict.BAD_SIGNATURE
        block = len(frame) - SIGNATURE_BLOCK_BYTES
        link_id = frame[block]
        timestamp = int.from_bytes(frame[block + 1 : block + 7], "little")
        sys_id, comp_id = frame_sender(frame)
        stream = (link_id, sys_id, comp_id)
        with self._lock:
            last = self._streams.get(stream)
            if last is not None and timestamp <= last:
                return Verdict.REPLAYED
            if last is None and timestamp + NEW_STREAM_MAX_LAG < self._timestamp:
                return Verdict.REPLAYED
            self._streams[stream] = timestamp
            self._timestamp = max(self._timestamp, timestamp)
        return Verdict.ACCEPTED


def message_ids(names: tuple[str, ...], key: str) -> frozenset[int]:
    """Message ids of ``names`` (MAVLink names such as RADIO_STATUS, or numbers); ConfigError if unknown."""
    by_name = {cls.msgname: msg_id for msg_id, cls in mavlink.mavlink_map.items()}
    out: set[int] = set()
    for name in names:
        if name.isdigit():
            out.add(int(name))
        elif name.upper() in by_name:
            out.add(by_name[name.upper()])
        else:
            raise ConfigError(f"{key}: {name!r} is not a MAVLink message name or id")
    return frozenset(out)
