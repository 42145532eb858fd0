"""Ground-truth traces: read the simulator's CSV into arrays, score them, and decimate them for plots.

The CSV is written by ``sim/recorder.py``. Columns are found by name (see ``COLUMNS``), so added
columns are harmless and a missing one is a ``TraceError`` naming it. The app's flight log
(runtime/flightlog.py) carries the desired yaw (``yaw_d_rad``) on the app's own clock; ``clock_offset_s``
finds that clock's offset from the simulation time by where both logs cross the same north position,
and ``with_desired_yaw`` resamples it onto the ground-truth time base.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.metrics import FlightMetrics, MetricParams, ObstacleSpan, evaluate_flight

FloatArray = NDArray[np.float64]


class TraceError(SqueezeError, ValueError):
    """A trace file is unreadable or lacks a column; the message names the file and the column."""


# Each quantity: the accepted column names, first match wins. The first name is the recorder's.
COLUMNS: Mapping[str, Sequence[str]] = {
    "time": ("time_s", "t_s"),
    "north": ("north_m", "position_ned_m_0", "x_ned_m"),
    "east": ("east_m", "position_ned_m_1", "y_ned_m"),
    "down": ("down_m", "position_ned_m_2", "z_ned_m"),
    "qw": ("qw", "quat_wxyz_0"),
    "qx": ("qx", "quat_wxyz_1"),
    "qy": ("qy", "quat_wxyz_2"),
    "qz": ("qz", "quat_wxyz_3"),
    "beta1": ("beta1_rad", "beta_rad_0"),
    "beta2": ("beta2_rad", "beta_rad_1"),
    "contact_force": ("contact_max_force_n", "contact_force_n"),
    "on_ground": ("on_ground",),
    "crashed": ("crashed",),
}
OPTIONAL = ("crashed", "on_ground")
DESIRED_YAW_COLUMNS = ("yaw_d_rad", "desired_yaw_rad")
APP_NORTH_COLUMNS = ("pos_n_m", "north_m")


@dataclass(frozen=True, slots=True)
class FlightTrace:
    """A flight as arrays on one time base; shapes (N,), (N, 3), (N,), (N, 2), (N,), (N,), (N,) or None."""

    time_s: FloatArray
    position_ned_m: FloatArray
    yaw_rad: FloatArray
    beta_rad: FloatArray
    contact_force_n: FloatArray
    crashed: NDArray[np.bool_]
    desired_yaw_rad: FloatArray | None = None
    on_ground: NDArray[np.bool_] | None = None

    def evaluate(
        self, span: ObstacleSpan, goal_ned_m: Sequence[float], params: MetricParams
    ) -> FlightMetrics:
        return evaluate_flight(
            time_s=self.time_s,
            position_ned_m=self.position_ned_m,
            yaw_rad=self.yaw_rad,
            beta_rad=self.beta_rad,
            contact_force_n=self.contact_force_n,
            crashed=self.crashed,
            span=span,
            goal_ned_m=np.asarray(goal_ned_m, dtype=np.float64),
            params=params,
            desired_yaw_rad=self.desired_yaw_rad,
            on_ground=self.on_ground,
        )

    def series(self, max_points: int) -> dict[str, list[float]]:
        """Plot-ready decimated copy (every k-th sample plus the last) small enough to keep in a record."""
        n = self.time_s.size
        step = max(1, math.ceil(n / max_points))
        idx = np.unique(np.concatenate((np.arange(0, n, step), [n - 1])))
        out = {
            "time_s": self.time_s[idx],
            "north_m": self.position_ned_m[idx, 0],
            "east_m": self.position_ned_m[idx, 1],
            "down_m": self.position_ned_m[idx, 2],
            "yaw_rad": self.yaw_rad[idx],
            "beta1_rad": self.beta_rad[idx, 0],
            "beta2_rad": self.beta_rad[idx, 1],
            "contact_force_n": self.contact_force_n[idx],
        }
        if self.desired_yaw_rad is not None:
            out["desired_yaw_rad"] = self.desired_yaw_rad[idx]
        return {k: [round(float(x), 5) for x in v] for k, v in out.items()}


def yaw_from_quat_wxyz(qw: FloatArray, qx: FloatArray, qy: FloatArray, qz: FloatArray) -> FloatArray:
    """Heading [rad] of body FRD -> NED quaternions (Z-Y-X yaw; 0 = north, +pi/2 = east)."""
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def _read_columns(path: Path) -> tuple[list[str], FloatArray]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(row for row in fh if not row.startswith("#"))
            header = next(reader, None)
            if header is None:
                raise TraceError(f"{path}: empty file, expected a CSV header")
            rows = [row for row in reader if row]
    except OSError as exc:
        raise TraceError(f"{path}: cannot read trace: {exc.strerror or exc}") from exc
    header = [h.strip() for h in header]
    if not rows:
        raise TraceError(f"{path}: no samples after the header")
    try:
        data = np.array([[_parse_cell(c) for c in row] for row in rows], dtype=np.float64)
    except ValueError as exc:
        raise TraceError(f"{path}: non-numeric cell: {exc}") from exc
    if data.shape[1] != len(header):
        raise TraceError(f"{path}: {data.shape[1]} cells per row but {len(header)} header names")
    return header, data


def _parse_cell(cell: str) -> float:
    text = cell.strip().lower()
    if text in ("true", "false"):
        return 1.0 if text == "true" else 0.0
    return float(text) if text else math.nan


def _find(header: list[str], names: Sequence[str]) -> int | None:
    for name in names:
        if name in header:
            return header.index(name)
    return None


def load_ground_truth_csv(path: str | Path) -> FlightTrace:
    """Read a ground-truth CSV (sim/recorder.py) into a ``FlightTrace``."""
    p = Path(path)
    header, data = _read_columns(p)
    cols: dict[str, FloatArray] = {}
    for quantity, names in COLUMNS.items():
        idx = _find(header, names)
        if idx is None:
            if quantity in OPTIONAL:
                continue
            raise TraceError(f"{p}: missing column for {quantity} (accepted names: {', '.join(names)})")
        cols[quantity] = data[:, idx]
    time_s = cols["time"]
    if time_s.size > 1 and not np.all(np.diff(time_s) > 0):
        raise TraceError(f"{p}: time column is not strictly increasing")
    desired_idx = _find(header, DESIRED_YAW_COLUMNS)
    n = time_s.size
    on_ground = (cols["on_ground"] > 0.5) if "on_ground" in cols else np.zeros(n, dtype=bool)
    return FlightTrace(
        time_s=time_s,
        position_ned_m=np.column_stack((cols["north"], cols["east"], cols["down"])),
        yaw_rad=yaw_from_quat_wxyz(cols["qw"], cols["qx"], cols["qy"], cols["qz"]),
        beta_rad=np.column_stack((cols["beta1"], cols["beta2"])),
        # The recorder's largest contact force includes the floor; on the ground it is the floor's, and an
        # obstacle interaction is what the metrics count, so those rows are masked.
        contact_force_n=np.where(on_ground, 0.0, np.nan_to_num(cols["contact_force"], nan=0.0)),
        crashed=(cols["crashed"] > 0.5) if "crashed" in cols else np.zeros(n, dtype=bool),
        desired_yaw_rad=None if desired_idx is None else data[:, desired_idx],
        on_ground=on_ground,
    )


def with_desired_yaw(trace: FlightTrace, time_s: FloatArray, desired_yaw_rad: FloatArray) -> FlightTrace:
    """The trace with the app's desired yaw resampled (zero-order hold) onto its time base.

    Both clocks must be the simulation time. Samples before the app's first value are NaN.
    """
    t = np.asarray(time_s, dtype=np.float64)
    d = np.unwrap(np.asarray(desired_yaw_rad, dtype=np.float64))
    if t.shape != d.shape or t.ndim != 1:
        raise TraceError(f"desired yaw: time and value arrays differ in shape ({t.shape} vs {d.shape})")
    idx = np.searchsorted(t, trace.time_s, side="right") - 1
    held = np.where(idx >= 0, d[np.clip(idx, 0, max(0, d.size - 1))] if d.size else np.nan, np.nan)
    return FlightTrace(
        time_s=trace.time_s,
        position_ned_m=trace.position_ned_m,
        yaw_rad=trace.yaw_rad,
        beta_rad=trace.beta_rad,
        contact_force_n=trace.contact_force_n,
        crashed=trace.crashed,
        desired_yaw_rad=np.asarray(held, dtype=np.float64),
        on_ground=trace.on_ground,
    )


def first_crossing_s(time_s: FloatArray, values: FloatArray, level: float) -> float | None:
    """First time [s] ``values`` rises through ``level`` (linear interpolation); None if it never does."""
    t = np.asarray(time_s, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    above = v >= level
    if not above.any():
        return None
    i = int(np.argmax(above))
    if i == 0:
        return float(t[0])
    v0, v1 = v[i - 1], v[i]
    return float(t[i - 1] + (level - v0) / (v1 - v0) * (t[i] - t[i - 1]))


def clock_offset_s(
    truth_time_s: FloatArray,
    truth_north_m: FloatArray,
    app_time_s: FloatArray,
    app_north_m: FloatArray,
    level_m: float,
) -> float | None:
    """``app_time - sim_time`` [s] from where both logs first cross ``level_m`` north; None if one never does.

    The app's north comes from motion capture, a few milliseconds late: that is the error of this offset.
    """
    a = first_crossing_s(truth_time_s, truth_north_m, level_m)
    b = first_crossing_s(app_time_s, app_north_m, level_m)
    if a is None or b is None:
        return None
    return b - a
