"""ControlStep's yaw rules and feed-forwards: the bounded admittance yaw, the return to the leg's heading
after the contact, and the reference's acceleration feed-forward in the sent set-point (every mode)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from squeeze_onboard.control.params import ControlParams
from squeeze_onboard.model import VehicleParams
from squeeze_onboard.model.rotations import wrap_pi
from squeeze_onboard.runtime.control_step import ControlStep
from squeeze_onboard.runtime.mission import Reference
from squeeze_onboard.runtime.params import MissionSegment, MissionSpec, OffboardParams
from squeeze_onboard.topics import ArmAngles, MocapPose

DT = 1.0 / 250.0
HALF = math.pi / 2
HEADING = 0.3  # rad: the leg's heading, not north, so the bound is checked about the heading


# The paper's yaw admittance (unbounded, no return) unless a test sets the strategy's bound or return.
PAPER_YAW = {"max_yaw_deviation_rad": math.pi, "yaw_return_rate_rad_s": 0.0}


def _mission(**kw: object) -> MissionSpec:
    fields = {**PAPER_YAW, **kw}
    return MissionSpec(segments=(MissionSegment(to_enu_m=(0.0, 3.0, 0.8)),), **fields)  # type: ignore[arg-type]


def _ref(t: float, down_m: float = -0.8) -> Reference:
    return Reference(t, (1.0, 0.0, down_m), (0.5, 0.0, 0.0), HEADING, "leg", 0, True, (0.1, 0.0, 0.0))


def _pose(t: float, yaw: float, down_m: float = -0.8) -> MocapPose:
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    return MocapPose(t, 0, math.nan, (1.0, 0.0, down_m), q, True, 1)


def _arms(t: float, fold_rad: float) -> ArmAngles:
    return ArmAngles(t, HALF - fold_rad, HALF - fold_rad, 0.0, 0.0, (True, True))


def _step(cs: ControlStep, t: float, yaw: float, fold_rad: float, down_m: float = -0.8):  # type: ignore[no-untyped-def]
    return cs.step(t, _pose(t, yaw, down_m), _arms(t, fold_rad), (True, True), _ref(t), np.zeros(3))


def _control_step(mission: MissionSpec, control: ControlParams | None = None) -> ControlStep:
    return ControlStep(VehicleParams(), control or ControlParams(), OffboardParams(), mission)


def test_the_paper_admittance_follows_any_yaw_the_walls_impose() -> None:
    cs = _control_step(_mission(admittance="always"))
    out = None
    for k in range(1500):  # 6 s with the vehicle twisted 60 deg off the heading
        out = _step(cs, k * DT, HEADING + math.radians(60), 0.0)
    assert out is not None
    assert wrap_pi(out.yaw_d_rad - HEADING) == pytest.approx(math.radians(60), abs=1e-3)


def test_the_bounded_admittance_stops_at_the_bound_and_does_not_wind_up() -> None:
    bound = math.radians(25)
    cs = _control_step(_mission(admittance="always", max_yaw_deviation_rad=bound))
    devs = [
        wrap_pi(_step(cs, k * DT, HEADING - math.radians(60), 0.0).yaw_d_rad - HEADING) for k in range(1500)
    ]
    assert min(devs) == pytest.approx(-bound)
    assert all(d >= -bound - 1e-12 for d in devs)
    # Within the bound it is the paper's admittance again, at once: no stored excess to unwind.
    t0 = 1500 * DT
    back = [
        wrap_pi(_step(cs, t0 + k * DT, HEADING - math.radians(10), 0.0).yaw_d_rad - HEADING)
        for k in range(500)
    ]
    assert back[25] > -bound  # moving off the bound within 0.1 s
    assert back[-1] == pytest.approx(-math.radians(10), abs=2e-3)


def test_after_the_contact_the_yaw_set_point_turns_back_to_the_heading_at_the_return_rate() -> None:
    rate = math.radians(20)
    cs = _control_step(_mission(admittance="contact", contact_hold_s=0.5, yaw_return_rate_rad_s=rate))
    fold = math.radians(40)
    t = 0.0
    # Before any contact the set-point is the leg's heading, whatever the vehicle's yaw.
    assert _step(cs, t, HEADING + 0.5, 0.0).yaw_d_rad == pytest.approx(HEADING)
    for _ in range(1000):  # 4 s in contact, twisted 30 deg
        t += DT
        out = _step(cs, t, HEADING + math.radians(30), fold)
    assert out.admittance_on and wrap_pi(out.yaw_d_rad - HEADING) == pytest.approx(math.radians(30), abs=1e-3)
    yaws = []
    for _ in range(750):  # 3 s out of contact: 0.5 s hold, then 20 deg/s back
        t += DT
        yaws.append(_step(cs, t, HEADING + math.radians(30), 0.0).yaw_d_rad)
    steps = [abs(b - a) for a, b in itertools.pairwise(yaws)]
    assert max(steps) <= rate * DT + 1e-12  # never a jump
    assert yaws[-1] == pytest.approx(HEADING, abs=1e-9)


def test_without_a_return_rate_the_last_admittance_yaw_is_held() -> None:
    cs = _control_step(_mission(admittance="contact", contact_hold_s=0.1))
    t = 0.0
    for _ in range(1000):
        t += DT
        _step(cs, t, HEADING + math.radians(30), math.radians(40))
    outs = []
    for _ in range(500):  # the vehicle back on its heading: the admittance follows it during the hold ...
        t += DT
        outs.append(_step(cs, t, HEADING, 0.0))
    off = [o.yaw_d_rad for o in outs if not o.admittance_on]
    assert len(off) > 400
    assert wrap_pi(off[0] - HEADING) > math.radians(10)  # ... then its last yaw is held, short of the heading
    assert off == pytest.approx([off[0]] * len(off))


@pytest.mark.parametrize("mode", ["px4", "attitude", "squeeze-firmware"])
def test_the_reference_acceleration_is_sent_as_it_is_folded_or_not(mode: str) -> None:
    cs = _control_step(_mission(), ControlParams(mode=mode))  # type: ignore[arg-type]
    sag = 0.1  # NED down: 0.1 m below the set-point
    for k, fold in enumerate((0.0, math.radians(40))):
        out = _step(cs, k * DT, HEADING, fold, down_m=-0.8 + sag)
        assert out.setpoint is not None and out.setpoint.acceleration_ned_m_s2 == (0.1, 0.0, 0.0)


def test_a_stale_arm_holds_its_last_folded_angle_never_the_unfolded_one() -> None:
    step = ControlStep(VehicleParams(), ControlParams(), OffboardParams(), _mission())
    fold = math.radians(30.0)
    out = step.step(0.0, _pose(0.0, HEADING), _arms(0.0, fold), (True, True), _ref(0.0), None)
    assert out.beta_rad == pytest.approx((HALF - fold, HALF - fold))
    stale = dataclasses.replace(_arms(DT, 0.0), valid=(False, True))  # arm 2's IMU gone, arm 4 opened
    out = step.step(DT, _pose(DT, HEADING), stale, (False, True), _ref(DT), None)
    assert out.beta_rad == pytest.approx((HALF - fold, HALF))
    out = step.step(2 * DT, _pose(2 * DT, HEADING), None, (False, False), _ref(2 * DT), None)
    assert out.beta_rad == pytest.approx((HALF - fold, HALF))
    assert out.props is step.mass_properties((HALF - fold, HALF))


def test_attitude_mode_refuses_a_step_without_a_velocity_estimate() -> None:
    from squeeze_onboard.runtime.control_step import MissingInputError

    control = dataclasses.replace(ControlParams(), mode="attitude")
    step = ControlStep(VehicleParams(), control, OffboardParams(), _mission())
    with pytest.raises(MissingInputError, match="no velocity estimate"):
        step.step(0.0, _pose(0.0, HEADING), _arms(0.0, 0.0), (True, True), _ref(0.0), None)
    moving = step.step(DT, _pose(DT, HEADING), _arms(DT, 0.0), (True, True), _ref(DT), np.array([0.5, 0, 0]))
    assert moving.setpoint is not None and moving.setpoint.thrust_normalised is not None
