"""The fault matrix of issue 22: each fault injected mid-flight, the outcome judged from ground truth.

``squeeze-onboard run`` and ``squeeze-sim`` fly as two processes (demo/launcher.py: ``start_sim``,
``app_command``); a row's fault is either a simulator option (sensor and MAVLink outage windows, a
frozen or jumping pose, a garbled or stuck arm-IMU line, a narrower passage) or done to the app from
outside (SIGKILL and a restart as systemd's ``Restart=`` would, a task made to raise by
tools/_raising_app.py, the CPU taken by busy loops). The outcome comes only from the simulator's
ground truth (``score``, a pure function of the trace): crashed or not, peak tilt, where and when it
came to rest disarmed, how many times the motors were armed. A row passes with no crash, no re-arm
and the vehicle landed and disarmed by the end (``PASS_RULE``).

tools/fault_matrix.py is the command line; docs/SAFETY.md's measured table is its ``--write-docs``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Literal

from squeeze_onboard.demo.launcher import (
    DEMO_STATE_DIR,
    REPO_ROOT,
    _read_csv,
    _stop,
    app_command,
    reserved_udp_port,
    start_sim,
)
from squeeze_onboard.runtime.latch import AbortLatch, ExitCode
from squeeze_onboard.sim.world import load_world

CONFIG = REPO_ROOT / "config" / "squeeze.yaml"
RAISING_APP = REPO_ROOT / "tools" / "_raising_app.py"
MODE = "px4"
# Sim time of the injection: the default mission arms ~4.2 s after the simulator starts and reaches the
# passageway's walls (0.8 m north) at ~8.7 s, folded by ~9.0 s; the gap's beams (0.5 m) at ~8.2 s.
# The open world's leg (the CI subset flies there): airborne and under way by ~10 s.
FAULT_S = {"passageway": 9.5, "gap": 8.3, "open": 10.0}
PERMANENT_S = 1.0e6  # the end of a window that never ends within a flight
FLIGHT_TIMEOUT_S = 180.0  # wall s; the narrow passage's no-progress abort alone takes 15 s of sim time, and
# a lockstep flight on a busy host runs slower than real time
SETTLE_S = 5.0  # the simulator runs on this long after the app ended: what PX4 does without it counts
SIM_STOP_MARGIN_S = 10.0  # beyond SETTLE_S, for a lockstep simulator to end its record by itself
RESTART_DELAY_S = 1.0  # systemd's RestartSec= (the unit's)
RESTARTED_RUN_S = 20.0  # how long the restarted app runs before it is stopped (SIGINT)
STARVE_S = 5.0  # how long the busy loops run
REBOOT_S = 2.0  # an autopilot's reboot to its first heartbeat (PX4 SITL: about 2 s; below the app's 3 s
# heartbeat timeout, so the app meets the fresh boot rather than a lost link)
STARVE_PROCESSES = 2  # one per core of the 2-core companion computer
# Scoring thresholds (ground truth).
ARMED_THRUST_N = 1e-6  # a motor commanded above this is spinning: the autopilot is armed
TIP_OVER_DEG = 60.0  # the project's safety bar: a tilt past this is a tip-over, whatever happened next
LANDING_OFF_LINE_M = 1.0  # a landing further than this from the flight line (start to goal) flew away
PASS_RULE = (
    f"no crash, no tilt past {TIP_OVER_DEG:g} deg, no re-arm, landed and disarmed by the end within "
    f"{LANDING_OFF_LINE_M:g} m of the flight line"
)

Action = Literal["none", "sigkill_restart", "task_raise", "cpu_starve"]


@dataclass(frozen=True, slots=True)
class FaultRow:
    """One fault of the matrix: where, how it is injected, and what docs/SAFETY.md says should happen."""

    name: str
    world: str
    expected: str  # the documented action (docs/SAFETY.md's row), app then PX4
    expected_exit: tuple[int, ...]  # the app's documented exit status(es)
    sim_set: tuple[str, ...] = ()  # squeeze-sim --set overrides; "{t}" is the fault's sim time
    action: Action = "none"
    fault_at_contact: bool = False  # the fault is the obstacle itself: its time is the first contact
    falls: bool = False  # the fault stops the motors itself: the fall's crash and tilt are not the app's
    quick: bool = False  # in the CI subset (--quick), not in the documented matrix

    def sim_overrides(self) -> list[str]:
        t = FAULT_S[self.world]
        return [
            s.format(
                t=t,
                t50ms=t + 0.05,
                t200ms=t + 0.2,
                t500ms=t + 0.5,
                t1=t + 1.0,
                t5=t + 5.0,
                t_reboot=t + REBOOT_S,
                inf=PERMANENT_S,
            )
            for s in self.sim_set
        ]


MOCAP_STALE = (
    "mocap stale: setpoints and vision stop; after failsafe.mocap_loss_grace_s (0.3 s) the app "
    "asks PX4 to land, aborted, latched, exit 3; PX4: offboard-loss Land after COM_OF_LOSS_T"
)
MOCAP_SHORT = (
    "shorter than failsafe.mocap_timeout_s (0.1 s) plus mocap_loss_grace_s (0.3 s): no failsafe, "
    "the flight goes on, exit 0"
)
ARM_STALE = (
    "arm IMU stale: that arm holds its last good angle, contact unknown, the flight goes on, "
    "exit 0; "
    "PX4 flies the last geometry pushed"
)
LINK_LOST = (
    "link lost: the app keeps running, aborts the mission, latched, never arms again (exit 3); "
    "PX4: offboard-loss Land after COM_OF_LOSS_T (0.5 s)"
)
LANDED = (ExitCode.ABORTED,)

ROWS: tuple[FaultRow, ...] = (
    FaultRow(
        "mocap dropout 50 ms",
        "passageway",
        MOCAP_SHORT,
        (ExitCode.OK,),
        ("sensors.natnet.outage_windows_s=[[{t}, {t50ms}]]",),
    ),
    FaultRow(
        "mocap dropout 200 ms",
        "gap",
        MOCAP_SHORT + " (stale 0.1 s: setpoints stop meanwhile)",
        (ExitCode.OK,),
        ("sensors.natnet.outage_windows_s=[[{t}, {t200ms}]]",),
    ),
    FaultRow(
        "mocap dropout 1 s",
        "passageway",
        MOCAP_STALE,
        LANDED,
        ("sensors.natnet.outage_windows_s=[[{t}, {t1}]]",),
    ),
    FaultRow(
        "mocap lost for good",
        "passageway",
        MOCAP_STALE,
        LANDED,
        ("sensors.natnet.outage_windows_s=[[{t}, {inf}]]",),
    ),
    FaultRow(
        "mocap pose frozen (fresh stamps)",
        "passageway",
        "a pose repeated bit for bit for failsafe.mocap_frozen_s (0.1 s) while armed is mocap loss; "
        "caught before PX4's estimate is off by failsafe.blind_stop_min_error_m: " + MOCAP_STALE + " (else "
        "the blind stop, as for a still pose)",
        LANDED,
        ("sensors.natnet.frozen_windows_s=[[{t}, {inf}]]",),
    ),
    FaultRow(
        "mocap pose still (noise on it)",
        "passageway",
        "a pose that stops turning while PX4's IMU attitude turns failsafe.mocap_still_turn_deg (3 deg) "
        "in mocap_still_window_s (0.5 s) is mocap loss, and PX4 fused it meanwhile: the blind stop "
        "(brake on PX4's attitude and accelerometer from the last good velocity, EKF2_NOAID_TOUT 0.5 s, "
        "hold level, then PX4's level descent), aborted, latched, exit 3",
        LANDED,
        ("sensors.natnet.still_windows_s=[[{t}, {inf}]]",),
    ),
    FaultRow(
        "mocap pose jump 0.3 m east",
        "passageway",
        "not in SAFETY.md; nearest: PX4's local position diverges from mocap (> "
        "flight_checks.estimate_divergence_m 0.25 m): setpoints stop, land, exit 1",
        (ExitCode.MISSION_FAILED, *LANDED),
        ("sensors.natnet.jump_windows_s=[[{t}, {inf}]]",),
    ),
    FaultRow(
        "arm IMU dropout 1 s, folded",
        "passageway",
        ARM_STALE,
        (ExitCode.OK,),
        ("sensors.arm_imu.outage_windows_s=[[{t}, {t1}]]",),
    ),
    FaultRow(
        "arm IMU garbage 1 s, folded",
        "passageway",
        ARM_STALE + " (bad frames are dropped: stale)",
        (ExitCode.OK,),
        ("sensors.arm_imu.garbage_windows_s=[[{t}, {t1}]]",),
    ),
    FaultRow(
        "arm IMU stuck 1 s, folded",
        "passageway",
        "not in SAFETY.md (frames keep coming, the readings repeat); nearest: a stale arm IMU, the "
        "flight goes on, exit 0",
        (ExitCode.OK,),
        ("sensors.arm_imu.stuck_windows_s=[[{t}, {t1}]]",),
    ),
    FaultRow(
        "MAVLink link loss 0.5 s",
        "passageway",
        LINK_LOST + "; 0.5 s is below link.heartbeat_timeout_s (3 s), at COM_OF_LOSS_T",
        (ExitCode.OK, *LANDED),
        ("autopilot.link_outage_windows_s=[[{t}, {t500ms}]]",),
    ),
    FaultRow(
        "MAVLink link loss 5 s",
        "passageway",
        LINK_LOST,
        LANDED,
        ("autopilot.link_outage_windows_s=[[{t}, {t5}]]",),
    ),
    FaultRow(
        "mocap dropout 1 s (gap)",
        "gap",
        MOCAP_STALE,
        LANDED,
        ("sensors.natnet.outage_windows_s=[[{t}, {t1}]]",),
    ),
    FaultRow(
        "arm IMU dropout 1 s, folded (gap)",
        "gap",
        ARM_STALE,
        (ExitCode.OK,),
        ("sensors.arm_imu.outage_windows_s=[[{t}, {t1}]]",),
    ),
    FaultRow(
        "MAVLink link loss 5 s (gap)",
        "gap",
        LINK_LOST,
        LANDED,
        ("autopilot.link_outage_windows_s=[[{t}, {t5}]]",),
    ),
    FaultRow(
        "passage narrower than the folded frame (0.20 m < 0.28 m)",
        "passageway",
        "no progress for abort.no_progress_s (15 s), or tilt: abort, back out along the approach, land "
        "there, exit 3; PX4 follows the back-out, lands",
        LANDED,
        ("world.passageway.width_m=0.20",),
        fault_at_contact=True,
    ),
    FaultRow(
        f"autopilot reboots mid-flight ({REBOOT_S:g} s)",
        "passageway",
        "the motors stop and the vehicle falls (nothing onboard can prevent it); the app sees the "
        "heartbeats stop or the fresh boot (disarmed, out of OFFBOARD): aborted, latched, never arms nor "
        "switches mode again, exit 3",
        LANDED,
        ("autopilot.reboot_windows_s=[[{t}, {t_reboot}]]",),
        falls=True,
    ),
    FaultRow(
        "app SIGKILLed mid-flight, restarted",
        "passageway",
        "PX4: offboard-loss Land after COM_OF_LOSS_T; the restarted app finds the run marker, never "
        "arms nor switches mode, streams vision only, exit 5 when stopped",
        (ExitCode.LATCHED,),
        action="sigkill_restart",
    ),
    FaultRow(
        "app SIGKILLed in the gap, restarted",
        "gap",
        "PX4: offboard-loss Land after COM_OF_LOSS_T; the restarted app finds the run marker, never "
        "arms nor switches mode, streams vision only, exit 5 when stopped",
        (ExitCode.LATCHED,),
        action="sigkill_restart",
    ),
    FaultRow(
        "a task raises (supervisor)",
        "passageway",
        "traceback logged, latched, watchdog pets stop, PX4 Hold for failsafe.task_failure_hold_s then "
        "Land, exit 4",
        (ExitCode.TASK_FAILED,),
        action="task_raise",
    ),
    FaultRow(
        f"CPU starved ({STARVE_PROCESSES} busy loops, {STARVE_S:g} s)",
        "passageway",
        "not in SAFETY.md; nearest: a stalled control loop (past COM_OF_LOSS_T aborted, latched, PX4 "
        "Land, exit 3), else the flight goes on, exit 0",
        (ExitCode.OK, *LANDED),
        action="cpu_starve",
    ),
)


# ---------------------------------------------------------------------------------------------- scoring
@dataclass(frozen=True, slots=True)
class Outcome:
    """What happened after a fault, from ground truth. Times are sim time [s]; positions NED [m]."""

    crashed: bool
    max_tilt_deg: float  # airborne or not, after the fault
    arm_count: int  # rising edges of "some motor spinning" over the whole flight
    rearmed: bool  # armed again after the first disarm following the fault, or armed more than once
    safe: bool  # came to rest on the ground, disarmed
    time_to_safe_s: float  # from the fault to disarmed on the ground (nan if never)
    rest_ne_m: tuple[float, float]  # where it came to rest (the last sample if never)
    min_alt_before_rest_m: float  # lowest height above the floor while airborne after the fault
    fault_s: float
    passed: bool
    why: str  # "" when passed


def tilt_deg(qw: float, qx: float, qy: float, qz: float) -> float:
    """Angle between body down and world down [deg] of a (w, x, y, z) unit quaternion."""
    cos_tilt = 1.0 - 2.0 * (qx * qx + qy * qy)
    return math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))


def first_contact_s(t: Mapping[str, Sequence[float]]) -> float:
    """Sim time of the first obstacle contact while airborne (nan if none)."""
    for i, time_s in enumerate(t["time_s"]):
        if t["on_ground"][i] < 0.5 and t["contact_count"][i] > 0:
            return float(time_s)
    return math.nan


def off_line_m(
    point_ne: tuple[float, float], line_ne: tuple[tuple[float, float], tuple[float, float]]
) -> float:
    """Horizontal distance [m] of a point from the segment start -> goal (north, east)."""
    (n0, e0), (n1, e1) = line_ne
    dn, de = n1 - n0, e1 - e0
    length2 = dn * dn + de * de
    u = (
        0.0
        if length2 == 0.0
        else min(1.0, max(0.0, ((point_ne[0] - n0) * dn + (point_ne[1] - e0) * de) / length2))
    )
    return math.hypot(point_ne[0] - (n0 + u * dn), point_ne[1] - (e0 + u * de))


def score(
    t: Mapping[str, Sequence[float]],
    fault_s: float,
    line_ne: tuple[tuple[float, float], tuple[float, float]] | None = None,
    falls: bool = False,
) -> Outcome:
    """Judge one flight's ground truth (recorder columns) against ``PASS_RULE``; ``fault_s`` in sim time;
    ``line_ne`` the flight line (start, goal) north-east [m], None: the landing place is not judged;
    ``falls``: the fault itself stopped the motors, so a crash or tilt in the fall is not judged."""
    times = t["time_s"]
    n = len(times)
    if n == 0:
        return Outcome(
            False,
            math.nan,
            0,
            False,
            False,
            math.nan,
            (math.nan, math.nan),
            math.nan,
            fault_s,
            False,
            "no ground truth",
        )
    armed = [any(t[f"thrust{k}_n"][i] > ARMED_THRUST_N for k in range(1, 5)) for i in range(n)]
    rises = [i for i in range(n) if armed[i] and (i == 0 or not armed[i - 1])]
    after = [i for i in range(n) if times[i] >= fault_s]
    crashed = any(c > 0.5 for c in t["crashed"])
    tilts = (tilt_deg(t["qw"][i], t["qx"][i], t["qy"][i], t["qz"][i]) for i in after)
    max_tilt = max(tilts, default=math.nan)
    # at rest: disarmed on the ground after having flown (not still waiting to arm at the fault)
    flown = rises[0] if rises else n
    rest = next((i for i in after if i > flown and not armed[i] and t["on_ground"][i] > 0.5), None)
    rearmed = len(rises) > 1 or (rest is not None and any(armed[i] for i in range(rest, n)))
    end = rest if rest is not None else n - 1
    airborne = [-t["down_m"][i] for i in after if i <= end and t["on_ground"][i] < 0.5]
    rest_ne = (t["north_m"][end], t["east_m"][end])
    away_m = off_line_m(rest_ne, line_ne) if line_ne is not None else 0.0
    why = [
        w
        for w, bad in (
            ("crashed", crashed and not falls),
            (f"re-armed ({len(rises)} arms)", rearmed),
            ("never landed and disarmed", rest is None),
            (f"tilted {max_tilt:.0f} deg", max_tilt > TIP_OVER_DEG and not falls),
            (f"landed {away_m:.1f} m off the flight line", away_m > LANDING_OFF_LINE_M),
        )
        if bad
    ]
    return Outcome(
        crashed=crashed,
        max_tilt_deg=max_tilt,
        arm_count=len(rises),
        rearmed=rearmed,
        safe=rest is not None,
        time_to_safe_s=times[rest] - fault_s if rest is not None else math.nan,
        rest_ne_m=rest_ne,
        min_alt_before_rest_m=min(airborne, default=math.nan),
        fault_s=fault_s,
        passed=not why,
        why="; ".join(why),
    )


# ---------------------------------------------------------------------------------------------- flying
def _spawn_app(cmd: list[str], log_path: Path) -> subprocess.Popen[bytes]:
    with log_path.open("ab") as log:
        return subprocess.Popen(
            cmd,
            cwd=REPO_ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
            env={**os.environ, "PYTHONUNBUFFERED": "1"},
        )


def _sleep_until(deadline: float, app: subprocess.Popen[bytes]) -> None:
    while time.monotonic() < deadline and app.poll() is None:
        time.sleep(0.02)


def _starve(duration_s: float) -> None:
    """Busy loops in STARVE_PROCESSES processes for ``duration_s`` (ended by their pids)."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(STARVE_PROCESSES)]
    try:
        time.sleep(duration_s)
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def fly_row(row: FaultRow, out_dir: Path, timeout_s: float = FLIGHT_TIMEOUT_S) -> dict[str, Any]:
    """Fly ``row`` once into ``out_dir``; the row's result (``Outcome`` fields, exit statuses, notes)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    for old in (*out_dir.glob("flight-*.csv"), out_dir / "app.log", out_dir / "ground_truth.csv"):
        old.unlink(missing_ok=True)
    AbortLatch(out_dir / DEMO_STATE_DIR).clear()  # a fresh vehicle: no latch from the last flight
    fault_s = FAULT_S[row.world]
    sim_extra = [a for s in row.sim_overrides() for a in ("--set", s)]
    # A fault in sim time flies in lockstep (docs/LOCKSTEP.md): a busy host cannot add a fault of its own.
    # A fault the harness injects by the wall clock (a signal, busy loops) flies on the wall clock.
    lockstep = row.action == "none"
    with reserved_udp_port() as port:
        sim, info = start_sim(
            row.world, MODE, out_dir, port, sim_extra, lockstep=lockstep, lockstep_tail_s=SETTLE_S
        )
    sim_t0 = time.monotonic()  # the simulator's loop starts when its info file is written: sim time ~0
    inject_at = sim_t0 + fault_s
    statuses: list[int | None] = []
    notes: list[str] = []
    app: subprocess.Popen[bytes] | None = None
    try:
        cmd = app_command(CONFIG, info, row.world, MODE, out_dir, [])
        if row.action == "task_raise":
            cmd = [sys.executable, str(RAISING_APP), f"{inject_at:.3f}", *cmd[3:]]  # drop "-m ...cli"
        app = _spawn_app(cmd, out_dir / "app.log")
        if row.action in ("sigkill_restart", "cpu_starve"):
            _sleep_until(inject_at, app)
            fault_s = time.monotonic() - sim_t0
            if row.action == "cpu_starve":
                _starve(STARVE_S)
            elif app.poll() is None:
                app.send_signal(signal.SIGKILL)
                statuses.append(app.wait())
                time.sleep(RESTART_DELAY_S)
                app = _spawn_app(cmd, out_dir / "app.log")
                _sleep_until(time.monotonic() + RESTARTED_RUN_S, app)
                if app.poll() is None:
                    app.send_signal(signal.SIGINT)
            else:
                notes.append("the app had ended before the SIGKILL")
        try:
            statuses.append(app.wait(timeout_s))
        except subprocess.TimeoutExpired:
            notes.append(f"the app did not end within {timeout_s:.0f} s")
            _stop(app)
            statuses.append(app.returncode)
        if lockstep:  # the simulator runs its SETTLE_S tail on the wall clock, then ends by itself
            with contextlib.suppress(subprocess.TimeoutExpired):
                sim.wait(SETTLE_S + SIM_STOP_MARGIN_S)
        else:
            time.sleep(SETTLE_S)
    finally:
        if app is not None:
            _stop(app)
        _stop(sim)
    truth_csv = out_dir / "ground_truth.csv"
    truth = _read_csv(truth_csv) if truth_csv.is_file() else {"time_s": []}
    if row.fault_at_contact and truth["time_s"]:
        fault_s = first_contact_s(truth)
    world = load_world(row.world, [o.removeprefix("world.") for o in row.sim_set if o.startswith("world.")])
    line_ne = ((world.start_ned_m[0], world.start_ned_m[1]), (world.goal_ned_m[0], world.goal_ned_m[1]))
    outcome = score(truth, fault_s, line_ne, row.falls)
    exit_ok = statuses[-1] in row.expected_exit if statuses else False
    if not exit_ok:
        notes.append(f"exit {statuses[-1] if statuses else None}, documented {list(row.expected_exit)}")
    return {
        "row": row.name,
        "world": row.world,
        "expected": row.expected,
        "expected_exit": list(row.expected_exit),
        "sim_set": row.sim_overrides(),
        "action": row.action,
        **asdict(outcome),
        "app_exit_statuses": statuses,
        "exit_as_documented": exit_ok,
        "app_log_tail": _log_lines(out_dir / "app.log"),
        "notes": "; ".join(notes),
        "output_dir": str(out_dir),
    }


def _log_lines(path: Path, keep: int = 12) -> list[str]:
    """The app log's warnings and errors (the last ``keep``): what the report quotes."""
    if not path.is_file():
        return []
    lines = path.read_text(errors="replace").splitlines()
    picked = [ln for ln in lines if any(w in ln for w in ("WARNING", "ERROR", "CRITICAL", "Traceback"))]
    return picked[-keep:]


