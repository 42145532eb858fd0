"""ChannelMonitor: ``age`` is the age ``snapshot`` reports, per channel (the NatNet reader checks it
after every datagram without computing the rates)."""

from __future__ import annotations

import math

from squeeze_onboard.drivers.base import ChannelMonitor


def test_age_is_the_snapshots_age_on_every_channel() -> None:
    m = ChannelMonitor(2, stale_timeout_s=0.1, rate_window_s=1.0, rate_min_hz=100.0, rate_max_hz=140.0)
    assert m.age(0, 5.0) == math.inf and m.age(1, 5.0) == math.inf
    for k in range(30):
        m.record(0, 1.0 + k / 120.0)
    m.record(1, 1.2)
    for now in (1.25, 1.3, 2.0, 7.5):
        ages = m.snapshot(now)[0]
        assert (m.age(0, now), m.age(1, now)) == ages
    assert m.age(1, 1.3) == 1.3 - 1.2
