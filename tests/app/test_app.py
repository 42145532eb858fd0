"""The runtime end to end in one process: mock sensor sources, the real link, a fake PX4 over loopback UDP.

Each test flies a short inline mission and injects one fault; assertions are on what the fake autopilot
received (setpoints, vision, commands), as in MAVSDK's own tests.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import os
import signal
import socket
import tempfile
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, replace
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.fake_autopilot import FakeAutopilot, free_udp_port
from squeeze_onboard.drivers.mock_sources import MockArmImuSource, MockMocapSource
from squeeze_onboard.runtime.app import OnboardApp
from squeeze_onboard.runtime.config import AppConfig, load_app_config
from squeeze_onboard.runtime.latch import ExitCode
from squeeze_onboard.runtime.link import MavlinkLink
from squeeze_onboard.runtime.params import MissionSegment, MissionSpec

CONFIG = Path(__file__).resolve().parents[2] / "config" / "squeeze.yaml"
FLIGHT_TIMEOUT_S = 20.0
CONDITION_TIMEOUT_S = 5.0

# Hovering at the start point already: take-off is instant, one short leg, brief hover, land.
SHORT_MISSION = MissionSpec(
    name="unit",
    world="open",
    start_enu_m=(0.0, 0.0, 0.8),
    admittance="always",
    segments=(MissionSegment(to_enu_m=(0.0, 0.0, 0.8), speed_m_s=0.5),),
    hover_s=1.0,
    leg_timeout_margin_s=0.5,
)
# The mock mocap never moves: a leg it cannot finish keeps the app streaming until it times out.
LONG_MISSION = replace(
    SHORT_MISSION,
    segments=(MissionSegment(to_enu_m=(0.0, 3.0, 0.8), speed_m_s=0.5),),
    leg_timeout_margin_s=0.0,
)


def app_overrides(port: int, *extra: str) -> tuple[str, ...]:
    return (
        f"link.url=udpin://127.0.0.1:{port}",
        "link.heartbeat_timeout_s=0.5",
        "link.command_timeout_s=1.0",
        "mocap.backend=mock",
        "arm_imu.backend=mock",
        "preflight.autopilot_timeout_s=5",
        "preflight.sensors_timeout_s=5",
        "logging.flight_log=false",
        *extra,
    )


def app_config(port: int, *extra: str) -> AppConfig:
    return load_app_config(CONFIG, app_overrides(port, *extra))


@dataclass
class Flight:
    app: OnboardApp
    px4: FakeAutopilot
    mocap: MockMocapSource
    arms: MockArmImuSource
    status: int


Scenario = Callable[[OnboardApp, FakeAutopilot, MockMocapSource, MockArmImuSource], Awaitable[None]]


async def until(condition: Callable[[], object], timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        await asyncio.sleep(0.005)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def fly(
    mission: MissionSpec,
    *extra: str,
    scenario: Scenario | None = None,
    tmp: Path | None = None,
    config_path: Path = CONFIG,
    px4_params: dict[str, tuple[float, int]] | None = None,
    px4_setup: Callable[[FakeAutopilot], None] | None = None,
    state_dir: Path | None = None,
) -> Flight:
    port = free_udp_port()
    state = state_dir if state_dir is not None else Path(tempfile.mkdtemp(prefix="squeeze-state-"))
    extra = (f"failsafe.state_directory={state}", *extra)
    config = app_config(port, *extra)
    if tmp is not None:
        config = replace(config, logging=replace(config.logging, flight_log=True, flush_rows=10))
    mocap = MockMocapSource(config.mocap)
    arms = MockArmImuSource(config.arm_imu)
    px4 = FakeAutopilot(port)
    px4.params.update(px4_params or {})
    if px4_setup is not None:
        px4_setup(px4)
    px4.start()
    app = OnboardApp(
        config,
        config_path=config_path,
        mocap=mocap,
        arm_imu=arms,
        mission=mission,
        log_dir=tmp,
        link_factory=lambda bridge: MavlinkLink(config.link, bridge),
    )
    app.set_overrides(app_overrides(port, *extra))

    async def main() -> int:
        run = asyncio.create_task(app.run())
        if scenario is not None:
            await scenario(app, px4, mocap, arms)
        return await asyncio.wait_for(run, FLIGHT_TIMEOUT_S)

    try:
        status = asyncio.run(main())
    finally:
        px4.stop()
    return Flight(app, px4, mocap, arms, status)


@pytest.mark.integration
def test_a_mission_streams_setpoints_and_vision_then_lands(tmp_path: Path) -> None:
    f = fly(SHORT_MISSION, tmp=tmp_path)
    assert f.status == 0 and f.app.mission_result == "done"
    # Armed by the app's own component (its COMMAND_ACK and PX4's reasons are read there), in OFFBOARD
    arm = f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)[0]
    assert arm.msg.get_srcComponent() == 196
    assert f.px4.commands(mavlink.MAV_CMD_NAV_LAND)
    modes = [r.msg.param2 for r in f.px4.commands(mavlink.MAV_CMD_DO_SET_MODE)]
    assert 6 in modes  # OFFBOARD
    setpoints = f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196)
    assert len(setpoints) > 100
    last = setpoints[-1].msg
    assert (last.x, last.y, last.z) == pytest.approx((0.0, 0.0, -0.8), abs=1e-6)
    # Streamed at the loop rate (one per 120 Hz mocap frame), not in bursts.
    times = [r.time_s for r in setpoints]
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert 90.0 < rate < 140.0
    odometry = f.px4.messages("ODOMETRY", 196)
    assert len(odometry) > len(setpoints)  # vision also before arming and after landing
    q = odometry[-1].msg.q
    assert abs(math.sqrt(sum(c * c for c in q)) - 1.0) < 1e-5
    assert odometry[-1].msg.estimator_type == mavlink.MAV_ESTIMATOR_TYPE_VISION
    # The geometry push (px4 mode) reached the autopilot's parameters.
    assert f.px4.params["CA_ROTOR0_PX"][0] == pytest.approx(
        f.app.control.nominal.rotor_positions_cg_m[0, 0], abs=1e-6
    )
    assert f.px4.params["EKF2_EV_CTRL"] == (15.0, mavlink.MAV_PARAM_TYPE_INT32)
    log_files = list(tmp_path.glob("flight-*.csv"))
    assert len(log_files) == 1
    lines = log_files[0].read_text().splitlines()
    header = [line for line in lines if line.startswith("#")]
    rows = [line for line in lines if not line.startswith("#")]
    assert any(line.startswith("# config ") for line in header)  # the run's config, for the record
    assert len(rows) > 100 and rows[0].startswith("time_s,phase,mode,sent")


@pytest.mark.integration
def test_mocap_loss_stops_the_stream_and_asks_px4_to_land() -> None:
    paused_at: list[float] = []

    async def lose_mocap(app: OnboardApp, px4: FakeAutopilot, mocap: MockMocapSource, _a: object) -> None:
        await until(lambda: app.setpoints_sent > 50, CONDITION_TIMEOUT_S, "setpoints streaming")
        mocap.pause()
        paused_at.append(time.monotonic())

    f = fly(LONG_MISSION, scenario=lose_mocap)
    assert f.app.mission_result == "aborted: mocap lost" and f.status == ExitCode.ABORTED
    limit = f.app.config.failsafe.mocap_timeout_s
    late = [
        r
        for r in f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196)
        if r.time_s > paused_at[0] + limit + 0.05
    ]
    assert late == []
    lands = f.px4.commands(mavlink.MAV_CMD_NAV_LAND)
    assert lands and lands[0].time_s > paused_at[0]


FOLD_RATE_RAD_S = 1.0
FOLD_TIME_S = 0.5  # arm 2 folds by 0.5 rad (29 deg) and stays there


@pytest.mark.integration
def test_a_stale_arm_imu_while_folded_holds_the_folded_geometry(caplog: pytest.LogCaptureFixture) -> None:
    seen: list[tuple[float, float]] = []
    pushed: list[float] = []

    async def fold_then_unplug(
        app: OnboardApp, px4: FakeAutopilot, _m: object, arms: MockArmImuSource
    ) -> None:
        await until(lambda: app.setpoints_sent > 30, CONDITION_TIMEOUT_S, "setpoints streaming")
        t0: list[float] = []

        def folding(t: float, arm: int) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
            if not t0:
                t0.append(t)
            rate = -FOLD_RATE_RAD_S if arm == 0 and t - t0[0] < FOLD_TIME_S else 0.0
            return (0.0, 0.0, rate), (0.0, 0.0, -9.81)

        arms.set_sample_function(folding)
        folded_beta = math.pi / 2 - FOLD_RATE_RAD_S * FOLD_TIME_S
        await until(
            lambda: (a := app.arm_angles.latest) is not None and abs(a.value.beta1_rad - folded_beta) < 0.05,
            CONDITION_TIMEOUT_S,
            "arm 2 seen folded",
        )
        folded_px = app.control.mass_properties((folded_beta, math.pi / 2)).rotor_positions_cg_m[1, 0]
        await until(
            lambda: abs(px4.params.get("CA_ROTOR1_PX", (0.0, 0))[0] - folded_px) < 0.01,
            CONDITION_TIMEOUT_S,
            "the folded geometry pushed",
        )
        arms.pause()
        await until(lambda: not any(app.health.arm_ok), CONDITION_TIMEOUT_S, "arm IMUs marked stale")
        sent_before = app.setpoints_sent
        await until(lambda: app.setpoints_sent > sent_before + 60, CONDITION_TIMEOUT_S, "streaming goes on")
        out = app.step_out.latest
        assert out is not None
        seen.append(out.value.beta_rad)
        pushed.append(px4.params["CA_ROTOR1_PX"][0] - folded_px)
        app.stop()

    with caplog.at_level(logging.WARNING, logger="squeeze_onboard"):
        f = fly(LONG_MISSION, scenario=fold_then_unplug)
    assert seen[0][0] == pytest.approx(math.pi / 2 - FOLD_RATE_RAD_S * FOLD_TIME_S, abs=0.05)
    assert seen[0][0] < math.pi / 2 - 0.4  # held folded, never the unfolded 90 deg
    assert abs(pushed[0]) < 0.01  # PX4 kept the folded geometry
    assert any("arm IMU 0 stale" in r.message for r in caplog.records)
    assert f.app.mission_result == "aborted: stopped while the vehicle was armed"  # not aborted by the IMU


@pytest.mark.integration
def test_link_loss_keeps_running_and_never_arms_again() -> None:
    async def cut_link(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: px4.armed and px4.custom_mode == 6 << 16, CONDITION_TIMEOUT_S, "offboard flight")
        px4.send_heartbeats = False
        await until(lambda: not app.health.link_up, CONDITION_TIMEOUT_S, "link counted lost")
        vision_before = app.vision_sent
        await until(lambda: app.vision_sent > vision_before + 20, CONDITION_TIMEOUT_S, "app keeps running")
        px4.armed = False  # PX4 landed on its own failsafe meanwhile
        px4.send_heartbeats = True  # the link comes back: the app sees it disarmed and ends the run

    f = fly(LONG_MISSION, scenario=cut_link)
    assert f.app.mission_result == "aborted: autopilot link lost" and f.status == ExitCode.ABORTED
    assert len(f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM)) == 1  # the one arm, never again


@pytest.mark.integration
def test_a_stalled_control_loop_lets_no_stale_setpoint_through() -> None:
    short_stall_s, long_stall_s = 0.15, 0.8  # below and above COM_OF_LOSS_T (preflight 0.5 s)
    windows: list[tuple[float, float]] = []

    def block(seconds: float) -> None:
        t0 = time.monotonic()
        time.sleep(seconds)  # blocks the event loop: the control loop is stalled
        windows.append((t0, time.monotonic()))

    async def stall(app: OnboardApp, px4: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: px4.armed and px4.custom_mode == 6 << 16, CONDITION_TIMEOUT_S, "offboard flight")
        block(short_stall_s)
        sent = app.setpoints_sent
        await until(lambda: app.setpoints_sent > sent + 10, CONDITION_TIMEOUT_S, "streaming resumes")
        block(long_stall_s)
        await until(
            lambda: app.mission_result == "aborted: control loop stalled", CONDITION_TIMEOUT_S, "abort"
        )
        px4.armed = False  # PX4's offboard-loss action landed it

    f = fly(LONG_MISSION, scenario=stall)
    got = f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196)
    for t0, t1 in windows:
        assert [r for r in got if t0 + 0.02 < r.time_s < t1] == []
    # After the long stall PX4 flies its failsafe: not one more setpoint, the mission is over.
    assert [r for r in got if r.time_s > windows[1][1] + 0.02] == []
    assert f.status == ExitCode.ABORTED and f.app.setpoints_sent == len(got)


@pytest.mark.integration
def test_non_finite_mocap_never_leaves_the_app() -> None:
    async def nan_pose(app: OnboardApp, px4: FakeAutopilot, mocap: MockMocapSource, _a: object) -> None:
        await until(lambda: app.setpoints_sent > 30, CONDITION_TIMEOUT_S, "setpoints streaming")
        mocap._pose_fn = lambda _t: ((0.0, math.nan, -0.8), (1.0, 0.0, 0.0, 0.0))  # tracking still "valid"
        await until(lambda: not app.health.mocap_ok, CONDITION_TIMEOUT_S, "NaN pose rejected")
        app.stop()

    f = fly(LONG_MISSION, scenario=nan_pose)
    for kind in ("SET_POSITION_TARGET_LOCAL_NED", "ODOMETRY"):
        for r in f.px4.messages(kind, 196):
            values = [r.msg.x, r.msg.y, r.msg.z]
            assert all(math.isfinite(v) for v in values), kind


AIRFRAME = {
    "MC_RR_INT_LIM": (0.3, mavlink.MAV_PARAM_TYPE_REAL32),
    "MC_AIRMODE": (0.0, mavlink.MAV_PARAM_TYPE_INT32),
}
TUNING = "preflight.px4_tuning=[MC_RR_INT_LIM=0.1, MC_AIRMODE=1]"


@pytest.mark.integration
def test_preflight_sets_the_px4_tuning_with_the_type_px4_reports() -> None:
    f = fly(SHORT_MISSION, TUNING, px4_params=dict(AIRFRAME))
    assert f.status == 0, f.app.mission_result
    value, ptype = f.px4.params["MC_RR_INT_LIM"]
    assert value == pytest.approx(0.1) and ptype == mavlink.MAV_PARAM_TYPE_REAL32
    assert f.px4.params["MC_AIRMODE"] == (1.0, mavlink.MAV_PARAM_TYPE_INT32)


@pytest.mark.integration
def test_preflight_check_refuses_to_arm_with_a_different_px4_tuning() -> None:
    airframe = dict(AIRFRAME)
    airframe.update(
        EKF2_EV_CTRL=(15.0, mavlink.MAV_PARAM_TYPE_INT32),
        EKF2_HGT_REF=(3.0, mavlink.MAV_PARAM_TYPE_INT32),
        COM_OF_LOSS_T=(0.5, mavlink.MAV_PARAM_TYPE_REAL32),
        COM_OBL_RC_ACT=(4.0, mavlink.MAV_PARAM_TYPE_INT32),
        COM_RC_IN_MODE=(4.0, mavlink.MAV_PARAM_TYPE_INT32),
        EKF2_NOAID_TOUT=(5_000_000.0, mavlink.MAV_PARAM_TYPE_INT32),
        MC_AIRMODE=(1.0, mavlink.MAV_PARAM_TYPE_INT32),
    )
    f = fly(SHORT_MISSION, TUNING, "preflight.param_policy=check", px4_params=airframe)
    assert f.status == 2
    why = "PX4 parameters: MC_RR_INT_LIM is 0.3, expected 0.1 (preflight.px4_tuning)"
    assert f.app.mission_result.endswith(why), f.app.mission_result
    assert f.px4.params["MC_RR_INT_LIM"] == (0.3, mavlink.MAV_PARAM_TYPE_REAL32)  # checked, not written
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []


@pytest.mark.integration
def test_preflight_refuses_to_arm_without_mocap() -> None:
    async def no_mocap(app: OnboardApp, _p: FakeAutopilot, mocap: MockMocapSource, _a: object) -> None:
        mocap.pause()

    f = fly(SHORT_MISSION, "preflight.sensors_timeout_s=0.5", scenario=no_mocap)
    assert f.status == 2 and "no live mocap" in f.app.mission_result
    assert f.px4.commands(mavlink.MAV_CMD_COMPONENT_ARM_DISARM) == []


@pytest.mark.integration
def test_sighup_reloads_live_gains_and_refuses_an_invalid_file(tmp_path: Path) -> None:
    cfg = tmp_path / "squeeze.yaml"
    original = CONFIG.read_text()
    cfg.write_text(original)
    gains: list[tuple[float, float, float]] = []

    async def retune(app: OnboardApp, _p: FakeAutopilot, _m: object, _a: object) -> None:
        await until(lambda: app.setpoints_sent > 10, CONDITION_TIMEOUT_S, "setpoints streaming")
        cfg.write_text(
            original.replace("m_psi_s2: 0.01", "m_psi_s2: 0.04").replace("d_psi_s: 0.2", "d_psi_s: 0.4")
        )
        os.kill(os.getpid(), signal.SIGHUP)
        await until(lambda: app.control.admittance.gains[0] == 0.04, CONDITION_TIMEOUT_S, "gains reloaded")
        gains.append(app.control.admittance.gains)
        cfg.write_text(original.replace("k_psi: 1.0", "k_psi: -1.0"))
        os.kill(os.getpid(), signal.SIGHUP)
        sent = app.setpoints_sent
        await until(
            lambda: app.setpoints_sent > sent + 20, CONDITION_TIMEOUT_S, "still flying after a bad reload"
        )
        gains.append(app.control.admittance.gains)
        app.stop()

    f = fly(LONG_MISSION, scenario=retune, config_path=cfg)
    assert gains == [(0.04, 0.4, 1.0), (0.04, 0.4, 1.0)]
    assert f.app.config.control.admittance.k_psi == 1.0


@pytest.mark.integration
def test_systemd_hears_ready_and_a_watchdog_kept_alive_by_the_control_loop(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify"))
    sock.setblocking(False)
    monkeypatch.setenv("NOTIFY_SOCKET", str(tmp_path / "notify"))
    monkeypatch.setenv("WATCHDOG_USEC", "200000")  # petted every 0.1 s
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    heard: list[bytes] = []

    def drain() -> None:
        with contextlib.suppress(BlockingIOError):
            while True:
                heard.append(sock.recv(4096))

    async def listen(app: OnboardApp, _p: FakeAutopilot, _m: object, _a: object) -> None:
        loop_started = time.monotonic()
        while time.monotonic() - loop_started < 1.0:  # a second of service life, then stop
            drain()
            await asyncio.sleep(0.01)
        app.stop()

    try:
        fly(LONG_MISSION, scenario=listen)
        drain()
    finally:
        sock.close()
    assert heard[0].startswith(b"READY=1")
    assert 5 <= heard.count(b"WATCHDOG=1") <= 15
    assert heard[-1] == b"STOPPING=1"


def test_plot_writes_the_three_figures(tmp_path: Path) -> None:
    from squeeze_onboard.demo.plots import plot_flight
    from squeeze_onboard.runtime.flightlog import COLUMNS, FlightLog

    log = FlightLog(tmp_path / "flight.csv", flush_rows=50)
    for i in range(200):
        row: list[object] = [0.0] * len(COLUMNS)
        row[0] = i / 120.0
        row[1], row[2] = "leg", "px4"
        row[COLUMNS.index("pos_n_m")] = i / 100.0
        row[COLUMNS.index("pos_d_m")] = -0.8
        row[COLUMNS.index("beta1_rad")] = math.pi / 2 - 0.5 * math.sin(i / 50.0) ** 2
        row[COLUMNS.index("beta2_rad")] = math.pi / 2
        log.row(row)
    log.close()
    paths = plot_flight(tmp_path / "flight.csv", tmp_path / "plots", world="gap")
    assert [p.name for p in paths] == ["trajectory_3d.png", "yaw.png", "arms.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


def test_the_3d_plot_has_one_scale_on_every_axis_and_the_obstacles_where_the_world_puts_them() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from squeeze_onboard.demo.plots import PLOT_PAD_M, _equal_scale, _obstacle_boxes
    from squeeze_onboard.sim.world import load_world

    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    # A flight north with a 5 cm lateral wobble: x spans 0.1 m, y 3 m, z 0.8 m.
    z_top = _equal_scale(ax, [([-0.05, 0.05], [0.0, 3.0], [0.0, 0.8])])
    spans = [hi - lo for lo, hi in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    assert spans == pytest.approx([0.1 + 2 * PLOT_PAD_M, 3.0 + 2 * PLOT_PAD_M, 0.8 + 2 * PLOT_PAD_M])
    aspect = ax.get_box_aspect()
    # Box sides proportional to the data spans: a metre is as long on x as on y and z.
    assert aspect[0] / aspect[1] == pytest.approx(spans[0] / spans[1])
    assert aspect[2] / aspect[1] == pytest.approx(spans[2] / spans[1])
    assert z_top == pytest.approx(0.8 + PLOT_PAD_M)
    plt.close(fig)
    world = load_world("passageway")
    boxes = _obstacle_boxes(world)
    assert len(boxes) == len(world.obstacles)
    for (xs, ys, zs), ob in zip(boxes, world.obstacles, strict=True):
        lo, hi = ob.min_ned_m, ob.max_ned_m  # (north, east, down)
        assert xs == pytest.approx((lo[1], hi[1])) and ys == pytest.approx((lo[0], hi[0]))
        assert zs == pytest.approx((-hi[2], -lo[2]))  # ENU up from NED down
    walls_east = sorted(xs[0] for xs, _, _ in boxes)
    assert walls_east[0] < -0.145 < 0.145 < walls_east[-1] + 0.02  # the 0.29 m passage around x = 0


@pytest.mark.integration
def test_timer_trigger_streams_at_the_configured_rate_above_the_mocap_rate() -> None:
    f = fly(SHORT_MISSION, "offboard.trigger=timer", "offboard.rate_hz=250")
    assert f.status == 0
    times = [r.time_s for r in f.px4.messages("SET_POSITION_TARGET_LOCAL_NED", 196)]
    rate = (len(times) - 1) / (times[-1] - times[0])
    assert 200.0 < rate < 270.0  # 250 Hz steps on 120 Hz mocap
    vision = [r.time_s for r in f.px4.messages("ODOMETRY", 196)]
    vision_rate = (len(vision) - 1) / (vision[-1] - vision[0])
    assert 100.0 < vision_rate < 140.0  # vision stays at the mocap rate