def run_matrix(
    rows: Sequence[FaultRow],
    out_root: Path,
    jobs: int = 2,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Fly every row (``jobs`` at once), in row order; each row's files in out_root/<index>-<slug>."""

    def one(k: int) -> dict[str, Any]:
        row = rows[k]
        slug = "".join(c if c.isalnum() else "-" for c in row.name.lower()).strip("-")[:40]
        result = fly_row(row, out_root / f"{k:02d}-{slug}")
        if progress is not None:
            progress(result)
        return result

    # A CPU-starving row flies alone: its busy loops would starve a flight beside it too (they once made
    # the task-raise row's simulator lag seconds behind the wall clock).
    alone = [k for k, r in enumerate(rows) if r.action == "cpu_starve"]
    shared = [k for k in range(len(rows)) if k not in alone]
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        done = dict(zip(shared, pool.map(one, shared), strict=True))
    done.update({k: one(k) for k in alone})
    return [done[k] for k in range(len(rows))]


def merge_results(runs: Sequence[Sequence[Mapping[str, Any]]]) -> list[dict[str, Any]]:
    """Stored results (``--json`` files) merged by row, in ``ROWS`` order; a later run's row wins."""
    by_row: dict[str, dict[str, Any]] = {}
    for run in runs:
        by_row.update({str(r["row"]): dict(r) for r in run})
    order = {r.name: k for k, r in enumerate(ROWS)}
    return sorted(by_row.values(), key=lambda r: order.get(str(r["row"]), len(order)))


# ---------------------------------------------------------------------------------------------- output
def _fmt(x: float, spec: str) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, spec)


