#!/usr/bin/env python3
"""Physics speed of the simulator: steps per second and real-time factor at the configured rate.

Scenarios: ``passageway`` (the vehicle hovering inside the 0.29 m passageway, both folded guards
pressed on the walls: contacts active every step), ``passageway_tick`` (the same, stepped 4 at a time
with the state read after each call, as the 250 Hz mock autopilot does) and ``open`` (free hover: no
contact). Target (issue 23): >= 50x real time at 1 kHz with contacts active, on one core.

``--startup`` also times a flight's start in a fresh interpreter (import, build the simulator, first
step: where numba compiles the kernels or loads them from its disk cache), once with an empty cache
folder (cold) and once more with the folder the first run filled (warm).

    tools/bench_sim.py [--steps N] [--repeat K] [--startup] [--json]

``--startup-root DIR`` times another checkout's start instead (the speed is always this checkout's).
``NUMBA_DISABLE_JIT=1`` measures the plain-Python kernels (the install without the ``sim`` extra).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from squeeze_onboard.model import VehicleParams, allocation_matrix
from squeeze_onboard.sim import PhysicsParams, Simulation, load_world

REAL_TIME_TARGET = 50.0  # issue 23: with contacts active (the old unrolled step managed 25x)
# Inside the passage the guards' reach l sin(beta) + r_guard equals the half width at this fold;
# starting a little wider presses them on the walls.
PRESS_M = 0.003
CHUNK_STEPS = 100  # steps per step() call: the physics alone
TICK_STEPS = 4  # 1 kHz physics under the 250 Hz mock autopilot, which reads the state every tick


def _scenario(name: str, vehicle: VehicleParams, physics: PhysicsParams) -> Simulation:
    world = load_world(name)
    sim = Simulation(vehicle, physics, world)
    if name == "passageway":
        wall = world.walls[0]
        half_width = abs(wall.center_ne_m[1]) - wall.half_size_ne_m[1]
        beta = math.asin((half_width + PRESS_M - vehicle.guard_radius_m) / vehicle.arm_length_m)
        north = wall.center_ne_m[0]
    else:
        beta = vehicle.beta_unfolded_rad
        north = world.start_ned_m[0]
    hover = np.linalg.solve(allocation_matrix(vehicle, beta, beta),
                            [vehicle.total_mass_kg * physics.gravity_m_s2, 0.0, 0.0, 0.0])
    sim.reset((north, 0.0, world.start_ned_m[2]), 0.0, beta_rad=(beta, beta), motor_thrust_n=hover)
    sim.command_motors(hover)
    return sim


def bench(name: str, steps: int, repeat: int, chunk: int) -> dict[str, float | str]:
    vehicle, physics = VehicleParams(), PhysicsParams()
    best = math.inf
    contact_steps = 0
    for _ in range(repeat):
        sim = _scenario(name, vehicle, physics)
        sim.step(10)
        contact_steps = 0
        t0 = time.perf_counter()
        for _ in range(steps // chunk):
            if sim.step(chunk).contacts:
                contact_steps += chunk
        best = min(best, time.perf_counter() - t0)
    done = (steps // chunk) * chunk
    sps = done / best
    return {
        "scenario": name if chunk == CHUNK_STEPS else f"{name}_tick",
        "steps_per_call": chunk,
        "step_rate_hz": physics.step_rate_hz,
        "steps": done,
        "us_per_step": 1e6 / sps,
        "steps_per_s": sps,
        "real_time_factor": sps / physics.step_rate_hz,
        "contact_fraction": contact_steps / done,
        "target_real_time_factor": REAL_TIME_TARGET,
    }


# A flight's start as squeeze-sim makes it: import, build and reset the simulator, one step. Prints
# the seconds to the end of each stage (from before the import) as JSON.
_STARTUP_CHILD = """
import json, sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[1])
from squeeze_onboard.model import VehicleParams
from squeeze_onboard.sim import PhysicsParams, Simulation, load_world
t_import = time.perf_counter() - t0
sim = Simulation(VehicleParams(), PhysicsParams(), load_world("passageway"))
t_build = time.perf_counter() - t0
sim.step(1)
print(json.dumps({"import_s": t_import, "build_s": t_build, "first_step_s": time.perf_counter() - t0}))
"""


def startup(root: Path) -> dict[str, dict[str, float]]:
    """Seconds to a flight's first physics step in a fresh interpreter, cold and warm compile cache, of
    the simulator in the checkout ``root``."""
    out: dict[str, dict[str, float]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-sim-cache-") as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for label in ("cold_cache", "warm_cache"):
            t0 = time.perf_counter()
            done = subprocess.run([sys.executable, "-c", _STARTUP_CHILD, str(root)], env=env, check=True,
                                  capture_output=True, text=True)
            out[label] = {**json.loads(done.stdout), "process_s": time.perf_counter() - t0}
    return out


def compiled() -> str:
    """What runs the kernels: numba and its version, or plain Python."""
    try:
        import numba
    except ImportError:
        return "plain Python (numba not installed)"
    return "plain Python (NUMBA_DISABLE_JIT)" if os.environ.get("NUMBA_DISABLE_JIT") == "1" else (
        f"numba {numba.__version__}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000, help="physics steps per run (default 5000)")
    parser.add_argument("--repeat", type=int, default=3, help="runs per scenario, best kept (default 3)")
    parser.add_argument("--startup", action="store_true",
                        help="also time a flight's start with a cold and a warm compile cache")
    parser.add_argument("--startup-root", type=Path, default=Path(__file__).resolve().parents[1],
                        help="time the start of the simulator in this checkout instead (e.g. a git "
                             "archive of an older commit)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    start = startup(args.startup_root) if args.startup else None
    results = [
        bench("passageway", args.steps, args.repeat, CHUNK_STEPS),
        bench("passageway", args.steps, args.repeat, TICK_STEPS),
        bench("open", args.steps, args.repeat, CHUNK_STEPS),
    ]
    if args.json:
        print(json.dumps({"kernels": compiled(), "results": results, "startup": start}, indent=2))
    else:
        print(f"kernels: {compiled()}")
        for r in results:
            print(f"{r['scenario']:>15}: {r['us_per_step']:6.1f} us/step  {r['steps_per_s']:9.0f} steps/s  "
                  f"{r['real_time_factor']:5.1f}x real time at {r['step_rate_hz']:.0f} Hz  "
                  f"(contacts in {100 * float(r['contact_fraction']):.0f} % of steps; target "
                  f"{REAL_TIME_TARGET:.0f}x)")
        for label, t in (start or {}).items():
            print(f"start-up, {label}: import {t['import_s']:.2f} s, simulator built {t['build_s']:.2f} s, "
                  f"first step {t['first_step_s']:.2f} s (process {t['process_s']:.2f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
