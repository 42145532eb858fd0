"""Reading the simulator's CSV (with the simulator's own recorder) and aligning the app's flight log."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from eval_synthetic import make_flight, write_csv

from squeeze_onboard.evaluation import score_flight
from squeeze_onboard.evaluation.metrics import MetricParams
from squeeze_onboard.evaluation.runners import _merge_desired_yaw
from squeeze_onboard.evaluation.traces import TraceError, clock_offset_s, load_ground_truth_csv
from squeeze_onboard.sim.recorder import GroundTruthRecorder
from squeeze_onboard.sim.state import Contact, SimState


def _state(t: float, north: float, yaw: float, beta1: float, contacts=(), on_ground=False) -> SimState:
    z = np.zeros(3)
    return SimState(
        time_s=t,
        position_ned_m=np.array([north, 0.01, -0.8]),
        velocity_ned_m_s=z,
        quat_wxyz=np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]),
        omega_frd_rad_s=z,
        beta_rad=np.array([beta1, math.pi / 2]),
        beta_rate_rad_s=np.zeros(2),
        motor_thrust_n=np.full(4, 2.7),
        specific_force_frd_m_s2=z,
        arm_gyro_rad_s=np.zeros((2, 3)),
        arm_specific_force_m_s2=np.zeros((2, 3)),
        contacts=tuple(contacts),
        on_ground=on_ground,
        crashed=False,
    )


def test_the_simulators_recorder_output_loads(tmp_path) -> None:
    beam = Contact("guard2", "beam_east", (0.5, 0.15, -0.8), (0.0, -3.0, 4.0), 0.001)  # |F| = 5 N
    floor = Contact("center", "ground", (0.0, 0.0, 0.0), (0.0, 0.0, -9.0), 0.0001)
    path = tmp_path / "truth.csv"
    with GroundTruthRecorder(path) as rec:
        rec.record(_state(0.0, 0.0, 0.0, math.pi / 2, [floor], on_ground=True))
        rec.record(_state(0.01, 0.1, 0.1, 1.2, [beam]))
        rec.record(_state(0.02, 0.2, 0.2, 1.3))
    trace = load_ground_truth_csv(path)
    np.testing.assert_allclose(trace.time_s, [0.0, 0.01, 0.02])
    np.testing.assert_allclose(trace.position_ned_m[:, 0], [0.0, 0.1, 0.2])
    np.testing.assert_allclose(trace.yaw_rad, [0.0, 0.1, 0.2], atol=1e-12)
    np.testing.assert_allclose(trace.beta_rad[:, 0], [math.pi / 2, 1.2, 1.3])
    np.testing.assert_allclose(trace.contact_force_n, [0.0, 5.0, 0.0])  # the floor is not an obstacle
    assert not trace.crashed.any()


def test_missing_column_and_bad_time_are_named(tmp_path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,north_m\n0,0\n", encoding="utf-8")
    with pytest.raises(TraceError, match="missing column for east"):
        load_ground_truth_csv(bad)
    syn = make_flight()
    path = write_csv(tmp_path / "t.csv", syn.trace)
    lines = path.read_text(encoding="utf-8").splitlines()
    path.write_text("\n".join([lines[0], lines[2], lines[1], *lines[3:]]) + "\n", encoding="utf-8")
    with pytest.raises(TraceError, match="not strictly increasing"):
        load_ground_truth_csv(path)
    with pytest.raises(TraceError, match="cannot read"):
        load_ground_truth_csv(tmp_path / "absent.csv")


def test_clock_offset_from_a_common_crossing() -> None:
    t = np.linspace(0.0, 10.0, 1001)
    north = 0.25 * t
    app_t = np.linspace(0.0, 10.0, 2501) + 1234.5
    app_north = 0.25 * (app_t - 1234.5)
    assert clock_offset_s(t, north, app_t, app_north, 0.3) == pytest.approx(1234.5, abs=1e-9)
    assert clock_offset_s(t, north, app_t, app_north, 99.0) is None


def test_desired_yaw_from_the_app_log_lands_on_the_truth_clock(tmp_path) -> None:
    syn = make_flight()
    t_app = syn.trace.time_s[::4] + 500.0  # the app's monotonic clock, at a quarter of the rate
    desired = syn.trace.yaw_rad[::4] - math.radians(3.0)
    log = tmp_path / "flight.csv"
    with log.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "pos_n_m", "yaw_d_rad"])
        for row in zip(t_app, syn.trace.position_ned_m[::4, 0], desired, strict=True):
            w.writerow([f"{v:.9g}" for v in row])
    merged = _merge_desired_yaw(syn.trace, log, syn.span)
    assert merged.desired_yaw_rad is not None
    d = merged.desired_yaw_rad
    # Zero-order hold of a 25 Hz log onto 100 Hz truth: within one app step of the true desired yaw.
    late = syn.trace.time_s > 1.0
    err = np.abs(d[late] - (syn.trace.yaw_rad[late] - math.radians(3.0)))
    assert float(err.max()) < math.radians(12.0) * 0.04 / 0.8 + 1e-6
    m = merged.evaluate(syn.span, syn.goal_ned_m, MetricParams())
    assert m.final_yaw_error_rad == pytest.approx(math.radians(3.0), abs=1e-6)


def test_score_flight_is_the_one_call_for_a_flown_mission(tmp_path) -> None:
    syn = make_flight(dip_m=0.2)  # built on the gap world's geometry (beams at 0.48-0.52 m, goal 1.5 m)
    truth = write_csv(tmp_path / "ground_truth.csv", syn.trace)
    m = score_flight(truth, "gap")
    # the world file gives the same span, top and goal the synthetic flight was built on
    assert m == load_ground_truth_csv(truth).evaluate(syn.span, syn.goal_ned_m, MetricParams())
    assert m.success and m.height_loss_m == pytest.approx(0.2, abs=2e-3)
    moved = score_flight(truth, "gap", sim_overrides=["world.goal_enu_m=[0.0, 2.5, 0.8]"])
    assert moved.final_position_error_m == pytest.approx(1.0, abs=1e-6) and not moved.success
