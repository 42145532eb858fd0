"""Latest-value topics and the wall-clock pacer's hand-over, as the loop thread sees them."""

from __future__ import annotations

import asyncio
import math

from squeeze_onboard.runtime.bridge import Stamped, Topic
from squeeze_onboard.runtime.lockstep import Channel, WallClockPacer


def test_a_topic_gives_its_newest_value_with_its_time_and_count() -> None:
    topic: Topic[str] = Topic("t")
    assert topic.latest is None and topic.fresh(1.0, 10.0) is None and topic.age_s(1.0) == math.inf
    seen: list[tuple[str, Stamped[str] | None]] = []
    topic.on_publish(lambda value: seen.append((value, topic.latest)))
    topic.publish("a", 1.0)
    topic.publish("b", 2.0)
    assert topic.latest == Stamped(2.0, "b", 2) and topic.latest is topic.latest
    assert seen == [("a", Stamped(1.0, "a", 1)), ("b", Stamped(2.0, "b", 2))]  # subscribers see it too
    assert topic.count == 2 and topic.age_s(2.5) == 0.5
    assert topic.fresh(2.5, 0.5) == "b" and topic.fresh(2.5, 0.4) is None


def test_the_wall_clock_pacer_once_closed_drops_hand_overs_and_its_wake_socket() -> None:
    loop = asyncio.new_event_loop()
    try:
        pacer = WallClockPacer(loop)
        seen: list[int] = []
        pacer.post(Channel.MOCAP, seen.append, (1,))
        loop.run_until_complete(asyncio.sleep(0))
        pacer.close()
        pacer.close()  # twice is harmless (shutdown paths may meet)
        pacer.post(Channel.MOCAP, seen.append, (2,))
        loop.run_until_complete(asyncio.sleep(0.01))
        assert seen == [1]
        assert pacer._wake_r.fileno() == -1 and pacer._wake_w.fileno() == -1
    finally:
        loop.close()
