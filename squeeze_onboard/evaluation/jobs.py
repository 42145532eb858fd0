"""The unit of work of the evaluation suite: a frozen ``FlightJob`` spec in, a ``FlightRecord`` out.

A job is fully described by its fields (no hidden state), so its key, a hash of its canonical JSON, names
its result on disk and lets any engine (the local process pool, Dask distributed) run it anywhere and
any rerun skip it. Jobs are pickled to workers and records are JSON on disk; both round-trip exactly.

Kinds:

* ``flight``: one mission of the simulator + app (``world``, ``mode``, ``seed``, ``rigid`` and the
  ``--set`` overrides of each side) scored by :mod:`squeeze_onboard.evaluation.metrics`; ``options``:
  an optional ``revision`` label, part of the key only (the same spec flown again after a code change);
* ``paper_sim``: one run of the paper's attitude-controller simulation (``options``: controller,
  fold angles, duration), cheap and process-free;
* ``trace``: re-score an existing ground-truth CSV (``options``: path, obstacle span, goal), so recorded
  flights can be re-evaluated when a metric definition changes without flying again.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass, field
from typing import Any, Literal, cast

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.metrics import FlightMetrics

JobKind = Literal["flight", "paper_sim", "trace"]
JOB_KINDS: tuple[str, ...] = ("flight", "paper_sim", "trace")
OptionValue = str | float | int | bool

# Bumped when the meaning of a job's fields changes, so old records on disk are not mistaken for new.
JOB_SCHEMA_VERSION = 1
KEY_HEX_CHARS = 20  # 80 bits: collision-free for any sweep this project will run, short enough to read


class JobSpecError(SqueezeError, ValueError):
    """A FlightJob (or a stored record) is malformed; the message names the field."""


def _check_override(side: str, text: str) -> None:
    if not isinstance(text, str) or "=" not in text or not text.split("=", 1)[0].strip():
        raise JobSpecError(f"FlightJob.{side}: override {text!r} must look like key.path=value")


@dataclass(frozen=True, slots=True)
class FlightJob:
    """One job spec. Overrides are ``key.path=value`` strings passed as ``--set`` to each process."""

    kind: JobKind = "flight"
    world: str = ""  # world name or path (config/worlds/NAME.yaml)
    mode: str = ""  # the app's control mode (px4, attitude, squeeze, ...)
    seed: int = 0
    rigid: bool = False  # fly the rigid (spring-less) variant
    app_overrides: tuple[str, ...] = ()
    sim_overrides: tuple[str, ...] = ()
    options: tuple[tuple[str, OptionValue], ...] = ()  # sorted (name, value) pairs, kind-specific

    def __post_init__(self) -> None:
        if self.kind not in JOB_KINDS:
            raise JobSpecError(f"FlightJob.kind: must be one of {', '.join(JOB_KINDS)}, got {self.kind!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise JobSpecError(f"FlightJob.seed: must be a non-negative integer, got {self.seed!r}")
        if self.kind == "flight" and not self.world:
            raise JobSpecError("FlightJob.world: a flight job needs a world")
        for side in ("app_overrides", "sim_overrides"):
            overrides = getattr(self, side)
            if not isinstance(overrides, tuple):
                raise JobSpecError(
                    f"FlightJob.{side}: must be a tuple of strings, got {type(overrides).__name__}"
                )
            for text in overrides:
                _check_override(side, text)
        names = [name for name, _ in self.options]
        if names != sorted(set(names)):
            raise JobSpecError(f"FlightJob.options: names must be unique and sorted, got {names}")
        for name, value in self.options:
            if not isinstance(value, str | int | float | bool):
                raise JobSpecError(
                    f"FlightJob.options[{name!r}]: must be str, int, float or bool, got {value!r}"
                )
            if isinstance(value, float) and not math.isfinite(value):
                raise JobSpecError(f"FlightJob.options[{name!r}]: must be finite, got {value!r}")

    @classmethod
    def make(
        cls, kind: JobKind = "flight", *, options: dict[str, OptionValue] | None = None, **kw: Any
    ) -> FlightJob:
        """Build a job from a plain options dict (sorted here) and list-or-tuple overrides."""
        for side in ("app_overrides", "sim_overrides"):
            if side in kw:
                kw[side] = tuple(kw[side])
        return cls(kind=kind, options=tuple(sorted((options or {}).items())), **kw)

    def option(self, name: str, default: OptionValue | None = None) -> OptionValue:
        """The value of option ``name``; ``default`` if absent (JobSpecError when absent and no default)."""
        for key, value in self.options:
            if key == name:
                return value
        if default is None:
            raise JobSpecError(f"FlightJob.options: {self.kind} job needs option {name!r}")
        return default

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "world": self.world,
            "mode": self.mode,
            "seed": self.seed,
            "rigid": self.rigid,
            "app_overrides": list(self.app_overrides),
            "sim_overrides": list(self.sim_overrides),
            "options": [[k, v] for k, v in self.options],
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> FlightJob:
        try:
            return cls(
                kind=data["kind"],
                world=data.get("world", ""),
                mode=data.get("mode", ""),
                seed=data.get("seed", 0),
                rigid=bool(data.get("rigid", False)),
                app_overrides=tuple(data.get("app_overrides", ())),
                sim_overrides=tuple(data.get("sim_overrides", ())),
                options=tuple((str(k), v) for k, v in data.get("options", ())),
            )
        except (KeyError, TypeError) as exc:
            raise JobSpecError(f"FlightJob: cannot rebuild from {data!r}: {exc}") from exc

    @property
    def key(self) -> str:
        """Stable hash of the spec: the same job gives the same key on every machine and Python version."""
        canonical = json.dumps(
            {"schema": JOB_SCHEMA_VERSION, **self.to_dict()}, sort_keys=True, separators=(",", ":")
        )
        return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:KEY_HEX_CHARS]

    def describe(self) -> str:
        """Short human label for progress bars and error messages."""
        parts: list[str] = [self.kind]
        parts += [p for p in (self.world, self.mode) if p]
        if self.rigid:
            parts.append("rigid")
        parts.append(f"seed={self.seed}")
        parts += list(self.app_overrides) + list(self.sim_overrides)
        parts += [f"{k}={v}" for k, v in self.options if k != "path"]
        return " ".join(parts)


RecordStatus = Literal["ok", "error"]


@dataclass(frozen=True, slots=True)
class FlightRecord:
    """The result of one job. ``status == "error"`` means no result (infrastructure failed); a flight
    that flew and failed its mission is ``"ok"`` with ``metrics.success`` False."""

    timestamp_s: float  # wall-clock (Unix) time the record was made: records are compared across machines
    key: str
    job: FlightJob
    status: RecordStatus
    error: str = ""
    metrics: FlightMetrics | None = None
    values: tuple[tuple[str, float], ...] = ()  # kind-specific scalars (paper_sim: tracking errors)
    artifacts: tuple[tuple[str, str], ...] = ()  # name -> path (ground-truth CSV, app log)
    wall_time_s: float = 0.0
    runner: str = ""
    series: dict[str, list[float]] = field(default_factory=dict)  # small plot-ready series (decimated)
    notes: str = ""  # why a flight failed, in the launcher's words (not an infrastructure error)

    def value(self, name: str) -> float:
        for key, v in self.values:
            if key == name:
                return v
        raise KeyError(f"record {self.key} ({self.job.describe()}) has no value {name!r}")

    def artifact(self, name: str) -> str | None:
        for key, path in self.artifacts:
            if key == name:
                return path
        return None

    def to_json(self) -> str:
        data = {
            "timestamp_s": self.timestamp_s,
            "key": self.key,
            "job": self.job.to_dict(),
            "status": self.status,
            "error": self.error,
            "metrics": None if self.metrics is None else _metrics_to_json(self.metrics),
            "values": [[k, _float_to_json(v)] for k, v in self.values],
            "artifacts": [[k, v] for k, v in self.artifacts],
            "wall_time_s": self.wall_time_s,
            "runner": self.runner,
            "series": {k: [_float_to_json(x) for x in v] for k, v in self.series.items()},
            "notes": self.notes,
        }
        return json.dumps(data, indent=1, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> FlightRecord:
        try:
            data = json.loads(text)
            metrics = data.get("metrics")
            return cls(
                timestamp_s=float(data["timestamp_s"]),
                key=str(data["key"]),
                job=FlightJob.from_dict(data["job"]),
                status=cast(RecordStatus, data["status"]),
                error=str(data.get("error", "")),
                metrics=None if metrics is None else _metrics_from_json(metrics),
                values=tuple((str(k), _float_from_json(v)) for k, v in data.get("values", ())),
                artifacts=tuple((str(k), str(v)) for k, v in data.get("artifacts", ())),
                wall_time_s=float(data.get("wall_time_s", 0.0)),
                runner=str(data.get("runner", "")),
                series={str(k): [_float_from_json(x) for x in v] for k, v in data.get("series", {}).items()},
                notes=str(data.get("notes", "")),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise JobSpecError(f"FlightRecord: not a valid record: {exc}") from exc


# JSON has no NaN; metrics use NaN for "undefined", so it is stored as null and restored.
def _float_to_json(v: float) -> float | None:
    return None if isinstance(v, float) and math.isnan(v) else v


def _float_from_json(v: Any) -> float:
    return math.nan if v is None else float(v)


def _metrics_to_json(m: FlightMetrics) -> dict[str, Any]:
    return {f.name: _float_to_json(getattr(m, f.name)) for f in dataclasses.fields(m)}


def _metrics_from_json(data: dict[str, Any]) -> FlightMetrics:
    kwargs: dict[str, Any] = {}
    for f in dataclasses.fields(FlightMetrics):
        # A metric added after the record was written reads as undefined (NaN / False / 0) until the
        # record is re-scored (--rescore) or re-flown.
        raw = data.get(f.name)
        if f.type in ("bool", bool):
            kwargs[f.name] = bool(raw)
        elif f.type in ("int", int):
            kwargs[f.name] = 0 if raw is None else int(raw)
        else:
            kwargs[f.name] = _float_from_json(raw)
    return FlightMetrics(**kwargs)
