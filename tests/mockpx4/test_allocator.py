"""PX4-style allocation: the effectiveness model is eq. (cam); geometry updates take effect while armed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.allocator import (
    NO_SATURATION,
    ControlAllocator,
    RotorGeometry,
    effectiveness_matrix,
)
from squeeze_onboard.mockpx4.parameters import PARAM_TYPE_REAL32
from squeeze_onboard.mockpx4.px4control import RateControl, RateGains
from squeeze_onboard.model.geometry import ROTOR_YAW_SIGNS, allocation_matrix_from_positions, mass_properties
from squeeze_onboard.model.params import VehicleParams
from tests.mockpx4.helpers import Bench, command, from_client

CT = 6.5


def rotors_for(vehicle: VehicleParams, beta1: float, beta2: float) -> tuple[RotorGeometry, ...]:
    props = mass_properties(vehicle, beta1, beta2)
    return tuple(
        RotorGeometry(
            tuple(float(v) for v in props.rotor_positions_cg_m[i]),
            (0.0, 0.0, -1.0),
            CT,
            float(ROTOR_YAW_SIGNS[i]) * vehicle.yaw_moment_coeff_m,
        )  # type: ignore[arg-type]
        for i in range(4)
    )


@pytest.mark.parametrize("betas", [(math.pi / 2, math.pi / 2), (math.radians(40), math.radians(60))])
def test_effectiveness_is_the_papers_cam(betas: tuple[float, float]) -> None:
    v = VehicleParams()
    b = effectiveness_matrix(rotors_for(v, *betas))
    cam = allocation_matrix_from_positions(
        mass_properties(v, *betas).rotor_positions_cg_m, v.yaw_moment_coeff_m
    )
    # PX4 rows (roll, pitch, yaw moment, Fz) vs the paper's (tau1, tau2, tau3, f); Fz points down.
    np.testing.assert_allclose(b[0:3], CT * cam[1:4], atol=1e-12)
    np.testing.assert_allclose(b[5], -CT * cam[0], atol=1e-12)
    np.testing.assert_allclose(b[3:5], 0.0, atol=1e-12)


def test_allocation_produces_only_the_demanded_axis() -> None:
    alloc = ControlAllocator(rotors_for(VehicleParams(), math.pi / 2, math.pi / 2))
    hover = alloc.allocate(np.zeros(3), 0.45)
    np.testing.assert_allclose(hover, 0.45, atol=1e-12)
    for axis in range(3):
        demand = np.zeros(3)
        demand[axis] = 0.1
        u = alloc.allocate(demand, 0.45)
        wrench = alloc.effectiveness @ (u - hover)
        others = [i for i in range(3) if i != axis]
        assert wrench[axis] > 0.0
        np.testing.assert_allclose(wrench[others], 0.0, atol=1e-9)
        assert wrench[5] == pytest.approx(0.0, abs=1e-9)  # thrust unchanged


def test_desaturation_keeps_outputs_in_range_and_roll_sign() -> None:
    alloc = ControlAllocator(rotors_for(VehicleParams(), math.pi / 2, math.pi / 2))
    u = alloc.allocate(np.array([1.0, 0.0, 1.0]), 0.95)
    assert np.all((u >= 0.0) & (u <= 1.0))
    wrench = alloc.effectiveness @ u
    assert wrench[0] > 0.0  # roll kept (priority over yaw); thrust reduced, never increased
    assert -wrench[5] / CT <= 4 * 0.95 + 1e-9


def test_saturation_feedback_names_the_axis_and_sense_the_mixer_cut() -> None:
    """PX4's control_allocator_status as the rate loop reads it: nothing while the torque is achieved; with
    both arms at the stop a nose-right (+) yaw demand the folded frame cannot give is flagged positive,
    and the same demand nose-left, which it can give, is not flagged at all."""
    v = VehicleParams()
    unfolded = ControlAllocator(rotors_for(v, math.pi / 2, math.pi / 2))
    folded = ControlAllocator(rotors_for(v, v.beta_folded_rad, v.beta_folded_rad))
    for alloc in (unfolded, folded):
        demand = np.array([0.05, -0.05, 0.1])
        u = alloc.allocate(demand, 0.45)
        np.testing.assert_allclose(alloc.allocated_torque(u), demand, atol=1e-9)
        assert alloc.saturation(demand, u) == NO_SATURATION
    for alloc in (unfolded, folded):
        demand = np.array([0.0, 0.0, 0.8])
        positive, negative = alloc.saturation(demand, alloc.allocate(demand, 0.45))
        assert positive == (False, False, True) and negative == (False, False, False)
        positive, negative = alloc.saturation(-demand, alloc.allocate(-demand, 0.45))
        assert positive[2] is False and negative[2] is True
    demand = np.array([0.0, 0.0, 0.3])
    u = folded.allocate(demand, 0.45)
    assert folded.allocated_torque(u)[2] < 0.5 * demand[2]  # the weak side: cut
    assert folded.saturation(demand, u) == ((False, False, True), (False, False, False))
    u = folded.allocate(-demand, 0.45)
    assert folded.saturation(-demand, u) == NO_SATURATION  # the strong side: delivered


def test_rate_integrator_does_not_wind_up_into_a_saturated_sense() -> None:
    """PX4 RateControl::updateIntegral: an axis saturated positive keeps integrating negative errors only
    (it unwinds), and one saturated negative keeps integrating positive ones."""
    gains = RateGains((0.15, 0.15, 0.2), (0.2, 0.2, 0.1), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.3, 0.3, 0.3))
    zero = np.zeros(3)
    wanted = np.array([0.0, 0.0, 1.0])  # 1 rad/s more nose-right yaw than the vehicle turns

    def integral_after(error: np.ndarray, positive: tuple[bool, bool, bool], steps: int = 100) -> float:
        rc = RateControl()
        for _ in range(steps):
            rc.update(gains, zero, error, 0.01, landed=False, saturation_positive=positive)
        return float(rc.update(gains, zero, zero, 0.01, landed=False, saturation_positive=positive)[2])

    free = integral_after(wanted, (False, False, False))
    assert free == pytest.approx(0.1 * 1.0 * 1.0 * (1.0 - (1.0 / math.radians(400.0)) ** 2), rel=1e-6)
    assert integral_after(wanted, (False, False, True)) == 0.0
    assert integral_after(-wanted, (False, False, True)) == pytest.approx(-free, rel=1e-6)
    rc = RateControl()
    for _ in range(100):
        rc.update(gains, zero, -wanted, 0.01, landed=False, saturation_negative=(False, False, True))
    assert float(rc.update(gains, zero, zero, 0.01, landed=False)[2]) == 0.0


def test_singular_geometry_is_refused_and_previous_kept() -> None:
    alloc = ControlAllocator(rotors_for(VehicleParams(), math.pi / 2, math.pi / 2))
    before = alloc.mix.copy()
    line = tuple(RotorGeometry((0.1 * i, 0.0, 0.0)) for i in range(4))  # no roll authority
    with pytest.raises(ValueError, match="singular"):
        alloc.update_geometry(line)
    np.testing.assert_array_equal(alloc.mix, before)


def _param_set(name: str, value: float) -> object:
    return from_client(mav.MAVLink_param_set_message(1, 1, name.encode(), value, PARAM_TYPE_REAL32))


def _send_geometry(bench: Bench, rotors: tuple[RotorGeometry, ...]) -> None:
    for i, rotor in enumerate(rotors):
        for axis, value in zip("XYZ", rotor.position_frd_m, strict=True):
            bench.send(_param_set(f"CA_ROTOR{i}_P{axis}", value))


def test_ca_rotor_update_while_armed_rebuilds_the_matrix() -> None:
    bench = Bench()
    v = VehicleParams()
    bench.run(1.5)  # past the first second after boot, in which PX4's modules see no parameter change
    assert bench.ack(command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)).result == mav.MAV_RESULT_ACCEPTED
    bench.run(1.1)  # a quiet second
    before = bench.ap.allocator.effectiveness.copy()
    folded = rotors_for(v, math.radians(35), math.radians(35))
    _send_geometry(bench, folded)
    bench.run(0.008)
    assert bench.ap.armed
    np.testing.assert_allclose(bench.ap.allocator.effectiveness, effectiveness_matrix(folded), atol=1e-6)
    assert not np.allclose(bench.ap.allocator.effectiveness, before)
    echoes = [m for m in bench.take("PARAM_VALUE") if m.param_id.startswith("CA_ROTOR")]
    assert len(echoes) == 12 and all(m.param_type == PARAM_TYPE_REAL32 for m in echoes)


def test_a_geometry_streamed_faster_than_once_a_second_reaches_the_allocation_a_second_apart() -> None:
    """PX4's allocator takes the burst's first two sets, then the values of one instant a second."""
    bench = Bench()
    v = VehicleParams()
    bench.run(2.5)
    folds_deg = [80, 70, 60, 50, 40]  # one set every 0.1 s
    for deg in folds_deg:
        _send_geometry(bench, rotors_for(v, math.radians(deg), math.radians(deg)))
        bench.run(0.1)
    def folded(deg: float) -> np.ndarray:
        return effectiveness_matrix(rotors_for(v, math.radians(deg), math.radians(deg)))

    np.testing.assert_allclose(bench.ap.allocator.effectiveness, folded(70), atol=1e-6)  # the burst's 2nd
    bench.run(0.55)  # one second after the first set: the latest values (40 deg) are taken
    np.testing.assert_allclose(bench.ap.allocator.effectiveness, folded(40), atol=1e-6)


def test_rate_gain_k_scales_the_rate_loop_while_armed() -> None:
    bench = Bench()
    bench.run(0.3)
    bench.ack(command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0))
    bench.run(1.1)
    p0 = bench.ap.rate_gains().p
    bench.send(_param_set("MC_ROLLRATE_K", 2.0))
    bench.run(0.008)
    g = bench.ap.rate_gains()
    assert g.p[0] == pytest.approx(2.0 * p0[0]) and g.p[1] == pytest.approx(p0[1])
    assert g.i[0] == pytest.approx(2.0 * bench.ap.params.get("MC_ROLLRATE_I"))


def test_a_rotor_with_weak_effectiveness_does_not_set_a_desaturation_gain() -> None:
    """Real PX4's own log (a landed SQUEEZE, passageway seed 2): at thrust 0.001 with a small roll and
    pitch demand PX4 put out (0.002, 0.002, 0, 0). Desaturating along roll, rotors 1 and 3 (entries
    below 0.2) must not set the gain: with them, the gain explodes and one motor is driven to 0.56."""
    xy_km = (
        (0.1258, 0.0001, -0.016),
        (-0.0009, -0.1243, 0.016),
        (-0.1242, 0.0001, -0.016),
        (-0.0057, 0.1231, 0.016),
    )
    alloc = ControlAllocator(tuple(RotorGeometry((x, y, 0.0), moment_ratio_m=km) for x, y, km in xy_km))
    u = alloc.allocate(np.array([0.024406308, 0.021873599, -0.0005197338]), 0.001)
    np.testing.assert_allclose(u, [0.002, 0.002, 0.0, 0.0], atol=2e-4)
