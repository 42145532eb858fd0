"""Flight metrics of section V, as pure functions over ground-truth arrays.

Every function takes numpy arrays (time [s], NED positions [m], yaw [rad], fold angles [rad],
contact-force magnitudes [N]) and plain numbers; nothing here reads files or clocks, so the app's demo
summary, the evaluation suite and the tests all compute the same numbers from the same definitions.

The quantities the paper reports for its two flights (section V-B, V-C) and how they are defined here:

* **interaction time**: from the start of the first contact episode with an obstacle to the end of the
  last one ("the interaction ... lasts for about 0.8 seconds");
* **height loss**: the reference altitude (median over ``pre_window_s`` before the interaction window)
  minus the lowest altitude from the window's start to ``recovery_window_s`` after its end ("a loss of
  height by approximately 30 cm"). The window is the contact span, widened to the time the CG spends
  inside the obstacle's along-track span, so near-wall thrust loss without contact still counts;
* **yaw change**: heading at the last airborne sample minus the heading before the interaction window;
* **peak fold**: the largest ``beta_unfolded - beta`` over both folding arms;
* **final position error**: the smallest mean distance to the goal over any ``settle_window_s`` after
  the interaction (the missions hover at the goal, then land);
* **passed the obstacle**: the CG got ``clearance_margin_m`` past its exit without ever being above its
  top inside it (flying over the beams is not flying through the gap);
* **stall time**: the longest stretch in contact while moving along the flight slower than
  ``stall_speed_m_s``; over ``max_stall_s`` the vehicle was stuck in the obstacle, not flying through;
* **contact episodes**: runs of contact force above a threshold, merged across gaps shorter than
  ``merge_gap_s`` (a bouncing guard is one episode, not twenty).

Arrays are never modified. Angles are radians; callers convert to degrees at the edges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.settings.loader import field_spec

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

BETA_UNFOLDED_RAD = math.pi / 2  # the arms' unfolded hard stop (paper Fig. 4b: beta = 90 deg)
WINDOW_TIME_TOLERANCE_S = 1e-6  # sample times are sums of float steps: a window's end within this counts


@dataclass(frozen=True, slots=True)
class MetricParams:
    """Thresholds and windows of the metric definitions (section ``metrics`` of config/evaluation.yaml)."""

    contact_force_threshold_n: float = field_spec(
        0.05,
        unit="N",
        min=0.0,
        doc="contact counts above this: 2 % of the ~2.7 N a rotor carries in hover, above numerical noise",
    )
    merge_gap_s: float = field_spec(
        0.05,
        unit="s",
        min=0.0,
        doc="contacts closer than this are one episode: a guard bouncing off a beam is one interaction",
    )
    pre_window_s: float = field_spec(
        0.5,
        unit="s",
        min=0.0,
        min_exclusive=True,
        doc="reference altitude/yaw window before the interaction: half a second of steady approach",
    )
    recovery_window_s: float = field_spec(
        1.5,
        unit="s",
        min=0.0,
        doc="how long after the interaction the lowest point is searched: the paper's dip ends within ~1 s",
    )
    goal_radius_m: float = field_spec(
        0.25,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="success needs the final CG within this of the goal: under one vehicle width (0.41 m)",
    )
    settle_window_s: float = field_spec(
        1.0,
        unit="s",
        min=0.0,
        min_exclusive=True,
        doc="the goal must be held this long: half the missions' 2 s hover, so the landing is not scored",
    )
    stall_speed_m_s: float = field_spec(
        0.05,
        unit="m/s",
        min=0.0,
        min_exclusive=True,
        doc="slower than this along the flight while in contact is wedged: a tenth of the legs' 0.5 m/s",
    )
    stall_smoothing_s: float = field_spec(
        0.2,
        unit="s",
        min=0.0,
        min_exclusive=True,
        doc="the along-track speed is the displacement over this window: a bounce is not a stall",
    )
    max_stall_s: float = field_spec(
        5.0,
        unit="s",
        min=0.0,
        doc="wedged longer than this is stuck, not squeezing through: SQUEEZE pauses up to ~2 s while the "
        "app's reference waits for it; a rigid frame stays wedged ~8 s until it is forced through",
    )
    clearance_margin_m: float = field_spec(
        0.21,
        unit="m",
        min=0.0,
        doc="the CG must get this far past the obstacle's exit to count as through: half the full width",
    )


@dataclass(frozen=True, slots=True)
class ObstacleSpan:
    """Where the obstacle is along the flight direction (north, NED) [m], from entry to exit, and how
    high its lowest top is above the floor [m] (a vehicle above it went over, not through)."""

    north_start_m: float
    north_end_m: float
    top_up_m: float = math.inf
    # The opening across the flight (east, NED) between the obstacles' inner faces: a CG outside it
    # while inside the north extent went around the obstacle, not through it. Unbounded by default.
    east_min_m: float = -math.inf
    east_max_m: float = math.inf
    # A turned opening (its axis ``axis_yaw_rad`` from north, + towards east): the east bounds above are
    # where its inner faces cross ``axis_north_m``, and they move by tan(axis_yaw_rad) per metre north.
    axis_yaw_rad: float = 0.0
    axis_north_m: float = 0.0

    def __post_init__(self) -> None:
        if not self.north_end_m >= self.north_start_m:
            raise ValueError(
                f"obstacle span: north_end_m ({self.north_end_m}) must be >= "
                f"north_start_m ({self.north_start_m})"
            )


@dataclass(frozen=True, slots=True)
class FlightMetrics:
    """The per-flight numbers of section V; NaN where a quantity is undefined (e.g. no interaction)."""

    success: bool
    crashed: bool
    passed_obstacle: bool
    flew_over: bool  # the CG was above the obstacle's top while inside its span: over it, not through it
    stall_time_s: float  # longest time wedged: in contact and (almost) not moving along the flight
    height_loss_m: float
    interaction_time_s: float
    contact_time_s: float  # summed duration of the episodes (<= interaction_time_s)
    contact_episodes: int
    peak_contact_force_n: float
    peak_fold_rad: float
    yaw_change_rad: float
    peak_yaw_deviation_rad: float
    final_desired_yaw_rad: float  # NaN when the app's desired yaw was not logged
    final_yaw_error_rad: float  # final yaw minus final desired yaw; NaN when not logged
    final_position_error_m: float
    duration_s: float
    # Through the obstacle to the goal without a crash, however long it was wedged on the way (success
    # also bounds the wedged time): separates "got there after grinding" from "did not get there".
    reached_goal: bool = False


def _as_1d(name: str, values: FloatArray | BoolArray, n: int | None = None) -> NDArray[Any]:
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{name}: expected {n} samples (one per time step), got {arr.shape[0]}")
    return arr


def _check_time(time_s: FloatArray) -> FloatArray:
    t = _as_1d("time_s", time_s).astype(np.float64)
    if t.size == 0:
        raise ValueError("time_s: empty trace")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("time_s: must be strictly increasing")
    return t


def wrap_pi(angle_rad: FloatArray | float) -> FloatArray:
    """Wrap angles to [-pi, pi)."""
    return np.asarray((np.asarray(angle_rad) + math.pi) % (2.0 * math.pi) - math.pi, dtype=np.float64)


def episodes(time_s: FloatArray, active: BoolArray, merge_gap_s: float) -> FloatArray:
    """Runs of ``active`` as an (K, 2) array of [start, end] times [s], merging gaps under ``merge_gap_s``.

    A run's start is the time of its first active sample and its end the time of its last active sample,
    so a single active sample is an episode of zero duration: the sampled trace cannot say more.
    """
    t = _check_time(time_s)
    a = _as_1d("active", active, t.size).astype(bool)
    if not a.any():
        return np.zeros((0, 2))
    edges = np.diff(np.concatenate(([0], a.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1) - 1
    merged: list[list[float]] = []
    for s, e in zip(starts, ends, strict=True):
        if merged and t[s] - merged[-1][1] < merge_gap_s:
            merged[-1][1] = float(t[e])
        else:
            merged.append([float(t[s]), float(t[e])])
    return np.array(merged)


def contact_episodes(
    time_s: FloatArray, contact_force_n: FloatArray, threshold_n: float, merge_gap_s: float
) -> FloatArray:
    """Contact episodes [s] (K, 2) from the magnitude of the obstacle contact force [N] (ground excluded)."""
    force = _as_1d("contact_force_n", contact_force_n)
    return episodes(time_s, force > threshold_n, merge_gap_s)


def interaction_time_s(contact_episodes_s: FloatArray) -> float:
    """First contact start to last contact end [s]; 0 when there was no contact."""
    if len(contact_episodes_s) == 0:
        return 0.0
    return float(contact_episodes_s[-1, 1] - contact_episodes_s[0, 0])


def span_window(time_s: FloatArray, north_m: FloatArray, span: ObstacleSpan) -> tuple[float, float] | None:
    """[first, last] time [s] the CG is inside the obstacle's along-track span; None if never."""
    t = _check_time(time_s)
    n = _as_1d("north_m", north_m, t.size)
    inside = (n >= span.north_start_m) & (n <= span.north_end_m)
    if not inside.any():
        return None
    idx = np.flatnonzero(inside)
    return float(t[idx[0]]), float(t[idx[-1]])


