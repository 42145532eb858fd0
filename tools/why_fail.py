#!/usr/bin/env python3
"""Why flights of the wide envelope fail (issue 25): each flight classified by mechanism, tuning draws only.

Reads the stored flights of ``envelope_wide`` (px4 mode, the per-mode set ``wide.modes=[px4]``) from a
results directory of ``tools/evaluate.py`` (``--fly`` flies the missing ones first, through the same
command), and for each flight reads its ground truth (the simulator's CSV), the app's flight log and the
app's log, and puts it in one class, first match wins:

==============================  =====================================================================
class                           definition (ground truth unless named)
==============================  =====================================================================
``through``                     the evaluation's success
``through, wedged too long``    through and to the goal, but wedged longer than ``metrics.max_stall_s``
``crash during back-out``       crashed after an abort that began before the tip-over did
``tipped before the opening``   the tilt past the app's abort limit (acos(weight / full thrust), 64 deg),
                                the tip-over begun (the tilt last under ``ONSET_TILT_DEG``) more than
                                ``ENTRANCE_DEPTH_M`` before the entrance, along the opening's axis
``tipped at the entrance``      ... within ``ENTRANCE_DEPTH_M`` of the entrance (wedged on the wall ends)
``tipped inside``               ... inside the opening
``exit instability``            ... in the first ``EXIT_WINDOW_M`` past the exit; or through and failed
                                with a tilt beyond ``EXIT_TILT_DEG`` there
``tipped after the exit``       ... farther on
``crash, upright``              crashed without a tilt past the limit
``went around``                 beyond the far end, but outside the opening within its extent (the
                                metrics' ``went_around``: past a wall's outer face), upright
``abort, not needed``           a safe abort (the app's exit 3) with the frame upright, of an opening
                                wider than the folded frame: every wide draw is one
``wedged, no abort``            not through, upright, no abort (the mission's timeout)
``missed the goal``             through, upright, farther than ``metrics.goal_radius_m`` from the goal
==============================  =====================================================================

A tip-over counts as a tip-over whether the app aborted on it (its tilt or rate criterion) or not, and
whether it ended on the floor or not; the table counts the crashes and aborts of each class.

Each flight also carries the geometry's verdict on its approach: the lateral offset across the opening's
axis at the entrance against ``model.geometry.entrance_centring_limit_m`` (w/2 - l: beyond it one arm
folds fully while the other overlaps its wall end), the folded width's margin (width - folded width) and
the approach yaw relative to the opening's axis.

``--pilot`` flies the same draws with the simulator's in-test pilot (tests/sim/sim_flight.py: PD/PID on
the true state, allocation with the current J(beta) at once, the paper's yaw admittance), in process: the
same world, friction and start yaw, no autopilot, no mocap noise or latency, no goal. It separates "the
physics cannot" from "the app does not".

Never the held-out draws: this tool has no draw-set option, refuses a results directory that holds
another set, and flies (``--fly``) the tuning draws only.

  nice -n 10 tools/why_fail.py --flights 48 --fly --workers 2 --results runs/why-wide --pilot --json
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import re
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

from squeeze_onboard.evaluation import cli_main  # noqa: E402
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord  # noqa: E402
from squeeze_onboard.evaluation.metrics import went_around  # noqa: E402
from squeeze_onboard.evaluation.params import EvaluationParams, load_evaluation_params  # noqa: E402
from squeeze_onboard.evaluation.runners import job_world, obstacle_span_of  # noqa: E402
from squeeze_onboard.evaluation.store import ResultStore  # noqa: E402
from squeeze_onboard.evaluation.suite import (  # noqa: E402
    Trial,
    build_suite,
    draw_seed,
    wide_envelope_draws,
)
from squeeze_onboard.evaluation.traces import clock_offset_s  # noqa: E402
from squeeze_onboard.model.geometry import entrance_centring_limit_m  # noqa: E402
from squeeze_onboard.runtime.latch import ExitCode  # noqa: E402
from squeeze_onboard.runtime.params import AbortParams  # noqa: E402
from squeeze_onboard.sim_config import load_sim_config, load_vehicle  # noqa: E402

DRAWS = "tuning"  # the only set this tool reads or flies (docs/EVALUATION.md, "Tuning and held-out draws")
MODE = "px4"
ENTRANCE_DEPTH_M = 0.1  # "at the entrance": within 0.1 m of it along the axis (the classes' boundary)
EXIT_WINDOW_M = 0.3  # the exit's dynamics: the first 0.3 m past the exit (the issue's window)
FOLDED_RAD = math.radians(8.0)  # a fold this far from 90 deg is contact (the app's contact_fold_rad)
EXIT_BEFORE_SAMPLES = 125  # the height before the exit: the median over the 0.5 s before (the 4 ms truth)
EXIT_TILT_DEG = 30.0  # a frame through the opening tilted beyond this in the exit window: exit instability
ONSET_TILT_DEG = 15.0  # a tip-over "begins" where the tilt last was under this (hovering and pushing: < 12)
ONE_ARM_FOLD_DEG = 30.0  # one arm folded this far with the other open: caught on one wall end
# what the correlation table looks at: the draw's numbers and the derived geometry
FACTORS = (
    "margin_m",
    "arm_error_still_deg",
    "abs_offset_across_m",
    "offset_over_limit",
    "abs_relative_yaw_deg",
    "abs_axis_yaw_deg",
    "speed_m_s",
    "friction",
    "length_m",
    "entrance_distance_m",
    "mocap_noise_m",
    "mocap_latency_s",
)
CLASSES = (
    "through",
    "through, wedged too long",
    "crash during back-out",
    "tipped before the opening",
    "tipped at the entrance",
    "tipped inside",
    "exit instability",
    "tipped after the exit",
    "crash, upright",
    "went around",
    "abort, not needed",
    "wedged, no abort",
    "missed the goal",
    "job error",
)
ABORT_RE = re.compile(r"ERROR squeeze_onboard\.runtime\.app: abort: (?P<reason>.*?)(; backing out|; landing)")
CRASH_RE = re.compile(r"CRITICAL squeeze_onboard\.runtime\.app: crashed: (?P<reason>.*?): killing the motors")
LOG_TIME_RE = re.compile(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) ")


class WhyFailError(ValueError):
    """Bad input to the tool (a results directory of another draw set, a missing log)."""


@dataclass
class Flight:
    """One flight of the wide envelope, its draw and what its logs say. Lengths [m], angles [deg]."""

    index: int
    key: str
    world: str
    draw: dict[str, float]
    margin_m: float  # width - folded width
    centring_limit_m: float | None  # w/2 - l (None where it does not apply)
    offset_across_m: float  # the flight line off the opening's centre line at the entrance, across its axis
    relative_yaw_deg: float  # approach yaw minus the opening's axis
    klass: str = ""
    success: bool = False
    crashed: bool = False
    passed: bool = False
    reached_goal: bool = False
    stall_s: float = math.nan
    height_loss_m: float = math.nan
    final_error_m: float = math.nan
    exit_status: float = math.nan
    abort_reason: str = ""
    abort_t_s: float | None = None  # simulation time
    crash_reason: str = ""
    max_tilt_deg: float = math.nan
    tilt_over_limit_t_s: float | None = None  # first time past the abort limit (simulation time)
    tilt_over_limit_s_m: float | None = None  # along the axis from the entrance, then
    tilt_over_limit_folded: bool | None = None  # an arm folded where the tip-over began
    onset_t_s: float | None = None  # where it began: the last sample under ONSET_TILT_DEG before the limit
    onset_fold_deg: tuple[float, float] | None = None  # each arm's fold then
    onset_one_arm: bool | None = None  # one arm folded beyond ONE_ARM_FOLD_DEG, the other open (hooked)
    onset_held_s: float = math.nan  # how long the frame had stood still along the axis by then
    exit_max_tilt_deg: float = math.nan  # in the first EXIT_WINDOW_M past the exit
    exit_height_loss_m: float = math.nan
    deepest_s_m: float = math.nan  # farthest along the axis from the entrance (CG)
    wedge_s_m: float = math.nan  # where the longest stall was (along the axis)
    entry_offset_measured_m: float = math.nan  # across the axis at the first fold (ground truth)
    first_fold_s_m: float = math.nan
    duration_s: float = math.nan
    notes: str = ""
    arm_error_still_deg: float = math.nan  # the app's arm-angle error while the true arm is still (99th pct)
    went_around: bool = False  # beyond the far end, but outside the opening inside its extent (metrics)
    pilot: dict[str, Any] | None = None

    def factor(self, name: str) -> float:
        if name == "margin_m":
            return self.margin_m
        if name == "abs_offset_across_m":
            return abs(self.offset_across_m)
        if name == "offset_over_limit":
            lim = self.centring_limit_m
            return abs(self.offset_across_m) / lim if lim else math.nan
        if name == "abs_relative_yaw_deg":
            return abs(self.relative_yaw_deg)
        if name == "abs_axis_yaw_deg":
            return abs(self.draw["axis_yaw_deg"])
        if name == "arm_error_still_deg":
            return self.arm_error_still_deg
        return float(self.draw[name])


# --- reading the logs ---------------------------------------------------------------------------------


def read_csv_columns(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV with '#' comment lines: numeric ones as float arrays, the rest as object arrays."""
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(row for row in fh if not row.startswith("#"))
        header = next(reader, None)
        if header is None:
            raise WhyFailError(f"{path}: empty file, expected a CSV header")
        rows = [row for row in reader if row]
    out: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        cells = [row[j] if j < len(row) else "" for row in rows]
        try:
            out[name.strip()] = np.array([float(c) if c != "" else math.nan for c in cells])
        except ValueError:
            out[name.strip()] = np.array(cells, dtype=object)
    return out


