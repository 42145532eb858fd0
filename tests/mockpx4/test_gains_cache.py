"""The rate, attitude and position controllers keep their gains between cycles (read again only when a
parameter changed, ParamStore.version): a PARAM_SET must still reach the very next cycle."""

from __future__ import annotations

import math

from squeeze_onboard.mockpx4.autopilot import MockAutopilot
from squeeze_onboard.mockpx4.params import AutopilotParams


def test_a_changed_parameter_reaches_the_next_gains() -> None:
    ap = MockAutopilot(AutopilotParams())
    rate = ap._rate_control
    pos = ap._pos_control
    before_rate, before_att, before_pos = rate.rate_gains(), rate.attitude_gains(), pos.gains()
    assert rate.rate_gains() is before_rate and pos.gains() is before_pos  # nothing changed: kept
    version = ap.params.version

    k = ap.params.get("MC_ROLLRATE_K")
    ap.params.set("MC_ROLLRATE_P", 2.0 * ap.params.get("MC_ROLLRATE_P"))
    ap.params.set("MC_YAWRATE_MAX", ap.params.get("MC_YAWRATE_MAX") / 2.0)
    ap.params.set("MPC_XY_P", ap.params.get("MPC_XY_P") + 0.5)
    assert ap.params.version == version + 3

    after_rate, after_att, after_pos = rate.rate_gains(), rate.attitude_gains(), pos.gains()
    assert math.isclose(after_rate.p[0], 2.0 * before_rate.p[0], rel_tol=1e-6)
    assert math.isclose(after_rate.p[0], ap.params.get("MC_ROLLRATE_P") * k, rel_tol=1e-12)
    assert after_rate.p[1:] == before_rate.p[1:]
    assert math.isclose(after_att.rate_max_rad_s[2], before_att.rate_max_rad_s[2] / 2.0, rel_tol=1e-6)
    assert math.isclose(after_pos.xy_p, before_pos.xy_p + 0.5, rel_tol=1e-6)


def test_setting_the_same_value_is_no_change() -> None:
    ap = MockAutopilot(AutopilotParams())
    gains = ap._rate_control.rate_gains()
    version = ap.params.version
    ap.params.set("MC_ROLLRATE_P", ap.params.get("MC_ROLLRATE_P"))
    assert ap.params.version == version
    assert ap._rate_control.rate_gains() is gains
