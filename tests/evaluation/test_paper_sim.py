"""The paper's simulation (tools/paper_sim.py, the real one) as the suite reports it: error over time,
divergence detected and timed, the report naming the time and printing no ratio of a divergent run."""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from squeeze_onboard.control import ControlParams
from squeeze_onboard.evaluation.params import EvaluationParams, load_evaluation_params
from squeeze_onboard.evaluation.report import render_markdown, write_figures
from squeeze_onboard.evaluation.runners import JobExecutor, load_tool_module
from squeeze_onboard.evaluation.suite import build_suite, check_headlines, headlines, summarise
from squeeze_onboard.model import VehicleParams

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
# Long enough for the standard controller to pass the 16 m bound (about 2.7 s) and the adaptive one to
# settle (0.18 m from 5 s on), short enough to be cheap.
SHORT_S = 6.0
SETTLE_S = 5.0
# At 1 s neither run has diverged and the standard controller is the nearer to x_d (6.6 m vs 6.8 m).
EARLY_S = 1.0


@pytest.fixture(scope="module")
def tool():
    return load_tool_module(load_evaluation_params().paper_sim.module_path)


def _params(duration_s: float = SHORT_S) -> EvaluationParams:
    p = load_evaluation_params()
    sim = dataclasses.replace(p.paper_sim, duration_s=duration_s, settle_s=SETTLE_S)
    return dataclasses.replace(p, paper_sim=sim)


def _run(params: EvaluationParams):
    trials = build_suite(params, "quick", ["controller_sim"])
    execute = JobExecutor(params)
    records = {t.job.key: execute(t.job, "") for t in trials}
    return trials, records, summarise(trials, records)


def test_divergence_reason_names_each_criterion(tool) -> None:
    d = tool.Divergence(position_error_m=16.0, tilt_deg=90.0)
    upright = np.eye(3)
    upside_down = np.diag([1.0, -1.0, -1.0])
    assert d.reason(np.array([5.0, 5.0, -4.0]), upright) is None
    assert "position error" in d.reason(np.array([16.5, 0.0, 0.0]), upright)
    assert "tilt" in d.reason(np.zeros(3), upside_down)
    assert d.reason(np.array([math.nan, 0.0, 0.0]), upright) == "non-finite state"


def test_standard_run_diverges_and_stops_adaptive_does_not(tool) -> None:
    vehicle, control = VehicleParams(), ControlParams()
    bound_m = 16.0
    standard = tool.simulate("standard", SHORT_S, vehicle, control, divergence=tool.Divergence(bound_m, 90.0))
    adaptive = tool.simulate("adaptive", SHORT_S, vehicle, control, divergence=tool.Divergence(bound_m, 90.0))
    assert standard["diverged_at_s"] is not None and 2.0 < standard["diverged_at_s"] < SHORT_S
    assert standard["t"][-1] == standard["diverged_at_s"]  # integration stopped at the divergence
    err = tool.position_error_m(standard)
    assert err[-1] > bound_m and np.all(err[:-1] <= bound_m)
    assert adaptive["diverged_at_s"] is None and adaptive["t"][-1] > SHORT_S - 0.01
    m_std, m_ad = tool.metrics(standard, SETTLE_S), tool.metrics(adaptive, SETTLE_S)
    assert (m_std["diverged"], m_ad["diverged"]) == (1.0, 0.0)
    assert m_std["diverged_at_s"] == standard["diverged_at_s"] and "diverged_at_s" not in m_ad
    assert tool.error_at_name(2.0) in m_std and tool.error_at_name(5.0) not in m_std  # not past divergence
    timeline = tool.error_timeline(standard, 50)
    assert len(timeline["time_s"]) <= 51
    assert timeline["time_s"][-1] == pytest.approx(standard["diverged_at_s"], abs=1e-4)
    assert timeline["position_error_m"][-1] > bound_m


def test_tilt_criterion_alone_stops_a_run(tool) -> None:
    # Without the position bound, a 45 deg tilt limit catches the standard controller (about 50 deg off R_d).
    s = tool.simulate(
        "standard", SHORT_S, VehicleParams(), ControlParams(), divergence=tool.Divergence(1e6, 45.0)
    )
    assert s["diverged_at_s"] is not None and "tilt" in s["divergence_reason"]


def test_report_names_the_divergence_time_and_prints_no_ratio(tmp_path) -> None:
    params = _params()
    trials, records, summaries = _run(params)
    h = headlines(params, summaries)
    assert h["paper_sim_adaptive_beats_standard"] == 1.0 and "paper_sim_adaptive_diverged_at_s" not in h
    assert check_headlines(params, h) == []
    text = render_markdown(params, trials, records, summaries, mode="quick", figures=[], generated="today")
    section = text.split("## Adaptive vs standard controller")[1].split("\n## ")[0]
    t_div = h["paper_sim_standard_diverged_at_s"]
    assert f"The standard controller diverges at t = {t_div:.2f} s: position error" in section
    assert "past 16 m" in section
    after = h["paper_sim_adaptive_position_error_max_after_settle_m"]
    assert f"The adaptive controller does not diverge and tracks within {after:.3g} m" in section
    assert "| t = 2 s |" in section and "diverged |" in section  # the standard's column past its divergence
    assert "Standard / adaptive" not in section and not re.search(r"\d\s*x\*\*|\d+(\.\d+)?x\b", section)
    written = write_figures(params, trials, records, summaries, tmp_path)
    png = [p for p in written if p.endswith("paper_sim.png")]
    assert png and Path(png[0]).read_bytes()[:8] == PNG_MAGIC


def test_a_standard_run_that_has_not_diverged_yet_is_not_beaten() -> None:
    # The paper: for a short distance the standard controller does not deviate much. With no divergence
    # within EARLY_S, it is the nearer of the two at the end, and the check says the adaptive one lost.
    params = _params(duration_s=EARLY_S)
    _, _, summaries = _run(params)
    h = headlines(params, summaries)
    assert "paper_sim_standard_diverged_at_s" not in h
    assert h["paper_sim_standard_position_error_end_m"] < h["paper_sim_adaptive_position_error_end_m"]
    assert h["paper_sim_adaptive_beats_standard"] == 0.0
    assert any("paper_sim_adaptive_beats_standard" in p for p in check_headlines(params, h))