def tilt_deg(g: dict[str, np.ndarray]) -> np.ndarray:
    x, y = g["qx"], g["qy"]
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)))


def _log_events(app_log: Path) -> dict[str, Any]:
    """Abort and crash reasons, and the wall-clock time of the abort."""
    events: dict[str, Any] = {"abort": "", "crash": "", "abort_wall": None}
    if not app_log.exists():
        return events
    for line in app_log.read_text(encoding="utf-8", errors="replace").splitlines():
        if m := ABORT_RE.search(line):
            events["abort"] = events["abort"] or m["reason"]
            if events["abort_wall"] is None and (t := LOG_TIME_RE.match(line)):
                events["abort_wall"] = t[1]
        elif m := CRASH_RE.search(line):
            events["crash"] = events["crash"] or m["reason"]
    return events


def _abort_time_s(
    flight_log: dict[str, np.ndarray], g: dict[str, np.ndarray], level_m: float
) -> float | None:
    """Simulation time of an abort: the app's first row in phase ``hover`` (the back-out's reference flies
    as a hover, runtime/abort.py: BackOut) in a flight that aborted, on the simulation's clock (the two logs
    aligned where both first cross ``level_m`` north, traces.clock_offset_s)."""
    phases = flight_log.get("phase")
    if phases is None:
        return None
    idx = [i for i, p in enumerate(phases) if str(p) == "hover"]
    if not idx:
        return None
    t_app = flight_log["time_s"]
    offset = clock_offset_s(g["time_s"], g["north_m"], t_app, flight_log["pos_n_m"], level_m)
    return float(t_app[idx[0]] - (offset or 0.0))


