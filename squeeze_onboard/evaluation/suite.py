"""The evaluation suite: which jobs answer which question, and how their records are summarised.

``build_suite(params, mode)`` lists ``Trial``s (experiment, variant, job, sweep point); several trials may
share one job (the nominal gap flight is both a paper flight and the SQUEEZE side of the rigid
comparison), and the executor runs each distinct job once. ``summarise`` groups records back by
experiment and variant; ``headlines`` extracts the numbers the CI holds to ``tolerances`` and
``check_headlines`` says which regressed.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.envelopes import (
    DRAW_SET_NAMES,
    DRAWS_OPTION,
    ENVELOPE_OPTION,
    EXPECT_OPTION,
    MIN_SEED_SEPARATION,
    Expect,
    WideDraw,
    draw_flight,
    narrow_draws,
    vehicle_widths,
    wide_draws,
)
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord, OptionValue
from squeeze_onboard.evaluation.params import Dimension, EvaluationParams, repo_root
from squeeze_onboard.evaluation.runners import APP_EXIT_STATUS_VALUE, ENDED_ON_GROUND_VALUE
from squeeze_onboard.evaluation.stats import Proportion, success_boundary, wilson_interval

SuiteMode = Literal["quick", "full"]
EXPERIMENTS: tuple[str, ...] = (
    "paper_flights",
    "rigid",
    "controller_sim",
    "controller_flight",
    "admittance",
    "modes",
    "geometry_updates",
    "improvement",
    "envelope_nominal",
    "envelope_wide",
    "envelope_narrow",
    "envelope_sweep",
    "envelope_heatmap",
    "calibration",
)
# The randomised experiments: they draw from a named draw set (envelopes.DrawSets); the held-out set
# flies these only (every other experiment is a fixed set-up or a sweep: tuning tools).
DRAW_EXPERIMENTS: tuple[str, ...] = ("envelope_nominal", "envelope_wide", "envelope_narrow")
# Fixed set-ups flown on seeds of a draw set when one other than the tuning set is named: the calibrated
# simulator's comparison (issue 25: its target is reported on held-out seeds). On the tuning set they keep
# seeds 0, 1, 2 (and their keys); on another set its seed + 0, 1, 2, the job naming the set.
SEEDED_EXPERIMENTS: tuple[str, ...] = ("improvement",)
QUICK_EXPERIMENTS: tuple[str, ...] = (
    "paper_flights",
    "rigid",
    "controller_sim",
    "admittance",
    "envelope_nominal",
)


class SuiteError(SqueezeError, ValueError):
    """A suite selection is invalid (unknown experiment, missing dimension)."""


@dataclass(frozen=True, slots=True)
class Trial:
    """One job seen from one experiment: which variant it belongs to and where in a sweep it sits."""

    experiment: str
    variant: str
    job: FlightJob
    point: tuple[tuple[str, float], ...] = ()


def _flight(
    params: EvaluationParams,
    world: str,
    seed: int,
    *,
    mode: str | None = None,
    rigid: bool = False,
    app: Sequence[str] = (),
    sim: Sequence[str] = (),
    revision: str = "",
    options: dict[str, OptionValue] | None = None,
) -> FlightJob:
    opts = dict(options or {})
    if revision:
        opts["revision"] = revision
    return FlightJob(
        kind="flight",
        world=world,
        mode=params.flights.baseline_mode if mode is None else mode,
        seed=seed,
        rigid=rigid,
        app_overrides=tuple(app),
        sim_overrides=tuple(sim),
        options=tuple(sorted(opts.items())),
    )


def draw_options(draws: str, envelope: str, expect: Expect = "through") -> dict[str, OptionValue]:
    """The options that name where a Monte Carlo flight's draw came from (part of its key).

    The nominal envelope's tuning jobs carry none: they keep the keys they had before the draw sets
    existed (they were all flown on the tuning seed), so the records already stored still answer them.
    Every held-out job names its set, so no held-out record can pass for a tuning one."""
    if (draws, envelope) == ("tuning", "nominal"):
        return {}
    opts: dict[str, OptionValue] = {DRAWS_OPTION: draws, ENVELOPE_OPTION: envelope}
    if expect != "through":
        opts[EXPECT_OPTION] = expect
    return opts


def job_draw_set(job: FlightJob) -> str:
    """The draw set a job belongs to: its ``draws`` option; a job without one is a tuning job (the
    fixed set-ups, sweeps and heat map fly the tuning seed, and the nominal envelope's tuning draws keep
    their old keys)."""
    return str(job.option(DRAWS_OPTION, "tuning"))


def job_expect(job: FlightJob) -> Expect:
    """What the job's flight should end in: through the obstacle to the goal, or a safe abort."""
    return "abort" if job.option(EXPECT_OPTION, "through") == "abort" else "through"


