#!/usr/bin/env python3
"""The contact strategy's figure (docs/APP.md, "The contact strategy"): the mission's reference at one
scripted entrance, from the shipped mission defaults and vehicle.

A point vehicle flies the leg north at 0.5 m/s, following the reference with a 0.2 s lag. At 0.8 m it meets
an entrance off-centre: the left arm folds 60 deg, the right one 20 deg, while it stands there; it moves
right at the speed the line walks (the centring), stands 2 s with both arms folded 45 deg (held), slides in at
0.6 m/s whatever the reference asks (it pops in), and its arms open at 1.8 m (the exit). The figure shows the
reference's lead along the leg, the reference's and the vehicle's speeds, and the line's shift beside the
leg, with the parts of the strategy that act.

    tools/contact_strategy_figure.py [--out docs/figures/contact_strategy.png] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from squeeze_onboard.model import VehicleParams  # noqa: E402
from squeeze_onboard.runtime.mission import MissionReference  # noqa: E402
from squeeze_onboard.runtime.params import MissionSegment, MissionSpec  # noqa: E402

DT_S = 1.0 / 120.0
LAG_S = 0.2  # the point vehicle's first-order lag behind the reference
ENTRANCE_M, EXIT_M = 0.8, 1.8
HOLD_S, POP_IN_M_S = 2.0, 0.6


def fly() -> dict[str, list[float]]:
    spec = MissionSpec(
        start_enu_m=(0.0, 0.0, 0.8),
        segments=(MissionSegment(to_enu_m=(0.0, 3.0, 0.8), speed_m_s=0.5),),
    )
    ref = MissionReference(spec, VehicleParams())
    pos = np.array([0.0, 0.0, -0.8])
    ref.begin_legs(0.0, pos)
    out: dict[str, list[float]] = {k: [] for k in ("t", "lead", "ref_speed", "speed", "shift", "east")}
    stage, held_since = "approach", 0.0
    last = pos.copy()
    for k in range(1, round(14.0 / DT_S)):
        t = k * DT_S
        north = pos[0]
        if stage == "approach" and north >= ENTRANCE_M:
            stage = "off-centre"
        if stage == "off-centre" and pos[1] >= 0.03:
            stage, held_since = "held", t
        if stage == "held" and t - held_since >= HOLD_S:
            stage = "pop-in"
        if stage == "pop-in" and north >= EXIT_M:
            stage = "out"
        folds = {"off-centre": (math.radians(60), math.radians(20)), "held": (math.radians(45),) * 2,
                 "pop-in": (math.radians(45),) * 2}.get(stage, (0.0, 0.0))
        r = ref.update(t, pos, folds)
        target = np.asarray(r.position_ned_m)
        step = (target - pos) * min(1.0, DT_S / LAG_S)
        if stage in ("off-centre", "held"):
            step[0] = 0.0  # the wall end holds it along the leg
        if stage == "held":
            step[1] = 0.0
        if stage == "pop-in":
            step[0] = POP_IN_M_S * DT_S
        pos = pos + step
        out["t"].append(t)
        out["lead"].append(target[0] - pos[0])
        out["ref_speed"].append(r.velocity_ned_m_s[0])
        out["speed"].append((pos[0] - last[0]) / DT_S)
        out["shift"].append(target[1])
        out["east"].append(pos[1])
        last = pos.copy()
        if r.phase != "leg":
            break
    return out


def plot(run: dict[str, list[float]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(run["t"])
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t, run["lead"], label="reference lead along the leg")
    axes[0].set_ylabel("lead [m]")
    axes[1].plot(t, run["ref_speed"], label="reference speed (fed forward)")
    axes[1].plot(t, run["speed"], "--", label="vehicle speed")
    axes[1].set_ylabel("speed [m/s]")
    axes[2].plot(t, run["shift"], label="the line (reference east)")
    axes[2].plot(t, run["east"], "--", label="vehicle east")
    axes[2].set_ylabel("east [m]")
    axes[2].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize=8)
    axes[0].set_title("The contact strategy at one entrance (tools/contact_strategy_figure.py)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "contact_strategy.png")
    parser.add_argument("--json", action="store_true", help="print the run's extremes as JSON")
    args = parser.parse_args(argv)
    run = fly()
    plot(run, args.out)
    summary = {
        "max_lead_m": max(run["lead"]),
        "max_shift_m": max(run["shift"]),
        "max_reference_speed_m_s": max(run["ref_speed"]),
        "duration_s": run["t"][-1],
        "figure": str(args.out),
    }
    print(json.dumps(summary, indent=2) if args.json else
          f"lead up to {summary['max_lead_m']:.2f} m, line shifted up to {summary['max_shift_m']:.3f} m, "
          f"reference up to {summary['max_reference_speed_m_s']:.2f} m/s; {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