# --- one flight ---------------------------------------------------------------------------------------


def _opening_frame(job: FlightJob) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(entrance centre NE, axis NE unit, right-of-axis NE unit, length along the axis) of a job's world."""
    world = job_world(job)
    obstacles = list(world.obstacles)
    if len(obstacles) != 2:
        raise WhyFailError(
            f"{job.world}: expected two obstacles (a gap or a passageway), got {len(obstacles)}"
        )
    yaw = float(obstacles[0].yaw_rad)
    axis = np.array([math.cos(yaw), math.sin(yaw)])
    right = np.array([-math.sin(yaw), math.cos(yaw)])
    mid = 0.5 * (np.array(obstacles[0].center_ne_m) + np.array(obstacles[1].center_ne_m))
    half_len = float(obstacles[0].half_size_ne_m[0])
    return mid - half_len * axis, axis, right, 2.0 * half_len


def line_offset_across_m(entrance_ne_m: np.ndarray, axis_ne: np.ndarray, right_ne: np.ndarray) -> float:
    """Where the flight line (east = 0, flown north) crosses the entrance's line across the opening's axis,
    its offset from the entrance's centre along ``right_ne`` [m] (+: the line runs right of the centre)."""
    u = float(entrance_ne_m[0] + entrance_ne_m[1] * axis_ne[1] / axis_ne[0])  # north where it crosses
    return float(np.dot(np.array([u, 0.0]) - entrance_ne_m, right_ne))


def analyse(
    trial: Trial,
    record: FlightRecord | None,
    index: int,
    folded_m: float,
    vehicle: Any,
    params: EvaluationParams,
) -> Flight:
    job = trial.job
    draw = dict(trial.point)
    entrance, axis, right, length = _opening_frame(job)
    width = float(draw["width_m"])
    limit = entrance_centring_limit_m(vehicle, width)
    f = Flight(
        index=index,
        key=job.key,
        world=job.world,
        draw=draw,
        margin_m=width - folded_m,
        centring_limit_m=limit,
        offset_across_m=line_offset_across_m(entrance, axis, right),
        relative_yaw_deg=float(draw["approach_yaw_deg"] - draw["axis_yaw_deg"]),
    )
    if record is None or record.status != "ok" or record.metrics is None:
        f.klass = "job error"
        f.notes = "no record" if record is None else record.error[:200]
        return f
    m = record.metrics
    f.success, f.crashed, f.passed, f.reached_goal = m.success, m.crashed, m.passed_obstacle, m.reached_goal
    f.stall_s, f.height_loss_m, f.final_error_m = m.stall_time_s, m.height_loss_m, m.final_position_error_m
    f.duration_s = m.duration_s
    f.exit_status = dict(record.values).get("app_exit_status", math.nan)
    f.notes = record.notes
    truth = record.artifact("ground_truth_csv")
    flight_log = record.artifact("app_log")
    if truth is None or not Path(truth).exists():
        raise WhyFailError(f"{job.key}: its ground truth is not on this machine ({truth})")
    g = read_csv_columns(Path(truth))
    work = Path(truth).parent
    events = _log_events(work / "app.log")
    f.abort_reason, f.crash_reason = events["abort"], events["crash"]
    fl = read_csv_columns(Path(flight_log)) if flight_log and Path(flight_log).exists() else {}
    if f.abort_reason and fl:
        f.abort_t_s = _abort_time_s(fl, g, 0.5 * (float(g["north_m"][0]) + float(entrance[0])))

    ne = np.column_stack((g["north_m"], g["east_m"])) - entrance
    s = ne @ axis  # along the axis from the entrance
    c = ne @ right  # across it (right of the axis)
    tilt = tilt_deg(g)
    beta = np.column_stack((g["beta1_rad"], g["beta2_rad"]))
    folded = np.max(np.abs(beta - 0.5 * math.pi), axis=1) > FOLDED_RAD
    airborne = g["on_ground"] < 0.5
    t = g["time_s"]
    f.max_tilt_deg = float(np.max(tilt))
    f.deepest_s_m = float(np.max(s))
    limit_deg = math.degrees(abort_tilt_limit_rad(vehicle))
    over = np.flatnonzero((tilt > limit_deg) & (t > 1.0))
    if over.size:
        i = int(over[0])
        f.tilt_over_limit_t_s = float(t[i])
        # where the tip-over began: the last sample before the crossing with the tilt under ONSET_TILT_DEG
        calm = np.flatnonzero(tilt[:i] < ONSET_TILT_DEG)
        j = int(calm[-1]) if calm.size else i
        f.tilt_over_limit_s_m = float(s[j])
        f.onset_t_s = float(t[j])
        fold_deg = np.degrees(np.abs(beta[j] - 0.5 * math.pi))
        f.onset_fold_deg = (float(fold_deg[0]), float(fold_deg[1]))
        f.tilt_over_limit_folded = bool(folded[j])
        f.onset_one_arm = bool(max(fold_deg) > ONE_ARM_FOLD_DEG and min(fold_deg) < math.degrees(FOLDED_RAD))
        # how long the frame had stood still along the axis (in contact) when the tip-over began
        dt = float(np.median(np.diff(t)))
        lag = max(1, round(params.metrics.stall_smoothing_s / dt))
        moving = np.flatnonzero(
            np.abs(s[lag : j + 1] - s[: j + 1 - lag]) / (lag * dt) > params.metrics.stall_speed_m_s
        )
        f.onset_held_s = float(t[j] - t[moving[-1] + lag]) if moving.size else float(t[j] - t[0])
    fold_idx = np.flatnonzero(folded & airborne)
    if fold_idx.size:
        f.entry_offset_measured_m = float(c[fold_idx[0]])
        f.first_fold_s_m = float(s[fold_idx[0]])
    past = np.flatnonzero(s > length)
    if past.size:
        i0 = int(past[0])
        win = np.flatnonzero((s > length) & (s <= length + EXIT_WINDOW_M) & (np.arange(s.size) >= i0))
        win = win[win < i0 + int(3.0 / max(float(np.median(np.diff(t))), 1e-3))]  # within 3 s of the exit
        if win.size:
            f.exit_max_tilt_deg = float(np.max(tilt[win]))
            before = g["down_m"][max(0, i0 - EXIT_BEFORE_SAMPLES) : i0 + 1]
            f.exit_height_loss_m = float(np.max(g["down_m"][win]) - np.median(before))
    if fl:
        f.arm_error_still_deg = arm_error_still_deg(
            fl, g, 0.5 * (float(g["north_m"][0]) + float(entrance[0]))
        )
    span = obstacle_span_of(job_world(job))
    f.went_around = bool(
        went_around(g["north_m"], g["east_m"], span)
        and np.max(g["north_m"]) >= span.north_end_m + params.metrics.clearance_margin_m
    )
    f.wedge_s_m = _longest_stall_at(t, s, g["contact_max_force_n"], airborne, params)
    f.klass = classify(f)
    return f


