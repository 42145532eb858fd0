"""The mock flying the real physics in-process (sim time, no sockets): takeoff, hold, failsafes, SQZGEOM."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.autopilot import MockAutopilot
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.squeeze_fw import decode_sqzgeom
from squeeze_onboard.model.geometry import mass_properties
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.model.rotations import quat_conjugate, quat_multiply
from squeeze_onboard.sim import PhysicsParams, Simulation, World
from tests.mockpx4.helpers import command, from_client, origin_message, settled, squeeze_airframe, vision_of

AP_DT_S = 1.0 / 250.0


class Flight:
    def __init__(self, firmware: str = "px4", origin: bool = True) -> None:
        self.vehicle = VehicleParams()
        self.sim = Simulation(
            self.vehicle, PhysicsParams(), World("open", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.0, ())
        )
        self.ap = MockAutopilot(
            settled(AutopilotParams(firmware=firmware)),  # type: ignore[arg-type]
            seed=3,
            airframe=squeeze_airframe(),
        )
        self.link = self.ap.add_link("test")
        if origin:  # a global origin (SET_GPS_GLOBAL_ORIGIN): Hold and Takeoff fly indoors
            self.ap.handle_message(self.link, origin_message(), 0.0)
        self.steps = round(AP_DT_S / self.sim.dt_s)
        self.vision = True
        self.max_tilt_rad = 0.0

    @property
    def t(self) -> float:
        return self.sim.time_s

    def send(self, msg: object) -> object:
        self.ap.handle_message(self.link, msg, self.t)
        return next((m for m in self.ap.drain(self.link) if m.get_type() == "COMMAND_ACK"), None)

    def fly(
        self, seconds: float, until: Callable[[], bool] | None = None, each: Callable[[], None] | None = None
    ) -> bool:
        end = self.t + seconds
        while self.t < end:
            state = self.sim.state
            if self.vision:
                self.ap.handle_message(self.link, vision_of(state, self.t), self.t)
            if each is not None:
                each()
            self.sim.command_motors(self.ap.step(self.t, state))
            self.sim.step(self.steps)
            self.ap.drain(self.link)
            R_z = 1.0 - 2.0 * (state.quat_wxyz[1] ** 2 + state.quat_wxyz[2] ** 2)
            self.max_tilt_rad = max(self.max_tilt_rad, math.acos(min(1.0, R_z)))
            if until is not None and until():
                return True
        return until is None


def _takeoff(f: Flight) -> None:
    f.fly(0.3)
    assert f.send(command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    assert f.send(command(mav.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]


@pytest.mark.parametrize("firmware", ["px4", "squeeze"])
def test_takeoff_hold_and_vision_loss_failsafe_landing(firmware: str) -> None:
    f = Flight(firmware)
    ground_z = f.sim.state.position_ned_m[2]
    _takeoff(f)
    assert f.fly(8.0, until=lambda: f.ap.mode is FlightMode.HOLD), "takeoff never completed"
    f.fly(2.0)
    target_z = ground_z - f.ap.params.get("MIS_TAKEOFF_ALT")
    truth = f.sim.state
    assert truth.position_ned_m[2] == pytest.approx(target_z, abs=0.15)
    assert float(np.linalg.norm(truth.position_ned_m[0:2])) < 0.15
    assert f.max_tilt_rad < math.radians(10.0)
    # The app's mocap forwarding stops: no position estimate, so PX4 can only descend.
    f.vision = False
    assert f.fly(15.0, until=lambda: not f.ap.armed), "never landed and disarmed"
    truth = f.sim.state
    assert f.ap.failsafe is False and truth.on_ground and not truth.crashed
    assert truth.position_ned_m[2] == pytest.approx(ground_z, abs=0.03)


def test_offboard_position_setpoints_move_the_vehicle_and_the_estimate_tracks_truth() -> None:
    f = Flight()
    _takeoff(f)
    assert f.fly(8.0, until=lambda: f.ap.mode is FlightMode.HOLD)
    target = (1.0, -0.5, -2.0)

    def stream() -> None:
        f.ap.handle_message(
            f.link,
            from_client(
                mav.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 2552, *target, 0, 0, 0, 0, 0, 0, 0.0, 0.0
                )
            ),
            f.t,
        )
        truth, est = f.sim.state, f.ap.estimate
        dq = quat_multiply(quat_conjugate(truth.quat_wxyz), est.quat_wxyz)
        errors["attitude_rad"] = max(errors["attitude_rad"], 2.0 * math.acos(min(1.0, abs(float(dq[0])))))
        errors["position_m"] = max(
            errors["position_m"], float(np.linalg.norm(truth.position_ned_m - est.position_ned_m))
        )

    errors = {"attitude_rad": 0.0, "position_m": 0.0}
    stream()
    assert f.send(command(mav.MAV_CMD_DO_SET_MODE, 129.0, 6.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    f.fly(8.0, each=stream)
    np.testing.assert_allclose(f.sim.state.position_ned_m, target, atol=0.15)
    assert f.ap.mode is FlightMode.OFFBOARD
    assert f.max_tilt_rad > math.radians(7.0)  # a real manoeuvre, which biases the accelerometer
    assert errors["attitude_rad"] < math.radians(1.5)  # EKF2-like attitude accuracy
    assert errors["position_m"] < 0.03


def _sqzgeom(vehicle: VehicleParams, beta: float) -> object:
    return _sqzgeom_pair(vehicle, beta, beta)


def test_sqzgeom_is_used_while_fresh_then_falls_back_to_nominal() -> None:
    f = Flight("squeeze")
    loop = f.ap._squeeze
    assert loop is not None
    folded = math.radians(50.0)
    f.ap.handle_message(f.link, _sqzgeom(f.vehicle, folded), f.t)
    J, cam = loop.current_model(f.t)
    np.testing.assert_allclose(J, mass_properties(f.vehicle, folded, folded).inertia_kg_m2, rtol=1e-6)
    assert not np.allclose(cam, loop.nominal_cam)
    f.fly(0.25, until=None)
    J, cam = loop.current_model(f.t)
    np.testing.assert_array_equal(J, loop.nominal_inertia)
    np.testing.assert_array_equal(cam, loop.nominal_cam)


def test_sqzgeom_validation_names_the_problem() -> None:
    good = [1.0, 1.2, 0.0, 0.0, 0.0, 0.004, 0.004, 0.007, 0.0, 0.0, 0.0]
    decode_sqzgeom("SQZGEOM", 1, good, 0.0)
    with pytest.raises(ValueError, match="array_id 2"):
        decode_sqzgeom("SQZGEOM", 2, good, 0.0)
    with pytest.raises(ValueError, match="positive definite"):
        decode_sqzgeom("SQZGEOM", 1, [*good[:5], -0.004, *good[6:]], 0.0)
    with pytest.raises(ValueError, match="beta"):
        decode_sqzgeom("SQZGEOM", 1, [4.0, *good[1:]], 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        decode_sqzgeom("SQZGEOM", 1, [math.nan, *good[1:]], 0.0)
    with pytest.raises(ValueError, match="needs 11"):
        decode_sqzgeom("SQZGEOM", 1, good[:5], 0.0)


def test_velocity_and_yaw_setpoints_mask_2503() -> None:
    f = Flight()
    _takeoff(f)
    assert f.fly(8.0, until=lambda: f.ap.mode is FlightMode.HOLD)

    def stream() -> None:
        f.ap.handle_message(
            f.link,
            from_client(
                mav.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 2503, 0, 0, 0, 0.5, 0.0, 0.0, 0, 0, 0, math.pi / 2, 0.0
                )
            ),
            f.t,
        )

    stream()
    assert f.send(command(mav.MAV_CMD_DO_SET_MODE, 129.0, 6.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    f.fly(4.0, each=stream)
    truth = f.sim.state
    assert truth.velocity_ned_m_s[0] == pytest.approx(0.5, abs=0.1)
    assert abs(truth.velocity_ned_m_s[1]) < 0.1 and abs(truth.velocity_ned_m_s[2]) < 0.1
    w, x, y, z = truth.quat_wxyz
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    assert yaw == pytest.approx(math.pi / 2, abs=0.05)


@pytest.mark.parametrize("firmware", ["px4", "squeeze"])
def test_attitude_target_with_the_thrust_model_hover_thrust_holds_height(firmware: str) -> None:
    """The app's conversion (ThrustModel.normalized(m g)) must really hover the simulated vehicle."""
    f = Flight(firmware)
    _takeoff(f)
    assert f.fly(8.0, until=lambda: f.ap.mode is FlightMode.HOLD)
    f.fly(1.0)
    hover = f.ap.thrust_model.normalized(f.vehicle.total_mass_kg * 9.81)

    def stream() -> None:
        f.ap.handle_message(
            f.link,
            from_client(
                mav.MAVLink_set_attitude_target_message(
                    0, 1, 1, 0b111, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, hover
                )
            ),
            f.t,
        )

    stream()
    assert f.send(command(mav.MAV_CMD_DO_SET_MODE, 129.0, 6.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    z0 = f.sim.state.position_ned_m[2]
    v0 = f.sim.state.velocity_ned_m_s[2]
    f.fly(1.5, each=stream)
    # Open-loop in height: a 1 % thrust error would be 0.1 m/s^2, i.e. 0.11 m drift over 1.5 s.
    assert f.sim.state.position_ned_m[2] - z0 - v0 * 1.5 == pytest.approx(0.0, abs=0.12)
    assert f.max_tilt_rad < math.radians(10.0)


def test_squeeze_firmware_with_sqzgeom_flies_through_the_gap() -> None:
    """The paper's scenario on the mock: offboard through the 0.30 m gap, arms fold, SQZGEOM streamed."""
    from squeeze_onboard.sim import load_world

    f = Flight("squeeze")
    f.sim = Simulation(f.vehicle, PhysicsParams(), load_world("gap"))
    world = f.sim.world
    f.ap.params.set("MIS_TAKEOFF_ALT", -world.start_ned_m[2])
    loop = f.ap._squeeze
    assert loop is not None
    min_beta = [math.pi, math.pi]

    def stream() -> None:
        st = f.sim.state
        min_beta[0], min_beta[1] = min(min_beta[0], st.beta_rad[0]), min(min_beta[1], st.beta_rad[1])
        f.ap.handle_message(
            f.link, _sqzgeom_pair(f.vehicle, float(st.beta_rad[0]), float(st.beta_rad[1])), f.t
        )
        f.ap.handle_message(
            f.link,
            from_client(
                mav.MAVLink_set_position_target_local_ned_message(
                    0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 2552, *world.goal_ned_m, 0, 0, 0, 0, 0, 0, 0.0, 0.0
                )
            ),
            f.t,
        )
        if loop.fresh(f.t):
            fresh_samples.append(1)

    fresh_samples: list[int] = []
    _takeoff(f)
    assert f.fly(8.0, until=lambda: f.ap.mode is FlightMode.HOLD)
    stream()
    assert f.send(command(mav.MAV_CMD_DO_SET_MODE, 129.0, 6.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    f.fly(10.0, each=stream)
    truth = f.sim.state
    assert not truth.crashed
    np.testing.assert_allclose(truth.position_ned_m, world.goal_ned_m, atol=0.15)
    assert max(min_beta) < math.radians(60.0)  # both arms folded in the gap (0.30 m < 0.41 m)
    assert loop.samples_accepted > 100 and fresh_samples


def _sqzgeom_pair(vehicle: VehicleParams, beta1: float, beta2: float) -> object:
    props = mass_properties(vehicle, beta1, beta2)
    J = props.inertia_kg_m2
    data = [beta1, beta2, *props.cg_m, J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[1, 2], J[2, 0]]
    return from_client(
        mav.MAVLink_debug_float_array_message(0, b"SQZGEOM", 1, data + [0.0] * (58 - len(data)))
    )
