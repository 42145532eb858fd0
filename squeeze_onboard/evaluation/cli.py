"""Command line of the evaluation suite; ``tools/evaluate.py`` and ``squeeze-onboard evaluate``
call ``cli_main``.

Exit codes: 0 done (and, with ``--check``, no headline regressed); 1 a headline regressed (``--check``)
or jobs failed; 2 bad arguments or configuration.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import math
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.autopilots import keep_section
from squeeze_onboard.evaluation.envelopes import DRAW_SET_NAMES
from squeeze_onboard.evaluation.executor import (
    BACKENDS,
    DASK_CONNECT_TIMEOUT_S,
    Backend,
    default_workers,
    run_jobs,
)
from squeeze_onboard.evaluation.params import EvaluationParams, load_evaluation_params, repo_root
from squeeze_onboard.evaluation.report import render_markdown, write_figures
from squeeze_onboard.evaluation.runners import JobExecutor
from squeeze_onboard.evaluation.store import ResultStore
from squeeze_onboard.evaluation.suite import (
    EXPERIMENTS,
    SuiteMode,
    Trial,
    build_suite,
    check_headlines,
    headlines,
    summarise,
)
from squeeze_onboard.settings.loader import add_override_argument

# A wall-clock flight job (real PX4 SITL) runs two busy processes (simulator + app): one flight per two
# cores keeps both real-time. A lockstep flight (the mock autopilot) runs them in turn: one core each
# (the pool gives each worker its own, executor.worker_cpus).
PROCESSES_PER_FLIGHT = 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="evaluate", description="Run the SQUEEZE evaluation suite (resumable).")
    p.add_argument(
        "--mode", choices=("quick", "full"), default="quick", help="quick: CI subset; full: everything"
    )
    p.add_argument(
        "--only",
        action="append",
        choices=EXPERIMENTS,
        metavar="EXPERIMENT",
        help=f"run only these experiments (repeatable): {', '.join(EXPERIMENTS)}",
    )
    p.add_argument(
        "--draws",
        choices=DRAW_SET_NAMES,
        default="tuning",
        help="the draw set of the randomised experiments (default tuning); heldout: flown once for the "
        "report, never for a decision (docs/EVALUATION.md, 'Tuning and held-out draws')",
    )
    p.add_argument(
        "--results",
        type=Path,
        default=None,
        help="results directory (default: runs/evaluation/MODE, or MODE-heldout for the held-out draws); "
        "reruns skip finished jobs; a directory holds one draw set only",
    )
    p.add_argument(
        "--config", type=Path, default=None, help="evaluation config (default: config/evaluation.yaml)"
    )
    add_override_argument(p, "override an evaluation config key (repeatable)")
    p.add_argument("--backend", choices=BACKENDS, default=None, help="execution engine (default: process)")
    p.add_argument("--workers", type=int, default=None, help="parallel jobs on the local pool")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Dask distributed scheduler address (implies --backend dask)",
    )
    p.add_argument(
        "--connect-timeout",
        type=float,
        default=DASK_CONNECT_TIMEOUT_S,
        metavar="S",
        help=f"give up connecting to the scheduler after S seconds (default {DASK_CONNECT_TIMEOUT_S:g})",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON on stdout")
    p.add_argument("--write-docs", action="store_true", help="write docs/RESULTS.md and docs/figures/*.png")
    p.add_argument("--docs-dir", type=Path, default=None, help="where RESULTS.md goes (default: docs/)")
    p.add_argument(
        "--check", action="store_true", help="exit 1 if a headline regressed beyond the tolerances"
    )
    p.add_argument(
        "--rescore",
        action="store_true",
        help="re-score stored flights from their logs with the current metric settings",
    )
    p.add_argument("--report-only", action="store_true", help="do not run anything; summarise stored records")
    p.add_argument(
        "--list", action="store_true", help="list the jobs (key, experiment, variant, spec) and exit"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _default_workers(trials: Sequence[Trial]) -> int:
    from squeeze_onboard.evaluation.runners import job_autopilot

    cores = default_workers()
    if any(t.job.kind == "flight" and job_autopilot(t.job) != "mock" for t in trials):
        return max(1, cores // PROCESSES_PER_FLIGHT)
    return cores


def _jsonable(x: Any) -> Any:
    if isinstance(x, float) and (math.isnan(x) or math.isinf(x)):
        return None
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    return x


DRAWS_FILE = "draws.json"  # in a results directory: the draw set its records belong to


class DrawSetMixError(SqueezeError, ValueError):
    """A results directory of one draw set was asked to hold another's records."""


def claim_results_dir(results: Path, draws: str, seed: int) -> dict[str, Any]:
    """Mark ``results`` as holding draw set ``draws`` (seed ``seed``), or refuse if it holds another.

    A store and its report hold one set only, so a held-out number can never be summed with tuning
    flights, nor a tuning run be reported from a held-out directory."""
    path = results / DRAWS_FILE
    mine = {"draws": draws, "seed": seed}
    if path.is_file():
        try:
            theirs = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise DrawSetMixError(f"{path}: unreadable ({exc}); it names the draw set of {results}") from exc
        if theirs.get("draws") != draws or theirs.get("seed") != seed:
            raise DrawSetMixError(
                f"{results} holds the {theirs.get('draws')!r} draws (seed {theirs.get('seed')}), not the "
                f"{draws!r} draws (seed {seed}): give each draw set its own --results directory"
            )
        return dict(theirs)
    results.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(mine, indent=1) + "\n", encoding="utf-8")
    return mine


