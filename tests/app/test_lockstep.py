"""Lockstep (docs/LOCKSTEP.md): the wire format, the app's virtual-time loop and gate, the simulator's
clock server, and the two together over real loopback sockets."""

from __future__ import annotations

import asyncio
import logging
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator

import pytest

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.protocol.lockstep import (
    UNCOUNTED,
    Channels,
    Control,
    Kind,
    LockstepProtocolError,
    Tick,
    decode,
    encode_control,
    encode_tick,
)
from squeeze_onboard.runtime.bridge import ThreadBridge
from squeeze_onboard.runtime.lockstep import (
    Channel,
    LockstepGate,
    LockstepLoop,
    WallClockPacer,
    foreign_job,
    parse_clock_url,
)
from squeeze_onboard.simulator.lockstep import LockstepServer

IO_TIMEOUT_S = 5.0
TICK_S = 0.004


# ------------------------------------------------------------------ wire format
def test_a_tick_and_the_controls_round_trip() -> None:
    tick = Tick(7, 28_000_000, 32_000_000, Channels(3, 96, UNCOUNTED))
    assert decode(encode_tick(tick)) == tick
    for kind, value in ((Kind.HELLO, 4242), (Kind.ACK, 7), (Kind.BYE, 0)):
        assert decode(encode_control(kind, value)) == Control(kind, value)


@pytest.mark.parametrize(
    ("data", "says"),
    [
        (b"SQ", "shorter than its header"),
        (b"XXXX\x01\x03" + bytes(8), "not a lockstep datagram"),
        (b"SQLK\x02\x03" + bytes(8), "version 2"),
        (b"SQLK\x01\x09" + bytes(8), "unknown lockstep message kind 9"),
        (b"SQLK\x01\x03" + bytes(4), "ACK of 4 payload bytes, expected 8"),
        (encode_tick(Tick(1, 10, 20, Channels()))[:-1], "TICK of 47 payload bytes"),
    ],
)
def test_a_bad_datagram_is_refused_with_what_was_wrong(data: bytes, says: str) -> None:
    with pytest.raises(LockstepProtocolError, match=says):
        decode(data)


def test_a_tick_whose_next_time_is_before_its_time_is_refused() -> None:
    with pytest.raises(LockstepProtocolError, match="before"):
        decode(encode_tick(Tick(1, 20, 10, Channels())))


def test_the_clock_address_is_checked() -> None:
    assert parse_clock_url("udp://127.0.0.1:4711") == ("127.0.0.1", 4711)
    for bad in ("127.0.0.1:4711", "udp://127.0.0.1", "udp://:4711", "udp://h:0", "udp://h:x"):
        with pytest.raises(ConfigError, match="--lockstep"):
            parse_clock_url(bad)


# ------------------------------------------------------------------ the loop
def test_the_loops_time_moves_only_when_told_and_its_timers_follow() -> None:
    loop = LockstepLoop()
    try:
        done: list[float] = []

        async def sleeper() -> None:
            await asyncio.sleep(0.010)
            done.append(loop.time())

        task = loop.create_task(sleeper())
        for _ in range(20):  # wall time passes; virtual time does not
            loop.run_until_complete(asyncio.sleep(0))
        assert not done and loop.time() == 0.0
        loop.advance_to(0.008)
        loop.run_until_complete(asyncio.sleep(0))
        assert not done
        loop.advance_to(0.012)
        loop.run_until_complete(task)
        assert done == [0.012]
        loop.advance_to(0.005)  # never backwards
        assert loop.time() == 0.012
    finally:
        loop.close()


def test_idle_sees_ready_callbacks_and_due_timers_only() -> None:
    # The idle test reads CPython's event-loop internals: this pins that they are still there.
    loop = LockstepLoop()
    try:
        assert hasattr(loop, "_ready") and hasattr(loop, "_scheduled")
        assert loop.idle()
        handle = loop.call_later(0.004, lambda: None)
        assert loop.idle()  # due in the future
        loop.advance_to(0.004)
        assert not loop.idle()  # due now
        handle.cancel()
        assert loop.idle()  # a cancelled timer is no work
        loop.call_soon(lambda: None)
        assert not loop.idle()
    finally:
        loop.close()


def test_detached_the_loop_runs_on_from_the_simulators_time_on_the_wall_clock() -> None:
    loop = LockstepLoop()
    try:
        loop.advance_to(12.5)
        loop.follow_wall_clock()
        t0 = loop.time()
        time.sleep(0.02)
        assert 12.5 <= t0 < loop.time() < 12.5 + 5.0
    finally:
        loop.close()


