"""The mock split into PX4's modules: a closed-loop OFFBOARD flight (arm, climb, offboard loss and the
failsafe's Hold, a commanded landing, the auto-disarm) replayed in-process, with what every cycle sent
checked against the state the modules hold; the topics' form; and the sizes the split is for."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4 import topics
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.px4control import RateGains
from squeeze_onboard.mockpx4.thrust_model import ThrustModel
from tests.mockpx4.helpers import command, from_client, vision_of
from tests.mockpx4.test_closed_loop import AP_DT_S, Flight

MOCK_DIR = Path(__file__).resolve().parents[2] / "squeeze_onboard" / "mockpx4"
CLIMB_Z_M = -1.0  # offboard position setpoint [m NED]
SETPOINTS_UNTIL_S = 6.0  # the client stops streaming here: offboard loss
LAND_AT_S = 9.0  # NAV_LAND from Hold
FLIGHT_S = 16.0
MAX_FUNCTION_LINES = 60
MAX_STATE_FIELDS = 15
# Known exceptions: a parameter table is data, not logic; the squeeze firmware loop predates the split.
SIZE_EXCEPTIONS = {"px4_params.py:px4_param_defs", "squeeze_fw.py:SqueezeAttitudeLoop"}


def _position_target(z_ned_m: float) -> Any:
    return from_client(
        mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 2552, 0.0, 0.0, z_ned_m, 0, 0, 0, 0, 0, 0, 0.0, 0.0
        )
    )


@dataclasses.dataclass
class Cycle:
    t_s: float
    armed: bool
    mode: FlightMode
    landed: bool
    failsafe: bool
    motors_n: np.ndarray
    truth_z_ned_m: float
    sent: list[Any]


def _replay(firmware: str) -> tuple[Flight, list[Cycle], list[Any]]:
    """Arm in OFFBOARD on a fresh setpoint, climb, stop the setpoints (failsafe: Hold), land, disarm."""
    f = Flight(firmware)
    commands = {
        round(0.3 / AP_DT_S): command(mav.MAV_CMD_DO_SET_MODE, 129.0, 6.0),
        round(0.4 / AP_DT_S): command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0),
        round(LAND_AT_S / AP_DT_S): command(mav.MAV_CMD_NAV_LAND),
    }
    cycles: list[Cycle] = []
    acks: list[Any] = []
    k = 0
    while f.t < FLIGHT_S:
        t, state = f.t, f.sim.state
        f.ap.handle_message(f.link, vision_of(state, t), t)
        if 0.2 < t < SETPOINTS_UNTIL_S:
            f.ap.handle_message(f.link, _position_target(CLIMB_Z_M), t)
        if k in commands:
            f.ap.handle_message(f.link, commands[k], t)
        motors = f.ap.step(t, state)
        f.sim.command_motors(motors)
        f.sim.step(f.steps)
        sent = f.ap.drain(f.link)
        acks += [m for m in sent if m.get_type() == "COMMAND_ACK"]
        cycles.append(
            Cycle(
                t,
                f.ap.armed,
                f.ap.mode,
                f.ap.landed,
                f.ap.failsafe,
                motors,
                float(state.position_ned_m[2]),
                sent,
            )
        )
        k += 1
    return f, cycles, acks


@pytest.fixture(scope="module", params=["px4", "squeeze"])
def flight(request: pytest.FixtureRequest) -> tuple[Flight, list[Cycle], list[Any]]:
    return _replay(request.param)


def test_the_commands_are_answered_once_and_accepted(flight: tuple[Flight, list[Cycle], list[Any]]) -> None:
    _, _, acks = flight
    assert [(a.command, a.result) for a in acks] == [
        (mav.MAV_CMD_DO_SET_MODE, mav.MAV_RESULT_ACCEPTED),
        (mav.MAV_CMD_COMPONENT_ARM_DISARM, mav.MAV_RESULT_ACCEPTED),
        (mav.MAV_CMD_NAV_LAND, mav.MAV_RESULT_ACCEPTED),
    ]


def test_the_flight_goes_through_the_phases_in_order(flight: tuple[Flight, list[Cycle], list[Any]]) -> None:
    f, cycles, _ = flight
    armed = [c for c in cycles if c.armed]
    assert armed and armed[0].mode is FlightMode.OFFBOARD
    airborne = [c for c in armed if not c.landed]
    assert airborne, "never took off"
    lost = next(c for c in armed if c.mode is not FlightMode.OFFBOARD)
    assert SETPOINTS_UNTIL_S < lost.t_s < SETPOINTS_UNTIL_S + 1.0 + f.ap.params.get("COM_OF_LOSS_T")
    # The default loss action (Position) needs RC, which the mock has not; the origin gives a global
    # position, so PX4 falls back to Hold, not Land.
    assert lost.mode is FlightMode.HOLD and not lost.failsafe
    assert {c.mode for c in armed if c.t_s > LAND_AT_S} == {FlightMode.LAND}
    assert not cycles[-1].armed, "the failsafe landing never disarmed"
    texts = [m.text for c in cycles for m in c.sent if m.get_type() == "STATUSTEXT"]
    assert "Failsafe activated" in texts and texts[-1] == "Disarmed by landing"
    assert f.sim.state.on_ground and not f.sim.state.crashed


def test_the_climb_reaches_the_setpoint_and_the_estimate_tracks_truth(
    flight: tuple[Flight, list[Cycle], list[Any]],
) -> None:
    f, cycles, _ = flight
    # the height just before the setpoints stop: the offboard position loop's result
    heights = [c.truth_z_ned_m for c in cycles if SETPOINTS_UNTIL_S - 1.0 < c.t_s < SETPOINTS_UNTIL_S]
    assert heights and max(abs(z - CLIMB_Z_M) for z in heights) < 0.1
    est = f.ap.estimate
    assert float(np.linalg.norm(est.position_ned_m - f.sim.state.position_ned_m)) < 0.05


def test_every_cycle_sends_what_the_modules_hold(flight: tuple[Flight, list[Cycle], list[Any]]) -> None:
    f, cycles, _ = flight
    max_n = f.ap.p.motor_thrust_max_n
    for c in cycles:
        if not c.armed:
            assert not np.any(c.motors_n), c.t_s  # disarmed: motors off
        assert np.all(c.motors_n >= 0.0) and np.all(c.motors_n <= max_n + 1e-9), c.t_s
        for m in c.sent:
            kind = m.get_type()
            if kind == "HEARTBEAT":
                assert bool(m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED) == c.armed, c.t_s
                assert m.custom_mode == c.mode.custom_mode, c.t_s
                assert (m.system_status == mav.MAV_STATE_CRITICAL) == c.failsafe, c.t_s
            elif kind == "EXTENDED_SYS_STATE":
                assert (m.landed_state == mav.MAV_LANDED_STATE_ON_GROUND) == c.landed, c.t_s
            elif kind == "ESTIMATOR_STATUS" and c.landed:
                assert m.flags & mav.ESTIMATOR_CONST_POS_MODE, c.t_s


def test_the_replay_is_deterministic() -> None:
    _, first, _ = _replay("px4")
    _, again, _ = _replay("px4")
    assert len(first) == len(again)
    for a, b in zip(first, again, strict=True):
        assert np.array_equal(a.motors_n, b.motors_n), a.t_s
        assert [m.to_dict() for m in a.sent] == [m.to_dict() for m in b.sent], a.t_s


def test_topics_are_frozen_timestamped_messages() -> None:
    found = [
        obj
        for obj in vars(topics).values()
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == topics.__name__
    ]
    assert len(found) >= 5
    for cls in found:
        params = cls.__dataclass_params__  # type: ignore[attr-defined]
        assert params.frozen, cls
        assert hasattr(cls, "__slots__"), cls
        assert dataclasses.fields(cls)[0].name == "timestamp_s", cls


def _sizes(path: Path) -> tuple[dict[str, int], dict[str, int]]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    functions: dict[str, int] = {}
    fields: dict[str, int] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            assert node.end_lineno is not None
            functions[f"{path.name}:{node.name}"] = node.end_lineno - node.lineno + 1
        elif isinstance(node, ast.ClassDef):
            names = {
                t.attr
                for sub in ast.walk(node)
                if isinstance(sub, ast.Assign | ast.AnnAssign)
                for t in (sub.targets if isinstance(sub, ast.Assign) else [sub.target])
                if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self"
            }
            fields[f"{path.name}:{node.name}"] = len(names)
    return functions, fields


def test_the_mock_has_no_long_function_and_no_class_with_many_state_fields() -> None:
    too_long, too_wide = [], []
    for path in sorted(MOCK_DIR.glob("*.py")):
        functions, fields = _sizes(path)
        too_long += [
            f"{k} ({n})" for k, n in functions.items() if n > MAX_FUNCTION_LINES and k not in SIZE_EXCEPTIONS
        ]
        too_wide += [
            f"{k} ({n})" for k, n in fields.items() if n > MAX_STATE_FIELDS and k not in SIZE_EXCEPTIONS
        ]
    assert too_long == [] and too_wide == []


def test_the_facade_keeps_the_api() -> None:
    f = Flight()
    ap = f.ap
    for name in ("handle_message", "step", "drain", "add_link", "status", "stream_interval_s", "rate_gains"):
        assert callable(getattr(ap, name)), name
    assert ap.armed is False and ap.mode is FlightMode.HOLD and ap.landed and not ap.failsafe
    assert ap.vision_samples_fused == 0 and ap.messages_rejected == 0 and ap.vision_samples_rejected == 0
    assert isinstance(ap.thrust_model, ThrustModel) and isinstance(ap.rate_gains(), RateGains)
    assert ap.allocator.effectiveness.shape[1] == 4