ARM_STILL_RAD_S = 0.05  # a true arm turning slower than this is still: its estimate has had time to settle
ARM_ERROR_PERCENTILE = 99.0


def arm_error_still_deg(flight_log: dict[str, np.ndarray], g: dict[str, np.ndarray], level_m: float) -> float:
    """The app's arm-angle estimate against the truth on the legs, at the samples where the true arm is
    still (the logs aligned as in ``_abort_time_s``): the ARM_ERROR_PERCENTILE-th percentile of the error
    over both arms [deg]. A still arm's estimate has no lag to excuse an error."""
    offset = clock_offset_s(g["time_s"], g["north_m"], flight_log["time_s"], flight_log["pos_n_m"], level_m)
    t = flight_log["time_s"] - (offset or 0.0)
    on_leg = np.array([str(p) == "leg" for p in flight_log["phase"]])
    errors = []
    for arm in ("beta1", "beta2"):
        truth = np.interp(t[on_leg], g["time_s"], g[f"{arm}_rad"])
        rate = np.abs(np.interp(t[on_leg], g["time_s"], g[f"{arm}_rate_rad_s"]))
        e = np.degrees(np.abs(flight_log[f"{arm}_rad"][on_leg] - truth))[rate < ARM_STILL_RAD_S]
        errors.append(e[np.isfinite(e)])
    both = np.concatenate(errors)
    return float(np.percentile(both, ARM_ERROR_PERCENTILE)) if both.size else math.nan


def abort_tilt_limit_rad(vehicle: Any) -> float:
    """The app's abort tilt (abort.max_tilt_deg 0: acos(weight / full thrust), runtime/abort.py)."""
    from squeeze_onboard.runtime.abort import AbortLimits

    return AbortLimits.from_params(AbortParams(), vehicle).max_tilt_rad


def _longest_stall_at(
    t: np.ndarray, s: np.ndarray, force: np.ndarray, airborne: np.ndarray, params: EvaluationParams
) -> float:
    """Where (along the axis) the longest stretch in contact with almost no progress along it was."""
    mp = params.metrics
    dt = float(np.median(np.diff(t)))
    lag = max(1, round(mp.stall_smoothing_s / dt))
    speed = np.zeros_like(s)
    speed[lag:] = (s[lag:] - s[:-lag]) / (t[lag:] - t[:-lag])
    stalled = (np.nan_to_num(force) > mp.contact_force_threshold_n) & airborne & (speed < mp.stall_speed_m_s)
    best, best_at, run, start = 0, math.nan, 0, 0
    for i, v in enumerate(stalled):
        if v:
            if run == 0:
                start = i
            run += 1
            if run > best:
                best, best_at = run, float(np.median(s[start : i + 1]))
        else:
            run = 0
    return best_at