# ------------------------------------------------------------------ the gate against a scripted simulator
class ScriptedSimulator:
    """The simulator's end of the clock, played by the test: sends TICKs, reads ACK/HELLO/BYE."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(IO_TIMEOUT_S)
        self.app: tuple[str, int] | None = None

    @property
    def address(self) -> tuple[str, int]:
        host, port = self.sock.getsockname()[:2]
        return str(host), int(port)

    def expect(self, kind: Kind) -> Control:
        data, addr = self.sock.recvfrom(256)
        msg = decode(data)
        assert isinstance(msg, Control) and msg.kind is kind, msg
        self.app = (str(addr[0]), int(addr[1]))
        return msg

    def tick(self, number: int, sent: Channels) -> None:
        t_ns = round(number * TICK_S * 1e9)
        assert self.app is not None
        self.sock.sendto(encode_tick(Tick(number, t_ns, t_ns + round(TICK_S * 1e9), sent)), self.app)


@pytest.fixture
def gated() -> Iterator[tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread]]:
    sim = ScriptedSimulator()
    loop = LockstepLoop()
    gate = LockstepGate(loop, sim.address, attach_timeout_s=1.0, stall_timeout_s=0.3,
                        watch_period_s=0.005, foreign_job_grace_s=0.02)
    stop = asyncio.Event()

    async def main() -> None:
        gate.start(lambda: True)
        await stop.wait()

    runner = threading.Thread(target=loop.run_until_complete, args=(main(),), daemon=True)
    runner.start()
    sim.expect(Kind.HELLO)
    try:
        yield loop, gate, sim, runner
    finally:
        loop.call_soon_threadsafe(stop.set)
        runner.join(IO_TIMEOUT_S)
        gate.close()
        loop.close()
        sim.sock.close()


def test_inputs_wait_for_the_tick_then_arrive_in_channel_order_at_its_time(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
) -> None:
    loop, gate, sim, _ = gated
    bridge = ThreadBridge(loop, gate)
    seen: list[tuple[str, float]] = []

    def got(what: str) -> None:
        seen.append((what, loop.time()))

    # Reader threads hand over in an order of their own; the MAVLink datagram is not read yet.
    bridge.post(got, "mavlink-1", channel=Channel.MAVLINK)
    bridge.consumed(Channel.MAVLINK, 1)
    bridge.post(got, "arm", channel=Channel.ARM_IMU)
    bridge.consumed(Channel.ARM_IMU, 64)
    bridge.post(got, "mocap", channel=Channel.MOCAP)
    bridge.consumed(Channel.MOCAP, 1)
    sim.tick(1, Channels(1, 64, 2))
    time.sleep(0.05)
    assert seen == []  # one MAVLink datagram of the two announced is still unread: nothing yet
    bridge.post(got, "mavlink-2", channel=Channel.MAVLINK)
    bridge.consumed(Channel.MAVLINK, 1)
    assert sim.expect(Kind.ACK).value == 1
    assert seen == [("mocap", 0.004), ("arm", 0.004), ("mavlink-1", 0.004), ("mavlink-2", 0.004)]
    assert gate.thread_time() == pytest.approx(0.008)  # what readers stamp the next tick's inputs with


def test_the_ack_waits_for_the_work_due_at_the_tick(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
) -> None:
    loop, _, sim, _ = gated
    ran: list[float] = []

    async def chain() -> None:  # a timer due at the tick, then more work it sets off
        await asyncio.sleep(0.006)
        await asyncio.sleep(0)
        ran.append(loop.time())

    loop.call_soon_threadsafe(lambda: loop.create_task(chain()))
    time.sleep(0.05)  # the task starts at t = 0: its timer is due at 0.006
    sim.tick(1, Channels())
    sim.expect(Kind.ACK)
    assert ran == []
    sim.tick(2, Channels())
    assert sim.expect(Kind.ACK).value == 2
    assert ran == [0.008]


def test_a_tick_whose_inputs_never_come_goes_on_after_the_stall_timeout(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
) -> None:
    _, gate, sim, _ = gated
    sim.tick(1, Channels(1, 0, 0))  # a mocap datagram the app never reads (lost)
    assert sim.expect(Kind.ACK).value == 1
    assert gate.resyncs == 1
    sim.tick(2, Channels(1, 0, 0))  # the same total: nothing more expected, no second wait
    assert sim.expect(Kind.ACK).value == 2
    assert gate.resyncs == 1
    assert gate.overdue_ticks == 0  # the wait for the loop's answer starts at the release, not before


def test_a_loop_that_never_goes_idle_is_acknowledged_after_the_stall_timeout_and_logged(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A flaw that keeps the loop busy at one instant (a task spinning on sleep(0)) must cost
    reproducibility, not the run: the tick is acknowledged after stall_timeout_s, with the loop thread's
    stack in the log."""
    loop, gate, sim, _ = gated
    spinning = threading.Event()

    async def spin() -> None:
        while not spinning.is_set():
            await asyncio.sleep(0)

    loop.call_soon_threadsafe(lambda: loop.create_task(spin()))
    started = time.monotonic()
    with caplog.at_level(logging.ERROR, logger="squeeze_onboard.runtime.lockstep"):
        sim.tick(1, Channels())
        assert sim.expect(Kind.ACK).value == 1
    spinning.set()
    assert time.monotonic() - started >= 0.3
    assert gate.overdue_ticks == 1
    (record,) = [r for r in caplog.records if "never acknowledged" in r.getMessage()]
    assert "spin" in record.getMessage()  # the stack names the spinning coroutine
    sim.tick(2, Channels())
    assert sim.expect(Kind.ACK).value == 2