def _split(dim: Dimension, value: float, app: list[str], sim: list[str]) -> None:
    a, s = dim.overrides(value)
    app += a
    sim += s


def paper_sim_options(params: EvaluationParams, controller: str) -> dict[str, OptionValue]:
    """The options of one ``paper_sim`` job: everything that changes its result is part of its key."""
    p = params.paper_sim
    return {
        "controller": controller,
        "duration_s": p.duration_s,
        "settle_s": p.settle_s,
        "report_times_s": ",".join(f"{t:g}" for t in p.report_times_s),
        "divergence_position_error_m": p.divergence_position_error_m,
        "divergence_tilt_deg": p.divergence_tilt_deg,
    }


def build_suite(
    params: EvaluationParams, mode: SuiteMode, only: Iterable[str] | None = None, draws: str = "tuning"
) -> list[Trial]:
    """Every trial of the suite in ``mode`` on the draw set ``draws``; ``only`` restricts it to the named
    experiments. The held-out set flies the randomised experiments only (DRAW_EXPERIMENTS)."""
    if draws not in DRAW_SET_NAMES:
        raise SuiteError(f"unknown draw set {draws!r} (expected one of: {', '.join(DRAW_SET_NAMES)})")
    default = QUICK_EXPERIMENTS if mode == "quick" else EXPERIMENTS
    if draws != "tuning":
        default = tuple(e for e in default if e in DRAW_EXPERIMENTS)
    selected = tuple(only) if only else default
    unknown = [e for e in selected if e not in EXPERIMENTS]
    if unknown:
        raise SuiteError(f"unknown experiment {unknown[0]!r} (expected one of: {', '.join(EXPERIMENTS)})")
    drawn = DRAW_EXPERIMENTS + SEEDED_EXPERIMENTS
    fixed = [e for e in selected if e not in drawn]
    if draws != "tuning" and fixed:
        raise SuiteError(
            f"experiment {fixed[0]!r} is not drawn from a draw set: it flies the tuning seed only, so it "
            f"cannot fly on the {draws!r} draws (those fly {', '.join(drawn)})"
        )
    f = params.flights
    seeds = range(f.seeds_quick if mode == "quick" else f.seeds_full)
    worlds = {"gap": f.gap_world, "passageway": f.passageway_world}
    trials: list[Trial] = []
    add = trials.append
    for exp in selected:
        if exp == "paper_flights":
            for name, world in worlds.items():
                for s in seeds:
                    add(Trial(exp, name, _flight(params, world, s)))
        elif exp == "rigid":
            for s in seeds:
                add(Trial(exp, "squeeze", _flight(params, f.gap_world, s)))
                add(Trial(exp, "rigid", _flight(params, f.gap_world, s, rigid=True)))
        elif exp == "controller_sim":
            for ctrl in params.paper_sim.controllers:
                add(Trial(exp, ctrl, FlightJob.make("paper_sim", options=paper_sim_options(params, ctrl))))
        elif exp == "controller_flight":
            for s in seeds:
                add(Trial(exp, "adaptive", _flight(params, f.passageway_world, s, mode=f.controller_mode)))
                add(
                    Trial(
                        exp,
                        "standard",
                        _flight(
                            params, f.passageway_world, s, mode=f.controller_mode, app=f.standard_controller
                        ),
                    )
                )
        elif exp == "admittance":
            world_names = ("passageway",) if mode == "quick" else ("gap", "passageway")
            for name in world_names:
                for s in seeds:
                    add(Trial(exp, f"{name}/on", _flight(params, worlds[name], s)))
                    add(Trial(exp, f"{name}/off", _flight(params, worlds[name], s, app=f.admittance_off)))
        elif exp == "modes":
            for m in f.modes:
                for name, world in worlds.items():
                    for s in seeds:
                        add(Trial(exp, f"{name}/{m}", _flight(params, world, s, mode=m)))
        elif exp == "geometry_updates":
            for s in seeds:
                add(Trial(exp, "on", _flight(params, f.passageway_world, s, mode="px4")))
                add(
                    Trial(
                        exp,
                        "off",
                        _flight(params, f.passageway_world, s, mode="px4", app=f.geometry_updates_off),
                    )
                )
        elif exp == "improvement":
            sim_cal = f.improvement_sim
            base = 0 if draws == "tuning" else draw_seed(params, draws)
            opts: dict[str, OptionValue] | None = None if draws == "tuning" else {DRAWS_OPTION: draws}
            for name, world in worlds.items():
                for s in seeds:
                    paper = _flight(params, world, base + s, app=f.paper_setup, sim=sim_cal, options=opts)
                    improved = _flight(params, world, base + s, app=f.improvement, sim=sim_cal, options=opts)
                    add(Trial(exp, f"{name}/paper", paper))
                    add(Trial(exp, f"{name}/improved", improved))
        elif exp == "envelope_nominal":
            trials += _nominal_trials(params, mode, draws)
        elif exp == "envelope_wide":
            trials += _wide_trials(params, mode, draws)
        elif exp == "envelope_narrow":
            trials += _narrow_trials(params, mode, draws)
        elif exp == "envelope_sweep":
            trials += _sweep_trials(params, mode)
        elif exp == "envelope_heatmap" and mode == "full":
            trials += _heatmap_trials(params)
        elif exp == "calibration":
            trials += _calibration_trials(params, mode)
    return trials


