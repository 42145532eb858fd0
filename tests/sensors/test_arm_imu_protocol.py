"""The arm-IMU wire codec: round trip, resync after garbage, CRC, truncation, counters."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from squeeze_onboard.drivers.params import ArmImuParams
from squeeze_onboard.errors import ConfigError
from squeeze_onboard.protocol.arm_imu import (
    FRAME_LEN,
    SYNC,
    ArmImuDecoder,
    ArmImuFrame,
    WrapUnwrapper,
    crc16_ccitt_false,
    encode_frame,
    line_load_fraction,
)
from squeeze_onboard.settings.loader import build_dataclass

finite32 = st.floats(width=32, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite32, finite32, finite32)
frames = st.builds(
    ArmImuFrame,
    board_time_us=st.integers(0, 2**32 - 1),
    arm_index=st.integers(0, 1),
    sequence=st.integers(0, 2**16 - 1),
    gyro_arm_rad_s=vec3,
    accel_arm_m_s2=vec3,
    status=st.integers(0, 255),
)


def encode(f: ArmImuFrame) -> bytes:
    return encode_frame(arm_index=f.arm_index, sequence=f.sequence, board_time_us=f.board_time_us,
                        gyro_arm_rad_s=f.gyro_arm_rad_s, accel_arm_m_s2=f.accel_arm_m_s2, status=f.status)


def test_crc_is_ccitt_false_check_value() -> None:
    # the catalogue's check value of CRC-16/CCITT-FALSE
    assert crc16_ccitt_false(b"123456789") == 0x29B1


def test_frame_layout_matches_the_documented_example() -> None:
    data = encode_frame(arm_index=1, sequence=0x1234, board_time_us=0x89ABCDEF,
                        gyro_arm_rad_s=(1.0, -0.5, 0.25), accel_arm_m_s2=(0.0, 0.0, -9.81), status=0x02)
    assert len(data) == FRAME_LEN == 38
    # the example printed in docs/arm_imu_protocol.md, byte for byte
    assert data == bytes.fromhex("a55a0120 01023412 efcdab89 0000803f000000bf0000803e"
                                 "00000000 00000000 c3f51cc1 416e".replace(" ", ""))
    assert data[:4] == bytes((0xA5, 0x5A, 0x01, 0x20))
    assert data[4:8] == bytes((0x01, 0x02, 0x34, 0x12))
    assert struct.unpack_from("<I", data, 8)[0] == 0x89ABCDEF
    assert struct.unpack_from("<H", data, 36)[0] == crc16_ccitt_false(data[2:36])


@given(st.lists(frames, min_size=1, max_size=8), st.data())
@settings(max_examples=150, deadline=None)
def test_round_trip_any_chunking(sent: list[ArmImuFrame], data: st.DataObject) -> None:
    stream = b"".join(encode(f) for f in sent)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=10)))
    decoder = ArmImuDecoder()
    got: list[ArmImuFrame] = []
    prev = 0
    for cut in [*cuts, len(stream)]:
        got += decoder.feed(stream[prev:cut])
        prev = cut
    assert got == sent  # float32 inputs survive exactly
    assert decoder.counters.frames_ok == len(sent)
    assert decoder.counters.bytes_discarded == 0
    assert decoder.buffered_bytes == 0


@given(st.binary(min_size=1, max_size=300), st.lists(frames, min_size=1, max_size=4))
@settings(max_examples=200, deadline=None)
def test_resync_after_random_garbage(garbage: bytes, sent: list[ArmImuFrame]) -> None:
    assume(not ArmImuDecoder().feed(garbage))  # garbage that is itself a valid frame is not garbage
    decoder = ArmImuDecoder()
    got = decoder.feed(garbage + b"".join(encode(f) for f in sent))
    assert got == sent
    c = decoder.counters
    assert c.bytes_discarded == len(garbage)
    assert c.resyncs >= 1


def test_garbage_between_frames_costs_nothing_but_itself() -> None:
    rng = np.random.default_rng(7)
    sent = [encode_frame(arm_index=i % 2, sequence=i, board_time_us=1000 * i, gyro_arm_rad_s=(0, 0, i),
                         accel_arm_m_s2=(0, 0, -9.81)) for i in range(50)]
    stream = bytearray()
    for frame in sent:
        stream += frame
        stream += rng.integers(0, 256, int(rng.integers(0, 20))).astype(np.uint8).tobytes()
        stream += SYNC  # false sync words are the hardest garbage
    decoder = ArmImuDecoder()
    got = decoder.feed(bytes(stream))
    assert [f.sequence for f in got] == list(range(50))


def test_crc_error_is_counted_and_the_next_frame_survives() -> None:
    good = encode_frame(arm_index=0, sequence=1, board_time_us=5, gyro_arm_rad_s=(1, 2, 3),
                        accel_arm_m_s2=(4, 5, 6))
    bad = bytearray(good)
    bad[20] ^= 0x40  # one bit of the gyro
    decoder = ArmImuDecoder()
    got = decoder.feed(bytes(bad) + good)
    assert len(got) == 1 and got[0].sequence == 1
    assert decoder.counters.crc_errors == 1
    assert decoder.counters.frames_ok == 1


def test_truncated_frame_then_full_frame() -> None:
    full = encode_frame(arm_index=1, sequence=9, board_time_us=7, gyro_arm_rad_s=(0, 0, 0),
                        accel_arm_m_s2=(0, 0, -9.81))
    decoder = ArmImuDecoder()
    assert decoder.feed(full[:20]) == []  # waits: could still complete
    got = decoder.feed(full)
    assert [f.sequence for f in got] == [9]
    assert decoder.counters.crc_errors == 1  # the truncated head plus the next bytes fail the CRC
    assert decoder.counters.bytes_discarded == 20


def test_unknown_version_and_bad_length_are_counted() -> None:
    good = encode_frame(arm_index=0, sequence=3, board_time_us=0, gyro_arm_rad_s=(0, 0, 0),
                        accel_arm_m_s2=(0, 0, 0))
    v2 = bytearray(good)
    v2[2] = 2
    bad_len = bytearray(good)
    bad_len[3] = 31
    decoder = ArmImuDecoder()
    got = decoder.feed(bytes(v2) + bytes(bad_len) + good)
    assert [f.sequence for f in got] == [3]
    assert decoder.counters.unknown_version == 1
    assert decoder.counters.length_errors == 1


def test_impossible_fields_with_valid_crc_are_rejected() -> None:
    good = bytearray(encode_frame(arm_index=0, sequence=4, board_time_us=0, gyro_arm_rad_s=(0, 0, 0),
                                  accel_arm_m_s2=(0, 0, 0)))
    bad_arm = bytearray(good)
    bad_arm[4] = 5
    bad_arm[36:38] = struct.pack("<H", crc16_ccitt_false(bad_arm[2:36]))
    nan = bytearray(good)
    nan[12:16] = struct.pack("<f", float("nan"))
    nan[36:38] = struct.pack("<H", crc16_ccitt_false(nan[2:36]))
    decoder = ArmImuDecoder()
    assert decoder.feed(bytes(bad_arm) + bytes(nan)) == []
    assert decoder.counters.field_errors == 2
    assert decoder.counters.crc_errors == 0


@given(st.lists(st.binary(max_size=200), max_size=20))
@settings(max_examples=200, deadline=None)
def test_feed_never_raises_and_stays_bounded(chunks: list[bytes]) -> None:
    decoder = ArmImuDecoder()
    for chunk in chunks:
        decoder.feed(chunk)
        assert decoder.buffered_bytes <= 4 * FRAME_LEN


def test_encode_rejects_bad_fields() -> None:
    with pytest.raises(ValueError, match="arm_index"):
        encode_frame(arm_index=2, sequence=0, board_time_us=0, gyro_arm_rad_s=(0, 0, 0),
                     accel_arm_m_s2=(0, 0, 0))
    with pytest.raises(ValueError, match="status"):
        encode_frame(arm_index=0, sequence=0, board_time_us=0, gyro_arm_rad_s=(0, 0, 0),
                     accel_arm_m_s2=(0, 0, 0), status=256)


def test_counters_wrap_in_the_wire_format() -> None:
    data = encode_frame(arm_index=0, sequence=65537, board_time_us=2**32 + 5, gyro_arm_rad_s=(0, 0, 0),
                        accel_arm_m_s2=(0, 0, 0))
    (frame,) = ArmImuDecoder().feed(data)
    assert (frame.sequence, frame.board_time_us) == (1, 5)


def test_unwrapper_counts_wraps_only_for_large_backward_steps() -> None:
    u = WrapUnwrapper(2**16)
    assert [u.update(v) for v in (65530, 65535, 3, 10)] == [65530, 65535, 65539, 65546]
    u2 = WrapUnwrapper(2**16)
    assert [u2.update(v) for v in (100, 90)] == [100, 90]  # a small step back is shown, not hidden


def test_byte_budget_and_baud_check() -> None:
    # 2 IMUs x 200 Hz x 38 bytes x 10 bits = 152 kbit/s
    assert line_load_fraction(200.0, 2, 460800) == pytest.approx(152000 / 460800)
    assert line_load_fraction(200.0, 2, 115200) > 1.0
    ArmImuParams(baud=230400)  # 66 %: fits below the 80 % limit
    with pytest.raises(ConfigError, match="baud 115200 is too slow"):
        build_dataclass(ArmImuParams, {"baud": 115200}, "arm_imu")
