"""The mock PX4's MAVLink links: per-link outboxes, stream intervals and parameter queues, and
STATUSTEXT (PX4's mavlink_log) to all of them. No sockets: the I/O shell drains the outboxes."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mav

MAX_PARAMS_PER_DRAIN = 40  # PX4 paces PARAM_REQUEST_LIST answers; so does the mock
MAX_OUTBOX = 2000  # per link: a stalled link must not grow memory without bound
STATUSTEXT_REPEAT_S = 1.0  # a repeated text is sent at most once per this


@dataclass(slots=True)
class Link:
    name: str
    intervals_s: dict[int, float]  # msg id -> interval; absent or <= 0 = off
    next_due_s: dict[int, float] = field(default_factory=dict)
    outbox: deque[Any] = field(default_factory=deque)
    param_queue: deque[int] = field(default_factory=deque)


class MavlinkLinks:
    """The links and what waits to go out on them."""

    def __init__(self) -> None:
        self.links: list[Link] = []
        self._statustext_last: dict[str, float] = {}

    def add(self, name: str, intervals_s: dict[int, float]) -> int:
        self.links.append(Link(name, intervals_s))
        return len(self.links) - 1

    def send(self, link_id: int, msg: Any) -> None:
        box = self.links[link_id].outbox
        if len(box) < MAX_OUTBOX:
            box.append(msg)

    def broadcast(self, msg: Any) -> None:
        for i in range(len(self.links)):
            self.send(i, msg)

    def statustext(self, severity: int, text: str, now_s: float | None = None) -> None:
        """STATUSTEXT to every link; with ``now_s`` repeats of one text are limited (1 per second)."""
        if now_s is not None:
            last = self._statustext_last.get(text, -math.inf)
            if now_s - last < STATUSTEXT_REPEAT_S:
                return
            self._statustext_last[text] = now_s
        self.broadcast(mav.MAVLink_statustext_message(severity, text[:50].encode()))

    def drain(self, link_id: int, param_value: Callable[[int], Any]) -> list[Any]:
        """The link's outbox, after up to MAX_PARAMS_PER_DRAIN queued PARAM_VALUEs (by index)."""
        link = self.links[link_id]
        for _ in range(min(MAX_PARAMS_PER_DRAIN, len(link.param_queue))):
            link.outbox.append(param_value(link.param_queue.popleft()))
        out = list(link.outbox)
        link.outbox.clear()
        return out