def draw_seed(params: EvaluationParams, draws: str) -> int:
    """The seed of draw set ``draws``."""
    return params.draws.get(draws).seed


def tuning_seed(params: EvaluationParams) -> int:
    """The seed the sweeps, the heat map and every fixed-set-up experiment fly (the tuning set's)."""
    return params.draws.tuning.seed


def nominal_draws(params: EvaluationParams, n: int, draws: str = "tuning") -> list[dict[str, float]]:
    """The uniform draws of the nominal envelope in draw set ``draws``: the same list on every run (the
    tuning set's are the draws seed 20201 always gave)."""
    _check_flights(n)
    rng = np.random.default_rng(draw_seed(params, draws))
    out = []
    for _ in range(n):
        out.append(
            {d.name: float(rng.uniform(d.nominal_low, d.nominal_high)) for d in params.envelope.dimensions}
        )
    return out


def _check_flights(n: int) -> None:
    if n > MIN_SEED_SEPARATION:
        raise SuiteError(
            f"{n} draws from one set: more than the {MIN_SEED_SEPARATION} simulator seeds that keep the "
            "sets' flights apart"
        )


def _nominal_trials(params: EvaluationParams, mode: SuiteMode, draws: str = "tuning") -> list[Trial]:
    """Variant ``nominal``: the app as recommended (with ``flights.improvement`` when it names one);
    variant ``paper``: the paper's set-up on the first ``nominal_paper_flights_*`` of the same draws;
    variant ``candidate``: the improvement plus ``flights.candidate``, in the simulator with
    ``flights.candidate_sim``, on the first ``nominal_candidate_flights_*``."""
    env = params.envelope
    quick = mode == "quick"
    n = env.nominal_flights_quick if quick else env.nominal_flights_full
    improvement = params.flights.improvement
    candidate, candidate_sim = params.flights.candidate, params.flights.candidate_sim
    n_candidate = 0
    # Both are judged against the app on the same draws, so neither flies beyond its n.
    n_paper = min(n, env.nominal_paper_flights_quick if quick else env.nominal_paper_flights_full)
    if candidate or candidate_sim:
        n_candidate = min(
            n, env.nominal_candidate_flights_quick if quick else env.nominal_candidate_flights_full
        )
    opts = draw_options(draws, "nominal")
    out = []
    for i, draw in enumerate(nominal_draws(params, n, draws)):
        app: list[str] = []
        sim: list[str] = []
        for d in env.dimensions:
            if d.nominal_high > d.nominal_low:
                _split(d, draw[d.name], app, sim)
        point = tuple(sorted(draw.items()))
        seed = draw_seed(params, draws) + i
        if i < n:
            job = _flight(params, env.world, seed, app=[*app, *improvement], sim=sim, options=opts)
            out.append(Trial("envelope_nominal", "nominal", job, point))
        if i < n_paper:
            paper = [*app, *params.flights.paper_setup]
            job = _flight(params, env.world, seed, app=paper, sim=sim, options=opts)
            out.append(Trial("envelope_nominal", "paper", job, point))
        if i < n_candidate:
            job = _flight(
                params,
                env.world,
                seed,
                app=[*app, *improvement, *candidate],
                sim=[*sim, *candidate_sim],
                revision=params.flights.candidate_revision,
                options=opts,
            )
            out.append(Trial("envelope_nominal", "candidate", job, point))
    return out


