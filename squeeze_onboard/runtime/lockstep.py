"""The app's side of lockstep (docs/LOCKSTEP.md): the simulator's clock, and the gate that paces inputs.

Two pieces, and they are the only difference between lockstep and wall-clock runs:

- ``LockstepLoop``: an asyncio event loop whose ``time()`` is the simulator's time. Every timer in the
  app (``asyncio.sleep``, ``wait_for``, the control loop's schedule, failsafe timeouts) and the app's
  injected clock (``loop.time``) follow it, so nothing else needs to know which mode it runs in.
- ``LockstepGate``: the pacer of ``ThreadBridge``. Reader threads hand over what they read as always;
  the gate holds it until the simulator's TICK says how much was sent on each channel and that much
  has been read, then, on the loop thread, moves time to the tick, delivers what it held in a fixed
  channel order (mocap, arm IMU, MAVLink; a foreign job's result goes to the loop at once, inside the
  tick it answers), lets the loop run until it is idle at that time,
  and answers ACK. The simulator runs its next period only then, so a run is the same whatever the
  host's load.

``WallClockPacer`` is the same interface for flight: hand-overs go to the loop at once.

The loop's idle test reads two CPython event-loop attributes (``_ready``, ``_scheduled``); the tests
pin that (tests/app/test_lockstep.py), so a Python that changes them fails loudly, not quietly.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import enum
import functools
import logging
import os
import socket
import sys
import threading
import time
import traceback
import weakref
from collections.abc import Callable
from concurrent.futures import Executor
from typing import Any, TypeVar, TypeVarTuple, Unpack

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.protocol.lockstep import (
    UNCOUNTED,
    Control,
    Kind,
    LockstepProtocolError,
    Tick,
    decode,
    encode_control,
)

log = logging.getLogger(__name__)

NS_PER_S = 1e9
WAKE_READ_BYTES = 4096  # a wake-up socket's read: every pending wake byte at once (posters send one each)
_T = TypeVar("_T")
_Ts = TypeVarTuple("_Ts")


class Channel(enum.IntEnum):
    """Where a hand-over came from; the order is the delivery order within a tick."""

    MOCAP = 0
    ARM_IMU = 1
    MAVLINK = 2
    OTHER = 3  # MAVSDK's results: not counted by the simulator, handed over at once


COUNTED = (Channel.MOCAP, Channel.ARM_IMU, Channel.MAVLINK)


class WallClockPacer:
    """Flight (and wall-clock simulation): hand-overs go straight to the loop; nothing is counted.

    Hand-overs that arrive while the loop has not yet run the previous ones share its wake-up: each
    ``call_soon_threadsafe`` writes the loop's self-pipe, and each write costs the loop a turn (epoll,
    a read of the pipe, the GIL taken back), which at the arm IMUs' 2 x 200 Hz and the mocap's rate was
    a good part of the control loop's CPU. They run in the order they were posted, each on its own:
    one that raises goes to the loop's exception handler, as a callback of its own would.

    The wake-up is a socket pair of the pacer's own that the loop watches as one more reader, not
    ``call_soon_threadsafe``: the loop then reads once per turn, where asyncio drains its self-pipe
    until a read would block (a second read, its exception and one more release of the GIL, several
    microseconds of the loop's CPU per wake-up on this project's machines: docs/APP.md). Construct it on
    the loop's thread (it registers the reader); ``close`` unregisters it.
    """

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop
        self._pending: collections.deque[tuple[Callable[..., Any], tuple[Any, ...]]] = collections.deque()
        self._wake_queued = False  # a wake byte is on its way (set by posters, cleared by _on_wake)
        self._closed = False
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        # The sockets close with the pacer, or once it is collected (a test's loop closed without it).
        self._close_sockets = weakref.finalize(self, _close_sockets, self._wake_r, self._wake_w)
        loop.add_reader(self._wake_r.fileno(), self._on_wake)

    def post(self, channel: Channel, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        self._pending.append((fn, args))
        if self._wake_queued:
            return  # the wake on its way runs it: _on_wake clears the flag before it pops, so none is lost
        self._wake_queued = True
        try:
            if self._closed or self._loop.is_closed():
                raise RuntimeError("the loop is closed")
            self._wake_w.send(b"\0")
        except (RuntimeError, OSError):
            # The loop is closing during shutdown: a late sample has nowhere to go and is not an error.
            self._pending.clear()
            self._wake_queued = False

    def _on_wake(self) -> None:
        """The loop saw the wake socket readable: read the wake bytes first, then run what was posted
        (a post after the read sends a byte of its own, so none is lost)."""
        try:  # noqa: SIM105 (a wake-up per hand-over: contextlib.suppress costs more than the try)
            self._wake_r.recv(WAKE_READ_BYTES)
        except (BlockingIOError, InterruptedError):
            pass
        self._drain()

    def _drain(self) -> None:
        self._wake_queued = False
        pending = self._pending
        while pending:
            fn, args = pending.popleft()
            try:
                fn(*args)
            except Exception as exc:
                self._loop.call_exception_handler(
                    {"message": f"Exception in hand-over {fn!r}", "exception": exc}
                )

    def consumed(self, channel: Channel, amount: int) -> None:
        """What a reader thread has read and handed over (datagrams, or bytes for the serial line)."""

    def thread_time(self) -> float:
        return time.monotonic()

    def start(self, inputs_ready: Callable[[], bool]) -> None:
        """Nothing to attach to."""

    def detach(self) -> None:
        """Nothing to detach from."""

    def close(self) -> None:
        """Stop watching the wake socket and close it (loop thread); later hand-overs are dropped."""
        if self._closed:
            return
        self._closed = True
        if not self._loop.is_closed():
            self._loop.remove_reader(self._wake_r.fileno())
        self._close_sockets()


def _close_sockets(*sockets: socket.socket) -> None:
    for sock in sockets:
        sock.close()


class LockstepLoop(asyncio.SelectorEventLoop):
    """An event loop on the simulator's clock: ``time()`` moves only when the gate says so."""

    def __init__(self) -> None:
        super().__init__()
        self._virtual_s = 0.0
        self._wall_anchor: float | None = None  # set once detached: time runs on from there
        self.foreign_jobs = 0  # work running on other threads whose result the loop awaits
        self.on_foreign_job_done: Callable[[], None] | None = None

    def time(self) -> float:
        if self._wall_anchor is not None:
            return self._virtual_s + (time.monotonic() - self._wall_anchor)
        return self._virtual_s

    def advance_to(self, t_s: float) -> None:
        if t_s > self._virtual_s:
            self._virtual_s = t_s

    def follow_wall_clock(self) -> None:
        """From now on time runs on the wall clock, continuing from the simulator's last time."""
        if self._wall_anchor is None:
            self._wall_anchor = time.monotonic()

    def run_in_executor(
        self, executor: Executor | None, func: Callable[[Unpack[_Ts]], _T], *args: *_Ts
    ) -> asyncio.Future[_T]:
        """As asyncio's, counted as a foreign job (MAVSDK's actions block in executor threads)."""
        future = super().run_in_executor(executor, func, *args)
        self.begin_foreign_job()
        future.add_done_callback(lambda _f: self.end_foreign_job())
        return future

    def begin_foreign_job(self) -> None:
        self.foreign_jobs += 1

    def end_foreign_job(self) -> None:
        self.foreign_jobs -= 1
        if self.on_foreign_job_done is not None:
            self.on_foreign_job_done()

    def idle(self) -> bool:
        """Nothing ready to run and no timer due at the current time (loop thread only)."""
        if self._ready:  # type: ignore[attr-defined]
            return False
        now = self._virtual_s
        return not any(
            not h.cancelled() and h.when() <= now
            for h in self._scheduled  # type: ignore[attr-defined]
        )


