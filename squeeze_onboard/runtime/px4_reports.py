"""What PX4 tells a companion computer about its health and its refusals: EVENT and STATUSTEXT.

PX4 (1.13 and later) reports arming checks and refusals through the MAVLink events protocol: an
EVENT message (id 410) carries a 32-bit event id (the component id in the top byte, a hash of the
event's name below it) and the log level; the text lives in PX4's events metadata
(``etc/extras/all_events.json.xz`` of a build), not on the wire. On real PX4 SITL (main, 2026) the
onboard link carries these EVENTs always, but STATUSTEXT only while a *ground station* heartbeat is
seen on that link (``MAV_TYPE_GCS``; a companion's ``MAV_TYPE_ONBOARD_CONTROLLER`` heartbeat is not
enough), so a companion that listens only for STATUSTEXT never learns why PX4 refused.

Seen there, indoors (GPS off) before vision: one health report, in order: "Arming check summary
event", then one event per failing check ("No heading reference", "No offboard signal", "Navigation
error: No valid global position estimate", ...), then "Health report summary event"; an arm request
in Hold is answered TEMPORARILY_REJECTED with the event "Arming denied: Resolve system health failures
first". ``KNOWN_EVENTS`` names the events an indoor arming can meet (ids and texts from that build's
metadata); any other id is reported by its number.

Pure: no sockets, no clock (times are passed in).
"""

from __future__ import annotations

import struct
from collections import deque
from dataclasses import dataclass

EVENT_MSG_ID = 410
MAVLINK_V2_MAGIC = 0xFD
MAVLINK_V2_HEADER_BYTES = 10
EVENT_HEADER_FORMAT = "<IIHBBB"  # id, event_time_boot_ms, sequence, dest. component, dest. system, levels
EVENT_PAYLOAD_BYTES = 53  # the header above plus 40 argument bytes (MAVLink 2 trims trailing zeros)
AUTOPILOT_EVENT_COMPONENT = 1  # events of PX4 itself (the top byte of the id)
LOG_LEVEL_MASK = 0x0F  # the external log level (0 emergency .. 7 debug) is the low nibble
LOG_LEVEL_WARNING = 4
PROTOCOL_LEVEL = 8  # summary events carry no level of their own
STATUSTEXT_CHUNK_BYTES = 50


def _event_id(sub_id: int) -> int:
    return AUTOPILOT_EVENT_COMPONENT << 24 | sub_id


ARMING_CHECK_SUMMARY = _event_id(11047904)
HEALTH_REPORT_SUMMARY = _event_id(1914663)

# PX4's event ids (name hashes, stable across versions) -> their text, from the metadata of PX4 main.
KNOWN_EVENTS: dict[int, str] = {
    ARMING_CHECK_SUMMARY: "Arming check summary event",
    HEALTH_REPORT_SUMMARY: "Health report summary event",
    _event_id(133277): "Arming denied: Resolve system health failures first",
    _event_id(2066387): "Arming denied: calibrating",
    _event_id(9091509): "Disarming denied: not landed",
    _event_id(13426421): "No heading reference",
    _event_id(16642797): "Heading estimate invalid",
    _event_id(9697819): "Horizontal position unstable",
    _event_id(8902208): "Horizontal velocity unstable",
    _event_id(9171208): "Vertical velocity unstable",
    _event_id(9634798): "Height estimate not stable",
    _event_id(10960133): "Position estimate has low accuracy",
    _event_id(6054338): "Waiting for estimator to initialize",
    _event_id(3613628): "High Accelerometer Bias",
    _event_id(9307221): "High Gyro Bias",
    _event_id(15713375): "Strong magnetic interference",
    _event_id(9608226): "Estimator not using GPS",
    _event_id(10450063): "No valid attitude estimate",
    _event_id(13835193): "Navigation error: No valid position estimate",
    _event_id(10011251): "Navigation error: No valid global position estimate",
    _event_id(12689900): "Navigation error: No valid altitude estimate",
    _event_id(11464574): "No offboard signal",
    _event_id(13679014): "Offboard requires local position",
    _event_id(12712246): "Offboard requires local velocity",
    _event_id(16265915): "Offboard requires attitude estimate",
    _event_id(1871713): "Mode not suitable for arming",
    _event_id(9643369): "Angular velocity not valid",
    _event_id(453929): "No manual control input",
    _event_id(79408): "Home position not set",
    _event_id(377561): "No valid mission available",
    _event_id(6801787): "No connection to the ground control station",
}


