"""PX4's flight modules see parameter changes through uORB::SubscriptionInterval on parameter_update
with 1 s: at most once a second, with the values of that instant, and after a quiet second at once and
once more right after. The mock's rate, attitude, position and allocation modules do the same
(parameters.ParameterUpdateSubscription); real PX4's own log is replayed against it in
tests/px4sitl/test_allocation_px4.py."""

from __future__ import annotations

import math

from squeeze_onboard.mockpx4.autopilot import MockAutopilot
from squeeze_onboard.mockpx4.parameters import ParameterUpdateSubscription
from squeeze_onboard.mockpx4.params import AutopilotParams


def _seen_at(changes_s: list[float], checks_s: list[float]) -> list[float]:
    """The check instants at which a module sees an update, for parameter changes at ``changes_s``."""
    ap = MockAutopilot(AutopilotParams())
    sub = ParameterUpdateSubscription(ap.params, boot_s=0.0)
    pending = sorted(changes_s)
    seen: list[float] = []
    for t in checks_s:
        while pending and pending[0] <= t:
            pending.pop(0)
            ap.params.set("MPC_XY_P", ap.params.get("MPC_XY_P") + 0.01)
        if sub.updated(t):
            seen.append(t)
    return seen


def _cycles(start_s: float, end_s: float, dt_s: float = 0.004) -> list[float]:
    return [round(start_s + i * dt_s, 6) for i in range(round((end_s - start_s) / dt_s))]


def test_nothing_is_seen_in_the_first_second_after_boot() -> None:
    assert _seen_at([0.2], _cycles(0.0, 1.2)) == [1.0]


def test_a_change_after_a_quiet_second_is_seen_at_once_and_one_more_right_after_it() -> None:
    changes = [5.0, 5.05, 5.1, 5.15]  # a geometry streamed at 20 Hz from t = 5 s
    assert _seen_at(changes, _cycles(4.0, 5.5)) == [5.0, 5.052]


def test_a_stream_of_changes_is_seen_once_a_second() -> None:
    changes = [round(5.0 + 0.05 * i, 3) for i in range(60)]  # 20 Hz for 3 s
    seen = _seen_at(changes, _cycles(4.0, 8.5))
    assert seen == [5.0, 5.052, 6.0, 7.0, 8.0]  # the last change (7.95 s) waits for 8 s


def test_no_change_is_no_update() -> None:
    assert _seen_at([], _cycles(0.0, 3.0)) == []


def test_a_changed_gain_reaches_the_modules_when_their_subscription_lets() -> None:
    ap = MockAutopilot(AutopilotParams())
    rate, pos = ap._rate_control, ap._pos_control
    before_rate, before_att, before_pos = rate.rate_gains(2.0), rate.attitude_gains(2.0), pos.gains(2.0)
    assert rate.rate_gains(2.004) is before_rate and pos.gains(2.004) is before_pos  # nothing changed: kept
    k = ap.params.get("MC_ROLLRATE_K")
    ap.params.set("MC_ROLLRATE_P", 2.0 * ap.params.get("MC_ROLLRATE_P"))
    ap.params.set("MC_YAWRATE_MAX", ap.params.get("MC_YAWRATE_MAX") / 2.0)
    ap.params.set("MPC_XY_P", ap.params.get("MPC_XY_P") + 0.5)
    after_rate, after_att, after_pos = rate.rate_gains(2.008), rate.attitude_gains(2.008), pos.gains(2.008)
    assert math.isclose(after_rate.p[0], 2.0 * before_rate.p[0], rel_tol=1e-6)
    assert math.isclose(after_rate.p[0], ap.params.get("MC_ROLLRATE_P") * k, rel_tol=1e-12)
    assert after_rate.p[1:] == before_rate.p[1:]
    assert math.isclose(after_att.rate_max_rad_s[2], before_att.rate_max_rad_s[2] / 2.0, rel_tol=1e-6)
    assert math.isclose(after_pos.xy_p, before_pos.xy_p + 0.5, rel_tol=1e-6)
    assert ap.rate_gains() is after_rate


def test_setting_the_same_value_is_no_change() -> None:
    ap = MockAutopilot(AutopilotParams())
    gains = ap._rate_control.rate_gains(2.0)
    version = ap.params.version
    ap.params.set("MC_ROLLRATE_P", ap.params.get("MC_ROLLRATE_P"))
    assert ap.params.version == version
    assert ap._rate_control.rate_gains(3.0) is gains