def run_suite(
    params: EvaluationParams,
    mode: SuiteMode,
    results: Path,
    *,
    draws: str = "tuning",
    only: Sequence[str] | None = None,
    backend: Backend = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S,
    progress: bool = True,
    run: bool = True,
    write_docs: bool = False,
    docs_dir: Path | None = None,
    rescore: bool = False,
    command: str = "tools/evaluate.py --write-docs",
) -> dict[str, Any]:
    """Run (or just summarise) the suite; the returned mapping is what ``--json`` prints."""
    trials = build_suite(params, mode, only, draws)
    seed = params.draws.get(draws).seed
    claim_results_dir(results, draws, seed)
    store = ResultStore(results)
    jobs = [t.job for t in trials]
    run_info: dict[str, Any] = {}
    if run:
        summary = run_jobs(
            jobs,
            store,
            JobExecutor(params),
            backend=backend,
            workers=workers or _default_workers(trials),
            scheduler=scheduler,
            connect_timeout_s=connect_timeout_s,
            progress=progress,
            desc=f"evaluate {mode}",
        )
        run_info = {
            "total": summary.total,
            "skipped": summary.skipped,
            "ran": summary.ran,
            "errors": summary.errors,
            "wall_time_s": round(summary.wall_time_s, 2),
        }
    if rescore:
        executor = JobExecutor(params)
        for record in store.lookup(jobs).values():
            fresh = executor.rescore(record)
            if fresh is not record:
                store.put(fresh)
    records = store.lookup(jobs)
    summaries = summarise(trials, records)
    heads = headlines(params, summaries)
    regressions = check_headlines(params, heads)
    errors = {r.key: r.error.splitlines()[0] if r.error else "" for r in records.values() if r.status != "ok"}
    out: dict[str, Any] = {
        "mode": mode,
        "draws": {"name": draws, "seed": seed, "heldout": draws == "heldout"},
        "results": str(results),
        "jobs": len({j.key for j in jobs}),
        "records": len(records),
        "run": run_info,
        "headlines": heads,
        "regressions": regressions,
        "job_errors": errors,
        "variants": [
            {
                "experiment": s.experiment,
                "variant": s.variant,
                "point": dict(s.point),
                "records": s.records,
                "errors": s.errors,
                "successes": s.success.successes,
                "trials": s.success.trials,
                "success_rate": s.success.rate,
                "success_ci95": [s.success.low, s.success.high],
                "reached_goal": s.reached.successes if s.reached is not None else None,
                "means": s.means,
            }
            for s in summaries
        ],
    }
    if write_docs:
        docs = docs_dir or (repo_root() / "docs")
        figures = write_figures(params, trials, records, summaries, docs / "figures")
        generated = dt.datetime.now(dt.UTC).strftime("%Y-%m-%d %H:%M UTC")
        text = render_markdown(
            params,
            trials,
            records,
            summaries,
            mode=mode,
            figures=figures,
            generated=generated,
            command=command,
            draws=draws,
        )
        results_md = docs / "RESULTS.md"
        if results_md.is_file():  # the PX4 SITL table (tools/px4_missions.py) is not the suite's: keep it
            text = keep_section(results_md.read_text(encoding="utf-8"), text)
        results_md.write_text(text, encoding="utf-8")
        out["docs"] = [str(docs / "RESULTS.md"), *figures]
    return dict(_jsonable(out))


def _print_human(out: dict[str, Any]) -> None:
    d = out["draws"]
    print(
        f"draws: {d['name']} (seed {d['seed']})"
        + (": HELD-OUT, flown for the report only, never for a decision" if d["heldout"] else "")
    )
    run = out.get("run") or {}
    if run:
        print(
            f"jobs: {run['total']} ({run['skipped']} already done, {run['ran']} run, {run['errors']} errors) "
            f"in {run['wall_time_s']:.1f} s"
        )
    for v in out["variants"]:
        rate = v["success_rate"]
        rate_txt = "n/a" if rate is None else f"{100 * rate:.0f} %"
        loss = v["means"].get("height_loss_m")
        loss_txt = "" if loss is None else f"  height loss {loss:.3f} m"
        pt = ", ".join(f"{k}={val:g}" for k, val in v["point"].items())
        print(
            f"{v['experiment']:>18} {v['variant']:<30} {pt:<34} success {v['successes']}/{v['trials']} "
            f"({rate_txt}){loss_txt}{'  errors ' + str(v['errors']) if v['errors'] else ''}"
        )
    for name, value in out["headlines"].items():
        print(f"headline {name} = {value if value is None else round(value, 4)}")
    for text in out["regressions"]:
        print(f"REGRESSION: {text}")
    for key, err in out["job_errors"].items():
        print(f"job error {key}: {err}")


def cli_main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        params = load_evaluation_params(args.config, tuple(args.overrides))
        backend: Backend = args.backend or ("dask" if args.scheduler else "process")
        suffix = "" if args.draws == "tuning" else f"-{args.draws}"
        results = args.results or (repo_root() / "runs" / "evaluation" / f"{args.mode}{suffix}")
        if args.list:
            for t in build_suite(params, args.mode, args.only, args.draws):
                print(f"{t.job.key} {t.experiment}/{t.variant} {t.job.describe()}")
            return 0
        out = run_suite(
            params,
            args.mode,
            results,
            draws=args.draws,
            only=args.only,
            backend=backend,
            workers=args.workers,
            scheduler=args.scheduler,
            connect_timeout_s=args.connect_timeout,
            progress=not args.no_progress and not args.json,
            run=not args.report_only,
            write_docs=args.write_docs,
            docs_dir=args.docs_dir,
            rescore=args.rescore,
            command=" ".join(
                ["tools/evaluate.py", *(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))]
            ),
        )
    except SqueezeError as exc:
        print(f"evaluate: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(out, indent=1, sort_keys=True))
    else:
        _print_human(out)
    if args.check and out["regressions"]:
        return 1
    return 1 if out["job_errors"] and args.check else 0