def printable(text: str) -> str:
    """The autopilot's text with control characters escaped (a newline would forge a journal line)."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


@dataclass(frozen=True, slots=True)
class AutopilotReport:
    """One message of the autopilot's: its level (MAV_SEVERITY order, 0 emergency .. 7 debug), text."""

    timestamp_s: float
    level: int
    text: str
    source: str  # "event" or "statustext"


@dataclass(frozen=True, slots=True)
class Px4Event:
    event_id: int
    level: int  # external log level; PROTOCOL_LEVEL for summary events

    @property
    def text(self) -> str:
        known = KNOWN_EVENTS.get(self.event_id)
        return known if known is not None else f"PX4 event {self.event_id:#010x}"


def decode_event(frame: bytes) -> Px4Event | None:
    """The EVENT in one raw MAVLink 2 frame (pymavlink hands unknown messages over as raw frames)."""
    if len(frame) < MAVLINK_V2_HEADER_BYTES or frame[0] != MAVLINK_V2_MAGIC:
        return None
    length = frame[1]
    payload = frame[MAVLINK_V2_HEADER_BYTES : MAVLINK_V2_HEADER_BYTES + length]
    payload = payload + bytes(max(0, EVENT_PAYLOAD_BYTES - len(payload)))
    event_id, _time_ms, _seq, _dest_comp, _dest_sys, levels = struct.unpack_from(EVENT_HEADER_FORMAT, payload)
    return Px4Event(int(event_id), int(levels) & LOG_LEVEL_MASK)


class ReportLog:
    """The autopilot's recent reports, the failing checks of its latest health report, and STATUSTEXT
    chunks joined (PX4 splits a text longer than 50 characters over messages with one id)."""

    def __init__(self, capacity: int = 200) -> None:
        self._reports: deque[AutopilotReport] = deque(maxlen=capacity)
        self._block: list[str] | None = None  # the health report being received
        self.health_failures: tuple[str, ...] = ()  # the failing checks of the latest complete report
        self.health_report_s = -float("inf")
        self._chunks: dict[int, list[str]] = {}

    def add_event(self, event: Px4Event, now_s: float) -> AutopilotReport | None:
        """Track one EVENT; the report to log, or None for the summary events of a health report."""
        if event.event_id == ARMING_CHECK_SUMMARY:
            self._block = []
            return None
        if event.event_id == HEALTH_REPORT_SUMMARY:
            if self._block is not None:
                self.health_failures = tuple(self._block)
                self.health_report_s = now_s
            self._block = None
            return None
        report = AutopilotReport(now_s, event.level, printable(event.text), "event")
        if self._block is not None:
            if event.level <= LOG_LEVEL_WARNING:
                self._block.append(event.text)
            return None  # a check of the health report: kept as health_failures, not logged one by one
        self._reports.append(report)
        return report

    def add_statustext(
        self, severity: int, text: str, message_id: int, chunk_seq: int, now_s: float
    ) -> AutopilotReport | None:
        """Track one STATUSTEXT; the report once its text is complete (None while chunks remain)."""
        text = text.rstrip("\0")
        if chunk_seq > 0 or len(text) >= STATUSTEXT_CHUNK_BYTES:
            parts = self._chunks.setdefault(message_id, [])
            parts.append(text)
            if len(text) >= STATUSTEXT_CHUNK_BYTES:
                return None
            text = "".join(self._chunks.pop(message_id))
        report = AutopilotReport(now_s, severity, printable(text.strip()), "statustext")
        self._reports.append(report)
        return report

    def since(self, t_s: float) -> list[AutopilotReport]:
        return [r for r in self._reports if r.timestamp_s >= t_s]

    def refusal_reasons(self, since_s: float) -> list[str]:
        """Texts that say why a command sent at ``since_s`` was refused: the reports since then at
        warning level or worse, then the failing checks of the latest health report."""
        texts = [r.text for r in self.since(since_s) if r.level <= LOG_LEVEL_WARNING]
        texts += [t for t in self.health_failures if t not in texts]
        return list(dict.fromkeys(texts))