def interaction_window(
    time_s: FloatArray, north_m: FloatArray, contact_episodes_s: FloatArray, span: ObstacleSpan
) -> tuple[float, float] | None:
    """The union hull of the contact span and the time spent inside the obstacle span; None if neither."""
    windows: list[tuple[float, float]] = []
    if len(contact_episodes_s):
        windows.append((float(contact_episodes_s[0, 0]), float(contact_episodes_s[-1, 1])))
    inside = span_window(time_s, north_m, span)
    if inside is not None:
        windows.append(inside)
    if not windows:
        return None
    return min(w[0] for w in windows), max(w[1] for w in windows)


def reference_value(time_s: FloatArray, values: FloatArray, t0_s: float, pre_window_s: float) -> float:
    """Median of ``values`` over [t0 - pre_window_s, t0]; the first sample's value if the window is empty."""
    t = _check_time(time_s)
    v = _as_1d("values", values, t.size)
    sel = (t >= t0_s - pre_window_s) & (t <= t0_s)
    if not sel.any():
        return float(v[0])
    return float(np.median(v[sel]))


def height_loss_m(
    time_s: FloatArray,
    altitude_up_m: FloatArray,
    window_s: tuple[float, float] | None,
    pre_window_s: float,
    recovery_window_s: float,
) -> float:
    """Reference altitude before ``window_s`` minus the lowest altitude in it (+ recovery) [m]; >= 0.

    0 when there is no interaction window: nothing to lose height to.
    """
    t = _check_time(time_s)
    alt = _as_1d("altitude_up_m", altitude_up_m, t.size)
    if window_s is None:
        return 0.0
    t0, t1 = window_s
    ref = reference_value(t, alt, t0, pre_window_s)
    sel = (t >= t0) & (t <= t1 + recovery_window_s)
    if not sel.any():
        return 0.0
    return max(0.0, ref - float(np.min(alt[sel])))


