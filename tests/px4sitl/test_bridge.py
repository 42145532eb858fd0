"""squeeze-sim as PX4 SITL's simulator: the HIL codec, the generated airframe, and real PX4 flying on it."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from squeeze_onboard.model.params import GRAVITY_M_S2, VehicleParams
from squeeze_onboard.px4sitl import hil
from squeeze_onboard.px4sitl.airframe import airframe_params, airframe_text, hover_thrust
from squeeze_onboard.px4sitl.launcher import Px4Install
from squeeze_onboard.px4sitl.params import Px4SitlParams

from .offboard_client import MAV_CMD_NAV_LAND, hover_in_offboard, px4_on_our_physics, tilt_rad


# ---------------------------------------------------------------- the codec (no PX4 needed)
def _yaw_quat(yaw_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2))


def test_a_north_vector_seen_from_a_vehicle_facing_east_points_to_its_left() -> None:
    x, y, z = hil.world_to_body(_yaw_quat(math.pi / 2), (1.0, 0.0, 0.0))
    assert (x, y, z) == pytest.approx((0.0, -1.0, 0.0), abs=1e-12)


def test_world_to_body_inverts_the_rotation_the_quaternion_describes() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        w, x, y, z = q
        r_body_to_ned = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        v_body = rng.normal(size=3)
        back = hil.world_to_body(q, r_body_to_ned @ v_body)
        assert back == pytest.approx(tuple(v_body), abs=1e-12)


def test_pressure_follows_the_standard_atmosphere() -> None:
    assert hil.pressure_hpa(0.0) == pytest.approx(1013.25)
    # ISA: 1 hPa is about 8.3 m near sea level; Tempe's 360 m is about 970.6 hPa
    assert hil.pressure_hpa(360.0) == pytest.approx(970.6, abs=0.2)
    assert hil.pressure_hpa(0.0) - hil.pressure_hpa(8.3) == pytest.approx(1.0, abs=0.02)


def test_motor_outputs_map_to_thrust_on_the_motor_curve() -> None:
    idle, top, c = 0.15, 6.0, 0.3
    assert hil.motor_thrusts_n([0.5] * 4, False, idle, top, c) == (0.0,) * 4
    thrust = hil.motor_thrusts_n([0.0, 1.0, 0.5, float("nan")], True, idle, top, c)
    assert thrust[0] == pytest.approx(idle)
    assert thrust[1] == pytest.approx(top)
    assert thrust[2] == pytest.approx(idle + (top - idle) * (0.7 * 0.5 + 0.3 * 0.25))
    assert thrust[3] == pytest.approx(idle)  # a NaN output is a stopped command, never a NaN thrust
    assert hil.motor_thrusts_n([2.0, -1.0], True, idle, top, c) == pytest.approx((top, idle, idle, idle))


def test_the_sensor_schedule_carries_mag_and_baro_at_their_rates() -> None:
    sched = hil.SensorSchedule.from_params(
        Px4SitlParams(imu_rate_hz=250.0, mag_rate_hz=50.0, baro_rate_hz=25.0)
    )
    fields = [sched.fields(i) for i in range(50)]
    assert all(f & hil.FIELDS_ACCEL == hil.FIELDS_ACCEL and f & hil.FIELDS_GYRO for f in fields)
    assert sum(bool(f & hil.FIELDS_MAG) for f in fields) == 10
    assert sum(bool(f & hil.FIELDS_BARO) for f in fields) == 5


# ---------------------------------------------------------------- the airframe
def _file_params(text: str) -> dict[str, float]:
    return {m[1]: float(m[2]) for m in re.finditer(r"^param set-default (\w+) (\S+)$", text, re.M)}


def test_the_airframe_is_the_paper_plus_frame_about_the_unfolded_cg() -> None:
    v = VehicleParams()
    params = _file_params(airframe_text(v, Px4SitlParams()))
    assert params["CA_ROTOR_COUNT"] == 4
    px = [params[f"CA_ROTOR{i}_PX"] for i in range(4)]
    py = [params[f"CA_ROTOR{i}_PY"] for i in range(4)]
    # motor 1 ahead, arm 2 left (FRD -y), motor 3 behind, arm 4 right, l = 0.125 m from the hinge centre
    assert px[0] > 0.1 and px[2] < -0.1 and py[1] < -0.1 and py[3] > 0.1
    assert py[1] == pytest.approx(-py[3]) and abs(py[0]) < 1e-9
    # about the CG: the mass-weighted rotor positions (point masses at the tips) sum to -M c
    assert px[0] - px[2] == pytest.approx(2 * v.arm_length_m, abs=1e-4)
    km = [params[f"CA_ROTOR{i}_KM"] for i in range(4)]
    assert km == pytest.approx([-v.yaw_moment_coeff_m, v.yaw_moment_coeff_m] * 2)
    assert [params[f"PWM_MAIN_FUNC{i}"] for i in range(1, 5)] == [101, 102, 103, 104]
    assert params["EKF2_EV_CTRL"] == 15 and params["EKF2_HGT_REF"] == 3 and params["EKF2_GPS_CTRL"] == 0


def test_hover_thrust_balances_the_weight_on_the_linear_thrust_curve() -> None:
    v = VehicleParams()
    u = hover_thrust(v)
    per_motor = v.motor_thrust_min_n + (v.motor_thrust_max_n - v.motor_thrust_min_n) * u
    assert 4 * per_motor == pytest.approx(v.total_mass_kg * GRAVITY_M_S2, rel=2e-3)
    with pytest.raises(ValueError, match="cannot hover"):
        hover_thrust(VehicleParams(center_mass_kg=5.0))


def test_every_airframe_value_is_finite_and_written_once() -> None:
    names = [n for n, _ in airframe_params(VehicleParams(), Px4SitlParams())]
    assert len(names) == len(set(names))
    text = airframe_text(VehicleParams(), Px4SitlParams())
    assert text.count("rc.mc_defaults") == 1 and "nan" not in text.lower()


# ---------------------------------------------------------------- real PX4 flying our physics
@pytest.mark.integration
@pytest.mark.slow
def test_real_px4_hovers_our_physics_on_vision_and_lands(px4_install: Px4Install) -> None:
    """PX4 (none_squeeze) boots on our sensors, fuses vision, takes OFFBOARD, hovers, auto-disarms."""
    # the simulator's mocap relay feeds PX4's EKF2 (as a lab's relay would); the client only flies
    with px4_on_our_physics(px4_install) as (runner, client, errors):
        hover = hover_in_offboard(runner, client, hover_s=0.0)
        tilts: list[float] = []
        heights: list[float] = []
        for _ in range(80):  # 8 s at the hover setpoint
            client.run_for(0.1, hover)
            tilts.append(tilt_rad(runner.state))
            heights.append(-float(runner.state.position_ned_m[2]))
        assert not errors, errors
        assert heights[-1] == pytest.approx(-hover[2], abs=0.1)
        assert max(tilts[20:]) < math.radians(10.0), f"hover tilt up to {math.degrees(max(tilts)):.1f} deg"
        assert not runner.state.crashed
        client.command(MAV_CMD_NAV_LAND)
        client.wait(lambda: not client.armed(), 40.0, None, "landed and auto-disarmed")
        assert runner.actuator_timeouts < runner.ticks * 0.01


def test_the_geometry_only_airframe_keeps_the_vehicle_and_drops_the_indoor_set_up() -> None:
    from squeeze_onboard.px4sitl.airframe import geometry_only

    full = _file_params(airframe_text(VehicleParams(), Px4SitlParams()))
    geometry = _file_params(geometry_only(airframe_text(VehicleParams(), Px4SitlParams())))
    assert "EKF2_EV_CTRL" in full and "EKF2_EV_CTRL" not in geometry and "COM_RC_IN_MODE" not in geometry
    assert {k: v for k, v in full.items() if k.startswith("CA_")} == {
        k: v for k, v in geometry.items() if k.startswith("CA_")
    }
    assert geometry["MPC_THR_HOVER"] == full["MPC_THR_HOVER"]
