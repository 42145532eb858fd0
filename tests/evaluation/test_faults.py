"""The fault matrix's scoring (evaluation/faults.py) on synthetic ground-truth traces, and its docs output."""

from __future__ import annotations

import math

import pytest

from squeeze_onboard.evaluation import faults

DT_S = 0.1
FAULT_S = 3.0


def trace(
    n: int,
    *,
    armed: list[bool],
    on_ground: list[bool],
    tilt_deg: float = 0.0,
    tilt_at: int | None = None,
    crashed_at: int | None = None,
) -> dict[str, list[float]]:
    """A ground-truth trace (recorder columns) of ``n`` rows at DT_S, level unless tilted at ``tilt_at``."""
    half = math.radians(tilt_deg) / 2.0
    t: dict[str, list[float]] = {k: [] for k in (
        "time_s", "north_m", "east_m", "down_m", "qw", "qx", "qy", "qz", "on_ground", "crashed",
        "contact_count", "thrust1_n", "thrust2_n", "thrust3_n", "thrust4_n")}
    for i in range(n):
        tilted = tilt_at is not None and i >= tilt_at
        t["time_s"].append(i * DT_S)
        t["north_m"].append(0.1 * i)
        t["east_m"].append(0.0)
        t["down_m"].append(-0.07 if on_ground[i] else -0.8)
        t["qw"].append(math.cos(half) if tilted else 1.0)
        t["qx"].append(math.sin(half) if tilted else 0.0)
        t["qy"].append(0.0)
        t["qz"].append(0.0)
        t["on_ground"].append(1.0 if on_ground[i] else 0.0)
        t["crashed"].append(1.0 if crashed_at is not None and i >= crashed_at else 0.0)
        t["contact_count"].append(2.0 if i == 35 else 0.0)
        for k in range(1, 5):
            t[f"thrust{k}_n"].append(2.7 if armed[i] else 0.0)
    return t


def flight(n: int = 100, arm: int = 10, land: int = 80, disarm: int = 85) -> tuple[list[bool], list[bool]]:
    armed = [arm <= i < disarm for i in range(n)]
    on_ground = [i < arm + 3 or i >= land for i in range(n)]
    return armed, on_ground


def test_a_landing_after_the_fault_passes_with_its_time_and_place() -> None:
    armed, ground = flight()
    o = faults.score(trace(100, armed=armed, on_ground=ground, tilt_deg=20.0, tilt_at=40), FAULT_S)
    assert o.passed and o.why == ""
    assert o.safe and o.arm_count == 1 and not o.rearmed and not o.crashed
    assert o.time_to_safe_s == pytest.approx(85 * DT_S - FAULT_S)
    assert o.rest_ne_m == pytest.approx((8.5, 0.0))
    assert o.max_tilt_deg == pytest.approx(20.0)
    assert o.min_alt_before_rest_m == pytest.approx(0.8)


def test_a_re_arm_after_the_failsafe_landing_fails_the_row() -> None:
    armed, ground = flight()
    armed = [a or 90 <= i < 95 for i, a in enumerate(armed)]  # the motors spin again on the ground
    o = faults.score(trace(100, armed=armed, on_ground=ground), FAULT_S)
    assert o.rearmed and o.arm_count == 2 and not o.passed
    assert "re-armed" in o.why


def test_a_crash_fails_the_row_even_when_the_motors_are_killed() -> None:
    armed, ground = flight(land=50, disarm=52)
    o = faults.score(trace(100, armed=armed, on_ground=ground, tilt_deg=100.0, tilt_at=45, crashed_at=50),
                     FAULT_S)
    assert o.crashed and o.safe and not o.passed
    assert o.why == "crashed; tilted 100 deg"
    assert o.max_tilt_deg == pytest.approx(100.0)


def test_a_fall_the_fault_itself_causes_is_not_judged_a_re_arm_after_it_is() -> None:
    """An autopilot reboot stops the motors: its crash and tilt are the fault's, not the app's failure."""
    armed, ground = flight(land=50, disarm=45)
    fell = trace(100, armed=armed, on_ground=ground, tilt_deg=100.0, tilt_at=48, crashed_at=50)
    o = faults.score(fell, FAULT_S, falls=True)
    assert o.crashed and o.safe and o.passed and o.why == ""
    assert not faults.score(fell, FAULT_S).passed
    rearmed = trace(100, armed=[a or i >= 90 for i, a in enumerate(armed)], on_ground=ground, crashed_at=50)
    o = faults.score(rearmed, FAULT_S, falls=True)
    assert not o.passed and o.why.startswith("re-armed")


def test_a_vehicle_still_flying_at_the_end_never_reached_the_safe_state() -> None:
    armed, ground = flight(land=200, disarm=200)
    o = faults.score(trace(100, armed=armed, on_ground=ground), FAULT_S)
    assert not o.safe and math.isnan(o.time_to_safe_s) and not o.passed
    assert o.why == "never landed and disarmed"
    assert o.rest_ne_m == pytest.approx((9.9, 0.0))  # the last sample


