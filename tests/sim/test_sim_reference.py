"""The reference runs (tests/sim/reference_runs.py) reproduce, bit for bit, the ground truth of the
hand-unrolled step that the named kernels replaced (digests written from commit 92cf573, and again when
friction was bounded to one step's stop: reference_runs.py's doc)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import reference_runs

REFERENCE = json.loads(reference_runs.REFERENCE_FILE.read_text())
CHILD_TIMEOUT_S = 120.0  # one plain-Python reference run takes ~2 s; generous for a loaded machine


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


def test_without_numba_the_same_physics_runs_as_plain_python() -> None:
    """The lean install (no ``sim`` extra): numba cannot be imported, the kernels run uncompiled, say so
    once, and give the same ground truth bit for bit."""
    child = (
        "import sys, json, logging\n"
        "sys.modules['numba'] = None  # import numba raises ImportError, as where it is not installed\n"
        "logging.basicConfig(level=logging.WARNING)\n"
        f"sys.path.insert(0, {str(Path(reference_runs.__file__).parent)!r})\n"
        "import reference_runs\n"
        "from squeeze_onboard.sim.dynamics import step\n"
        "assert not hasattr(step.advance, 'py_func'), 'compiled'\n"
        "print(json.dumps(reference_runs.run('landing', reference_runs.load_package(None))))\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    done = subprocess.run([sys.executable, "-c", child], capture_output=True, text=True, env=env,
                          timeout=CHILD_TIMEOUT_S)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == REFERENCE["landing"]
    assert done.stderr.count("numba is not installed") == 1
