"""Reference runs of the simulator: scripted runs whose every state is hashed, pinned against the ground
truth of the hand-unrolled step that the named kernels (sim/dynamics) replaced.

The runs cover every branch of the step: box walls with folded arms pressed on them (passageway), beams
(gap, flexible and rigid), cylinder posts with the rotors' near-wall thrust loss and an external wrench,
the test stand (clamped), a free tumble with no gravity, stops or damping, a landing on the feet and a
crash into the floor. Each run is open loop (commands from the step count only), so it depends on the
physics alone.

    python tests/sim/reference_runs.py [--root CHECKOUT] [--write]

prints each run's digest; ``--root`` imports ``squeeze_onboard`` from another checkout (the digests in
``reference_runs.json`` were first written by ``--root`` a ``git archive`` of commit 92cf573, the last with
the 600-line ``Simulation._advance``, and ``--write``; the named kernels reproduced them bit for bit. They
were written again, with ``--write``, when friction was bounded to one step's stop (issue 25,
sim/dynamics/contact_force.py): an intended change of the physics). tests/sim/test_sim_reference.py
checks the current code against them.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import struct
import sys
from collections.abc import Callable
from pathlib import Path
from types import ModuleType
from typing import Any

REFERENCE_FILE = Path(__file__).with_name("reference_runs.json")
STEPS_PER_CALL = 10  # states hashed every 10 physics steps (10 ms at 1 kHz)


def _hover(sim: Any, share: float = 1.0) -> list[float]:
    """Equal thrusts that carry ``share`` of the weight (plain arithmetic: no BLAS in the digest)."""
    v = sim.vehicle
    return [share * v.total_mass_kg * sim.physics.gravity_m_s2 / 4.0] * 4


def _passage_fold(sim: Any, press_m: float) -> float:
    """The fold at which the guards reach ``press_m`` past the passage's walls."""
    v, wall = sim.vehicle, sim.world.walls[0]
    half_width = abs(wall.center_ne_m[1]) - wall.half_size_ne_m[1]
    return math.asin((half_width + press_m - v.guard_radius_m) / v.arm_length_m)


