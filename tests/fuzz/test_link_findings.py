"""Findings in files this branch may not edit (runtime/link.py, runtime/app.py), kept as strict xfails."""

from __future__ import annotations

import logging

import pytest
from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.runtime.config import AppConfig
from squeeze_onboard.runtime.link import MavlinkLink


class _Transport:
    description = "test://"
    frames_align_with_reads = True

    def read(self, timeout_s: float) -> bytes:
        return b""

    def write(self, data: bytes) -> None:
        pass

    def close(self) -> None:
        pass


def test_a_statustext_cannot_forge_a_log_line(caplog: pytest.LogCaptureFixture) -> None:
    link = MavlinkLink(AppConfig().link, bridge=None, transport=_Transport(),  # type: ignore[arg-type]
                       use_mavsdk=False)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = mav.statustext_encode(6, b"ok\nERROR squeeze_onboard.runtime.app: forged").pack(mav)
    with caplog.at_level(logging.INFO, logger="squeeze_onboard.runtime.link"):
        link._on_bytes(bytes(frame), ("127.0.0.1", 14580))
    messages = [r.getMessage() for r in caplog.records if r.name == "squeeze_onboard.runtime.link"]
    assert messages, "the STATUSTEXT was not logged at all"
    assert not any("\n" in m for m in messages)
