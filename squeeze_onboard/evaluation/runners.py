"""Turn one ``FlightJob`` into one ``FlightRecord``: the only place the suite touches other parts.

* ``flight``: flies the mission with the app's demo launcher (``demo.launcher.run_demo``, see ``fly``)
  and scores the simulator's ground-truth CSV with ``metrics``; the suite never re-implements the
  launcher. App overrides starting ``mission:`` edit the world's mission file (legs are a list that
  ``--set`` cannot reach): ``mission:segments.*.speed_m_s=0.8``.
* ``paper_sim``: calls the core engineer's paper simulation (tools/paper_sim.py) for one controller.
* ``trace``: scores an existing CSV (re-evaluation, and cheap jobs for engine tests).

``JobExecutor`` is a small frozen (picklable) callable so the local pool and Dask workers receive the
settings with the job instead of re-reading config files on another machine.
"""

from __future__ import annotations

import csv
import dataclasses
import importlib.util
import inspect
import math
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.executor import worker_cpus
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord, JobSpecError
from squeeze_onboard.evaluation.metrics import FlightMetrics, MetricParams, ObstacleSpan
from squeeze_onboard.evaluation.params import EvaluationParams, repo_root
from squeeze_onboard.evaluation.traces import (
    APP_NORTH_COLUMNS,
    DESIRED_YAW_COLUMNS,
    FlightTrace,
    clock_offset_s,
    load_ground_truth_csv,
    with_desired_yaw,
)

MISSION_PREFIX = "mission:"
# Values a flight record keeps besides its metrics: the app's exit status (the launcher's summary) and
# whether the ground truth ends on the floor; a safe abort is judged on both (suite.safe_abort).
APP_EXIT_STATUS_VALUE = "app_exit_status"
ENDED_ON_GROUND_VALUE = "ended_on_ground"
APP_CONFIG_ERROR_STATUS = 2  # squeeze-onboard's exit status for an invalid configuration (cli.py)
LOG_TAIL_LINES = 5  # of app.log quoted in an error record
# runtime/app.py logs this when its control loop did not run for longer than its failsafe allows: the
# host, not the vehicle, failed (seen when other jobs saturate both cores).
RUN_DEMO_PARAMETERS = (
    "world",
    "mode",
    "config_path",
    "out_dir",
    "overrides",
    "timeout_s",
    "plots",
    "sim_extra",
    "autopilot",
    "lockstep",
    "cpus",
)
# A flight job's option naming the autopilot: "mock" (the default) or "px4-sitl" (real PX4 SITL firmware,
# found through $PX4_SITL_DIR by squeeze-sim; docs/PX4_SITL.md)
AUTOPILOT_OPTION = "autopilot"
AUTOPILOTS = ("mock", "px4-sitl")


class RunnerError(SqueezeError, RuntimeError):
    """A job could not be run (a part it needs is missing, a process failed); the message says which."""


@dataclass(frozen=True, slots=True)
class FlightOutputs:
    """What flying one mission left behind."""

    ground_truth_csv: Path
    app_log: Path | None = None
    summary: Mapping[str, Any] | None = None  # the launcher's own summary (also its summary.json)
    runner: str = ""


