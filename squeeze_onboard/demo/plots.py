"""The paper's figures from a flight log (matplotlib, Agg, PNG): degrees and ENU only at this edge.

* trajectory_3d.png: the 3D path in the arena's ENU coordinates with the obstacles (Fig. gap/passageway);
* yaw.png: current yaw and the admittance's desired yaw over time (Fig. yawplotgap/passagewayyaw);
* arms.png: the fold angles beta1, beta2 over time (90 deg = unfolded).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from squeeze_onboard.extras import require
from squeeze_onboard.runtime.flightlog import read_flight_log


def _world(name: str | None) -> Any:
    if not name:
        return None
    from squeeze_onboard.sim.world import load_world

    try:
        return load_world(name)
    except (ValueError, OSError):
        return None


PLOT_PAD_M = 0.25  # margin around the path and obstacles on every axis of the 3D plot


def _obstacle_boxes(world: Any) -> list[tuple[tuple[float, float], tuple[float, float], tuple[float, float]]]:
    """Each obstacle's (east, north, up) extents in the arena's ENU coordinates [m] (a turned box's
    bounding box)."""
    boxes = []
    for ob in world.obstacles:
        (n0, e0, _), (n1, e1, _) = ob.min_ned_m, ob.max_ned_m
        boxes.append(((e0, e1), (n0, n1), (-ob.z_bottom_ned_m, -ob.z_top_ned_m)))
    return boxes


def _draw_obstacles(ax: Any, world: Any, z_max_m: float) -> None:
    import numpy as np

    for ob in world.obstacles:
        z0, z1 = -ob.z_bottom_ned_m, min(-ob.z_top_ned_m, z_max_m)  # drawn up to the top of the plot
        # ENU: x = east, y = north, z = up. The four vertical faces, translucent, and the edges.
        corners = ob.corners_ne_m()
        xs = [e for _, e in corners] + [corners[0][1]]
        ys = [n for n, _ in corners] + [corners[0][0]]
        for z in (z0, z1):
            ax.plot(xs, ys, [z] * 5, color="0.4", linewidth=0.6)
        for x, y in zip(xs[:4], ys[:4], strict=True):
            ax.plot([x, x], [y, y], [z0, z1], color="0.4", linewidth=0.6)
        for i in range(4):
            xx = np.array([[xs[i], xs[i + 1]], [xs[i], xs[i + 1]]])
            yy = np.array([[ys[i], ys[i + 1]], [ys[i], ys[i + 1]]])
            zz = np.array([[z0, z0], [z1, z1]])
            ax.plot_surface(xx, yy, zz, color="0.6", alpha=0.2, linewidth=0)


def _equal_scale(ax: Any, points: list[tuple[list[float], list[float], list[float]]]) -> float:
    """One metre is the same length on every axis: limits from the data, box aspect from the ranges.

    Returns the top of the z axis [m]."""
    lims = []
    for axis in range(3):
        vals = [v for p in points for v in p[axis] if math.isfinite(v)]
        lo, hi = (min(vals), max(vals)) if vals else (0.0, 1.0)
        lims.append((lo - PLOT_PAD_M, hi + PLOT_PAD_M))
    ax.set_xlim(*lims[0])
    ax.set_ylim(*lims[1])
    ax.set_zlim(*lims[2])
    ax.set_box_aspect(tuple(hi - lo for lo, hi in lims))
    return lims[2][1]


def draw_trajectory_3d(
    ax: Any,
    world: Any,
    path_enu_m: tuple[Sequence[float], Sequence[float], Sequence[float]],
    label: str,
    reference_enu_m: tuple[Sequence[float], Sequence[float], Sequence[float]] | None = None,
) -> None:
    """The paper's 3D figure on a matplotlib 3D axis: the path (and reference) through the world's
    obstacles, in the arena's ENU axes [m], one metre the same length on every axis."""
    east, north, up = (list(v) for v in path_enu_m)
    ax.plot(east, north, up, label=label, color="C0")
    extents: list[tuple[list[float], list[float], list[float]]] = [(east, north, up)]
    if reference_enu_m is not None:
        ref_e, ref_n, ref_u = (list(v) for v in reference_enu_m)
        ax.plot(ref_e, ref_n, ref_u, "--", label="reference", color="C1", linewidth=0.8)
        extents.append((ref_e, ref_n, ref_u))
    if world is not None:
        for bx, by, bz in _obstacle_boxes(world):
            # Tall walls would flatten the plot: their height is clipped to the flight's.
            extents.append((list(bx), list(by), [max(min(bz), 0.0)]))
    z_max = _equal_scale(ax, extents)
    if world is not None:
        _draw_obstacles(ax, world, z_max)
    from matplotlib.ticker import MaxNLocator

    # Few ticks: with equal scale the east axis of a flight north is a narrow side of the box.
    for axis, n_ticks in ((ax.xaxis, 3), (ax.yaxis, 4), (ax.zaxis, 4)):
        axis.set_major_locator(MaxNLocator(n_ticks))
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")


def plot_flight(
    log_csv: Path, out_dir: Path, *, world: str | None = None, truth_csv: Path | None = None
) -> list[Path]:
    """Write the three PNGs for ``log_csv`` into ``out_dir``; returns their paths."""
    matplotlib = require("matplotlib", "plots", "plotting a flight log")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    data = read_flight_log(log_csv)
    t = data["time_s"]
    if not t:
        raise ValueError(f"{log_csv}: the flight log has no rows")
    t0 = t[0]
    ts = [x - t0 for x in t]
    w = _world(world)
    paths: list[Path] = []

    fig = plt.figure(figsize=(7, 7))
    ax = fig.add_subplot(projection="3d")
    east, north, up = data["pos_e_m"], data["pos_n_m"], [-d for d in data["pos_d_m"]]
    label = "mocap (app)"
    if truth_csv is not None and truth_csv.is_file():
        truth = read_flight_log(truth_csv)
        east, north, up = truth["east_m"], truth["north_m"], [-d for d in truth["down_m"]]
        label = "ground truth"
    reference = (data["ref_e_m"], data["ref_n_m"], [-d for d in data["ref_d_m"]])
    draw_trajectory_3d(ax, w, (east, north, up), label, reference)
    ax.set_title("3D trajectory" + (f" ({w.name})" if w is not None else ""))
    ax.legend(loc="upper left")
    paths.append(out_dir / "trajectory_3d.png")
    fig.savefig(paths[-1], dpi=120)
    plt.close(fig)

    paths.append(
        _degrees_over_time(
            plt,
            ts,
            [(data["yaw_rad"], "yaw"), (data["yaw_d_rad"], "desired yaw (admittance)")],
            "yaw [deg]",
            "Yaw and desired yaw, eq. (admittance)",
            out_dir / "yaw.png",
        )
    )
    paths.append(
        _degrees_over_time(
            plt,
            ts,
            [(data["beta1_rad"], "beta1 (arm 2)"), (data["beta2_rad"], "beta2 (arm 4)")],
            "arm angle [deg]",
            "Arm fold angles (90 deg = unfolded)",
            out_dir / "arms.png",
        )
    )
    return paths


def _degrees_over_time(
    plt: Any,
    ts: Sequence[float],
    series_rad: Sequence[tuple[Sequence[float], str]],
    ylabel: str,
    title: str,
    path: Path,
) -> Path:
    """One PNG of angles [rad, shown in degrees] against time [s]; returns its path."""
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for values, label in series_rad:
        ax.plot(ts, [math.degrees(v) for v in values], label=label)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend()
    ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