def classify(f: Flight) -> str:
    """The flight's class (the module's table), first match wins."""
    if f.success:
        return "through"
    if f.reached_goal:
        return "through, wedged too long"
    if f.tilt_over_limit_t_s is not None:
        # begun upright: before the tip-over began (a tilt or rate abort during the tip-over is not)
        began = f.onset_t_s if f.onset_t_s is not None else f.tilt_over_limit_t_s
        upright_abort = f.abort_t_s is not None and f.abort_t_s < began
        if upright_abort and (f.crashed or f.crash_reason):
            return "crash during back-out"
        where = f.tilt_over_limit_s_m
        length = f.draw["length_m"]
        if where is None or where < -ENTRANCE_DEPTH_M:
            return "tipped before the opening"
        if where <= ENTRANCE_DEPTH_M:
            return "tipped at the entrance"
        if where <= length:
            return "tipped inside"
        if where <= length + EXIT_WINDOW_M:
            return "exit instability"
        return "tipped after the exit"
    if f.crashed or f.crash_reason:
        return "crash, upright"
    if f.went_around:
        return "went around"
    if f.passed and f.exit_max_tilt_deg > EXIT_TILT_DEG:
        return "exit instability"
    if f.exit_status == float(ExitCode.ABORTED):
        return "abort, not needed"
    if not f.passed:
        return "wedged, no abort"
    return "missed the goal"


# --- the in-test pilot --------------------------------------------------------------------------------


PILOT_VARIANTS = ("as-is", "no-yield", "soft-push", "stale-geometry")
# soft-push: the pilot's horizontal acceleration limit in contact cut from its 4 m/s^2 (sim_flight.py:
# STIFF_ACCEL_LIMIT_M_S2, "the push that folds both arms at once") to its free-flight 3 m/s^2 halved
SOFT_PUSH_ACCEL_M_S2 = 1.5
NO_YIELD_TIME_S = 1e9  # no-yield: the lateral set-point's lag behind the vehicle in contact (0.5 s as-is)
_PILOT_AS_IS: dict[str, tuple[float, float]] = {}  # the pilot's own constants, kept to restore them


def fly_pilot(job: FlightJob, draw: dict[str, float], variant: str = "as-is") -> dict[str, Any]:
    """The in-test pilot (tests/sim/sim_flight.py) through the job's world, friction and start yaw.

    ``variant``: ``as-is``; ``no-yield``: its lateral set-point does not follow the vehicle in contact (it
    holds the line against the walls' centring, as a position loop on the leg's line does);
    ``soft-push``: its contact push limited to SOFT_PUSH_ACCEL_M_S2; ``stale-geometry``: inertia and
    allocation always of the unfolded frame (a controller that never learns the fold)."""
    sys.path.insert(0, str(ROOT / "tests" / "sim"))
    import sim_flight  # the in-test pilot: not part of the package

    from squeeze_onboard.model import allocation_matrix, mass_properties
    from squeeze_onboard.sim import Simulation

    if variant not in PILOT_VARIANTS:
        raise WhyFailError(
            f"unknown pilot variant {variant!r} (expected one of: {', '.join(PILOT_VARIANTS)})"
        )
    as_is = _PILOT_AS_IS.setdefault(
        "constants", (sim_flight.LATERAL_YIELD_TIME_S, sim_flight.STIFF_ACCEL_LIMIT_M_S2)
    )
    sim_flight.LATERAL_YIELD_TIME_S = NO_YIELD_TIME_S if variant == "no-yield" else as_is[0]
    sim_flight.STIFF_ACCEL_LIMIT_M_S2 = SOFT_PUSH_ACCEL_M_S2 if variant == "soft-push" else as_is[1]
    if variant == "stale-geometry":
        sim_flight.allocation_matrix = lambda vp, b1, b2: allocation_matrix(
            vp, vp.beta_unfolded_rad, vp.beta_unfolded_rad
        )
        sim_flight.mass_properties = lambda vp, b1, b2: mass_properties(
            vp, vp.beta_unfolded_rad, vp.beta_unfolded_rad
        )
    else:
        sim_flight.allocation_matrix, sim_flight.mass_properties = allocation_matrix, mass_properties
    fly_through = sim_flight.fly_through

    sim_o = [o for o in job.sim_overrides if o.startswith("physics.")]
    config = load_sim_config(ROOT / "config" / "sim.yaml", sim_o)
    vehicle = load_vehicle(ROOT / "config" / "squeeze.yaml")
    world = job_world(job)
    sim = Simulation(vehicle, config.physics, world)
    t0 = time.perf_counter()
    r = fly_through(sim, yaw_rad=world.start_yaw_rad, speed_m_s=float(draw["speed_m_s"]))
    states = r.states
    q = np.array([st.quat_wxyz for st in states])
    tilt = np.degrees(np.arccos(np.clip(1.0 - 2.0 * (q[:, 1] ** 2 + q[:, 2] ** 2), -1.0, 1.0)))
    pos = np.array([st.position_ned_m for st in states])
    down = pos[:, 2]
    around = went_around(pos[:, 0], pos[:, 1], obstacle_span_of(world))
    return {
        # the pilot's own test, and inside the opening (as the app's flights are judged)
        "passed": bool(r.passed and not around),
        "went_around": bool(around),
        "crashed": bool(r.crashed),
        "past_obstacle_m": float(r.past_obstacle_m),
        "touched": bool(r.touched),
        "max_tilt_deg": float(np.max(tilt)),
        "height_loss_m": float(np.max(down) - down[0]),
        "peak_fold_deg": float(90.0 - math.degrees(r.min_beta_rad)),
        "variant": variant,
        "wall_time_s": time.perf_counter() - t0,
    }


# --- the report -----------------------------------------------------------------------------------------