@dataclass(frozen=True, slots=True)
class JobExecutor:
    """``execute(job, work_dir) -> FlightRecord`` with the evaluation settings bound."""

    params: EvaluationParams

    def __call__(self, job: FlightJob, work_dir: str) -> FlightRecord:
        start = time.monotonic()
        if job.kind == "trace":
            record = self._trace(job)
        elif job.kind == "paper_sim":
            record = self._paper_sim(job)
        else:
            record = self._flight(job, Path(work_dir))
        return dataclasses.replace(record, timestamp_s=time.time(), wall_time_s=time.monotonic() - start)

    # --- kinds ---------------------------------------------------------------------------------------
    def _scored(
        self,
        job: FlightJob,
        trace: FlightTrace,
        span: ObstacleSpan,
        goal: tuple[float, float, float],
        runner: str,
        artifacts: tuple[tuple[str, str], ...],
    ) -> FlightRecord:
        metrics = trace.evaluate(span, goal, self.params.metrics)
        return FlightRecord(
            timestamp_s=time.time(),
            key=job.key,
            job=job,
            status="ok",
            metrics=metrics,
            artifacts=artifacts,
            runner=runner,
            series=trace.series(self.params.flights.series_points),
            values=(
                ("span_north_start_m", span.north_start_m),
                ("span_north_end_m", span.north_end_m),
                ("span_top_up_m", span.top_up_m),
                *(
                    ()
                    if trace.on_ground is None or not trace.on_ground.size
                    else ((ENDED_ON_GROUND_VALUE, 1.0 if bool(trace.on_ground[-1]) else 0.0),)
                ),
            ),
        )

    def _trace(self, job: FlightJob) -> FlightRecord:
        path = Path(str(job.option("path")))
        span = ObstacleSpan(
            float(job.option("span_north_start_m")),
            float(job.option("span_north_end_m")),
            float(job.option("span_top_up_m", math.inf)),
        )
        goal = (
            float(job.option("goal_north_m")),
            float(job.option("goal_east_m")),
            float(job.option("goal_down_m")),
        )
        trace = load_ground_truth_csv(path)
        return self._scored(job, trace, span, goal, "trace", (("ground_truth_csv", str(path)),))

    def _paper_sim(self, job: FlightJob) -> FlightRecord:
        """One controller of tools/paper_sim.py, through its own ``simulate`` and ``metrics``."""
        from squeeze_onboard.control import ControlParams
        from squeeze_onboard.model import VehicleParams

        cfg = self.params.paper_sim
        module = load_tool_module(cfg.module_path)
        for name in ("simulate", "metrics", "error_timeline", "Divergence"):
            if not callable(getattr(module, name, None)):
                raise RunnerError(f"{cfg.module_path}: has no callable {name!r}")
        divergence = module.Divergence(
            float(job.option("divergence_position_error_m")), float(job.option("divergence_tilt_deg"))
        )
        series = module.simulate(
            str(job.option("controller")),
            float(job.option("duration_s")),
            VehicleParams(),
            ControlParams(),
            divergence=divergence,
        )
        times = tuple(float(t) for t in str(job.option("report_times_s")).split(",") if t)
        values = _scalars(
            module.metrics(series, float(job.option("settle_s")), times), f"{cfg.module_path}:metrics"
        )
        plot = module.error_timeline(series, self.params.flights.series_points)
        reason = series.get("divergence_reason")
        return FlightRecord(
            timestamp_s=time.time(),
            key=job.key,
            job=job,
            status="ok",
            values=values,
            runner=f"{cfg.module_path}:simulate",
            series=plot,
            notes=f"diverged: {reason}" if reason else "",
        )

    def _flight(self, job: FlightJob, work_dir: Path) -> FlightRecord:
        notes: list[str] = []
        out = fly(job, work_dir, self.params)
        record = self._score_logs(job, out.ground_truth_csv, out.app_log, out.runner)
        summary = out.summary or {}
        if summary.get("reason"):
            notes.append(str(summary["reason"]))
        status = summary.get("app_exit_status")
        if status not in (0, None):
            notes.append(f"app exit status {status}")
        values = record.values
        if isinstance(status, int) and not isinstance(status, bool):
            values = (*values, (APP_EXIT_STATUS_VALUE, float(status)))  # a safe abort is judged on it
        return dataclasses.replace(record, notes="; ".join(notes), values=values)

    def _score_logs(self, job: FlightJob, truth: Path, app_log: Path | None, runner: str) -> FlightRecord:
        trace, span, goal = flight_trace(job, truth, app_log)
        artifacts = [("ground_truth_csv", str(truth))]
        if app_log is not None:
            artifacts.append(("app_log", str(app_log)))
        return self._scored(job, trace, span, goal, runner, tuple(artifacts))

    def rescore(self, record: FlightRecord) -> FlightRecord:
        """The record re-scored from its logs with the current metric settings (no flying).

        Records whose logs are not on this machine (another Dask worker's disk) are returned unchanged.
        """
        truth = record.artifact("ground_truth_csv")
        if record.status != "ok" or record.job.kind != "flight" or truth is None or not Path(truth).is_file():
            return record
        log = record.artifact("app_log")
        fresh = self._score_logs(
            record.job, Path(truth), Path(log) if log and Path(log).is_file() else None, record.runner
        )
        kept = tuple((k, v) for k, v in record.values if k == APP_EXIT_STATUS_VALUE)  # not in the logs
        return dataclasses.replace(
            fresh,
            timestamp_s=time.time(),
            wall_time_s=record.wall_time_s,
            notes=record.notes,
            values=(*fresh.values, *kept),
        )