def test_a_foreign_job_holds_the_ack_for_its_grace_and_no_longer(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
) -> None:
    loop, _, sim, _ = gated
    release = threading.Event()

    def blocking_call() -> str:  # a MAVSDK action: blocks until the autopilot answers
        release.wait(IO_TIMEOUT_S)
        return "done"

    results: list[tuple[str, float]] = []

    async def caller() -> None:
        results.append((await loop.run_in_executor(None, blocking_call), loop.time()))

    loop.call_soon_threadsafe(lambda: loop.create_task(caller()))
    time.sleep(0.05)
    started = time.monotonic()
    sim.tick(1, Channels())
    sim.expect(Kind.ACK)  # after the grace: the job waits on the autopilot, time must go on
    assert time.monotonic() - started >= 0.02
    release.set()  # the answer came in tick 1's inputs: the job ends before tick 2 is answered
    time.sleep(0.05)
    sim.tick(2, Channels())
    assert sim.expect(Kind.ACK).value == 2
    assert results == [("done", 0.004)]


def test_a_foreign_jobs_result_posted_through_the_gate_lands_in_the_tick_it_answers(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
) -> None:
    """MAVSDK's discovery posts its result (Channel.OTHER) from its own thread: it is not held for the
    next tick, so the job ends within the grace and the tick is answered after it, at the tick's time."""
    loop, gate, sim, _ = gated
    results: list[float] = []

    async def discover() -> None:
        fut: asyncio.Future[str] = loop.create_future()

        def answer() -> None:  # MAVSDK's thread, 5 ms after the tick's heartbeat reached it
            time.sleep(0.005)
            gate.post(Channel.OTHER, lambda: fut.done() or fut.set_result("system"), ())

        threading.Thread(target=answer, daemon=True).start()
        with foreign_job(loop):
            await fut
        results.append(loop.time())

    sim.tick(1, Channels())
    assert sim.expect(Kind.ACK).value == 1
    loop.call_soon_threadsafe(lambda: loop.create_task(discover()))
    time.sleep(0.002)  # the job is waiting
    sim.tick(2, Channels())
    assert sim.expect(Kind.ACK).value == 2
    assert results == [2 * TICK_S]


def test_detached_the_gate_says_bye_and_hands_over_at_once(
    gated: tuple[LockstepLoop, LockstepGate, ScriptedSimulator, threading.Thread],
) -> None:
    loop, gate, sim, _ = gated
    seen: list[str] = []
    gate.post(Channel.MOCAP, seen.append, ("held",))
    loop.call_soon_threadsafe(gate.detach)
    sim.expect(Kind.BYE)
    gate.post(Channel.MOCAP, seen.append, ("straight",))
    deadline = time.monotonic() + IO_TIMEOUT_S
    while len(seen) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert seen == ["held", "straight"]


def test_the_wall_clock_pacer_hands_over_at_once_and_foreign_jobs_are_nothing() -> None:
    loop = asyncio.new_event_loop()
    try:
        pacer = WallClockPacer(loop)
        seen: list[int] = []
        pacer.post(Channel.MOCAP, seen.append, (1,))
        pacer.consumed(Channel.MOCAP, 1)
        loop.run_until_complete(asyncio.sleep(0))
        assert seen == [1]
        with foreign_job(loop):
            pass
    finally:
        loop.close()


