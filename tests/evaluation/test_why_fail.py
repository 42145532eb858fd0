"""tools/why_fail.py: the classes of failure and the approach's geometry (no flying)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from squeeze_onboard.evaluation.runners import load_tool_module
from squeeze_onboard.runtime.latch import ExitCode

why = load_tool_module("tools/why_fail.py")

DRAW = {
    "width_m": 0.31,
    "length_m": 1.0,
    "entrance_distance_m": 1.0,
    "axis_yaw_deg": 0.0,
    "lateral_offset_m": 0.05,
    "approach_yaw_deg": 0.0,
    "speed_m_s": 0.6,
    "friction": 0.3,
    "mocap_noise_m": 0.001,
    "mocap_latency_s": 0.01,
}


def _flight(**kw: Any) -> Any:
    f = why.Flight(
        index=0,
        key="k",
        world="passageway",
        draw=dict(DRAW),
        margin_m=0.03,
        centring_limit_m=0.03,
        offset_across_m=-0.05,
        relative_yaw_deg=0.0,
        exit_status=0.0,
    )
    for name, value in kw.items():
        setattr(f, name, value)
    return f


@pytest.mark.parametrize("yaw_deg", [0.0, 10.0, -7.0])
@pytest.mark.parametrize("lateral_m", [0.05, -0.08, 0.0])
def test_the_line_offset_is_the_distance_across_the_axis_from_the_entrance_centre(
    yaw_deg: float, lateral_m: float
) -> None:
    yaw = math.radians(yaw_deg)
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    right = np.array([-math.sin(yaw), math.cos(yaw)])
    entrance = np.array([1.2, lateral_m])
    off = why.line_offset_across_m(entrance, axis, right)
    # the crossing point lies on the flight line (east 0) and on the entrance's line across the axis
    point = entrance + off * right
    assert point[1] == pytest.approx(0.0, abs=1e-12)
    assert np.dot(point - entrance, axis) == pytest.approx(0.0, abs=1e-12)
    assert off == pytest.approx(-lateral_m / math.cos(yaw))


def test_a_success_is_through_whatever_else_happened() -> None:
    assert why.classify(_flight(success=True, reached_goal=True, passed=True)) == "through"


def test_a_tip_over_is_placed_where_it_began_along_the_axis() -> None:
    def where(s_m: float) -> str:
        f = _flight(tilt_over_limit_t_s=10.0, tilt_over_limit_s_m=s_m, crashed=True)
        return str(why.classify(f))

    assert where(-0.3) == "tipped before the opening"
    assert where(0.05) == "tipped at the entrance"
    assert where(0.5) == "tipped inside"
    assert where(1.0 + 0.5 * why.EXIT_WINDOW_M) == "exit instability"
    assert where(1.0 + 2.0 * why.EXIT_WINDOW_M) == "tipped after the exit"


def test_an_abort_begun_upright_that_ends_in_a_crash_is_a_back_out_crash() -> None:
    tipped_later = _flight(abort_reason="no progress", abort_t_s=5.0, tilt_over_limit_t_s=9.0, crashed=True)
    assert why.classify(tipped_later) == "crash during back-out"
    # the abort was the tilt criterion noticing a tip-over: it is a tip-over, where it began
    tipped_first = _flight(
        abort_reason="tilt 86 deg",
        abort_t_s=9.1,
        tilt_over_limit_t_s=9.0,
        tilt_over_limit_s_m=0.02,
        crashed=True,
    )
    assert why.classify(tipped_first) == "tipped at the entrance"
    # a rate abort while the tip-over is under way (begun at 8.7 s, past the tilt limit at 9.0 s)
    rate_abort = _flight(
        abort_reason="roll/pitch rate",
        abort_t_s=8.8,
        onset_t_s=8.7,
        tilt_over_limit_t_s=9.0,
        tilt_over_limit_s_m=0.5,
        crashed=True,
    )
    assert why.classify(rate_abort) == "tipped inside"


def test_upright_outcomes() -> None:
    aborted = _flight(abort_reason="retries exhausted", abort_t_s=5.0, exit_status=float(ExitCode.ABORTED))
    assert why.classify(aborted) == "abort, not needed"
    assert why.classify(_flight(passed=False)) == "wedged, no abort"
    assert why.classify(_flight(passed=True, went_around=True)) == "went around"
    assert why.classify(_flight(passed=True, final_error_m=0.5)) == "missed the goal"
    assert why.classify(_flight(passed=True, exit_max_tilt_deg=45.0)) == "exit instability"
    assert why.classify(_flight(reached_goal=True, passed=True, stall_s=9.0)) == "through, wedged too long"


def test_the_tool_reads_the_tuning_draws_only(tmp_path: Any) -> None:
    (tmp_path / "draws.json").write_text('{"draws": "heldout", "seed": 1}', encoding="utf-8")
    with pytest.raises(why.WhyFailError, match="tuning"):
        why.check_results_dir(tmp_path)
    assert why.main(["--results", str(tmp_path)]) == 2
