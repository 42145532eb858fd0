"""The reference runs (tests/sim/reference_runs.py) reproduce, bit for bit, the ground truth of the
hand-unrolled step that the named kernels replaced (digests written from commit 92cf573)."""

from __future__ import annotations

import json

import pytest
import reference_runs

REFERENCE = json.loads(reference_runs.REFERENCE_FILE.read_text())


def test_every_run_has_a_reference_and_exercises_its_regime() -> None:
    assert set(REFERENCE) == set(reference_runs.RUNS)
    touching = ("passageway", "gap", "rigid_gap", "posts", "landing", "crash")
    assert all(REFERENCE[name]["contact_calls"] > 0 for name in touching)
    assert REFERENCE["crash"]["crashed"] and not REFERENCE["landing"]["crashed"]
    assert REFERENCE["landing"]["ground_calls"] > 0


@pytest.mark.parametrize("name", sorted(reference_runs.RUNS))
def test_reference_run_is_bit_identical(name: str) -> None:
    got = reference_runs.run(name, reference_runs.load_package(None))
    assert got == REFERENCE[name], f"{name}: the ground truth changed (see reference_runs.py to rewrite it)"