def yaw_change_rad(time_s: FloatArray, yaw_rad: FloatArray, t0_s: float, pre_window_s: float) -> float:
    """Final heading minus the heading before ``t0_s`` [rad], wrapped to [-pi, pi)."""
    t = _check_time(time_s)
    yaw = np.unwrap(_as_1d("yaw_rad", yaw_rad, t.size))
    ref = reference_value(t, yaw, t0_s, pre_window_s)
    return float(wrap_pi(yaw[-1] - ref))


def peak_yaw_deviation_rad(
    time_s: FloatArray, yaw_rad: FloatArray, t0_s: float, pre_window_s: float
) -> float:
    """Largest |heading - heading before t0_s| over the rest of the flight [rad]."""
    t = _check_time(time_s)
    yaw = np.unwrap(_as_1d("yaw_rad", yaw_rad, t.size))
    ref = reference_value(t, yaw, t0_s, pre_window_s)
    sel = t >= t0_s
    if not sel.any():
        return 0.0
    return float(np.max(np.abs(wrap_pi(yaw[sel] - ref))))


def peak_fold_rad(beta_rad: FloatArray, unfolded_rad: float = BETA_UNFOLDED_RAD) -> float:
    """Largest fold ``unfolded - beta`` over all samples and both arms [rad]; beta has shape (N, 2)."""
    b = np.asarray(beta_rad, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 2:
        raise ValueError(f"beta_rad: expected shape (N, 2), got {b.shape}")
    if b.size == 0:
        return 0.0
    return max(0.0, float(np.max(unfolded_rad - b)))


def final_position_error_m(
    time_s: FloatArray,
    position_ned_m: FloatArray,
    goal_ned_m: FloatArray,
    after_s: float,
    settle_window_s: float,
) -> float:
    """How close the vehicle came to holding the goal after ``after_s`` [m].

    The smallest mean distance to the goal over any ``settle_window_s`` stretch after ``after_s``: the
    mission hovers at the goal and then lands, so the last sample (on the floor) says nothing about
    reaching the target, and a single close sample would reward flying through it.
    """
    t = _check_time(time_s)
    p = np.asarray(position_ned_m, dtype=np.float64)
    if p.shape != (t.size, 3):
        raise ValueError(f"position_ned_m: expected shape ({t.size}, 3), got {p.shape}")
    dist = np.linalg.norm(p - np.asarray(goal_ned_m, dtype=np.float64), axis=1)
    sel = t >= after_s
    if not sel.any():
        return float(dist[-1])
    ts, ds = t[sel], dist[sel]
    if settle_window_s <= WINDOW_TIME_TOLERANCE_S:
        return float(np.min(ds))
    # Mean over [t_i, t_end] for each start i, t_end the first sample at least a window later, from
    # cumulative trapezoids (uneven sampling allowed). The tolerance keeps a sample that lies a window
    # later only up to rounding (t_i + 1.0 s computed from 0.008 s steps) as that window's end.
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(ts))))
    ends = np.searchsorted(ts, ts + settle_window_s - WINDOW_TIME_TOLERANCE_S, side="left")
    full = ends < ts.size
    if not full.any():
        return float(np.mean(ds))
    starts = np.flatnonzero(full)
    span = ts[ends[starts]] - ts[starts]
    means = (cum[ends[starts]] - cum[starts]) / np.maximum(span, WINDOW_TIME_TOLERANCE_S)
    return float(np.min(means))


