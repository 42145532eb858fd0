"""Mode encoding (PX4_FACTS values), thrust model round trips, parameter wire encoding."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from squeeze_onboard.mockpx4.modes import FlightMode, base_mode
from squeeze_onboard.mockpx4.parameters import (
    PARAM_TYPE_INT32,
    PARAM_TYPE_REAL32,
    ParamDef,
    ParamRejectedError,
    ParamStore,
    int32_to_wire,
    wire_to_int32,
)
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.thrust_model import ThrustModel, esc_from_normalized, motor_curve
from squeeze_onboard.model.params import GRAVITY_M_S2, VehicleParams


@pytest.mark.parametrize(
    ("mode", "custom_mode"),
    [
        (FlightMode.OFFBOARD, 393216),
        (FlightMode.POSCTL, 196608),
        (FlightMode.HOLD, 50593792),
        (FlightMode.TAKEOFF, 33816576),
        (FlightMode.LAND, 100925440),
        (FlightMode.RTL, 84148224),
    ],
)
def test_custom_mode_matches_px4(mode: FlightMode, custom_mode: int) -> None:
    assert mode.custom_mode == custom_mode
    assert FlightMode.from_custom_mode(custom_mode) is mode


def test_every_mode_round_trips_and_bad_modes_are_named() -> None:
    for mode in FlightMode:
        assert FlightMode.from_custom_mode(mode.custom_mode) is mode
    with pytest.raises(ValueError, match="main mode 9"):
        FlightMode.from_main_sub(9, 0)
    with pytest.raises(ValueError, match="sub mode 42"):
        FlightMode.from_main_sub(4, 42)
    assert base_mode(False) == 1 and base_mode(True) == 129


@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_thrust_model_round_trip(u: float, fac: float, curve: float) -> None:
    model = ThrustModel(4, 0.15, 6.0, fac, curve)
    assert model.normalized(model.thrust_n(u)) == pytest.approx(u, abs=1e-9)


def test_matching_thr_mdl_fac_linearises_the_motor() -> None:
    v = VehicleParams()  # the physics' motors: the mock's defaults must describe them
    p = AutopilotParams()
    assert (p.motor_thrust_idle_n, p.motor_thrust_max_n) == (v.motor_thrust_min_n, v.motor_thrust_max_n)
    model = ThrustModel(4, p.motor_thrust_idle_n, p.motor_thrust_max_n, 0.3, 0.3)
    span = v.motor_thrust_max_n - v.motor_thrust_min_n
    for u in (0.0, 0.25, 0.5, 1.0):
        assert model.thrust_n(u) == pytest.approx(4 * (v.motor_thrust_min_n + span * u))
    # With a mismatched THR_MDL_FAC the response bends (the motor's curve shows through).
    bent = ThrustModel(4, p.motor_thrust_idle_n, p.motor_thrust_max_n, 0.0, 0.3)
    assert bent.thrust_n(0.5) < model.thrust_n(0.5)
    # The ESC inverse really inverts PX4's model: (1 - a) s + a s^2 = u.
    s = esc_from_normalized(0.4, 0.3)
    assert motor_curve(s, 0.3) == pytest.approx(0.4)
    hover = model.normalized(v.total_mass_kg * GRAVITY_M_S2)
    assert 0.3 < hover < 0.6


def test_thrust_model_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="thr_mdl_fac"):
        ThrustModel(4, 0.1, 6.0, 1.5, 0.3)
    with pytest.raises(ValueError, match="motor_thrust_idle_n"):
        ThrustModel(4, 7.0, 6.0, 0.3, 0.3)


@given(st.integers(-(2**31), 2**31 - 1))
def test_int_params_are_bytewise_on_the_wire(value: int) -> None:
    wire = int32_to_wire(value)
    if math.isfinite(wire):  # NaN patterns cannot be compared as floats, only round-tripped
        assert wire_to_int32(wire) == value


def test_param_store_types_ranges_and_change_count() -> None:
    store = ParamStore(
        [ParamDef("A_INT", PARAM_TYPE_INT32, 3, "", 0, 10), ParamDef("B_F", PARAM_TYPE_REAL32, 0.5)]
    )
    version = store.version
    assert store.wire_value("A_INT") == int32_to_wire(3)
    assert store.wire_value("A_INT") != 3.0  # bytewise, not a numeric cast
    store.set_from_wire("A_INT", int32_to_wire(7), PARAM_TYPE_INT32)
    assert store.get("A_INT") == 7 and store.version == version + 1
    with pytest.raises(ParamRejectedError, match="is INT32"):
        store.set_from_wire("A_INT", 7.0, PARAM_TYPE_REAL32)
    with pytest.raises(ParamRejectedError, match="outside"):
        store.set("A_INT", 11)
    with pytest.raises(ParamRejectedError, match="not finite"):
        store.set("B_F", math.nan)
    with pytest.raises(ParamRejectedError, match="unknown"):
        store.set("NOPE", 1.0)
    assert store.get("A_INT") == 7 and store.get("B_F") == 0.5