def flight_trace(
    job: FlightJob, truth: Path, app_log: Path | None
) -> tuple[FlightTrace, ObstacleSpan, tuple[float, float, float]]:
    """A flown job's ground truth (with the app's desired yaw when its log is given), span and goal."""
    span, goal = world_geometry(job)
    trace = load_ground_truth_csv(truth)
    if app_log is not None:
        trace = _merge_desired_yaw(trace, app_log, span)
    return trace, span, goal


def score_flight(
    truth_csv: str | Path,
    world: str,
    *,
    flight_log: str | Path | None = None,
    sim_overrides: Sequence[str] = (),
    params: MetricParams | None = None,
) -> FlightMetrics:
    """Section V's numbers for one flown mission: the call for the demo's summary (``demo/launcher.py``).

    ``truth_csv`` is squeeze-sim's ground truth, ``world`` the world it flew (with the simulator's
    ``world.*`` overrides, if any), ``flight_log`` the app's flight CSV (for the desired yaw).
    """
    job = FlightJob(world=world, sim_overrides=tuple(sim_overrides))
    trace, span, goal = flight_trace(job, Path(truth_csv), Path(flight_log) if flight_log else None)
    return trace.evaluate(span, goal, params or MetricParams())


def _scalars(result: Any, where: str) -> tuple[tuple[str, float], ...]:
    if not isinstance(result, Mapping):
        raise RunnerError(f"{where}: expected a mapping of name -> number, got {type(result).__name__}")
    out = []
    for k, v in sorted(result.items()):
        if isinstance(v, (bool, int | float | np.floating | np.integer)):
            out.append((str(k), float(v)))
    if not out:
        raise RunnerError(f"{where}: returned no scalar values")
    return tuple(out)


def load_tool_module(relative_path: str) -> ModuleType:
    """Import a script under the repository (tools/*.py is not a package) by path."""
    path = repo_root() / relative_path
    if not path.is_file():
        raise RunnerError(f"{path}: not found (needed by the evaluation suite; see docs/EVALUATION.md)")
    name = "_squeeze_tool_" + path.stem
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise RunnerError(f"{path}: cannot be imported")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _merge_desired_yaw(trace: FlightTrace, app_log: Path, span: ObstacleSpan) -> FlightTrace:
    """Attach the app's desired yaw (its flight log) to the ground truth; unchanged if not alignable."""
    try:
        with app_log.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(row for row in fh if not row.startswith("#"))
            names = reader.fieldnames or []
            ycol = next((c for c in DESIRED_YAW_COLUMNS if c in names), None)
            ncol = next((c for c in APP_NORTH_COLUMNS if c in names), None)
            if ycol is None or ncol is None or "time_s" not in names:
                return trace
            rows = [
                (float(r["time_s"]), float(r[ncol]), float(r[ycol]))
                for r in reader
                if r.get(ycol) not in (None, "") and r.get(ncol) not in (None, "")
            ]
    except (OSError, ValueError):
        return trace
    if len(rows) < 2:
        return trace
    arr = np.array(rows)
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    # Align where the vehicle approaches the obstacle: both logs are there, whatever the take-off did.
    level = span.north_start_m - 0.5 * (span.north_start_m - float(trace.position_ned_m[0, 0]))
    offset = clock_offset_s(trace.time_s, trace.position_ned_m[:, 0], arr[:, 0], arr[:, 1], level)
    if offset is None:
        return trace
    return with_desired_yaw(trace, arr[:, 0] - offset, arr[:, 2])


# --- flying one mission -------------------------------------------------------------------------------
def sim_arguments(job: FlightJob) -> list[str]:
    """The squeeze-sim arguments of a job beyond what the demo launcher sets itself."""
    argv = ["--seed", str(job.seed)]
    if job.rigid:
        argv.append("--rigid")
    for text in job.sim_overrides:
        argv += ["--set", text]
    return argv


def job_autopilot(job: FlightJob) -> str:
    """The autopilot a flight job flies with (its ``autopilot`` option; the mock by default)."""
    autopilot = str(dict(job.options).get(AUTOPILOT_OPTION, "mock"))
    if autopilot not in AUTOPILOTS:
        raise JobSpecError(f"FlightJob.options.{AUTOPILOT_OPTION}: one of {AUTOPILOTS}, got {autopilot!r}")
    return autopilot


def mission_overrides(job: FlightJob) -> tuple[list[str], list[str]]:
    """Split a job's app overrides into (mission-file edits ``mission:key.path=v``, plain app overrides)."""
    edits = [o.removeprefix(MISSION_PREFIX) for o in job.app_overrides if o.startswith(MISSION_PREFIX)]
    plain = [o for o in job.app_overrides if not o.startswith(MISSION_PREFIX)]
    return edits, plain


