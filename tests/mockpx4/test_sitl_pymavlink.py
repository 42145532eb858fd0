"""squeeze-sim as a subprocess, driven by a pymavlink client over real UDP on loopback: the parameter
protocol (types, echo, unknown names) and the offboard-loss failsafe, checked against ground truth."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.parameters import PARAM_TYPE_INT32, PARAM_TYPE_REAL32, int32_to_wire
from tests.mockpx4.sitl import VisionBridge, read_truth, squeeze_sim

pytestmark = pytest.mark.integration

REPLY_TIMEOUT_S = 3.0
HEALTHY_TIMEOUT_S = 10.0
SILENCE_S = 1.0  # how long "no answer" is waited for (PX4 answers within milliseconds)
CLIMB_TIMEOUT_S = 10.0
VISION_PERIOD_S = 1.0 / 50.0
SETPOINT_PERIOD_S = 1.0 / 20.0


class Client:
    """A pymavlink GCS whose receive loop runs in a thread (so the vision stream never stalls)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{port}", source_system=255, source_component=190
        )
        self.lock = threading.Lock()
        self.msgs: list[object] = []
        self.latest: dict[str, object] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._rx, name="test-mavlink-rx", daemon=True)
        self._thread.start()

    def _rx(self) -> None:
        while not self._stop.is_set():
            m = self.conn.recv_match(blocking=True, timeout=0.05)
            if m is None:
                continue
            with self.lock:
                self.msgs.append(m)
                self.latest[m.get_type()] = m

    def send(self, fn: str, *args: object) -> None:
        with self.lock:
            getattr(self.conn.mav, fn)(*args)

    def find(self, mtype: str, pred=lambda m: True, timeout_s: float = REPLY_TIMEOUT_S) -> object:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                for i, m in enumerate(self.msgs):
                    if m.get_type() == mtype and pred(m):
                        del self.msgs[: i + 1]
                        return m
            time.sleep(0.01)
        return None

    def clear(self) -> None:
        with self.lock:
            self.msgs.clear()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.conn.close()


def _param_value(client: Client, name: str) -> object:
    return client.find("PARAM_VALUE", lambda m: m.param_id == name)