def shipped_vehicle_widths() -> tuple[float, float]:
    """(folded, unfolded) width [m] of the vehicle the simulator flies (config/squeeze.yaml)."""
    from squeeze_onboard.sim_config import load_vehicle

    v = vehicle_widths(load_vehicle(repo_root() / "config" / "squeeze.yaml"))
    return v.folded_m, v.unfolded_m


def wide_envelope_draws(params: EvaluationParams, n: int, draws: str = "tuning") -> list[WideDraw]:
    """The first ``n`` draws of the wide envelope in draw set ``draws``."""
    from squeeze_onboard.evaluation.envelopes import VehicleWidths

    _check_flights(n)
    return wide_draws(params.wide, draw_seed(params, draws), n, VehicleWidths(*shipped_vehicle_widths()))


def narrow_envelope_draws(params: EvaluationParams, n: int, draws: str = "tuning") -> list[WideDraw]:
    """The first ``n`` draws narrower than the folded frame in draw set ``draws``."""
    from squeeze_onboard.evaluation.envelopes import VehicleWidths

    _check_flights(n)
    return narrow_draws(params.wide, draw_seed(params, draws), n, VehicleWidths(*shipped_vehicle_widths()))


def _wide_trials(params: EvaluationParams, mode: SuiteMode, draws: str) -> list[Trial]:
    """Variant ``app``: the app as recommended (``flights.improvement``) on every wide draw; ``paper``:
    the paper's set-up on the first ``wide.paper_flights_*``; ``candidate``: the improvement plus
    ``flights.candidate`` on the first ``wide.candidate_flights_full`` (tuning draws only)."""
    env = params.wide
    quick = mode == "quick"
    n = env.flights_quick if quick else env.flights_full
    f = params.flights
    n_paper = min(n, env.paper_flights_quick if quick else env.paper_flights_full)
    n_candidate = 0 if quick or not (f.candidate or f.candidate_sim) else min(n, env.candidate_flights_full)
    opts = draw_options(draws, "wide")
    out = []
    for draw in wide_envelope_draws(params, n, draws):
        app, sim = draw_flight(draw, env)
        seed = draw_seed(params, draws) + draw.index
        point = draw.point()
        job = _flight(
            params, draw.world, seed, mode=draw.mode, app=[*app, *f.improvement], sim=sim, options=opts
        )
        out.append(Trial("envelope_wide", "app", job, point))
        if draw.index < n_paper:
            paper = [*app, *f.paper_setup]
            job = _flight(params, draw.world, seed, mode=draw.mode, app=paper, sim=sim, options=opts)
            out.append(Trial("envelope_wide", "paper", job, point))
        if draw.index < n_candidate:
            job = _flight(
                params,
                draw.world,
                seed,
                mode=draw.mode,
                app=[*app, *f.improvement, *f.candidate],
                sim=[*sim, *f.candidate_sim],
                revision=f.candidate_revision,
                options=opts,
            )
            out.append(Trial("envelope_wide", "candidate", job, point))
    return out


