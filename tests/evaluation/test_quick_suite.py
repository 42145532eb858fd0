"""CI's guard on the headline results: the quick suite, flown for real, must stay within its tolerances.

Four flights (gap, passageway, rigid gap, passageway without admittance; ~20 s each, one at a time on two
cores) and the paper's simulation. Tolerances: ``tolerances`` in config/evaluation.yaml.
"""

from __future__ import annotations

import pytest

from squeeze_onboard.evaluation.cli import run_suite
from squeeze_onboard.evaluation.params import load_evaluation_params

pytestmark = [pytest.mark.integration, pytest.mark.slow]

HEADLINES = (
    "gap_success_rate",
    "passageway_success_rate",
    "rigid_gap_success_rate",
    "gap_height_loss_m",
    "passageway_height_loss_m",
    "paper_sim_standard_over_adaptive",
)


def test_quick_suite_holds_its_headline_results(tmp_path) -> None:
    pytest.importorskip(
        "squeeze_onboard.runtime.demo", reason="the flight stack (demo launcher) is not built"
    )
    out = run_suite(load_evaluation_params(), "quick", tmp_path / "results", progress=False)
    assert out["job_errors"] == {}, out["job_errors"]
    assert out["records"] == out["jobs"]
    missing = [h for h in HEADLINES if out["headlines"].get(h) is None]
    assert not missing, f"headlines not produced: {missing}"
    assert out["regressions"] == [], out["regressions"]