def passageway(pkg: ModuleType, record: Callable[[Any, int, Callable[[int], list[float]]], None]) -> None:
    """Folded, pressed on both walls, pushed north through the passage with a rocking differential."""
    sim = pkg.Simulation(pkg.VehicleParams(), pkg.PhysicsParams(), pkg.load_world("passageway"))
    beta = _passage_fold(sim, 0.004)
    north = sim.world.walls[0].center_ne_m[0] - 0.3
    hover = _hover(sim)
    sim.reset((north, 0.01, -0.8), 0.02, beta_rad=(beta, beta + 0.01), motor_thrust_n=hover)
    sim.set_external_wrench(force_ned_n=(0.6, 0.0, 0.0))

    def cmd(k: int) -> list[float]:
        d = 0.03 * ((k // 7) % 3 - 1)
        return [hover[0] + d, hover[1] - d, hover[2] + d, hover[3] - d]

    record(sim, 150, cmd)


def gap(pkg: ModuleType, record: Callable[..., None], rigid: bool = False) -> None:
    """Pushed into the beams from the start, slightly yawed and off centre."""
    world = pkg.load_world("gap")
    sim = pkg.Simulation(pkg.VehicleParams(), pkg.PhysicsParams(), world, rigid=rigid)
    hover = _hover(sim)
    start = world.start_ned_m
    sim.reset((start[0] + 0.25, start[1] + 0.03, start[2]), 0.05, motor_thrust_n=hover)
    sim.set_external_wrench(force_ned_n=(3.0, 0.2, 0.0))
    record(sim, 120, lambda k: [f * (1.0 + 0.01 * (k % 3)) for f in hover])


def rigid_gap(pkg: ModuleType, record: Callable[..., None]) -> None:
    gap(pkg, record, rigid=True)


def posts(pkg: ModuleType, record: Callable[..., None]) -> None:
    """Between two cylinder posts, the rotors close to them (thrust loss), under a force and a torque."""
    world = pkg.world_from_mapping({
        "schema_version": 1, "name": "posts", "start_enu_m": [0.0, 0.0, 0.8], "goal_enu_m": [0.0, 2.0, 0.8],
        "obstacles": [
            {"name": "left", "shape": "cylinder", "radius_m": 0.03, "center_enu_m": [-0.2, 0.45],
             "height_m": 2.0},
            {"name": "right", "shape": "cylinder", "radius_m": 0.03, "center_enu_m": [0.21, 0.45],
             "height_m": 2.0},
        ],
    })
    physics = dataclasses.replace(pkg.PhysicsParams(), wall_thrust_loss=0.3)
    sim = pkg.Simulation(pkg.VehicleParams(), physics, world)
    hover = _hover(sim, 1.02)
    sim.reset(world.start_ned_m, 0.0, beta_rad=(1.2, 1.3), motor_thrust_n=hover)
    sim.set_external_wrench(force_ned_n=(1.5, -0.1, 0.0), torque_frd_nm=(0.002, -0.001, 0.004))
    record(sim, 120, lambda k: hover if k % 2 else [hover[0] * 1.02, hover[1], hover[2] * 0.98, hover[3]])


def test_stand(pkg: ModuleType, record: Callable[..., None]) -> None:
    """Centre body held, the rotors' drag torque on the arms: released folded, the springs throw the arms
    onto the unfolded stops, the rotors swing them."""
    physics = dataclasses.replace(pkg.PhysicsParams(), rotor_torque_on_arm=True)
    sim = pkg.Simulation(pkg.VehicleParams(), physics, pkg.load_world("open"), clamped=True)
    sim.reset((0.0, 0.0, -1.0), 0.3, beta_rad=(0.9, 1.2))
    fold, open_ = [0.5, 3.0, 0.5, 0.1], [2.0, 0.2, 2.0, 2.5]
    record(sim, 100, lambda k: fold if (k // 30) % 2 == 0 else open_)


def free_tumble(pkg: ModuleType, record: Callable[..., None]) -> None:
    """No gravity, drag, hinge friction or stops: a spinning body with swinging arms."""
    physics = dataclasses.replace(pkg.PhysicsParams(), gravity_m_s2=0.0, hinge_damping_nm_s_rad=0.0,
                                  hinge_stops=False, drag_coeff_n_s2_m2=0.0, angular_drag_nm_s_rad=0.0)
    sim = pkg.Simulation(pkg.VehicleParams(), physics, pkg.load_world("open"))
    sim.reset((0.0, 0.0, -2.0), 0.1, velocity_ned_m_s=(0.1, -0.2, 0.05), omega_frd_rad_s=(1.5, -2.0, 3.0),
              beta_rad=(1.0, 1.4), beta_rate_rad_s=(2.0, -1.0))
    record(sim, 100, lambda k: [0.0, 0.0, 0.0, 0.0])


def landing(pkg: ModuleType, record: Callable[..., None]) -> None:
    """Let down on the feet, tilted and drifting, then the motors stop."""
    sim = pkg.Simulation(pkg.VehicleParams(), pkg.PhysicsParams(), pkg.load_world("open"))
    hover = _hover(sim)
    sim.reset((0.0, 0.0, -0.25), 0.0, velocity_ned_m_s=(0.2, 0.1, 0.3), quat_wxyz=(0.999, 0.03, -0.02, 0.01),
              motor_thrust_n=hover)
    record(sim, 120, lambda k: _hover(sim, 0.9) if k < 60 else [0.0, 0.0, 0.0, 0.0])


def crash(pkg: ModuleType, record: Callable[..., None]) -> None:
    """Into the floor at 4 m/s, rolled over."""
    sim = pkg.Simulation(pkg.VehicleParams(), pkg.PhysicsParams(), pkg.load_world("open"))
    sim.reset((0.0, 0.0, -0.6), 0.0, velocity_ned_m_s=(1.0, 0.0, 4.0), quat_wxyz=(0.9, 0.4, 0.1, 0.0))
    record(sim, 60, lambda k: [0.0, 0.0, 0.0, 0.0])


RUNS: dict[str, Callable[..., None]] = {
    "passageway": passageway, "gap": gap, "rigid_gap": rigid_gap, "posts": posts, "test_stand": test_stand,
    "free_tumble": free_tumble, "landing": landing, "crash": crash,
}


def state_bytes(s: Any) -> bytes:
    """Every field of a SimState, exactly (floats as their IEEE bytes, contacts by repr)."""
    parts = [struct.pack("<d??", s.time_s, s.on_ground, s.crashed)]
    for name in ("position_ned_m", "velocity_ned_m_s", "quat_wxyz", "omega_frd_rad_s", "beta_rad",
                 "beta_rate_rad_s", "motor_thrust_n", "specific_force_frd_m_s2", "arm_gyro_rad_s",
                 "arm_specific_force_m_s2"):
        parts.append(getattr(s, name).astype("<f8").tobytes())
    parts.append(repr([(c.part, c.obstacle, c.point_ned_m, c.force_ned_n, c.penetration_m)
                       for c in s.contacts]).encode())
    return b"".join(parts)


def run(name: str, pkg: ModuleType) -> dict[str, object]:
    """One reference run: its digest and what it exercised."""
    h = hashlib.sha256()
    seen = {"calls": 0, "contact_calls": 0, "ground_calls": 0, "crashed": False}

    def record(sim: Any, calls: int, cmd: Callable[[int], list[float]]) -> None:
        for k in range(calls):
            sim.command_motors(cmd(k))
            s = sim.step(STEPS_PER_CALL)
            h.update(state_bytes(s))
            seen["calls"] += 1
            seen["contact_calls"] += bool(s.contacts)
            seen["ground_calls"] += s.on_ground
        seen["crashed"] = s.crashed

    RUNS[name](pkg, record)
    return {"sha256": h.hexdigest(), **seen}


def load_package(root: Path | None) -> ModuleType:
    """A namespace with the simulator's public names, from ``root``'s checkout or the installed one."""
    if root is not None:
        sys.path.insert(0, str(root.resolve()))
    import squeeze_onboard.model as model
    import squeeze_onboard.sim as sim
    import squeeze_onboard.sim.world as world

    if root is not None and not Path(sim.__file__).resolve().is_relative_to(root.resolve()):
        raise SystemExit(f"--root {root}: squeeze_onboard was imported from {sim.__file__}")
    pkg = ModuleType("reference_package")
    pkg.VehicleParams = model.VehicleParams  # type: ignore[attr-defined]
    for name in ("Simulation", "PhysicsParams", "load_world", "world_from_mapping"):
        setattr(pkg, name, getattr(sim, name, None) or getattr(world, name))
    return pkg


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, help="import squeeze_onboard from this checkout")
    parser.add_argument("--write", action="store_true", help=f"write the digests to {REFERENCE_FILE.name}")
    args = parser.parse_args(argv)
    pkg = load_package(args.root)
    results = {name: run(name, pkg) for name in RUNS}
    print(json.dumps(results, indent=2))
    if args.write:
        REFERENCE_FILE.write_text(json.dumps(results, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