def _narrow_trials(params: EvaluationParams, mode: SuiteMode, draws: str) -> list[Trial]:
    """Variant ``app``: the app as recommended on openings narrower than the folded frame, where the
    correct outcome is a safe abort (``correct``)."""
    env = params.wide
    n = env.narrow_flights_quick if mode == "quick" else env.narrow_flights_full
    opts = draw_options(draws, "narrow", expect="abort")
    out = []
    for draw in narrow_envelope_draws(params, n, draws):
        app, sim = draw_flight(draw, env)
        seed = draw_seed(params, draws) + draw.index
        job = _flight(
            params,
            draw.world,
            seed,
            mode=draw.mode,
            app=[*app, *params.flights.improvement],
            sim=sim,
            options=opts,
        )
        out.append(Trial("envelope_narrow", "app", job, draw.point()))
    return out


def _sweep_trials(params: EvaluationParams, mode: SuiteMode) -> list[Trial]:
    env = params.envelope
    n = env.sweep_flights_quick if mode == "quick" else env.sweep_flights_full
    names = {d.name for d in env.dimensions}
    unknown = [name for name in env.sweep_only if name not in names]
    if unknown:
        raise SuiteError(f"envelope.sweep_only names {unknown[0]!r}, which is not in envelope.dimensions")
    out = []
    for d in env.dimensions:
        if env.sweep_only and d.name not in env.sweep_only:
            continue
        for value in d.sweep:
            for k in range(n):
                app: list[str] = []
                sim: list[str] = []
                _split(d, value, app, sim)
                app += params.flights.improvement  # the envelope of the app as recommended
                out.append(
                    Trial(
                        "envelope_sweep",
                        d.name,
                        _flight(params, env.world, tuning_seed(params) + k, app=app, sim=sim),
                        ((d.name, value),),
                    )
                )
    return out


def _dimension(params: EvaluationParams, name: str) -> Dimension:
    for d in params.envelope.dimensions:
        if d.name == name:
            return d
    raise SuiteError(f"envelope.heatmap names {name!r}, which is not in envelope.dimensions")


def heatmap_axes(params: EvaluationParams) -> tuple[Dimension, list[float], Dimension, list[float]]:
    env = params.envelope
    dx, dy = (_dimension(params, n) for n in env.heatmap)

    def axis(d: Dimension) -> list[float]:
        lo, hi = (min(d.sweep), max(d.sweep)) if d.sweep else (d.nominal_low, d.nominal_high)
        return [float(v) for v in np.linspace(lo, hi, env.heatmap_points)]

    return dx, axis(dx), dy, axis(dy)


def _heatmap_trials(params: EvaluationParams) -> list[Trial]:
    env = params.envelope
    dx, xs, dy, ys = heatmap_axes(params)
    out = []
    for x in xs:
        for y in ys:
            for k in range(env.heatmap_flights):
                app: list[str] = []
                sim: list[str] = []
                _split(dx, x, app, sim)
                _split(dy, y, app, sim)
                app += params.flights.improvement
                out.append(
                    Trial(
                        "envelope_heatmap",
                        "grid",
                        _flight(params, env.world, tuning_seed(params) + k, app=app, sim=sim),
                        ((dx.name, x), (dy.name, y)),
                    )
                )
    return out


def calibration_grid(params: EvaluationParams) -> list[tuple[float, float, float]]:
    c = params.calibration
    return [(fr, st, wl) for fr in c.friction for st in c.stiffness_n_m for wl in c.wall_thrust_loss]


def _calibration_trials(params: EvaluationParams, mode: SuiteMode) -> list[Trial]:
    c = params.calibration
    grid = calibration_grid(params)
    if mode == "quick":
        grid = grid[: c.quick_points]
    f = params.flights
    out = []
    for fr, st, wl in grid:
        sim = [f"{c.friction_key}={fr:g}", f"{c.stiffness_key}={st:g}", f"{c.wall_loss_key}={wl:g}"]
        point = (("friction", fr), ("stiffness_n_m", st), ("wall_thrust_loss", wl))
        for name, world in (("gap", f.gap_world), ("passageway", f.passageway_world)):
            job = _flight(params, world, 0, app=f.paper_setup, sim=sim)
            out.append(Trial("calibration", name, job, point))
    return out


