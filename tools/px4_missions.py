#!/usr/bin/env python3
"""Fly the paper's gap and passageway missions on real PX4 SITL and on the mock, and tabulate both.

    PX4_SITL_DIR=... tools/px4_missions.py [--seeds 0 1 2] [--worlds gap passageway] [--workers 1]
                                           [--results DIR] [--json] [--write-docs]

Each job is a flight of the evaluation suite (squeeze_onboard/evaluation) with the option
``autopilot``: the same world, app set-up and seed once per autopilot. Records are kept in
``--results`` (default ``evaluation-results/px4``), so a rerun flies only what is missing.
``--write-docs`` puts the table into docs/RESULTS.md (its marked block; the suite's report keeps it).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

from squeeze_onboard.evaluation.autopilots import (
    AUTOPILOTS,
    SETUPS,
    as_json,
    cells,
    mission_jobs,
    render_section,
    replace_section,
)
from squeeze_onboard.evaluation.executor import run_jobs
from squeeze_onboard.evaluation.params import load_evaluation_params, repo_root
from squeeze_onboard.evaluation.runners import JobExecutor
from squeeze_onboard.evaluation.store import ResultStore
from squeeze_onboard.px4sitl.launcher import Px4NotFoundError, find_px4_sitl


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--worlds", nargs="+", default=["gap", "passageway"])
    p.add_argument(
        "--workers", type=int, default=1, help="flights at once (each runs PX4, the sim and the app)"
    )
    p.add_argument("--setups", nargs="+", choices=SETUPS, default=list(SETUPS), help="app set-ups to fly")
    p.add_argument(
        "--autopilots", nargs="+", choices=AUTOPILOTS, default=list(AUTOPILOTS), help="autopilots to fly on"
    )
    p.add_argument("--results", type=Path, default=Path("evaluation-results/px4"))
    p.add_argument("--config", type=Path, default=None, help="evaluation settings (config/evaluation.yaml)")
    p.add_argument("--json", action="store_true", help="print the table as JSON")
    p.add_argument("--write-docs", action="store_true", help="write the table into docs/RESULTS.md")
    args = p.parse_args(argv)
    try:
        find_px4_sitl()
    except Px4NotFoundError as exc:
        print(f"px4_missions: {exc}", file=sys.stderr)
        return 2
    params = load_evaluation_params(args.config)
    jobs = mission_jobs(params, args.worlds, args.seeds, args.setups, args.autopilots)
    store = ResultStore(args.results)
    summary = run_jobs(jobs, store, JobExecutor(params), workers=args.workers, progress=not args.json)
    records = [r for r in (store.get(j) for j in jobs) if r is not None]
    table = cells(records)
    command = "tools/px4_missions.py " + " ".join(shlex.quote(a) for a in (argv or sys.argv[1:]))
    section = render_section(table, command.strip(), args.seeds)
    if args.json:
        print(json.dumps({"cells": as_json(table), "ran": summary.ran, "errors": summary.errors}, indent=2))
    else:
        print(section)
    if args.write_docs:
        results_md = repo_root() / "docs" / "RESULTS.md"
        results_md.write_text(
            replace_section(results_md.read_text(encoding="utf-8"), section), encoding="utf-8"
        )
    return 0 if summary.errors == 0 else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    raise SystemExit(main())