def passed_obstacle(north_m: FloatArray, span: ObstacleSpan, clearance_margin_m: float) -> bool:
    """True once the CG got ``clearance_margin_m`` past the obstacle's exit."""
    n = _as_1d("north_m", north_m)
    return bool(n.size and np.max(n) >= span.north_end_m + clearance_margin_m)


def along_track_speed_m_s(time_s: FloatArray, north_m: FloatArray, window_s: float) -> FloatArray:
    """Speed north [m/s] as the displacement over ``window_s`` centred on each sample (interpolated)."""
    t = _check_time(time_s)
    n = _as_1d("north_m", north_m, t.size)
    lo = np.clip(t - 0.5 * window_s, t[0], t[-1])
    hi = np.clip(t + 0.5 * window_s, t[0], t[-1])
    span = hi - lo
    speed = np.zeros_like(t)
    ok = span > 0
    speed[ok] = (np.interp(hi[ok], t, n) - np.interp(lo[ok], t, n)) / span[ok]
    return speed


def stall_time_s(
    time_s: FloatArray, north_m: FloatArray, in_contact: BoolArray, params: MetricParams
) -> float:
    """Longest stretch [s] in contact while moving north slower than ``stall_speed_m_s`` (wedged)."""
    speed = along_track_speed_m_s(time_s, north_m, params.stall_smoothing_s)
    wedged = _as_1d("in_contact", in_contact, speed.size).astype(bool) & (speed < params.stall_speed_m_s)
    eps = episodes(time_s, wedged, params.merge_gap_s)
    return float(np.max(eps[:, 1] - eps[:, 0])) if len(eps) else 0.0


def went_around(north_m: FloatArray, east_m: FloatArray, span: ObstacleSpan) -> bool:
    """True if the CG was ever outside the opening (east) while inside the obstacle's north extent (a
    turned opening's bounds move east by tan(axis_yaw_rad) per metre north of ``axis_north_m``)."""
    n = _as_1d("north_m", north_m)
    e = _as_1d("east_m", east_m, n.size)
    if span.axis_yaw_rad != 0.0:
        e = e - (n - span.axis_north_m) * math.tan(span.axis_yaw_rad)
    inside = (n >= span.north_start_m) & (n <= span.north_end_m)
    return bool(np.any((e[inside] < span.east_min_m) | (e[inside] > span.east_max_m)))