# --- summaries ---------------------------------------------------------------------------------------
@dataclass(frozen=True, slots=True)
class VariantSummary:
    """Aggregates over the records of one (experiment, variant[, point])."""

    experiment: str
    variant: str
    point: tuple[tuple[str, float], ...]
    records: int
    errors: int
    success: Proportion
    means: dict[str, float] = field(default_factory=dict)  # mean of each metric / value over ok records
    maxima: dict[str, float] = field(default_factory=dict)
    reached: Proportion | None = None  # FlightMetrics.reached_goal: through to the goal, any wedge time


FLIGHT_METRICS = (
    "height_loss_m",
    "interaction_time_s",
    "contact_time_s",
    "stall_time_s",
    "contact_episodes",
    "peak_contact_force_n",
    "peak_fold_rad",
    "yaw_change_rad",
    "peak_yaw_deviation_rad",
    "final_desired_yaw_rad",
    "final_yaw_error_rad",
    "final_position_error_m",
    "duration_s",
)


def _finite_mean(xs: list[float]) -> float:
    vals = [x for x in xs if not math.isnan(x)]
    return float(np.mean(vals)) if vals else math.nan


def _finite_max(xs: list[float]) -> float:
    vals = [x for x in xs if not math.isnan(x)]
    return float(np.max(vals)) if vals else math.nan


def safe_abort(record: FlightRecord) -> bool:
    """The flight aborted safely: no crash, not through the obstacle, the app exited as aborted
    (runtime.latch.ExitCode.ABORTED) and the vehicle ended on the ground."""
    from squeeze_onboard.runtime.latch import ExitCode

    m = record.metrics
    if record.status != "ok" or m is None:
        return False
    values = dict(record.values)
    return (
        not m.crashed
        and not m.passed_obstacle
        and values.get(APP_EXIT_STATUS_VALUE) == float(ExitCode.ABORTED)
        and values.get(ENDED_ON_GROUND_VALUE) == 1.0
    )


def correct(record: FlightRecord) -> bool:
    """The flight ended as its job expects: through to the goal (``metrics.success``), or, for a job
    expecting an abort (an opening narrower than the folded frame), a ``safe_abort``."""
    if job_expect(record.job) == "abort":
        return safe_abort(record)
    return record.status == "ok" and record.metrics is not None and record.metrics.success


def summarise_group(
    experiment: str, variant: str, point: tuple[tuple[str, float], ...], records: Sequence[FlightRecord]
) -> VariantSummary:
    ok = [r for r in records if r.status == "ok"]
    flights = [r for r in ok if r.metrics is not None]
    successes = sum(1 for r in flights if correct(r))
    reached = sum(1 for r in flights if r.metrics is not None and r.metrics.reached_goal)
    means: dict[str, float] = {}
    maxima: dict[str, float] = {}
    if flights:
        for name in FLIGHT_METRICS:
            xs = [float(getattr(r.metrics, name)) for r in flights]
            means[name] = _finite_mean(xs)
            maxima[name] = _finite_max(xs)
    value_names = sorted({k for r in ok for k, _ in r.values})
    for name in value_names:
        xs = [v for r in ok for k, v in r.values if k == name]
        means[name] = _finite_mean(xs)
        maxima[name] = _finite_max(xs)
    return VariantSummary(
        experiment,
        variant,
        point,
        len(records),
        len(records) - len(ok),
        wilson_interval(successes, len(flights)),
        means,
        maxima,
        wilson_interval(reached, len(flights)),
    )


def summarise(trials: Sequence[Trial], records: Mapping[str, FlightRecord]) -> list[VariantSummary]:
    """One summary per (experiment, variant, point), in suite order. Missing records count as absent."""
    groups: dict[tuple[str, str, tuple[tuple[str, float], ...]], list[FlightRecord]] = {}
    for t in trials:
        # Monte Carlo points are all different: they aggregate as one variant.
        point = () if t.experiment in DRAW_EXPERIMENTS else t.point
        bucket = groups.setdefault((t.experiment, t.variant, point), [])
        rec = records.get(t.job.key)
        if rec is not None:
            bucket.append(rec)
    return [summarise_group(e, v, p, rs) for (e, v, p), rs in groups.items()]