class LockstepGate:
    """The app's end of the lockstep channel (see the module doc). Construct on the loop's thread."""

    def __init__(
        self,
        loop: LockstepLoop,
        simulator: tuple[str, int],
        *,
        attach_timeout_s: float,
        stall_timeout_s: float,
        watch_period_s: float,
        foreign_job_grace_s: float,
    ) -> None:
        self._loop = loop
        self._simulator = simulator
        self._attach_timeout_s = attach_timeout_s
        self._stall_timeout_s = stall_timeout_s
        self._watch_period_s = watch_period_s
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.setblocking(False)
        self._lock = threading.Lock()
        self._held: list[list[tuple[Callable[..., Any], tuple[Any, ...]]]] = [[] for _ in Channel]
        self._consumed = [0, 0, 0]
        self._offset = [0, 0, 0]  # added to the simulator's counts after a resync
        self._pending: Tick | None = None  # the TICK waiting for its inputs
        self._pending_since = 0.0  # wall clock
        self._last_acked = -1
        self._release_scheduled = False
        self._thread_time_s = 0.0
        self._closed = threading.Event()
        self._attached = False
        self._detached = False
        self._foreign_job_grace_s = foreign_job_grace_s
        self._job_wait: tuple[Tick, float] | None = None  # the tick idle but for foreign jobs, since
        loop.on_foreign_job_done = self._on_foreign_job_done
        self._loop_thread = threading.get_ident()  # start() says which, it runs on the loop
        self._overdue_tick = -1  # the last tick reported overdue (released, never acknowledged)
        self.overdue_ticks = 0
        self.ticks = 0
        self.resyncs = 0
        self.protocol_errors = 0
        self._watch: threading.Thread | None = None
        self._cpu_at_attach_s = 0.0  # the process's CPU time at HELLO (time.process_time, all threads)

    # ---------------------------------------------------------------- lifecycle
    def start(self, inputs_ready: Callable[[], bool]) -> None:
        """Listen for TICKs; attach (HELLO) from a thread once ``inputs_ready()`` or after the timeout.
        Called on the loop's thread."""
        self._loop_thread = threading.get_ident()
        self._loop.add_reader(self._sock.fileno(), self._on_datagram)
        self._watch = threading.Thread(
            target=self._watch_body, args=(inputs_ready,), name="lockstep-watch", daemon=True
        )
        self._watch.start()

    def detach(self) -> None:
        """Leave the simulator's clock (loop thread): BYE, no more ACKs, time on the wall clock.

        The app calls it the moment its run has ended, so the tick it leaves at is the same in every
        run; what it does after (cancelling tasks, joining threads) then takes wall-clock time."""
        with self._lock:
            if self._detached:
                return
            self._detached = True
            held = self._held
            self._held = [[] for _ in Channel]
        # What was held goes to the loop before BYE goes out: a sample that arrives once the simulator
        # has its BYE comes straight, and must run after the held ones (it is newer).
        for channel in held:
            for fn, args in channel:
                self._loop.call_soon(fn, *args)
        with contextlib.suppress(OSError):
            self._sock.sendto(encode_control(Kind.BYE), self._simulator)
        with contextlib.suppress(Exception):
            self._loop.remove_reader(self._sock.fileno())
        self._loop.follow_wall_clock()
        cpu_s = time.process_time() - self._cpu_at_attach_s
        log.info(
            "lockstep: detached from the simulator's clock at t = %.3f s after %d ticks; process CPU %.0f us"
            " per tick", self._loop.time(), self.ticks, 1e6 * cpu_s / max(1, self.ticks),
        )

    def close(self) -> None:
        if self._closed.is_set():
            return
        self.detach()
        self._closed.set()
        if self._watch is not None and self._watch is not threading.current_thread():
            self._watch.join(2.0 * self._watch_period_s)
        self._sock.close()

    def _watch_body(self, inputs_ready: Callable[[], bool]) -> None:
        deadline = time.monotonic() + self._attach_timeout_s
        while not self._closed.is_set() and not inputs_ready() and time.monotonic() < deadline:
            self._closed.wait(self._watch_period_s)
        if self._closed.is_set():
            return
        if not inputs_ready():
            log.warning("lockstep: inputs not open after %.1f s; attaching anyway", self._attach_timeout_s)
        with self._lock:  # what was read before HELLO (the NatNet handshake) is not the simulator's count
            self._offset = list(self._consumed)
        self._cpu_at_attach_s = time.process_time()
        self._sock.sendto(encode_control(Kind.HELLO, os.getpid()), self._simulator)
        self._attached = True
        log.info("lockstep: attached to the simulator's clock at %s:%d", *self._simulator)
        while not self._closed.wait(self._watch_period_s):
            self._check_pending()
            with self._lock:
                waited = self._job_wait
                if waited is not None and time.monotonic() - waited[1] > self._foreign_job_grace_s:
                    self._job_wait = None
                else:
                    waited = None
            if waited is not None:
                self._call_soon(functools.partial(self._ack_when_idle, waited[0], force=True))

    def _check_pending(self) -> None:
        """A tick stuck for ``stall_timeout_s`` (watch thread) since it came, or since it was released.
        Its inputs never all came: resync. Released but never acknowledged: log what holds the loop (its
        thread's stack, the work it has ready, the foreign jobs), then acknowledge it anyway, so that a
        flaw here costs reproducibility, not the flight."""
        with self._lock:
            tick = self._pending
            if (
                tick is None
                or tick.number == self._overdue_tick
                or time.monotonic() - self._pending_since <= self._stall_timeout_s
            ):
                return
            released = self._release_scheduled
            if released:
                self._overdue_tick = tick.number
        if not released:
            self._call_soon(self._resync)
            return
        self.overdue_ticks += 1
        frame = sys._current_frames().get(self._loop_thread)
        stack = "".join(traceback.format_stack(frame)[-8:]) if frame is not None else "(no frame)"
        ready = [_describe(h) for h in list(getattr(self._loop, "_ready", ()))[:5]]
        log.error(
            "lockstep: tick %d released %.1f s ago but never acknowledged; foreign jobs %d, ready %s; "
            "the loop thread is at:\n%s; acknowledging it anyway",
            tick.number, self._stall_timeout_s, self._loop.foreign_jobs, ready, stack,
        )
        self._call_soon(functools.partial(self._ack_when_idle, tick, force=True, overdue=True))

    # ---------------------------------------------------------------- reader threads
    def post(self, channel: Channel, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
        with self._lock:
            # What the simulator counts waits for its tick. The rest (a foreign job's result: MAVSDK's
            # discovery) goes to the loop at once: the tick it answers is held for it (foreign-job
            # grace), so it lands in that tick, not in whichever tick the thread happened to beat.
            if not self._detached and channel is not Channel.OTHER:
                self._held[channel].append((fn, args))
                return
        with contextlib.suppress(RuntimeError):  # detached: as on the wall clock
            self._loop.call_soon_threadsafe(fn, *args)

    def consumed(self, channel: Channel, amount: int) -> None:
        with self._lock:
            self._consumed[channel] += amount
            ready = self._complete_locked()
        if ready:
            self._call_soon(self._release)

    def thread_time(self) -> float:
        """The time reader threads stamp with: the tick whose inputs they are reading."""
        if self._detached:
            return self._loop.time()
        return self._thread_time_s

    # ---------------------------------------------------------------- loop thread
    def _on_datagram(self) -> None:
        while True:
            try:
                data = self._sock.recv(256)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # ICMP from a simulator not up yet
            try:
                msg = decode(data)
            except LockstepProtocolError as exc:
                self.protocol_errors += 1
                log.warning("lockstep: %s", exc)
                continue
            if isinstance(msg, Control):
                continue  # nothing the simulator says besides TICK
            with self._lock:
                if self._detached:
                    return
                if msg.number <= self._last_acked or self._pending is not None:
                    continue  # a repeat
                self._pending = msg
                self._pending_since = time.monotonic()
                ready = self._complete_locked()
            if ready:
                self._release()

    def _complete_locked(self) -> bool:
        tick = self._pending
        if tick is None or self._release_scheduled:
            return False
        for ch, sent in zip(COUNTED, tick.sent.as_tuple(), strict=True):
            if sent != UNCOUNTED and self._consumed[ch] < sent + self._offset[ch]:
                return False
        self._release_scheduled = True
        self._pending_since = time.monotonic()  # from now on the loop's answer is what is awaited
        return True

    def _resync(self) -> None:
        with self._lock:
            tick = self._pending
            if tick is None or self._release_scheduled or self._detached:
                return
            short = []
            for ch, sent in zip(COUNTED, tick.sent.as_tuple(), strict=True):
                missing = sent + self._offset[ch] - self._consumed[ch]
                if sent != UNCOUNTED and missing > 0:
                    self._offset[ch] -= missing
                    short.append(f"{ch.name.lower()} {missing}")
            self._release_scheduled = True
            self._pending_since = time.monotonic()
        self.resyncs += 1
        log.warning("lockstep: tick %d waited %.1f s for inputs that never came (%s); going on without",
                    tick.number, self._stall_timeout_s, ", ".join(short))
        self._release()

    def _release(self) -> None:
        with self._lock:
            tick = self._pending
            if tick is None or self._detached:
                return
            batch = self._held
            self._held = [[] for _ in Channel]
        self._loop.advance_to(tick.time_ns / NS_PER_S)
        for channel in batch:  # FIFO, each in its own handle as call_soon_threadsafe would run them
            for fn, args in channel:
                self._loop.call_soon(fn, *args)
        self._loop.call_soon(self._ack_when_idle, tick)

    def _ack_when_idle(self, tick: Tick, force: bool = False, overdue: bool = False) -> None:
        if self._detached or tick.number <= self._last_acked:
            return
        if not overdue and not self._loop.idle():
            self._loop.call_soon(self._ack_when_idle, tick, force)
            return
        if self._loop.foreign_jobs and not force:
            # Work on another thread (a MAVSDK call) may hand the loop its result in a moment: give
            # it up to foreign_job_grace_s of wall clock, re-checked when it ends (job-done hook) or
            # when the watch thread sees the grace run out. A job that needs the autopilot's answer
            # gets it in a later tick, so time must go on without it after the grace.
            with self._lock:
                self._job_wait = (tick, time.monotonic())
            return
        with self._lock:
            self._job_wait = None
            self._thread_time_s = tick.next_time_ns / NS_PER_S
            self._pending = None
            self._release_scheduled = False
            self._last_acked = tick.number
        self.ticks += 1
        with contextlib.suppress(OSError):
            self._sock.sendto(encode_control(Kind.ACK, tick.number), self._simulator)

    def _on_foreign_job_done(self) -> None:
        with self._lock:
            waited = self._job_wait
            self._job_wait = None
        if waited is not None:
            self._loop.call_soon(self._ack_when_idle, waited[0])

    def _call_soon(self, fn: Callable[[], None]) -> None:
        with contextlib.suppress(RuntimeError):  # the loop closed: nothing left to pace
            self._loop.call_soon_threadsafe(fn)


Pacer = WallClockPacer | LockstepGate


def _describe(handle: Any) -> str:
    """A ready handle for the log: its task's coroutine when it steps a task, else its callback."""
    callback = getattr(handle, "_callback", handle)
    owner = getattr(callback, "__self__", None)
    if isinstance(owner, asyncio.Task):
        return f"task {owner.get_coro().__qualname__}"  # type: ignore[union-attr]
    return getattr(callback, "__qualname__", repr(callback))


def foreign_job(loop: asyncio.AbstractEventLoop) -> contextlib.AbstractContextManager[None]:
    """Around an await whose result another thread delivers (not through the bridge): lockstep's loop
    then waits for it a moment before it lets time go on (see ``LockstepGate``); elsewhere nothing."""
    if isinstance(loop, LockstepLoop):
        return _ForeignJob(loop)
    return contextlib.nullcontext()


class _ForeignJob(contextlib.AbstractContextManager[None]):
    def __init__(self, loop: LockstepLoop) -> None:
        self._loop = loop

    def __enter__(self) -> None:
        self._loop.begin_foreign_job()

    def __exit__(self, *exc: object) -> None:
        self._loop.end_foreign_job()


def parse_clock_url(url: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` of the simulator's lockstep clock -> (host, port); ConfigError naming the fault."""
    prefix = "udp://"
    if not url.startswith(prefix):
        raise ConfigError(f"--lockstep {url!r}: expected udp://HOST:PORT")
    host, sep, port_text = url[len(prefix):].rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ConfigError(f"--lockstep {url!r}: expected udp://HOST:PORT with a port in 1..65535")
    return host, int(port_text)