def test_the_wall_clock_pacer_runs_hand_overs_in_order_and_survives_one_that_raises() -> None:
    loop = asyncio.new_event_loop()
    errors: list[BaseException | None] = []
    loop.set_exception_handler(lambda _loop, context: errors.append(context.get("exception")))
    try:
        pacer = WallClockPacer(loop)
        seen: list[int] = []

        def boom(_: int) -> None:
            raise ValueError("bad sample")

        def feeder() -> None:  # a reader thread posting faster than the loop turns
            for i in range(500):
                pacer.post(Channel.ARM_IMU, seen.append, (i,))
                if i == 250:
                    pacer.post(Channel.ARM_IMU, boom, (i,))

        thread = threading.Thread(target=feeder)
        thread.start()
        deadline = time.monotonic() + IO_TIMEOUT_S
        while (len(seen) < 500 or thread.is_alive()) and time.monotonic() < deadline:
            loop.run_until_complete(asyncio.sleep(0.001))
        thread.join(IO_TIMEOUT_S)
        assert seen == list(range(500))
        assert len(errors) == 1 and isinstance(errors[0], ValueError)
        pacer.post(Channel.MOCAP, seen.append, (-1,))  # after a drain the next post wakes the loop again
        loop.run_until_complete(asyncio.sleep(0))
        assert seen[-1] == -1
    finally:
        loop.close()
    pacer.post(Channel.MOCAP, seen.append, (-2,))  # the loop closed: dropped, no error
    assert seen[-1] == -1


# ------------------------------------------------------------------ the simulator's server
class ScriptedApp:
    def __init__(self, server: LockstepServer) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(IO_TIMEOUT_S)
        self.server = ("127.0.0.1", server.port)

    def say(self, kind: Kind, value: int = 0) -> None:
        self.sock.sendto(encode_control(kind, value), self.server)

    def next_tick(self) -> Tick:
        msg = decode(self.sock.recvfrom(256)[0])
        assert isinstance(msg, Tick)
        return msg


def _exchange_in_thread(server: LockstepServer, number: int, sent: Channels) -> list[bool]:
    out: list[bool] = []
    t = threading.Thread(target=lambda: out.append(server.exchange(number, 0.004, 0.008, sent)))
    t.start()
    t.join(IO_TIMEOUT_S)
    return out


def test_the_server_counts_from_the_attach_and_waits_for_the_ack() -> None:
    server = LockstepServer("127.0.0.1", 0, ack_timeout_s=IO_TIMEOUT_S, poll_s=0.002)
    app = ScriptedApp(server)
    try:
        assert not server.exchange(1, 0.004, 0.008, Channels())  # nobody attached: nothing to wait for
        app.say(Kind.HELLO, 0)
        time.sleep(0.05)
        server.poll(Channels(5, 100, 7))  # sent before the attach: not the app's to count
        assert server.attached
        threading.Timer(0.05, lambda: app.say(Kind.ACK, 1)).start()
        assert server.exchange(1, 0.004, 0.008, Channels(6, 164, 9))
        tick = app.next_tick()
        assert (tick.number, tick.time_ns, tick.next_time_ns) == (1, 4_000_000, 8_000_000)
        assert tick.sent == Channels(1, 64, 2)
        threading.Timer(0.05, lambda: app.say(Kind.BYE)).start()
        assert _exchange_in_thread(server, 2, Channels(6, 164, 9)) == [False]
        assert not server.attached
    finally:
        server.close()


def test_the_server_lets_go_of_an_app_that_died() -> None:
    server = LockstepServer("127.0.0.1", 0, ack_timeout_s=IO_TIMEOUT_S, poll_s=0.002)
    try:
        code = (
            "import socket,os,sys;from squeeze_onboard.protocol.lockstep import Kind,encode_control;"
            "s=socket.socket(socket.AF_INET,socket.SOCK_DGRAM);"
            f"s.sendto(encode_control(Kind.HELLO,os.getpid()),('127.0.0.1',{server.port}))"
        )
        subprocess.run([sys.executable, "-c", code], check=True, timeout=IO_TIMEOUT_S)
        time.sleep(0.05)
        server.poll(Channels())
        assert server.attached
        started = time.monotonic()
        assert not server.exchange(1, 0.004, 0.008, Channels())
        assert time.monotonic() - started < 1.0  # seen dead at once, not after the ack timeout
        assert server.stats().detaches == 1
    finally:
        server.close()


def test_the_launcher_pins_a_child_and_its_threads_to_the_cores_given() -> None:
    """run_demo(cpus=...): the simulator and the app start with that affinity, and so do their threads."""
    import os
    import subprocess
    import sys

    from squeeze_onboard.demo.launcher import _pinned

    core = max(os.sched_getaffinity(0))
    probe = (
        "import os, threading; out = []; "
        "t = threading.Thread(target=lambda: out.append(sorted(os.sched_getaffinity(0)))); "
        "t.start(); t.join(); print(sorted(os.sched_getaffinity(0)), out[0])"
    )
    pin = _pinned(frozenset({core}))
    cmd = [sys.executable, "-c", probe]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True, preexec_fn=pin)
    assert done.stdout.split() == [f"[{core}]", f"[{core}]"]
    assert _pinned(None) is None