def find(summaries: Sequence[VariantSummary], experiment: str, variant: str) -> VariantSummary | None:
    for s in summaries:
        if s.experiment == experiment and s.variant == variant and not s.point:
            return s
    return None


def sweep_boundaries(
    params: EvaluationParams, summaries: Sequence[VariantSummary]
) -> dict[str, float | None]:
    """Per swept dimension: the value where success falls below ``envelope.boundary_rate``."""
    out: dict[str, float | None] = {}
    for d in params.envelope.dimensions:
        pts = [s for s in summaries if s.experiment == "envelope_sweep" and s.variant == d.name]
        if not pts:
            continue
        values = [dict(s.point)[d.name] for s in pts]
        rates = [s.success.rate for s in pts]
        # Walk from the sweep point nearest the nominal centre (friction's sweep starts below it).
        centre = 0.5 * (d.nominal_low + d.nominal_high)
        start = min(values, key=lambda v: abs(v - centre))
        out[d.name] = success_boundary(
            values, rates, params.envelope.boundary_rate, decreasing=d.decreasing, start=start
        )
    return out


def calibration_scores(
    params: EvaluationParams, summaries: Sequence[VariantSummary]
) -> list[dict[str, float]]:
    """Per grid point: our height losses and their RMS distance to the paper's (gap, passageway)."""
    by_point: dict[tuple[tuple[str, float], ...], dict[str, float]] = {}
    for s in summaries:
        if s.experiment != "calibration" or not s.records:
            continue
        by_point.setdefault(s.point, dict(s.point))[f"{s.variant}_height_loss_m"] = s.means.get(
            "height_loss_m", math.nan
        )
        by_point[s.point][f"{s.variant}_success"] = s.success.rate
    paper = params.paper
    rows = []
    for row in by_point.values():
        g = row.get("gap_height_loss_m", math.nan)
        p = row.get("passageway_height_loss_m", math.nan)
        row["rms_error_m"] = math.sqrt(
            0.5 * ((g - paper.gap_height_loss_m) ** 2 + (p - paper.passageway_height_loss_m) ** 2)
        )
        rows.append(row)
    rows.sort(key=lambda r: (math.isnan(r["rms_error_m"]), r["rms_error_m"]))
    return rows


# --- headlines and regression ------------------------------------------------------------------------
def headlines(params: EvaluationParams, summaries: Sequence[VariantSummary]) -> dict[str, float]:
    """The numbers the README quotes and CI guards; a headline whose experiment was not run is absent."""
    out: dict[str, float] = {}

    def put(prefix: str, s: VariantSummary | None) -> None:
        if s is None or not s.success.trials:
            return
        out[f"{prefix}_success_rate"] = s.success.rate
        for name in (
            "height_loss_m",
            "interaction_time_s",
            "final_position_error_m",
            "peak_fold_rad",
            "contact_episodes",
            "peak_contact_force_n",
            "yaw_change_rad",
        ):
            if name in s.means:
                out[f"{prefix}_{name}"] = s.means[name]

    put("gap", find(summaries, "paper_flights", "gap"))
    put("passageway", find(summaries, "paper_flights", "passageway"))
    put("rigid_gap", find(summaries, "rigid", "rigid"))
    out.update(paper_sim_headlines(params, summaries))
    nom = find(summaries, "envelope_nominal", "nominal")
    if nom is not None and nom.success.trials:
        out["envelope_nominal_success_rate"] = nom.success.rate
        out["envelope_nominal_success_low"] = nom.success.low
        out["envelope_nominal_flights"] = float(nom.success.trials)
    for exp, what in (("envelope_wide", "success"), ("envelope_narrow", "safe_abort")):
        s = find(summaries, exp, "app")
        if s is not None and s.success.trials:
            out[f"{exp}_{what}_rate"] = s.success.rate
            out[f"{exp}_{what}_low"] = s.success.low
            out[f"{exp}_flights"] = float(s.success.trials)
    return out


