"""Turn one ``FlightJob`` into one ``FlightRecord``: the only place the suite touches other parts.

* ``flight``: flies the mission with the app engineer's launcher (see ``fly``) and scores the simulator's
  ground-truth CSV with ``metrics``; the suite never re-implements the launcher.
* ``paper_sim``: calls the core engineer's paper simulation (tools/paper_sim.py) for one controller.
* ``trace``: scores an existing CSV (re-evaluation, and cheap jobs for engine tests).

``JobExecutor`` is a small frozen (picklable) callable so the local pool and Dask workers receive the
settings with the job instead of re-reading config files on another machine.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord, JobSpecError
from squeeze_onboard.evaluation.metrics import ObstacleSpan
from squeeze_onboard.evaluation.params import EvaluationParams, repo_root
from squeeze_onboard.evaluation.traces import FlightTrace, load_ground_truth_csv


class RunnerError(SqueezeError, RuntimeError):
    """A job could not be run (a part it needs is missing, a process failed); the message says which."""


@dataclass(frozen=True, slots=True)
class FlightOutputs:
    """What flying one mission left behind."""

    ground_truth_csv: Path
    span: ObstacleSpan
    goal_ned_m: tuple[float, float, float]
    app_log: Path | None = None
    summary: Mapping[str, Any] | None = None  # the launcher's own JSON summary, kept in the record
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
        return FlightRecord(
            timestamp_s=time.time(),
            key=job.key,
            job=job,
            status=record.status,
            error=record.error,
            metrics=record.metrics,
            values=record.values,
            artifacts=record.artifacts,
            wall_time_s=time.monotonic() - start,
            runner=record.runner,
            series=record.series,
        )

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
            values=(("span_north_start_m", span.north_start_m), ("span_north_end_m", span.north_end_m)),
        )

    def _trace(self, job: FlightJob) -> FlightRecord:
        path = Path(str(job.option("path")))
        span = ObstacleSpan(float(job.option("span_north_start_m")), float(job.option("span_north_end_m")))
        goal = (
            float(job.option("goal_north_m")),
            float(job.option("goal_east_m")),
            float(job.option("goal_down_m")),
        )
        trace = load_ground_truth_csv(path)
        return self._scored(job, trace, span, goal, "trace", (("ground_truth_csv", str(path)),))

    def _paper_sim(self, job: FlightJob) -> FlightRecord:
        """One controller of tools/paper_sim.py: its own ``simulate`` and ``metrics``, nothing re-implemented."""
        from squeeze_onboard.control import ControlParams
        from squeeze_onboard.model import VehicleParams

        cfg = self.params.paper_sim
        module = load_tool_module(cfg.module_path)
        for name in ("simulate", "metrics"):
            if not callable(getattr(module, name, None)):
                raise RunnerError(f"{cfg.module_path}: has no function {name!r}")
        controller = str(job.option("controller"))
        series = module.simulate(
            controller, float(job.option("duration_s")), VehicleParams(), ControlParams()
        )
        values = _scalars(module.metrics(series, float(job.option("settle_s"))), f"{cfg.module_path}:metrics")
        t = np.asarray(series["t"], dtype=np.float64)
        err = np.linalg.norm(np.asarray(series["pos"]) - np.asarray(series["target"]), axis=1)
        step = max(1, math.ceil(t.size / self.params.flights.series_points))
        plot = {
            "time_s": [round(float(x), 4) for x in t[::step]],
            "position_error_m": [round(float(x), 5) for x in err[::step]],
        }
        return FlightRecord(
            timestamp_s=time.time(),
            key=job.key,
            job=job,
            status="ok",
            values=values,
            runner=f"{cfg.module_path}:simulate",
            series=plot,
        )

    def _flight(self, job: FlightJob, work_dir: Path) -> FlightRecord:
        out = fly(job, work_dir, self.params)
        trace = load_ground_truth_csv(out.ground_truth_csv)
        artifacts = [("ground_truth_csv", str(out.ground_truth_csv))]
        if out.app_log is not None:
            artifacts.append(("app_log", str(out.app_log)))
            trace = _merge_desired_yaw(trace, out.app_log)
        record = self._scored(job, trace, out.span, out.goal_ned_m, out.runner, tuple(artifacts))
        if out.summary is not None:
            (work_dir / "summary.json").write_text(
                json.dumps(out.summary, indent=1, default=str), encoding="utf-8"
            )
        return record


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


def _merge_desired_yaw(trace: FlightTrace, app_log: Path) -> FlightTrace:
    """Attach the app's desired yaw when its log has one on the simulation time base; else unchanged."""
    from squeeze_onboard.evaluation.traces import DESIRED_YAW_COLUMNS, with_desired_yaw

    try:
        import csv

        with app_log.open(newline="", encoding="utf-8") as fh:
            reader = csv.DictReader(row for row in fh if not row.startswith("#"))
            names = reader.fieldnames or []
            col = next((c for c in DESIRED_YAW_COLUMNS if c in names), None)
            tcol = next((c for c in ("sim_time_s", "time_s") if c in names), None)
            if col is None or tcol is None:
                return trace
            rows = [(float(r[tcol]), float(r[col])) for r in reader if r.get(col) not in (None, "")]
    except (OSError, ValueError):
        return trace
    if not rows:
        return trace
    arr = np.array(rows)
    order = np.argsort(arr[:, 0], kind="stable")
    return with_desired_yaw(trace, arr[order, 0], arr[order, 1])