def test_parameters_and_offboard_loss_failsafe(tmp_path: Path) -> None:
    with squeeze_sim(tmp_path) as sim:
        client = Client(sim.client_port)
        try:
            hb = client.find("HEARTBEAT", timeout_s=REPLY_TIMEOUT_S + 5.0)
            assert hb is not None, "no heartbeat from squeeze-sim"
            assert (hb.get_srcSystem(), hb.get_srcComponent(), hb.autopilot, hb.type) == (1, 1, 12, 2)

            # --- parameter protocol
            client.send("param_request_read_send", 1, 1, b"COM_OF_LOSS_T", -1)
            v = _param_value(client, "COM_OF_LOSS_T")
            assert v is not None and v.param_type == PARAM_TYPE_REAL32 and v.param_value == pytest.approx(1.0)
            client.send("param_set_send", 1, 1, b"COM_OBL_RC_ACT", int32_to_wire(4), PARAM_TYPE_INT32)
            v = _param_value(client, "COM_OBL_RC_ACT")
            assert v is not None and v.param_type == PARAM_TYPE_INT32 and v.param_value == int32_to_wire(4)
            client.send("param_set_send", 1, 1, b"COM_OBL_RC_ACT", 5.0, PARAM_TYPE_REAL32)  # wrong type
            assert _param_value(client, "COM_OBL_RC_ACT") is None  # PX4 SITL: dropped without an echo
            client.send("param_request_read_send", 1, 1, b"COM_OBL_RC_ACT", -1)
            v = _param_value(client, "COM_OBL_RC_ACT")
            assert v is not None and v.param_type == PARAM_TYPE_INT32 and v.param_value == int32_to_wire(4)
            client.send("param_set_send", 1, 1, b"MIS_TAKEOFF_ALT", 1.2, PARAM_TYPE_REAL32)
            v = _param_value(client, "MIS_TAKEOFF_ALT")
            assert v is not None and v.param_value == pytest.approx(1.2)
            client.send("param_set_send", 1, 1, b"NOT_A_PX4_PARAM", 1.0, PARAM_TYPE_REAL32)
            assert _param_value_within(client, "NOT_A_PX4_PARAM", SILENCE_S) is None
            client.send("param_request_list_send", 1, 1)
            first = client.find("PARAM_VALUE")
            assert first is not None
            seen = {first.param_index}
            while len(seen) < first.param_count:
                m = client.find("PARAM_VALUE")
                assert m is not None, f"list stopped after {len(seen)} of {first.param_count}"
                seen.add(m.param_index)
            assert seen == set(range(first.param_count))
            # Fast heartbeats so the mode change is timed to 0.1 s.
            client.send("command_long_send", 1, 1, 511, 0, 0, 100_000, 0, 0, 0, 0, 0)
            assert client.find("COMMAND_ACK", lambda m: m.command == 511).result == 0

            # --- fly offboard, then let the setpoints die
            with VisionBridge(sim.info["natnet"]) as bridge:
                streaming = {"vision": True, "setpoints": True}

                def stream() -> None:
                    next_sp = 0.0
                    while streaming["vision"]:
                        pose = bridge.latest()
                        if pose is not None:
                            (n, e, d), (r, p, y) = pose
                            client.send(
                                "vision_position_estimate_send", int(time.monotonic() * 1e6), n, e, d, r, p, y
                            )
                        now = time.monotonic()
                        if streaming["setpoints"] and now >= next_sp:
                            client.send(
                                "set_position_target_local_ned_send",
                                0,
                                1,
                                1,
                                1,
                                2552,
                                0.0,
                                0.0,
                                -1.0,
                                0,
                                0,
                                0,
                                0,
                                0,
                                0,
                                0.0,
                                0.0,
                            )
                            next_sp = now + SETPOINT_PERIOD_S
                        time.sleep(VISION_PERIOD_S)

                streamer = threading.Thread(target=stream, name="test-vision", daemon=True)
                streamer.start()
                try:
                    # PX4's indoor order (seen on SITL): setpoints streaming, OFFBOARD selected, then arm.
                    client.send("command_long_send", 1, 1, 176, 0, 1, 6, 0, 0, 0, 0, 0)
                    assert client.find("COMMAND_ACK", lambda m: m.command == 176).result == 0
                    healthy = client.find(
                        "SYS_STATUS",
                        lambda m: m.onboard_control_sensors_health & (1 << 28),
                        timeout_s=HEALTHY_TIMEOUT_S,
                    )
                    assert healthy is not None, "never armable: vision not fused"
                    client.send("command_long_send", 1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
                    assert client.find("COMMAND_ACK", lambda m: m.command == 400).result == 0
                    up = client.find("LOCAL_POSITION_NED", lambda m: m.z < -0.9, timeout_s=CLIMB_TIMEOUT_S)
                    assert up is not None, "did not climb to the offboard setpoint"
                    streaming["setpoints"] = False
                    stopped = time.monotonic()
                    hb = client.find(
                        "HEARTBEAT",
                        lambda m: m.custom_mode != FlightMode.OFFBOARD.custom_mode,
                        timeout_s=REPLY_TIMEOUT_S,
                    )
                    elapsed = time.monotonic() - stopped
                    assert hb is not None, "offboard loss never triggered"
                    assert hb.custom_mode == FlightMode.LAND.custom_mode  # COM_OBL_RC_ACT = 4
                    assert 0.9 <= elapsed <= 2.2, elapsed  # COM_OF_LOSS_T = 1 s, seen on 1 Hz heartbeats
                    landed = client.find(
                        "EXTENDED_SYS_STATE", lambda m: m.landed_state == 1, timeout_s=CLIMB_TIMEOUT_S
                    )
                    assert landed is not None, "never landed after the failsafe"
                finally:
                    streaming["vision"] = False
                    streamer.join(2.0)
        finally:
            client.close()
        assert sim.stop() == 0
    rows = read_truth(sim.ground_truth_csv)
    assert min(r["down_m"] for r in rows) == pytest.approx(-1.0, abs=0.2)  # climbed to the setpoint (NED)
    assert rows[-1]["on_ground"] == 1.0 and max(r["crashed"] for r in rows) == 0.0
    assert math.isclose(rows[-1]["north_m"], 0.0, abs_tol=0.3)


def _param_value_within(client: Client, name: str, timeout_s: float) -> object:
    return client.find("PARAM_VALUE", lambda m: m.param_id == name, timeout_s=timeout_s)