def flew_over(north_m: FloatArray, altitude_up_m: FloatArray, span: ObstacleSpan) -> bool:
    """True if the CG was ever above the obstacle's top while inside its north extent."""
    n = _as_1d("north_m", north_m)
    alt = _as_1d("altitude_up_m", altitude_up_m, n.size)
    inside = (n >= span.north_start_m) & (n <= span.north_end_m)
    return bool(np.any(alt[inside] > span.top_up_m))


def evaluate_flight(
    *,
    time_s: FloatArray,
    position_ned_m: FloatArray,
    yaw_rad: FloatArray,
    beta_rad: FloatArray,
    contact_force_n: FloatArray,
    crashed: BoolArray,
    span: ObstacleSpan,
    goal_ned_m: FloatArray,
    params: MetricParams,
    desired_yaw_rad: FloatArray | None = None,
    on_ground: BoolArray | None = None,
) -> FlightMetrics:
    """All of section V's numbers for one flight. Shapes: (N,), (N, 3), (N,), (N, 2), (N,), (N,).

    ``on_ground`` (N,) marks samples resting on the floor: headings are read at the last airborne sample,
    since touching down can twist the vehicle on its feet.
    """
    t = _check_time(time_s)
    pos = np.asarray(position_ned_m, dtype=np.float64)
    if pos.shape != (t.size, 3):
        raise ValueError(f"position_ned_m: expected shape ({t.size}, 3), got {pos.shape}")
    north = pos[:, 0]
    altitude = -pos[:, 2]
    force = _as_1d("contact_force_n", contact_force_n, t.size)
    crash = _as_1d("crashed", crashed, t.size).astype(bool)
    eps = contact_episodes(t, force, params.contact_force_threshold_n, params.merge_gap_s)
    window = interaction_window(t, north, eps, span)
    t_ref = window[0] if window is not None else float(t[0])
    crashed_any = bool(crash.any())
    over = flew_over(north, altitude, span)
    around = went_around(north, pos[:, 1], span)
    passed = passed_obstacle(north, span, params.clearance_margin_m) and not over and not around
    stall = stall_time_s(t, north, force > params.contact_force_threshold_n, params)
    t_after = window[1] if window is not None else float(t[0])
    final_err = final_position_error_m(t, pos, goal_ned_m, t_after, params.settle_window_s)
    yaw = _as_1d("yaw_rad", yaw_rad, t.size)
    end = t.size
    if on_ground is not None:
        airborne = np.flatnonzero(~_as_1d("on_ground", on_ground, t.size).astype(bool))
        if airborne.size:
            end = int(airborne[-1]) + 1
    final_desired = math.nan
    final_yaw_err = math.nan
    if desired_yaw_rad is not None:
        desired = _as_1d("desired_yaw_rad", desired_yaw_rad, t.size)[:end]
        finite = np.flatnonzero(np.isfinite(desired))
        if finite.size:
            final_desired = float(desired[finite[-1]])
            final_yaw_err = float(wrap_pi(yaw[finite[-1]] - final_desired))
    reached = (not crashed_any) and passed and final_err <= params.goal_radius_m
    return FlightMetrics(
        reached_goal=reached,
        success=reached and stall <= params.max_stall_s,
        crashed=crashed_any,
        passed_obstacle=passed,
        flew_over=over,
        stall_time_s=stall,
        height_loss_m=height_loss_m(t, altitude, window, params.pre_window_s, params.recovery_window_s),
        interaction_time_s=interaction_time_s(eps),
        contact_time_s=float(np.sum(eps[:, 1] - eps[:, 0])) if len(eps) else 0.0,
        contact_episodes=len(eps),
        peak_contact_force_n=float(np.max(force)) if force.size else 0.0,
        peak_fold_rad=peak_fold_rad(beta_rad),
        yaw_change_rad=yaw_change_rad(t[:end], yaw[:end], t_ref, params.pre_window_s),
        peak_yaw_deviation_rad=peak_yaw_deviation_rad(t[:end], yaw[:end], t_ref, params.pre_window_s),
        final_desired_yaw_rad=final_desired,
        final_yaw_error_rad=final_yaw_err,
        final_position_error_m=final_err,
        duration_s=float(t[-1] - t[0]),
    )