def _tail(path: Path) -> str:
    try:
        lines = path.read_text(encoding="utf-8", errors="replace").strip().splitlines()
    except OSError:
        return f"(no {path.name})"
    return " | ".join(lines[-LOG_TAIL_LINES:])


def edit_mapping(data: Any, edits: Sequence[str]) -> Any:
    """Apply ``a.0.b=value`` edits (integer parts index lists, ``*`` means every element) to a YAML tree.

    The app's ``--set`` cannot reach into the mission file's list of legs, so the suite writes a derived
    mission file per job and points ``mission.file`` at it.
    """
    import copy

    from squeeze_onboard.settings.loader import parse_override

    out = copy.deepcopy(data)
    for text in edits:
        parts, value = parse_override(text)
        nodes = [out]
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            nxt = []
            for node in nodes:
                keys: list[Any]
                if isinstance(node, list):
                    if part == "*":
                        keys = list(range(len(node)))
                    elif part.lstrip("-").isdigit() and -len(node) <= int(part) < len(node):
                        keys = [int(part)]
                    else:
                        raise RunnerError(
                            f"mission edit {text!r}: {part!r} does not index a {len(node)}-list"
                        )
                elif isinstance(node, dict):
                    if not last and part not in node:
                        raise RunnerError(f"mission edit {text!r}: no key {part!r}")
                    keys = [part]
                else:
                    raise RunnerError(f"mission edit {text!r}: {part!r} is below a value, not a section")
                for k in keys:
                    if last:
                        node[k] = copy.deepcopy(value)
                    else:
                        nxt.append(node[k])
            nodes = nxt
    return out


def write_mission_variant(world: str, edits: Sequence[str], work_dir: Path) -> Path:
    """The world's mission file with ``edits`` applied, written into the job's folder."""
    import yaml

    from squeeze_onboard.settings.loader import load_yaml_mapping

    source = repo_root() / "config" / "missions" / f"{world}.yaml"
    data = edit_mapping(load_yaml_mapping(source), edits)
    work_dir.mkdir(parents=True, exist_ok=True)
    # absolute: the app reads a relative mission.file from its config file's folder, not from here
    path = work_dir.resolve() / "mission.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def validate_flight_job(job: FlightJob, work_dir: Path) -> list[str]:
    """Check every override of a flight job against the real config schemas before anything starts.

    Returns the app overrides to fly with (mission edits become a ``mission.file`` in ``work_dir``).
    A bad key or value raises ``ConfigError`` naming it, so a typo in config/evaluation.yaml is a job
    error with the schema's message, not a flight that silently failed to take off.
    """
    from squeeze_onboard.runtime.config import load_app_config
    from squeeze_onboard.runtime.mission import load_mission_file
    from squeeze_onboard.sim_config import load_sim_config, load_vehicle

    root = repo_root() / "config"
    job_world(job)
    sim = [o for o in job.sim_overrides if not o.startswith(("world.", "vehicle."))]
    load_sim_config(root / "sim.yaml", sim)
    load_vehicle(root / "squeeze.yaml", [o for o in job.sim_overrides if o.startswith("vehicle.")])
    edits, app = mission_overrides(job)
    if edits:
        mission = write_mission_variant(job.world, edits, work_dir)
        load_mission_file(mission)
        app = [f"mission.file={mission}", *app]
    load_app_config(root / "squeeze.yaml", app)
    return app