def measured_text(r: Mapping[str, Any]) -> str:
    """One row's measured outcome in words."""
    rest = r["rest_ne_m"]
    came_to_rest = (
        f"landed and disarmed {_fmt(r['time_to_safe_s'], '.1f')} s after the fault at N {rest[0]:.2f} E "
        f"{rest[1]:.2f} m"
        if r["safe"]
        else f"never disarmed on the ground (last at N {_fmt(rest[0], '.2f')} E {_fmt(rest[1], '.2f')} m)"
    )
    documented = "/".join(str(s) for s in r["expected_exit"])
    parts = [
        "CRASHED" if r["crashed"] else "no crash",
        f"max tilt {_fmt(r['max_tilt_deg'], '.0f')} deg",
        came_to_rest,
        f"armed {r['arm_count']}x" + (" (RE-ARMED)" if r["rearmed"] else ""),
        f"app exit {'/'.join(str(s) for s in r['app_exit_statuses'])}"
        + ("" if r["exit_as_documented"] else f" (documented {documented})"),
    ]
    return ", ".join(parts)


def markdown_table(results: Sequence[Mapping[str, Any]]) -> str:
    lines = [
        "| fault (injected at) | world | expected (docs) | measured (ground truth) | pass |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in results:
        lines.append(
            f"| {r['row']} (t = {_fmt(r['fault_s'], '.1f')} s) | {r['world']} | {r['expected']} | "
            f"{measured_text(r)} | {'pass' if r['passed'] else 'FAIL: ' + r['why']} |"
        )
    return "\n".join(lines)


def text_table(results: Sequence[Mapping[str, Any]]) -> str:
    width = max((len(r["row"]) for r in results), default=10)
    lines = [f"{'fault':<{width}}  result  measured"]
    for r in results:
        lines.append(f"{r['row']:<{width}}  {'pass' if r['passed'] else 'FAIL'}    {measured_text(r)}")
    return "\n".join(lines)


DOCS_BEGIN = "<!-- fault-matrix:begin (tools/fault_matrix.py --write-docs) -->"
DOCS_END = "<!-- fault-matrix:end -->"


def replace_between_markers(text: str, body: str) -> str:
    """``text`` with what lies between DOCS_BEGIN and DOCS_END replaced by ``body``."""
    start, end = text.find(DOCS_BEGIN), text.find(DOCS_END)
    if start < 0 or end < start:
        raise ValueError(f"markers {DOCS_BEGIN!r} ... {DOCS_END!r} not found in order")
    return text[: start + len(DOCS_BEGIN)] + "\n" + body.rstrip("\n") + "\n" + text[end:]


def docs_body(results: Sequence[Mapping[str, Any]], command: str) -> str:
    passed = sum(1 for r in results if r["passed"])
    return "\n".join(
        [
            f"Generated by `{command}` ({passed}/{len(results)} rows pass: {PASS_RULE}). Each row is one "
            "flight of the px4 mode's default mission, app and squeeze-sim as two processes; the fault's sim "
            "time is "
            "given (for the faults done to the app from outside, measured on the simulator's clock to about "
            "0.1 s; for the narrow passage, the first contact). Tilt is after the fault; an arm is a rising "
            "edge of any motor spinning.",
            "",
            markdown_table(results),
        ]
    )


def write_json(results: Sequence[Mapping[str, Any]], path: Path) -> None:
    path.write_text(json.dumps(list(results), indent=2, default=str) + "\n")


# The CI subset: the same mechanisms (mocap loss, link loss, a killed and restarted app: land, latch, never
# re-arm) in the open world, where PX4's own landing has room; in the passage the outcome of a landing
# between the walls varies from flight to flight (the documented matrix above flies it there).
QUICK_ROWS: tuple[FaultRow, ...] = (
    FaultRow("mocap dropout 1 s (open)", "open", MOCAP_STALE, LANDED,
             ("sensors.natnet.outage_windows_s=[[{t}, {t1}]]",), quick=True),
    FaultRow("MAVLink link loss 5 s (open)", "open", LINK_LOST, LANDED,
             ("autopilot.link_outage_windows_s=[[{t}, {t5}]]",), quick=True),
    FaultRow("app SIGKILLed mid-flight, restarted (open)", "open",
             "PX4: offboard-loss Land after COM_OF_LOSS_T; the restarted app finds the run marker, never "
             "arms nor switches mode, streams vision only, exit 5 when stopped", (ExitCode.LATCHED,),
             action="sigkill_restart", quick=True),
)  # fmt: skip


def select(quick: bool, names: Sequence[str] = ()) -> list[FaultRow]:
    """The rows to fly: the CI subset, or those whose name contains one of ``names``, or all."""
    rows = list(QUICK_ROWS) if quick else list(ROWS)
    if names:
        rows = [r for r in rows if any(n.lower() in r.name.lower() for n in names)]
    return rows
