"""The paper's missions on real PX4 SITL beside the mock autopilot (issue 26, ``tools/px4_missions.py``).

The same flight jobs (world, app set-up, seed) are flown once with the mock autopilot and once with real
PX4 SITL firmware on the same physics; each cell of the table is one (world, set-up, autopilot) over the
seeds. The table goes into docs/RESULTS.md between ``SECTION_BEGIN`` and ``SECTION_END``; the suite's
own report keeps that block when it rewrites the file (``keep_section``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord
from squeeze_onboard.evaluation.params import EvaluationParams
from squeeze_onboard.evaluation.runners import AUTOPILOT_OPTION, AUTOPILOTS

SECTION_BEGIN = "<!-- px4-sitl results: begin (tools/px4_missions.py --write-docs) -->"
SECTION_END = "<!-- px4-sitl results: end -->"
SETUPS = ("paper", "improvement")


@dataclass(frozen=True, slots=True)
class Cell:
    """One (world, set-up, autopilot) over its seeds."""

    world: str
    setup: str
    autopilot: str
    flights: int
    successes: int
    crashes: int
    errors: int
    height_loss_m: float  # mean over the flights that have one
    interaction_time_s: float
    peak_fold_deg: float
    yaw_change_deg: float
    final_error_m: float
    notes: tuple[str, ...]


def mission_jobs(
    params: EvaluationParams,
    worlds: Sequence[str],
    seeds: Sequence[int],
    setups: Sequence[str] = SETUPS,
    autopilots: Sequence[str] = AUTOPILOTS,
) -> list[FlightJob]:
    """Every (world, set-up, autopilot, seed) job of the given set-ups and autopilots, in a stable order."""
    overrides = {"paper": tuple(params.flights.paper_setup), "improvement": tuple(params.flights.improvement)}
    jobs = []
    for world in worlds:
        for setup in (s for s in SETUPS if s in setups):
            for autopilot in (a for a in AUTOPILOTS if a in autopilots):
                for seed in seeds:
                    jobs.append(
                        FlightJob(
                            world=world,
                            mode=params.flights.baseline_mode,
                            seed=seed,
                            app_overrides=overrides[setup],
                            options=((AUTOPILOT_OPTION, autopilot), ("setup", setup)),
                        )
                    )
    return jobs


def _mean(xs: Sequence[float]) -> float:
    finite = [x for x in xs if math.isfinite(x)]
    return sum(finite) / len(finite) if finite else math.nan


def cells(records: Sequence[FlightRecord]) -> list[Cell]:
    groups: dict[tuple[str, str, str], list[FlightRecord]] = {}
    for r in records:
        opts = dict(r.job.options)
        groups.setdefault((r.job.world, str(opts["setup"]), str(opts[AUTOPILOT_OPTION])), []).append(r)
    out = []
    for (world, setup, autopilot), rs in groups.items():
        ok = [r.metrics for r in rs if r.status == "ok" and r.metrics is not None]
        notes = tuple(f"seed {r.job.seed}: {r.notes or r.error}" for r in rs if r.notes or r.error)
        out.append(
            Cell(
                world=world,
                setup=setup,
                autopilot=autopilot,
                flights=len(rs),
                successes=sum(m.success for m in ok),
                crashes=sum(m.crashed for m in ok),
                errors=len(rs) - len(ok),
                height_loss_m=_mean([m.height_loss_m for m in ok]),
                interaction_time_s=_mean([m.interaction_time_s for m in ok]),
                peak_fold_deg=math.degrees(_mean([m.peak_fold_rad for m in ok])),
                yaw_change_deg=math.degrees(_mean([abs(m.yaw_change_rad) for m in ok])),
                final_error_m=_mean([m.final_position_error_m for m in ok]),
                notes=notes,
            )
        )
    order = {(w, s, a): i for i, (w, s, a) in enumerate((c.world, c.setup, c.autopilot) for c in out)}
    return sorted(out, key=lambda c: (c.world, SETUPS.index(c.setup), AUTOPILOTS.index(c.autopilot), order))


def _f(x: float, digits: int) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.{digits}f}"


def render_section(table: Sequence[Cell], command: str, seeds: Sequence[int]) -> str:
    lines = [
        SECTION_BEGIN,
        "## The paper's missions on real PX4 SITL beside the mock",
        "",
        f"Produced by `{command}`: each mission flown by the app (`control.mode` px4) with the same seeds "
        f"({', '.join(str(s) for s in seeds)}) on the mock autopilot and on real PX4 SITL firmware "
        "(docs/PX4_SITL.md) over the same physics. *paper*: `flights.paper_setup`; *improvement*: the "
        "shipped set-up with `flights.improvement` of config/evaluation.yaml. Means over the flights that "
        "have the quantity.",
        "",
        "| world | set-up | autopilot | success | crashed | errors | height loss [m] | interaction [s] "
        "| peak fold [deg] | yaw change [deg] | final error [m] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in table:
        lines.append(
            f"| {c.world} | {c.setup} | {c.autopilot} | {c.successes}/{c.flights} | {c.crashes} | {c.errors} "
            f"| {_f(c.height_loss_m, 3)} | {_f(c.interaction_time_s, 2)} | {_f(c.peak_fold_deg, 1)} "
            f"| {_f(c.yaw_change_deg, 1)} | {_f(c.final_error_m, 3)} |"
        )
    notes = [(c, n) for c in table for n in c.notes]
    if notes:
        lines += ["", "What the launcher said about the flights that failed:", ""]
        lines += [f"- {c.world}, {c.setup}, {c.autopilot}, {n}" for c, n in notes]
    lines.append(SECTION_END)
    return "\n".join(lines) + "\n"


def replace_section(document: str, section: str) -> str:
    """``document`` with its marked block replaced by ``section`` (appended when it has none)."""
    if SECTION_BEGIN in document and SECTION_END in document:
        head, rest = document.split(SECTION_BEGIN, 1)
        _, tail = rest.split(SECTION_END, 1)
        return head + section.rstrip("\n") + tail
    return document.rstrip("\n") + "\n\n" + section


def keep_section(old_document: str, new_document: str) -> str:
    """The suite's new RESULTS.md with the marked block of the old one carried over (if it had one)."""
    if SECTION_BEGIN not in old_document or SECTION_END not in old_document:
        return new_document
    block = SECTION_BEGIN + old_document.split(SECTION_BEGIN, 1)[1].split(SECTION_END, 1)[0] + SECTION_END
    return replace_section(new_document, block + "\n")


def as_json(table: Sequence[Cell]) -> list[Mapping[str, object]]:
    return [
        {
            "world": c.world,
            "setup": c.setup,
            "autopilot": c.autopilot,
            "flights": c.flights,
            "successes": c.successes,
            "crashes": c.crashes,
            "errors": c.errors,
            "height_loss_m": c.height_loss_m,
            "interaction_time_s": c.interaction_time_s,
            "peak_fold_deg": c.peak_fold_deg,
            "yaw_change_deg": c.yaw_change_deg,
            "final_error_m": c.final_error_m,
            "notes": list(c.notes),
        }
        for c in table
    ]