def _mean(xs: Sequence[float]) -> float:
    v = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def correlations(flights: Sequence[Flight]) -> dict[str, dict[str, float]]:
    """Per factor: its mean over the failures and over the successes, and the point-biserial correlation
    of failing with it (Pearson's r of the 0/1 failure with the factor)."""
    ok = [f for f in flights if f.klass != "job error"]
    fail = np.array([0.0 if f.klass == "through" else 1.0 for f in ok])
    out: dict[str, dict[str, float]] = {}
    for name in FACTORS:
        x = np.array([f.factor(name) for f in ok])
        good = np.isfinite(x)
        r = math.nan
        if good.sum() > 2 and np.std(x[good]) > 0 and np.std(fail[good]) > 0:
            r = float(np.corrcoef(x[good], fail[good])[0, 1])
        out[name] = {
            "mean_failed": _mean(list(x[fail == 1.0])),
            "mean_through": _mean(list(x[fail == 0.0])),
            "r_fail": r,
        }
    return out


def summarise(flights: Sequence[Flight]) -> dict[str, Any]:
    classes: dict[str, Any] = {}
    for name in CLASSES:
        members = [f for f in flights if f.klass == name]
        if not members:
            continue
        reps = sorted(members, key=lambda f: f.index)[:2]
        classes[name] = {
            "count": len(members),
            "draws": [f.index for f in members],
            "means": {k: _mean([f.factor(k) for f in members]) for k in FACTORS},
            "beyond_centring_limit": sum(
                1
                for f in members
                if f.centring_limit_m is not None and abs(f.offset_across_m) > f.centring_limit_m
            ),
            "worlds": {w: sum(1 for f in members if f.world == w) for w in ("gap", "passageway")},
            "crashed": sum(1 for f in members if f.crashed or f.crash_reason),
            "aborted": sum(1 for f in members if f.abort_reason),
            "representatives": [_brief(f) for f in reps],
        }
    n = len([f for f in flights if f.klass != "job error"])
    through = sum(1 for f in flights if f.klass == "through")
    cells: dict[str, dict[str, int]] = {}
    for f in flights:
        if f.klass == "job error":
            continue
        beyond = f.centring_limit_m is not None and abs(f.offset_across_m) > f.centring_limit_m
        cell = cells.setdefault(
            f"{f.world}, {'beyond' if beyond else 'within'} w/2 - l", {"flights": 0, "failed": 0}
        )
        cell["flights"] += 1
        cell["failed"] += f.klass != "through"
    out: dict[str, Any] = {
        "draws": DRAWS,
        "mode": MODE,
        "flights": n,
        "through": through,
        "classes": classes,
        "by_geometry": dict(sorted(cells.items())),
        "correlations": correlations(flights),
    }
    piloted = [f for f in flights if f.pilot is not None]
    if piloted:
        out["pilot"] = {
            "flights": len(piloted),
            "passed": sum(1 for f in piloted if f.pilot and f.pilot["passed"]),
            "crashed": sum(1 for f in piloted if f.pilot and f.pilot["crashed"]),
            "app_failed_pilot_passed": [
                f.index for f in piloted if f.klass != "through" and f.pilot and f.pilot["passed"]
            ],
            "both_failed": [
                f.index for f in piloted if f.klass != "through" and f.pilot and not f.pilot["passed"]
            ],
            "app_through_pilot_failed": [
                f.index for f in piloted if f.klass == "through" and f.pilot and not f.pilot["passed"]
            ],
        }
    return out


def _brief(f: Flight) -> dict[str, Any]:
    d = {k: round(float(v), 4) for k, v in f.draw.items()}
    return {
        "draw": f.index,
        "world": f.world,
        **d,
        "margin_m": round(f.margin_m, 4),
        "offset_across_m": round(f.offset_across_m, 4),
        "centring_limit_m": None if f.centring_limit_m is None else round(f.centring_limit_m, 4),
        "relative_yaw_deg": round(f.relative_yaw_deg, 2),
        "stall_s": round(f.stall_s, 2),
        "max_tilt_deg": round(f.max_tilt_deg, 1),
        "tip_began_at_s_m": None if f.tilt_over_limit_s_m is None else round(f.tilt_over_limit_s_m, 3),
        "tip_fold_deg": None if f.onset_fold_deg is None else [round(x) for x in f.onset_fold_deg],
        "tip_one_arm": f.onset_one_arm,
        "tip_after_held_s": None if not math.isfinite(f.onset_held_s) else round(f.onset_held_s, 2),
        "exit_max_tilt_deg": round(f.exit_max_tilt_deg, 1) if math.isfinite(f.exit_max_tilt_deg) else None,
        "height_loss_m": round(f.height_loss_m, 3) if math.isfinite(f.height_loss_m) else None,
        "final_error_m": round(f.final_error_m, 3) if math.isfinite(f.final_error_m) else None,
        "abort": f.abort_reason,
        "crash": f.crash_reason,
        "wedge_at_s_m": round(f.wedge_s_m, 3) if math.isfinite(f.wedge_s_m) else None,
        "arm_error_still_deg": round(f.arm_error_still_deg, 1)
        if math.isfinite(f.arm_error_still_deg)
        else None,
        "pilot": f.pilot,
    }