def fly(job: FlightJob, work_dir: Path, params: EvaluationParams) -> FlightOutputs:
    """Fly ``job`` once with the app's demo launcher (``demo.launcher.run_demo``) and locate its logs.

    The launcher starts squeeze-sim and ``squeeze-onboard run`` as two processes on free loopback ports,
    so flights in parallel workers do not collide. With the mock autopilot they fly in lockstep on the
    simulator's clock (docs/LOCKSTEP.md): a busy host slows a flight down but cannot change it, and one
    seed gives one ground truth. Real PX4 SITL flies on the wall clock.
    """
    if job.kind != "flight":
        raise JobSpecError(f"fly: not a flight job: {job.describe()}")
    try:
        from squeeze_onboard.demo.launcher import run_demo
    except ImportError as exc:
        raise RunnerError("squeeze_onboard.demo.launcher.run_demo is not available: cannot fly") from exc
    missing = [p for p in RUN_DEMO_PARAMETERS if p not in inspect.signature(run_demo).parameters]
    if missing:
        raise RunnerError(f"demo.launcher.run_demo no longer takes {', '.join(missing)}: update runners.fly")
    work_dir.mkdir(parents=True, exist_ok=True)
    app = validate_flight_job(job, work_dir)
    autopilot = job_autopilot(job)
    lockstep = autopilot == "mock"
    summary = run_demo(
        world=job.world,
        mode=job.mode or None,
        config_path=repo_root() / "config" / "squeeze.yaml",
        out_dir=work_dir,
        overrides=app,
        timeout_s=params.flights.timeout_s,
        plots=False,
        sim_extra=sim_arguments(job),
        autopilot=autopilot,
        lockstep=lockstep,
        # the two processes of a lockstep flight take turns: on the worker's own core, not spread (less
        # CPU per flight); real PX4 SITL runs on the wall clock beside the app and keeps every core
        cpus=worker_cpus() if lockstep else None,
    )
    if summary.get("app_exit_status") == APP_CONFIG_ERROR_STATUS:
        tail = _tail(work_dir / "app.log")
        raise RunnerError(f"the app refused its configuration (exit {APP_CONFIG_ERROR_STATUS}): {tail}")
    gt = summary.get("ground_truth_csv")
    if not gt or not Path(gt).is_file():
        reason = summary.get("reason", "no reason given")
        raise RunnerError(f"the demo left no ground truth ({reason}) in {work_dir}")
    log = summary.get("flight_log")
    return FlightOutputs(
        ground_truth_csv=Path(gt),
        app_log=Path(log) if log and Path(log).is_file() else None,
        summary=summary,
        runner="demo.launcher.run_demo",
    )


def job_world(job: FlightJob) -> Any:
    """The ``sim.world.World`` a job flies in: its world file with the job's ``world.*`` sim overrides."""
    from squeeze_onboard.sim.world import load_world

    overrides = [o.removeprefix("world.") for o in job.sim_overrides if o.startswith("world.")]
    return load_world(job.world, overrides)


def world_geometry(job: FlightJob) -> tuple[ObstacleSpan, tuple[float, float, float]]:
    """Obstacle span along north and the goal (NED) of a job's world."""
    world = job_world(job)
    goal = world.goal_ned_m
    return obstacle_span_of(world), (float(goal[0]), float(goal[1]), float(goal[2]))


def obstacle_span_of(world: Any) -> ObstacleSpan:
    """North extent of all obstacles of a ``sim.world.World``; a zero-length span midway if it has none.

    Two obstacles (a gap or a passageway) also bound the opening between their inner faces; turned with
    the obstacles' yaw (both the same: the world's ``axis_yaw_deg``), the bounds are given where the faces
    cross the north of the opening's centre."""
    lows = [o.min_ned_m[0] for o in world.obstacles]
    highs = [o.max_ned_m[0] for o in world.obstacles]
    if not lows:
        mid = 0.5 * (float(world.start_ned_m[0]) + float(world.goal_ned_m[0]))
        return ObstacleSpan(mid, mid)
    top = min(-o.z_top_ned_m for o in world.obstacles)
    east_min, east_max = -math.inf, math.inf
    axis_yaw, axis_north = 0.0, 0.0
    if len(world.obstacles) == 2:  # a gap or a passageway: the opening between the inner faces
        west, east = sorted(world.obstacles, key=lambda o: o.center_ne_m[1])
        if west.yaw_rad == 0.0 and east.yaw_rad == 0.0:
            east_min = float(west.center_ne_m[1] + west.half_size_ne_m[1])
            east_max = float(east.center_ne_m[1] - east.half_size_ne_m[1])
        elif west.yaw_rad == east.yaw_rad:
            axis_yaw = float(west.yaw_rad)
            axis_north = 0.5 * float(west.center_ne_m[0] + east.center_ne_m[0])
            c, s = math.cos(axis_yaw), math.sin(axis_yaw)

            def face_east(o: Any, sign: float) -> float:
                # the inner face: the centre moved half the box's width across the axis (right: (-s, c))
                fn = o.center_ne_m[0] + sign * o.half_size_ne_m[1] * -s
                fe = o.center_ne_m[1] + sign * o.half_size_ne_m[1] * c
                return float(fe + (axis_north - fn) * s / c)

            east_min, east_max = face_east(west, 1.0), face_east(east, -1.0)
    return ObstacleSpan(
        float(min(lows)), float(max(highs)), float(top), east_min, east_max, axis_yaw, axis_north
    )