def paper_sim_headlines(params: EvaluationParams, summaries: Sequence[VariantSummary]) -> dict[str, float]:
    """The paper's simulation as the figure reads: each controller's error at its end (its divergence or
    the end of the run) and when it diverged; the adaptive controller's largest error after settle; and
    ``paper_sim_adaptive_beats_standard``: 1.0 when the adaptive controller did not diverge and the
    standard one diverged or ended farther from x_d (both ran the same time then), else 0.0. Never a
    ratio: the errors of a run stopped at divergence measure the bound, not the controller."""
    out: dict[str, float] = {}
    runs = {c: find(summaries, "controller_sim", c) for c in ("adaptive", "standard")}
    for ctrl, s in runs.items():
        if s is None or "diverged" not in s.means:
            continue
        out[f"paper_sim_{ctrl}_position_error_end_m"] = s.means["position_error_end_m"]
        if s.means["diverged"] > 0.0:
            out[f"paper_sim_{ctrl}_diverged_at_s"] = s.means["diverged_at_s"]
    ad, st = runs["adaptive"], runs["standard"]
    if ad is not None and "position_error_max_after_settle_m" in ad.means:
        after_settle = ad.means["position_error_max_after_settle_m"]
        out["paper_sim_adaptive_position_error_max_after_settle_m"] = after_settle
    if ad is not None and st is not None and "diverged" in ad.means and "diverged" in st.means:
        standard_worse = st.means["diverged"] > 0.0 or (
            st.means["position_error_end_m"] > ad.means["position_error_end_m"]
        )
        out["paper_sim_adaptive_beats_standard"] = float(ad.means["diverged"] == 0.0 and standard_worse)
    return out


def check_headlines(params: EvaluationParams, values: Mapping[str, float]) -> list[str]:
    """Regressions beyond ``tolerances``: one message per violated headline; absent headlines are skipped."""
    tol = params.tolerances
    problems: list[str] = []

    def have(name: str) -> bool:
        return name in values and not math.isnan(values[name])

    def at_most(name: str, limit: float) -> None:
        if have(name) and values[name] > limit:
            problems.append(f"{name} = {values[name]:.3f} exceeds {limit:.3f}")

    if tol.gap_must_succeed and have("gap_success_rate") and values["gap_success_rate"] < 1.0:
        problems.append(f"gap_success_rate = {values['gap_success_rate']:.2f}: SQUEEZE must pass the gap")
    if (
        tol.passageway_must_succeed
        and have("passageway_success_rate")
        and values["passageway_success_rate"] < 1.0
    ):
        problems.append(
            f"passageway_success_rate = {values['passageway_success_rate']:.2f}: "
            "SQUEEZE must pass the passageway"
        )
    if tol.rigid_gap_must_fail and have("rigid_gap_success_rate") and values["rigid_gap_success_rate"] > 0.0:
        problems.append(
            f"rigid_gap_success_rate = {values['rigid_gap_success_rate']:.2f}: "
            "a rigid frame wider than the gap must not pass"
        )
    at_most("gap_height_loss_m", tol.gap_height_loss_max_m)
    at_most("passageway_height_loss_m", tol.passageway_height_loss_max_m)
    at_most("gap_interaction_time_s", tol.interaction_time_max_s)
    at_most("passageway_interaction_time_s", tol.interaction_time_max_s)
    at_most("gap_final_position_error_m", tol.final_position_error_max_m)
    at_most("passageway_final_position_error_m", tol.final_position_error_max_m)
    at_most("paper_sim_adaptive_position_error_max_after_settle_m", tol.paper_sim_adaptive_error_max_m)
    beats = "paper_sim_adaptive_beats_standard"
    if tol.adaptive_must_beat_standard and have(beats) and values[beats] < 1.0:
        problems.append(
            f"{beats} = {values[beats]:.0f}: in the paper's simulation the adaptive controller diverged, or "
            "the standard one neither diverged nor ended farther from x_d"
        )
    return problems