def print_table(summary: dict[str, Any], flights: Sequence[Flight]) -> None:
    print(
        f"wide envelope, {summary['mode']} mode, {summary['draws']} draws, variant {summary['variant']}: "
        f"{summary['through']}/{summary['flights']} through"
    )
    print()
    head = (
        f"{'class':28s} {'n':>3s} {'margin':>7s} {'|off|':>6s} {'off/lim':>7s} {'|dyaw|':>6s} {'speed':>5s} "
        f"{'fric':>5s} {'len':>5s} {'>lim':>4s} {'crash':>5s} {'abort':>5s}  draws"
    )
    print(head)
    for name, c in summary["classes"].items():
        mm = c["means"]
        print(
            f"{name:28s} {c['count']:3d} {mm['margin_m']:7.3f} {mm['abs_offset_across_m']:6.3f} "
            f"{mm['offset_over_limit']:7.2f} {mm['abs_relative_yaw_deg']:6.1f} {mm['speed_m_s']:5.2f} "
            f"{mm['friction']:5.2f} {mm['length_m']:5.2f} {c['beyond_centring_limit']:4d} {c['crashed']:5d} "
            f"{c['aborted']:5d}  "
            f"{','.join(str(i) for i in c['draws'][:12])}{'...' if len(c['draws']) > 12 else ''}"
        )
    print()
    print(f"{'world, entrance offset vs the centring limit':48s} {'flights':>7s} {'failed':>6s}")
    for name, cell in summary["by_geometry"].items():
        print(f"{name:48s} {cell['flights']:7d} {cell['failed']:6d}")
    print()
    print(f"{'factor':22s} {'failed':>9s} {'through':>9s} {'r(fail)':>8s}")
    for name, v in summary["correlations"].items():
        print(f"{name:22s} {v['mean_failed']:9.4f} {v['mean_through']:9.4f} {v['r_fail']:8.2f}")
    print()
    for name, c in summary["classes"].items():
        if name == "through":
            continue
        for rep in c["representatives"]:
            print(f"[{name}] " + ", ".join(f"{k}={v}" for k, v in rep.items() if v not in (None, "", [])))
    if "pilot" in summary:
        p = summary["pilot"]
        print()
        print(
            f"in-test pilot on the same draws: {p['passed']}/{p['flights']} through, {p['crashed']} crashed; "
            f"app failed where the pilot passed: {p['app_failed_pilot_passed']}; "
            f"both failed: {p['both_failed']}; "
            f"app through, pilot not: {p['app_through_pilot_failed']}"
        )
    print()
    print(
        f"{'draw':>4s} {'world':10s} {'class':28s} {'width':>6s} {'off':>7s} {'lim':>6s} {'dyaw':>6s} "
        f"{'v':>5s} {'stall':>5s} {'tilt':>5s} pilot"
    )
    for f in flights:
        lim = f"{f.centring_limit_m:6.3f}" if f.centring_limit_m is not None else "     -"
        pilot = (
            ""
            if f.pilot is None
            else (
                "through"
                if f.pilot["passed"]
                else "crash"
                if f.pilot["crashed"]
                else f"stuck {f.pilot['past_obstacle_m']:+.2f}"
            )
        )
        print(
            f"{f.index:4d} {f.world:10s} {f.klass:28s} {f.draw['width_m']:6.3f} "
            f"{f.offset_across_m:+7.3f} {lim} "
            f"{f.relative_yaw_deg:+6.1f} {f.draw['speed_m_s']:5.2f} {f.stall_s:5.1f} {f.max_tilt_deg:5.1f} "
            f"{pilot}"
        )


