"""Synthetic flights with known answers, for the metric, engine and report tests (not a test module)."""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from squeeze_onboard.evaluation.jobs import FlightJob
from squeeze_onboard.evaluation.metrics import ObstacleSpan
from squeeze_onboard.evaluation.traces import COLUMNS, FlightTrace

BEAM_TOP_UP_M = 0.9  # the paper's 90 cm beams
SAMPLE_RATE_HZ = 100.0  # the recorder's default rate (physics 1 kHz, a row every 10 steps)


@dataclass(frozen=True)
class Synthetic:
    """A straight flight north at constant height with a known dip, contact, fold and yaw step."""

    trace: FlightTrace
    span: ObstacleSpan
    goal_ned_m: tuple[float, float, float]
    height_loss_m: float
    contact_start_s: float
    contact_end_s: float
    peak_force_n: float
    fold_rad: float
    yaw_change_rad: float


def make_flight(
    *,
    dip_m: float = 0.30,
    contact: tuple[float, float] = (4.0, 4.8),
    bounce_gaps_s: tuple[float, ...] = (),
    fold_deg: float = 35.0,
    yaw_step_deg: float = 12.0,
    initial_yaw_deg: float = 0.0,
    end_north_m: float = 1.5,
    crash_at_s: float | None = None,
    altitude_m: float = 0.8,
    peak_force_n: float = 2.5,
) -> Synthetic:
    """Fly north from 0 to ``end_north_m`` in 6 s, hover 4 s; the obstacle sits at north 0.48-0.52 m.

    The altitude dips by ``dip_m`` (half-cosine) centred on the contact, the arms fold by ``fold_deg``
    during it and the yaw steps by ``yaw_step_deg`` during it. ``bounce_gaps_s`` are times inside the
    contact where the force drops to zero for 3 samples (30 ms) to test episode merging.
    """
    t = np.arange(0.0, 10.0, 1.0 / SAMPLE_RATE_HZ)
    north = np.clip(t / 6.0, 0.0, 1.0) * end_north_m
    c0, c1 = contact
    mid, half = 0.5 * (c0 + c1), 0.5 * (c1 - c0)
    bump = np.where(np.abs(t - mid) < half, 0.5 * (1 + np.cos(np.pi * (t - mid) / half)), 0.0)
    down = -(altitude_m - dip_m * bump)
    in_contact = (t >= c0) & (t <= c1)
    force = np.where(in_contact, peak_force_n * (0.5 + 0.5 * bump), 0.0)
    for g in bounce_gaps_s:
        force[(t >= g) & (t < g + 0.03)] = 0.0
    beta = np.full((t.size, 2), math.pi / 2)
    beta[:, 0] -= math.radians(fold_deg) * bump
    beta[:, 1] -= 0.5 * math.radians(fold_deg) * bump
    yaw = math.radians(initial_yaw_deg) + math.radians(yaw_step_deg) * np.clip((t - c0) / (c1 - c0), 0.0, 1.0)
    crashed = np.zeros(t.size, dtype=bool)
    if crash_at_s is not None:
        crashed[t >= crash_at_s] = True
    trace = FlightTrace(
        time_s=t,
        position_ned_m=np.column_stack((north, np.zeros_like(t), down)),
        yaw_rad=yaw,
        beta_rad=beta,
        contact_force_n=force,
        crashed=crashed,
    )
    return Synthetic(
        trace=trace,
        span=ObstacleSpan(0.48, 0.52, BEAM_TOP_UP_M),
        goal_ned_m=(1.5, 0.0, -altitude_m),
        height_loss_m=dip_m,
        contact_start_s=float(t[in_contact][0]),
        contact_end_s=float(t[in_contact][-1]),
        peak_force_n=float(force.max()),
        fold_rad=math.radians(fold_deg),
        yaw_change_rad=math.radians(yaw_step_deg),
    )


def write_csv(path: Path, trace: FlightTrace) -> Path:
    """Write a trace in the recorder's column names (the first accepted name of each quantity)."""
    q = np.column_stack(
        (
            np.cos(trace.yaw_rad / 2),
            np.zeros(trace.time_s.size),
            np.zeros(trace.time_s.size),
            np.sin(trace.yaw_rad / 2),
        )
    )
    cols = {
        COLUMNS["time"][0]: trace.time_s,
        COLUMNS["north"][0]: trace.position_ned_m[:, 0],
        COLUMNS["east"][0]: trace.position_ned_m[:, 1],
        COLUMNS["down"][0]: trace.position_ned_m[:, 2],
        COLUMNS["qw"][0]: q[:, 0],
        COLUMNS["qx"][0]: q[:, 1],
        COLUMNS["qy"][0]: q[:, 2],
        COLUMNS["qz"][0]: q[:, 3],
        COLUMNS["beta1"][0]: trace.beta_rad[:, 0],
        COLUMNS["beta2"][0]: trace.beta_rad[:, 1],
        COLUMNS["contact_force"][0]: trace.contact_force_n,
        COLUMNS["on_ground"][0]: np.zeros(trace.time_s.size, dtype=int),
        COLUMNS["crashed"][0]: trace.crashed.astype(int),
    }
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for row in zip(*cols.values(), strict=True):
            w.writerow([f"{v:.9g}" for v in row])
    return path


def trace_job(path: Path, syn: Synthetic, seed: int = 0) -> FlightJob:
    return FlightJob.make(
        "trace",
        seed=seed,
        options={
            "path": str(path),
            "span_north_start_m": syn.span.north_start_m,
            "span_north_end_m": syn.span.north_end_m,
            "span_top_up_m": syn.span.top_up_m,
            "goal_north_m": syn.goal_ned_m[0],
            "goal_east_m": syn.goal_ned_m[1],
            "goal_down_m": syn.goal_ned_m[2],
        },
    )