# --- flying one mission -------------------------------------------------------------------------------
def fly(job: FlightJob, work_dir: Path, params: EvaluationParams) -> FlightOutputs:
    """Fly ``job`` once and return the paths of its logs.

    Uses the app's demo launcher (``squeeze-onboard demo --json``) as a subprocess, so each flight gets
    fresh processes and ports, and a hung flight is killed after ``flights.timeout_s``.
    """
    if job.kind != "flight":
        raise JobSpecError(f"fly: not a flight job: {job.describe()}")
    work_dir.mkdir(parents=True, exist_ok=True)
    argv = demo_argv(job, work_dir, params)
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    try:
        proc = subprocess.run(
            argv,
            cwd=repo_root(),
            env=env,
            capture_output=True,
            text=True,
            timeout=params.flights.timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired as exc:
        raise RunnerError(f"flight timed out after {params.flights.timeout_s} s: {' '.join(argv)}") from exc
    (work_dir / "demo.stdout").write_text(proc.stdout, encoding="utf-8")
    (work_dir / "demo.stderr").write_text(proc.stderr, encoding="utf-8")
    summary = _last_json_object(proc.stdout)
    if summary is None:
        tail = "\n".join(proc.stderr.strip().splitlines()[-8:])
        raise RunnerError(f"demo exited {proc.returncode} without a JSON summary: {' '.join(argv)}\n{tail}")
    return outputs_from_summary(summary, work_dir, job, f"demo-cli(rc={proc.returncode})")


def demo_argv(job: FlightJob, work_dir: Path, params: EvaluationParams) -> list[str]:
    """The demo command line of one flight job."""
    argv = [
        sys.executable,
        "-m",
        "squeeze_onboard.cli",
        "demo",
        "--world",
        job.world,
        "--json",
        "--seed",
        str(job.seed),
        "--log-dir",
        str(work_dir),
    ]
    if job.mode:
        argv += ["--mode", job.mode]
    if job.rigid:
        argv.append("--rigid")
    for text in job.app_overrides:
        argv += ["--set", text]
    for text in job.sim_overrides:
        argv += ["--sim-set", text]
    return argv


def _last_json_object(stdout: str) -> dict[str, Any] | None:
    """The demo prints one JSON object (possibly after other lines): take the last parseable one."""
    text = stdout.strip()
    if not text:
        return None
    try:
        data = json.loads(text)
        return data if isinstance(data, dict) else None
    except json.JSONDecodeError:
        pass
    for line in reversed(text.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                data = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(data, dict):
                return data
    return None


def _find_key(data: Mapping[str, Any], names: tuple[str, ...]) -> Any:
    """Search a nested JSON summary for the first of ``names`` (depth-first)."""
    for name in names:
        if name in data:
            return data[name]
    for value in data.values():
        if isinstance(value, Mapping):
            found = _find_key(value, names)
            if found is not None:
                return found
    return None


def outputs_from_summary(
    summary: Mapping[str, Any], work_dir: Path, job: FlightJob, runner: str
) -> FlightOutputs:
    """Locate the ground-truth CSV, app log, obstacle span and goal from a demo summary (or the world)."""
    gt = _find_key(summary, ("ground_truth_csv", "ground_truth", "sim_csv", "truth_csv"))
    gt_path = Path(gt) if gt else None
    if gt_path is None or not gt_path.is_file():
        candidates = sorted(work_dir.rglob("*ground*truth*.csv")) or sorted(work_dir.rglob("*truth*.csv"))
        if not candidates:
            raise RunnerError(f"no ground-truth CSV in the demo summary or under {work_dir}")
        gt_path = candidates[-1]
    log = _find_key(summary, ("flight_log", "app_log", "flight_log_csv"))
    log_path = Path(log) if log and Path(log).is_file() else None
    span, goal = world_geometry(job)
    return FlightOutputs(
        ground_truth_csv=gt_path, span=span, goal_ned_m=goal, app_log=log_path, summary=summary, runner=runner
    )


def world_geometry(job: FlightJob) -> tuple[ObstacleSpan, tuple[float, float, float]]:
    """Obstacle span along north and the goal (NED) of a job's world, from the simulator's world loader."""
    try:
        from squeeze_onboard.sim import world as world_mod
    except ImportError as exc:
        raise RunnerError("squeeze_onboard.sim.world is not available: cannot locate the obstacles") from exc
    world_overrides = [o.split("world.", 1)[1] for o in job.sim_overrides if o.startswith("world.")]
    world = world_mod.load_world(job.world, world_overrides)
    return obstacle_span_of(world), tuple(float(x) for x in world.goal_ned_m)  # type: ignore[return-value]


def obstacle_span_of(world: Any) -> ObstacleSpan:
    """North extent of every obstacle of a world (beams, walls): min and max over their north bounds."""
    lows: list[float] = []
    highs: list[float] = []
    for obstacle in getattr(world, "obstacles", ()):
        lo, hi = _north_bounds(obstacle)
        lows.append(lo)
        highs.append(hi)
    if not lows:
        start = float(world.start_ned_m[0])
        goal = float(world.goal_ned_m[0])
        mid = 0.5 * (start + goal)
        return ObstacleSpan(mid, mid)
    return ObstacleSpan(min(lows), max(highs))


def _north_bounds(obstacle: Any) -> tuple[float, float]:
    for lo_name, hi_name in (("min_ned_m", "max_ned_m"), ("lower_ned_m", "upper_ned_m")):
        lo, hi = getattr(obstacle, lo_name, None), getattr(obstacle, hi_name, None)
        if lo is not None and hi is not None:
            return float(lo[0]), float(hi[0])
    centre = getattr(obstacle, "center_ned_m", None)
    size = getattr(obstacle, "size_m", None)
    if centre is not None and size is not None:
        return float(centre[0]) - 0.5 * float(size[0]), float(centre[0]) + 0.5 * float(size[0])
    raise RunnerError(f"obstacle {obstacle!r}: cannot find its north extent")


def nan_if_none(x: float | None) -> float:
    return math.nan if x is None else float(x)