def _jsonable(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


# --- one flight's trace ---------------------------------------------------------------------------------


def print_trace(work_dir: Path, t0_s: float, t1_s: float, every: int) -> None:
    """The ground truth (simulation clock) and the app's flight log (the app's clock) of one flight's work
    directory between ``t0_s`` and ``t1_s``, every ``every``-th row: the numbers the findings quote."""
    g = read_csv_columns(work_dir / "ground_truth.csv")
    q = np.column_stack((g["qw"], g["qx"], g["qy"], g["qz"]))
    tilt = tilt_deg(g)
    roll = np.degrees(
        np.arctan2(2 * (q[:, 0] * q[:, 1] + q[:, 2] * q[:, 3]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2))
    )
    yaw = np.degrees(
        np.arctan2(2 * (q[:, 0] * q[:, 3] + q[:, 1] * q[:, 2]), 1 - 2 * (q[:, 2] ** 2 + q[:, 3] ** 2))
    )
    print("ground truth: t N E D vN vE tilt roll yaw beta1 beta2 contacts force[N] thrust1-4[N] crashed")
    rows = np.flatnonzero((g["time_s"] >= t0_s) & (g["time_s"] <= t1_s))[::every]
    for i in rows:
        print(
            f"{g['time_s'][i]:6.2f} {g['north_m'][i]:6.3f} {g['east_m'][i]:6.3f} {g['down_m'][i]:6.3f} "
            f"{g['v_north_m_s'][i]:5.2f} {g['v_east_m_s'][i]:5.2f} "
            f"{tilt[i]:5.1f} {roll[i]:6.1f} {yaw[i]:6.1f} "
            f"{math.degrees(g['beta1_rad'][i]):4.0f} {math.degrees(g['beta2_rad'][i]):4.0f} "
            f"{int(g['contact_count'][i]):2d} {g['contact_max_force_n'][i]:5.1f} "
            + " ".join(f"{g[f'thrust{k}_n'][i]:4.1f}" for k in range(1, 5))
            + f" {int(g['crashed'][i])}"
        )
    logs = sorted(work_dir.glob("flight-*.csv"))
    if not logs:
        return
    a = read_csv_columns(logs[0])
    print("app flight log: t phase N E refN refE refvN yaw yaw_d beta1 beta2")
    rows = np.flatnonzero((a["time_s"] >= t0_s) & (a["time_s"] <= t1_s))[::every]
    for i in rows:
        print(
            f"{a['time_s'][i]:6.2f} {a['phase'][i]:5s} {a['pos_n_m'][i]:6.3f} {a['pos_e_m'][i]:6.3f} "
            f"{a['ref_n_m'][i]:6.3f} {a['ref_e_m'][i]:6.3f} {a['ref_vn_m_s'][i]:5.2f} "
            f"{math.degrees(a['yaw_rad'][i]):6.1f} {math.degrees(a['yaw_d_rad'][i]):6.1f} "
            f"{math.degrees(a['beta1_rad'][i]):4.0f} {math.degrees(a['beta2_rad'][i]):4.0f}"
        )


# --- main ----------------------------------------------------------------------------------------------


def eval_overrides(n: int, variant: str = "app") -> list[str]:
    """The evaluation's settings for the first ``n`` px4 draws; variant ``paper`` adds the paper's set-up
    (config/squeeze.yaml as shipped) on the same draws, ``app`` is the recommended set-up only."""
    paper = n if variant == "paper" else 0
    return [f"wide.flights_full={n}", f"wide.paper_flights_full={paper}", f"wide.modes=[{MODE}]"]


def check_results_dir(results: Path) -> None:
    marker = results / "draws.json"
    if marker.exists():
        data = json.loads(marker.read_text(encoding="utf-8"))
        if data.get("draws") != DRAWS:
            raise WhyFailError(
                f"{results}: holds the {data.get('draws')!r} draws; this tool reads {DRAWS!r} only"
            )


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--results", type=Path, default=ROOT / "runs" / "why-wide", help="results directory")
    p.add_argument("--flights", type=int, default=48, help="the first N px4 draws of the wide envelope")
    p.add_argument("--fly", action="store_true", help="fly the missing flights first (tools/evaluate.py)")
    p.add_argument("--workers", type=int, default=1, help="evaluation workers with --fly")
    p.add_argument(
        "--variant",
        choices=("app", "paper"),
        default="app",
        help="app: the recommended set-up (flights.improvement, what the evaluation's wide headline flies); "
        "paper: config/squeeze.yaml as shipped (the paper's set-up)",
    )
    p.add_argument(
        "--set",
        dest="settings",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an evaluation setting (config/evaluation.yaml), e.g. a set-up under trial as "
        "flights.improvement=[...]; repeatable; draws.* is refused (tuning draws only)",
    )
    p.add_argument("--pilot", action="store_true", help="fly the in-test pilot on the same draws")
    p.add_argument("--pilot-variant", choices=PILOT_VARIANTS, default="as-is", help="the pilot's ablation")
    p.add_argument(
        "--trace",
        metavar="DRAW_OR_DIR",
        help="print one flight's ground truth and app log instead (a draw index in --results, or a work dir)",
    )
    p.add_argument("--between", type=float, nargs=2, default=(0.0, 1e9), metavar=("T0_S", "T1_S"))
    p.add_argument("--every", type=int, default=25, help="--trace: every N-th row (truth 4 ms, app ~8 ms)")
    p.add_argument("--json", action="store_true", help="print the summary and every flight as JSON")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.flights < 1:
        print("--flights must be at least 1", file=sys.stderr)
        return 2
    try:
        check_results_dir(args.results)
    except WhyFailError as exc:
        print(exc, file=sys.stderr)
        return 2
    bad = [o for o in args.settings if "=" not in o or o.split("=", 1)[0].strip().startswith("draws")]
    if bad:
        print(f"--set {bad[0]!r}: needs KEY=VALUE and may not touch draws.* (tuning draws only)",
              file=sys.stderr)
        return 2
    overrides = eval_overrides(args.flights, args.variant) + list(args.settings)
    if args.trace is not None and not args.trace.isdigit():
        print_trace(Path(args.trace), args.between[0], args.between[1], max(1, args.every))
        return 0
    if args.fly:
        argv_eval = ["--mode", "full", "--only", "envelope_wide", "--results", str(args.results)]
        argv_eval += ["--workers", str(args.workers)]
        for o in overrides:
            argv_eval += ["--set", o]
        rc = cli_main(argv_eval)
        if rc not in (0, 1):
            return rc
    params = load_evaluation_params(None, tuple(overrides))
    trials = [t for t in build_suite(params, "full", ["envelope_wide"], DRAWS) if t.variant == args.variant]
    store = ResultStore(args.results)
    vehicle = load_vehicle(ROOT / "config" / "squeeze.yaml")
    seed = draw_seed(params, DRAWS)
    draws = {d.index: d for d in wide_envelope_draws(params, args.flights, DRAWS)}
    if args.trace is not None:
        by_index = {t.job.seed - seed: t for t in trials}
        if int(args.trace) not in by_index:
            print(f"--trace {args.trace}: not among the first {args.flights} draws", file=sys.stderr)
            return 2
        work_dir = store.work_dir(by_index[int(args.trace)].job)
        print_trace(work_dir, args.between[0], args.between[1], max(1, args.every))
        return 0
    flights = []
    for trial in trials:
        index = trial.job.seed - seed
        record = store.get(trial.job)
        f = analyse(trial, record, index, float(vehicle.folded_width_m), vehicle, params)
        if args.pilot:
            f.pilot = fly_pilot(trial.job, f.draw, args.pilot_variant)
        assert draws[index].world == trial.job.world
        flights.append(f)
    summary = summarise(flights)
    summary["variant"] = args.variant
    if args.json:
        print(json.dumps(_jsonable({"summary": summary, "flights": [asdict(f) for f in flights]}), indent=1))
    else:
        print_table(summary, flights)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