def test_resting_disarmed_before_the_fault_is_not_the_safe_state_after_it() -> None:
    armed, ground = flight(arm=40)  # still on the ground, disarmed, at the fault time (row 30)
    o = faults.score(trace(100, armed=armed, on_ground=ground), FAULT_S)
    assert o.safe and o.time_to_safe_s == pytest.approx(85 * DT_S - FAULT_S)


def test_no_ground_truth_fails() -> None:
    o = faults.score({"time_s": []}, FAULT_S)
    assert not o.passed and o.why == "no ground truth"


def test_the_fault_of_a_narrow_passage_is_its_first_airborne_contact() -> None:
    armed, ground = flight()
    assert faults.first_contact_s(trace(100, armed=armed, on_ground=ground)) == pytest.approx(3.5)


def test_tilt_of_a_quaternion() -> None:
    assert faults.tilt_deg(1.0, 0.0, 0.0, 0.0) == pytest.approx(0.0)
    assert faults.tilt_deg(0.0, 1.0, 0.0, 0.0) == pytest.approx(180.0)
    h = math.radians(30.0) / 2
    assert faults.tilt_deg(math.cos(h), 0.0, math.sin(h), 0.0) == pytest.approx(30.0)
    assert faults.tilt_deg(math.cos(h), 0.0, 0.0, math.sin(h)) == pytest.approx(0.0)  # yaw is no tilt


def test_the_docs_table_is_replaced_between_its_markers_only() -> None:
    armed, ground = flight()
    o = faults.score(trace(100, armed=armed, on_ground=ground), FAULT_S)
    row = faults.ROWS[0]
    result = {"row": row.name, "world": row.world, "expected": row.expected, "expected_exit": [0],
              "app_exit_statuses": [3], "exit_as_documented": False, **{
                  k: getattr(o, k) for k in o.__slots__}}  # type: ignore[attr-defined]
    body = faults.docs_body([result], "tools/fault_matrix.py --write-docs")
    assert "| mocap dropout 50 ms (t = 3.0 s) |" in body and "app exit 3 (documented 0)" in body
    doc = f"before\n{faults.DOCS_BEGIN}\nold\n{faults.DOCS_END}\nafter\n"
    new = faults.replace_between_markers(doc, body)
    assert new.startswith(f"before\n{faults.DOCS_BEGIN}\nGenerated by") and new.endswith(
        f"{faults.DOCS_END}\nafter\n") and "old" not in new
    assert faults.replace_between_markers(new, body) == new  # idempotent
    with pytest.raises(ValueError, match="markers"):
        faults.replace_between_markers("no markers", body)


def test_every_row_is_injected_where_the_vehicle_is_in_the_obstacle_and_the_quick_subset_is_small() -> None:
    assert all(r.world in faults.FAULT_S for r in faults.ROWS)
    assert 2 <= len(faults.select(quick=True)) <= 3
    assert [r.name for r in faults.select(False, ["link loss"])] == [
        "MAVLink link loss 0.5 s", "MAVLink link loss 5 s", "MAVLink link loss 5 s (gap)"]
    for r in faults.ROWS:
        assert all("{" not in s for s in r.sim_overrides()), r.name


def test_stored_runs_merge_by_row_in_matrix_order_the_later_run_winning() -> None:
    first = [{"row": faults.ROWS[2].name, "passed": False}, {"row": faults.ROWS[0].name, "passed": True}]
    again = [{"row": faults.ROWS[2].name, "passed": True}]
    merged = faults.merge_results([first, again])
    assert [r["row"] for r in merged] == [faults.ROWS[0].name, faults.ROWS[2].name]
    assert all(r["passed"] for r in merged)


def test_a_landing_far_from_the_flight_line_or_a_tip_over_fails_the_row() -> None:
    line = ((0.0, 0.0), (3.0, 0.0))
    assert faults.off_line_m((1.5, 0.4), line) == pytest.approx(0.4)
    assert faults.off_line_m((139.0, -2.7), line) == pytest.approx(math.hypot(136.0, 2.7))
    armed = [0] * 10 + [1] * 60 + [0] * 30
    ground = [1] * 12 + [0] * 55 + [1] * 33
    flight = trace(100, armed=armed, on_ground=ground, tilt_deg=70.0, tilt_at=45)
    o = faults.score(flight, FAULT_S, line)
    assert not o.passed and "tilted 70 deg" in o.why
    far = trace(100, armed=armed, on_ground=ground)
    far["east_m"] = [5.0] * 100
    o = faults.score(far, FAULT_S, line)
    assert not o.passed and "off the flight line" in o.why
