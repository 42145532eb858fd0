"""The CSV ground-truth recorder: header, one row per N steps, values that round-trip."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from squeeze_onboard.model import VehicleParams
from squeeze_onboard.sim import GroundTruthRecorder, PhysicsParams, Simulation, load_world
from squeeze_onboard.sim.recorder import COLUMNS


def test_recorder_writes_every_nth_step_readably(tmp_path: Path) -> None:
    vehicle, physics = VehicleParams(), PhysicsParams()
    sim = Simulation(vehicle, physics, load_world("gap"))
    path = tmp_path / "truth.csv"
    recorded = []
    with GroundTruthRecorder(path, every_n_steps=physics.record_every_n_steps) as rec:
        rec.offer(sim.state, sim.step_count)
        for _ in range(95):
            state = sim.step()
            if rec.offer(state, sim.step_count):
                recorded.append(state)
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0].keys()) == list(COLUMNS)
    assert len(rows) == 10  # steps 0, 10, ..., 90
    assert [float(r["time_s"]) for r in rows] == pytest.approx([0.01 * i for i in range(10)])
    last = rows[-1]
    assert recorded[-1].time_s == pytest.approx(0.09)
    assert float(last["down_m"]) == recorded[-1].position_ned_m[2]  # repr() round-trips floats exactly
    assert float(last["qw"]) == recorded[-1].quat_wxyz[0]
    assert int(last["contact_count"]) == 4  # the four feet on the floor
    assert float(last["contact_max_force_n"]) == pytest.approx(vehicle.total_mass_kg * 9.81 / 4, rel=1e-3)
    assert last["on_ground"] == "1" and last["crashed"] == "0"
    assert float(last["beta1_rad"]) == pytest.approx(vehicle.beta_unfolded_rad)


def test_recorder_rejects_a_zero_interval(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="every_n_steps"):
        GroundTruthRecorder(tmp_path / "x.csv", every_n_steps=0)
