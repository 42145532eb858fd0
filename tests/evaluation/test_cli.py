"""The evaluate command line end to end on cheap jobs (the paper's simulation), locally and through Dask."""

from __future__ import annotations

import json

import pytest

from squeeze_onboard.evaluation import cli_main

# A 6 s excerpt of the paper's 20 s simulation: the standard controller diverges at about 2.7 s, the
# adaptive one has settled by 5 s.
SHORT_SIM = ["--only", "controller_sim", "--set", "paper_sim.duration_s=6", "--set", "paper_sim.settle_s=5"]
DASK_STARTUP_TIMEOUT_S = 30.0


def test_list_prints_one_line_per_trial(capsys) -> None:
    assert cli_main(["--list", *SHORT_SIM]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 2
    assert all(len(line.split()[0]) == 20 for line in lines)
    assert {line.split()[1] for line in lines} == {"controller_sim/adaptive", "controller_sim/standard"}


def test_bad_config_override_exits_2_naming_the_key(capsys, tmp_path) -> None:
    assert cli_main(["--results", str(tmp_path), "--set", "draws.heldout.seed=-1", "--list"]) == 2
    assert "draws.heldout.seed" in capsys.readouterr().err


def test_run_check_resume_and_write_docs(capsys, tmp_path) -> None:
    args = [
        *SHORT_SIM,
        "--results",
        str(tmp_path / "r"),
        "--backend",
        "serial",
        "--json",
        "--check",
        "--write-docs",
        "--docs-dir",
        str(tmp_path / "docs"),
    ]
    assert cli_main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["run"]["ran"] == 2 and out["regressions"] == []
    assert out["headlines"]["paper_sim_adaptive_beats_standard"] == 1.0
    diverged_at = out["headlines"]["paper_sim_standard_diverged_at_s"]
    results_md = (tmp_path / "docs" / "RESULTS.md").read_text(encoding="utf-8")
    assert f"The standard controller diverges at t = {diverged_at:.2f} s" in results_md
    assert "Standard / adaptive" not in results_md
    assert cli_main(args) == 0
    assert json.loads(capsys.readouterr().out)["run"]["skipped"] == 2


def test_a_regression_fails_check(capsys, tmp_path) -> None:
    # Demand an impossible advantage: the headline is then a regression and --check exits 1.
    args = [
        *SHORT_SIM,
        "--results",
        str(tmp_path),
        "--backend",
        "serial",
        "--json",
        "--check",
        "--set",
        "tolerances.paper_sim_adaptive_error_max_m=0.0",
    ]
    assert cli_main(args) == 1
    regression = json.loads(capsys.readouterr().out)["regressions"][0]
    assert "paper_sim_adaptive_position_error_max_after_settle_m" in regression


def test_dask_scheduler_over_loopback_tcp(capsys, tmp_path) -> None:
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=":0",
        timeout=DASK_STARTUP_TIMEOUT_S,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        rc = cli_main(
            [*SHORT_SIM, "--results", str(tmp_path), "--scheduler", cluster.scheduler_address, "--json"]
        )
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["run"]["ran"] == 2 and out["run"]["errors"] == 0
    assert out["headlines"]["paper_sim_adaptive_beats_standard"] == 1.0


def test_unreachable_scheduler_is_a_clear_error(capsys, tmp_path) -> None:
    # Port 9 (discard) on loopback: nothing listens, so the connection is refused at once.
    rc = cli_main(
        [*SHORT_SIM, "--results", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"]
    )
    assert rc == 2
    assert "cannot connect to the Dask scheduler" in capsys.readouterr().err
