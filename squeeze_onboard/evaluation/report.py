"""docs/RESULTS.md and docs/figures/*.png from a results directory (``tools/evaluate.py --write-docs``).

Tables put the paper's section V figures beside ours; figures follow the paper's Figs. 9-10 (3D
trajectory through the obstacle in the arena's ENU axes, yaw and desired yaw against time) plus arm
angles and the envelope heat map. Degrees appear only here, at the edge.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.evaluation.jobs import FlightRecord
from squeeze_onboard.evaluation.metrics import FlightMetrics
from squeeze_onboard.evaluation.params import EvaluationParams, repo_root
from squeeze_onboard.evaluation.runners import (
    APP_EXIT_STATUS_VALUE,
    ENDED_ON_GROUND_VALUE,
    load_tool_module,
    obstacle_span_of,
)
from squeeze_onboard.evaluation.stats import Proportion, wilson_interval
from squeeze_onboard.evaluation.suite import (
    Trial,
    VariantSummary,
    calibration_scores,
    correct,
    find,
    headlines,
    heatmap_axes,
    job_expect,
    safe_abort,
    sweep_boundaries,
)
from squeeze_onboard.model import entrance_centring_limit_m
from squeeze_onboard.settings.loader import load_yaml_mapping
from squeeze_onboard.sim.world import load_world
from squeeze_onboard.sim_config import load_vehicle

NOT_RUN = "not run"
PAPER_SIM_ERROR_FLOOR_M = 1e-4  # paper_sim.png's log axis clips |x - x_d| here
FIGURES = ("trajectories_3d.png", "yaw.png", "arm_angles.png", "paper_sim.png", "envelope_heatmap.png")


def _fmt(x: float | None, digits: int = 2, scale: float = 1.0) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "n/a"
    return f"{x * scale:.{digits}f}"


def _deg(x: float | None, digits: int = 1) -> str:
    return _fmt(x, digits, 180.0 / math.pi)


def _rate(p: Proportion) -> str:
    if not p.trials:
        return "n/a"
    return f"{p.successes}/{p.trials} ({100 * p.rate:.0f} %, 95 % CI {100 * p.low:.0f}-{100 * p.high:.0f} %)"


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    out += ["| " + " | ".join(row) + " |" for row in rows]
    return [*out, ""]


def _variant_rows(summaries: Sequence[VariantSummary], experiment: str) -> list[list[str]]:
    rows = []
    for s in summaries:
        if s.experiment != experiment or s.point:
            continue
        m = s.means
        rows.append(
            [
                s.variant,
                _rate(s.success),
                _fmt(m.get("height_loss_m")),
                _fmt(m.get("interaction_time_s")),
                _fmt(m.get("stall_time_s"), 1),
                _deg(m.get("yaw_change_rad")),
                _deg(m.get("peak_yaw_deviation_rad")),
                _deg(m.get("peak_fold_rad")),
                _fmt(m.get("contact_episodes"), 1),
                _fmt(m.get("peak_contact_force_n"), 1),
                _fmt(m.get("final_position_error_m")),
                str(s.errors) if s.errors else "",
            ]
        )
    return rows


VARIANT_HEADER = (
    "variant",
    "success",
    "height loss [m]",
    "interaction [s]",
    "wedged [s]",
    "yaw change [deg]",
    "peak yaw dev. [deg]",
    "peak fold [deg]",
    "contact episodes",
    "peak force [N]",
    "final error [m]",
    "job errors",
)

SECTIONS: tuple[tuple[str, str, str], ...] = (
    ("rigid", "SQUEEZE vs the rigid variant (gap)", "A rigid 0.41 m frame must fail the 0.30 m gap."),
    (
        "controller_flight",
        "Adaptive vs standard attitude controller (passageway)",
        "control.adaptive=false flies the paper's standard controller with the unfolded J, in "
        "flights.controller_mode (the mode that runs eq. (control_tau) with J(beta)).",
    ),
    ("admittance", "Yaw admittance on vs off", "Eq. (admittance) outer loop engaged or not."),
    (
        "modes",
        "Control modes of the app",
        "px4: position set-points; attitude: R_d + thrust; "
        "squeeze-firmware: torque + thrust to eq. (control_tau).",
    ),
    (
        "geometry_updates",
        "Geometry updates to PX4 on vs off (px4 mode, passageway)",
        "CA_ROTOR*_P* and MC_*RATE_K pushed as the arms fold, or not.",
    ),
    ("improvement", "Beyond the paper: the app's improvement", ""),
)


def render_markdown(
    params: EvaluationParams,
    trials: Sequence[Trial],
    records: Mapping[str, FlightRecord],
    summaries: Sequence[VariantSummary],
    *,
    mode: str,
    figures: Sequence[str],
    generated: str,
    command: str = "tools/evaluate.py --write-docs",
    draws: str = "tuning",
) -> str:
    """The whole RESULTS.md as text; ``command`` is how it was produced (printed at the top), ``draws``
    the draw set its randomised experiments flew (named in the header)."""
    paper = params.paper
    lines = [
        "# Evaluation results",
        "",
        f"Generated by `{command}` ({mode} mode) on {generated}; "
        f"{len(records)} of {len({t.job.key for t in trials})} jobs have a record. "
        "How each number is defined: docs/EVALUATION.md. Do not edit by hand.",
        "",
        draws_header(params, draws),
        "",
        *(
            [
                "Quick mode flies one seed per variant: each row is one flight, an example rather than a "
                "rate; flights are real-time two-process runs, so a rerun of the same job varies a little.",
                "",
            ]
            if mode == "quick"
            else []
        ),
        "## The paper's two flights (section V)",
        "",
    ]
    gap = find(summaries, "paper_flights", "gap")
    pas = find(summaries, "paper_flights", "passageway")

    def col(s: VariantSummary | None, name: str, fmt: str = "m") -> str:
        if s is None or not s.success.trials:
            return NOT_RUN
        v = s.means.get(name)
        return _deg(v) if fmt == "deg" else _fmt(v, 1 if fmt == "n" else 2)

    rows = [
        [
            "obstacle",
            f"gap {paper.gap_width_m:.2f} m (vehicle {paper.vehicle_width_m:.2f} m)",
            "",
            f"passageway {paper.passageway_width_m:.2f} m x {paper.passageway_length_m:.1f} m",
            "",
        ],
        [
            "success",
            "yes",
            _rate(gap.success) if gap else NOT_RUN,
            "yes",
            _rate(pas.success) if pas else NOT_RUN,
        ],
        [
            "height loss [m]",
            f"~{paper.gap_height_loss_m:.2f}",
            col(gap, "height_loss_m"),
            f"~{paper.passageway_height_loss_m:.2f}",
            col(pas, "height_loss_m"),
        ],
        [
            "interaction time [s]",
            f"~{paper.gap_interaction_time_s:.1f}",
            col(gap, "interaction_time_s"),
            f"~{paper.passageway_interaction_time_s:.1f}",
            col(pas, "interaction_time_s"),
        ],
        [
            "yaw change [deg]",
            "visible (Fig. 9b)",
            col(gap, "yaw_change_rad", "deg"),
            "visible (Fig. 10b)",
            col(pas, "yaw_change_rad", "deg"),
        ],
        [
            "final desired yaw [deg]",
            "follows yaw",
            col(gap, "final_desired_yaw_rad", "deg"),
            "follows yaw",
            col(pas, "final_desired_yaw_rad", "deg"),
        ],
        [
            "peak arm fold [deg]",
            "not given",
            col(gap, "peak_fold_rad", "deg"),
            "not given",
            col(pas, "peak_fold_rad", "deg"),
        ],
        [
            "contact episodes",
            "not given",
            col(gap, "contact_episodes", "n"),
            "not given",
            col(pas, "contact_episodes", "n"),
        ],
        [
            "peak contact force [N]",
            "not given",
            col(gap, "peak_contact_force_n", "n"),
            "not given",
            col(pas, "peak_contact_force_n", "n"),
        ],
        [
            "final position error [m]",
            "reaches target",
            col(gap, "final_position_error_m"),
            "reaches target",
            col(pas, "final_position_error_m"),
        ],
    ]
    lines += _table(["", "paper: gap", "ours: gap", "paper: passageway", "ours: passageway"], rows)
    speeds = {
        name: _leg_speeds(world)
        for name, world in (
            ("gap", params.flights.gap_world),
            ("passageway", params.flights.passageway_world),
        )
    }
    lines += [
        f"Mode `{params.flights.baseline_mode}`; mean over the seeds flown. The missions fly their legs at "
        + ", ".join(f"{s} m/s ({n})" for n, s in speeds.items() if s)
        + "; the paper gives no speed (1 m of passageway in about 1 s suggests about 1 m/s), so our "
        "interaction times scale with 1/speed and are not the paper's.",
        "",
    ]

    lines += _paper_sim_section(params, trials, records, summaries)

    for exp, title, note in SECTIONS:
        rows = _variant_rows(summaries, exp)
        lines += [f"## {title}", ""]
        if note:
            lines += [note, ""]
        if exp == "improvement" and params.flights.improvement_name:
            sim_cal = params.flights.improvement_sim
            lines += [
                f"Improvement: {params.flights.improvement_name} (`{' '.join(params.flights.improvement)}`)"
                + (f", flown in the calibrated simulator (`{' '.join(sim_cal)}`)" if sim_cal else "")
                + "; `paper` is the paper's set-up in the same simulator. docs/APP.md explains each part.",
                "",
            ]
        lines += _table(VARIANT_HEADER, rows) if rows else [NOT_RUN + ".", ""]

    failed = [
        r
        for r in records.values()
        if r.job.kind == "flight" and (r.status != "ok" or (r.metrics is not None and not correct(r)))
    ]
    if failed:
        lines += [
            "## Failed flights",
            "",
            "What the launcher or the runner said, per failed flight (logs: `RESULTS/work/KEY/`).",
            "",
        ]
        rows = []
        for r in sorted(failed, key=lambda r: r.job.describe()):
            why = (
                r.error.splitlines()[0]
                if r.status != "ok"
                else "; ".join(
                    dict.fromkeys(x for x in (*_why(r, params).split("; "), *r.notes.split("; ")) if x)
                )
            )
            rows.append([f"`{r.key}`", r.job.describe(), why.replace("|", "/")])
        lines += _table(["key", "job", "why"], rows)
    lines += _envelope_section(params, summaries)
    lines += _wide_section(params, summaries, draws)
    lines += _same_draws_lines(params, trials, records)
    lines += _nominal_by_dimension(params, trials, records)
    lines += _calibration_section(params, summaries)
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{Path(f).stem}](figures/{Path(f).name})" for f in figures]
        lines += [""]
    return "\n".join(lines).rstrip() + "\n"


def _paper_sim_section(
    params: EvaluationParams,
    trials: Sequence[Trial],
    records: Mapping[str, FlightRecord],
    summaries: Sequence[VariantSummary],
) -> list[str]:
    """The paper's simulation as its figure reads: |x - x_d| over time per controller until it diverges,
    when it diverged and why; no ratio (a run stopped at divergence measures the bound)."""
    p = params.paper_sim
    title = "## Adaptive vs standard controller under persistent morphing (paper IV-A, Fig. sim_control)"
    lines = [title, ""]
    ran = [
        (c, s)
        for c in p.controllers
        if (s := find(summaries, "controller_sim", c)) is not None
        and s.records > s.errors
        and "diverged" in s.means
    ]
    if not ran:
        return [*lines, f"{NOT_RUN} (needs {p.module_path}).", ""]
    lines += [
        f"{p.module_path}: arms held folded, up to {p.duration_s:g} s. A run stops when it diverges: "
        f"|x - x_d| past {p.divergence_position_error_m:g} m, a tilt past {p.divergence_tilt_deg:g} deg or a "
        "non-finite state. |x - x_d| [m] (figure: paper_sim.png):",
        "",
    ]

    error_at_name = load_tool_module(p.module_path).error_at_name  # the tool names its metrics

    def at(s: VariantSummary, when: float) -> str:
        v = s.means.get(error_at_name(when))
        if v is not None and not math.isnan(v):
            return f"{v:#.3g}"
        return "diverged" if s.means["diverged"] > 0.0 and when > s.means["diverged_at_s"] else "not reached"

    def end(s: VariantSummary) -> str:
        return f"{s.means['simulated_s']:.2f}" + (" (diverged)" if s.means["diverged"] > 0.0 else "")

    def after_settle(s: VariantSummary) -> str:
        v = s.means.get("position_error_max_after_settle_m")
        if v is not None and not math.isnan(v):
            return f"{v:#.3g}"
        return "diverged" if s.means["diverged"] > 0.0 else "not reached"

    rows = [[f"t = {when:g} s", *(at(s, when) for _, s in ran)] for when in p.report_times_s]
    rows += [
        ["end of the run [s]", *(end(s) for _, s in ran)],
        ["at its end", *(f"{s.means['position_error_end_m']:#.3g}" for _, s in ran)],
        [f"largest from {p.settle_s:g} s on", *(after_settle(s) for _, s in ran)],
        [
            "attitude error max [deg] (until its end)",
            *(f"{s.means['attitude_error_max_deg']:.1f}" for _, s in ran),
        ],
    ]
    lines += _table(["time", *(c for c, _ in ran)], rows)
    for ctrl, s in ran:
        record = _first_flight(trials, records, "controller_sim", ctrl)
        lines.append(f"- {_paper_sim_verdict(params, ctrl, s, record)}")
    h = headlines(params, summaries)
    if "paper_sim_adaptive_beats_standard" in h:
        lines.append(
            "- Regression check: the adaptive controller "
            + ("beats" if h["paper_sim_adaptive_beats_standard"] > 0.0 else "does NOT beat")
            + " the standard one (it does not diverge; the standard one diverges or ends farther from x_d)."
        )
    return [
        *lines,
        "",
        "The paper: for a short distance the standard controller does not deviate much; when the morphing "
        "persists it deviates significantly, whereas the adaptive controller tracks accurately.",
        "",
    ]


def _paper_sim_verdict(
    params: EvaluationParams, ctrl: str, s: VariantSummary, record: FlightRecord | None
) -> str:
    """One sentence per controller: when it diverged and why, or how closely it tracked after settle."""
    err_end = s.means["position_error_end_m"]
    if s.means["diverged"] > 0.0:
        reason = record.notes.removeprefix("diverged: ") if record is not None and record.notes else ""
        return (
            f"The {ctrl} controller diverges at t = {s.means['diverged_at_s']:.2f} s: "
            + (reason or f"|x - x_d| = {err_end:.3g} m")
            + "."
        )
    after = s.means.get("position_error_max_after_settle_m")
    if after is None or math.isnan(after):
        return (
            f"The {ctrl} controller does not diverge in {s.means['simulated_s']:.1f} s; "
            f"it ends {err_end:.3g} m from x_d."
        )
    return (
        f"The {ctrl} controller does not diverge and tracks within {after:.3g} m after settle "
        f"(from {params.paper_sim.settle_s:g} s on; {err_end:.3g} m at {s.means['simulated_s']:.1f} s)."
    )


def draws_header(params: EvaluationParams, draws: str) -> str:
    """The report's line naming the draw set (docs/EVALUATION.md, "Tuning and held-out draws")."""
    seed = params.draws.get(draws).seed
    if draws == "heldout":
        return (
            f"**Draw set: held-out (seed {seed}).** These randomised draws are flown once, for this report, "
            "after each change was adopted on the tuning draws; no decision may be taken on them. Only the "
            "randomised experiments fly on them, and the calibrated simulator's comparison (\"the app's "
            "improvement\") on the set's seeds."
        )
    return (
        f"Draw set: tuning (seed {seed}): the draws changes are judged on (in-sample); the held-out "
        "numbers, if any, are in a report of their own (`--draws heldout`)."
    )


def _wide_section(params: EvaluationParams, summaries: Sequence[VariantSummary], draws: str) -> list[str]:
    """The wide envelope and its narrow extra (openings narrower than the folded frame: safe aborts)."""
    env = params.wide
    lines = [f"## The wide envelope ({draws} draws)", ""]
    app = find(summaries, "envelope_wide", "app")
    if app is None or not app.success.trials:
        lines += [f"Wide envelope: {NOT_RUN}.", ""]
    else:
        try:
            from squeeze_onboard.evaluation.suite import shipped_vehicle_widths

            folded, unfolded = shipped_vehicle_widths()
            width = f"{folded + env.width_over_folded_m:.3f} to {unfolded:.3f} m"
        except ConfigError:
            width = "from the folded to the unfolded width"
        lines += [
            f"Worlds {', '.join(env.worlds)}; modes {', '.join(env.modes)}; width {width}; passage length "
            f"{env.length_m[0]:g} to {env.length_m[1]:g} m; entrance {env.entrance_distance_m[0]:g} to "
            f"{env.entrance_distance_m[1]:g} m away; axis turned {env.axis_yaw_deg[0]:g} to "
            f"{env.axis_yaw_deg[1]:g} deg; lateral offset {env.lateral_offset_m[0]:g} to "
            f"{env.lateral_offset_m[1]:g} m; approach yaw {env.approach_yaw_deg[0]:g} to "
            f"{env.approach_yaw_deg[1]:g} deg; speed {env.speed_m_s[0]:g} to {env.speed_m_s[1]:g} m/s; "
            f"friction {env.friction[0]:g} to {env.friction[1]:g}; mocap noise {env.mocap_noise_m[0]:g} to "
            f"{env.mocap_noise_m[1]:g} m, latency {env.mocap_latency_s[0]:g} to "
            f"{env.mocap_latency_s[1]:g} s.",
            "",
            f"The app as recommended: **{_rate(app.success)}**; through to the goal however long wedged: "
            f"{_rate(app.reached) if app.reached is not None else NOT_RUN}; the goal is >= "
            f"{100 * params.envelope.goal_success_rate:.0f} % (its 95 % lower bound: "
            f"{100 * app.success.low:.1f} %).",
            "",
        ]
        lines += _table(VARIANT_HEADER, _variant_rows(summaries, "envelope_wide"))
    narrow = find(summaries, "envelope_narrow", "app")
    if narrow is not None and narrow.success.trials:
        lines += [
            f"Openings {env.narrow_below_folded_m[0]:g} to {env.narrow_below_folded_m[1]:g} m narrower "
            "than the folded frame, where the correct outcome is a safe abort (no crash, not through, the "
            f"app exits as aborted, the vehicle ends on the floor): **{_rate(narrow.success)}** safe aborts.",
            "",
        ]
    return lines


def _leg_speeds(world: str) -> str:
    """The leg speeds [m/s] of the world's mission file, for the report's caption ("" if unreadable)."""

    try:
        data = load_yaml_mapping(repo_root() / "config" / "missions" / f"{world}.yaml")
    except ConfigError:
        return ""
    speeds = sorted({float(s["speed_m_s"]) for s in data.get("segments") or () if "speed_m_s" in s})
    return "/".join(f"{v:g}" for v in speeds)


def _why(record: FlightRecord, params: EvaluationParams) -> str:
    m = record.metrics
    if m is None:
        return "no metrics"
    if job_expect(record.job) == "abort":
        values = dict(record.values)
        status = values.get(APP_EXIT_STATUS_VALUE)
        aborts = (
            ("crashed", m.crashed),
            ("went through an opening narrower than the folded frame", m.passed_obstacle),
            (
                f"app exit status {status if status is None else int(status)}, not aborted",
                not safe_abort(record)
                and not m.crashed
                and not m.passed_obstacle
                and values.get(ENDED_ON_GROUND_VALUE) == 1.0,
            ),
            ("did not end on the floor", values.get(ENDED_ON_GROUND_VALUE) != 1.0),
        )
        return "; ".join(text for text, bad in aborts if bad)
    checks = (
        ("crashed", m.crashed),
        ("flew over the obstacle", m.flew_over),
        ("did not get through", not m.passed_obstacle),
        (f"wedged {m.stall_time_s:.1f} s", m.stall_time_s > params.metrics.max_stall_s),
        (
            f"final position error {m.final_position_error_m:.2f} m",
            m.final_position_error_m > params.metrics.goal_radius_m,
        ),
    )
    return "; ".join(text for text, bad in checks if bad)


def _envelope_section(params: EvaluationParams, summaries: Sequence[VariantSummary]) -> list[str]:
    env = params.envelope
    lines = ["## The nominal envelope (Monte Carlo, a tuning envelope)", ""]
    dims = ", ".join(
        f"{d.name} {d.nominal_low:g} to {d.nominal_high:g} {d.unit}".rstrip()
        for d in env.dimensions
        if d.nominal_high > d.nominal_low
    )
    nom = find(summaries, "envelope_nominal", "nominal")
    if nom is None or not nom.success.trials:
        lines += [f"Nominal envelope: {NOT_RUN}.", ""]
    else:
        verdict = (
            "meets"
            if nom.success.low >= env.goal_success_rate
            else ("is consistent with" if nom.success.high >= env.goal_success_rate else "misses")
        )
        improvement = params.flights.improvement
        who = f"the app with its improvement (`{' '.join(improvement)}`)" if improvement else "the app"
        lines += [
            f"Nominal envelope ({env.world}; {dims or 'no randomised dimension'}), {who}: "
            f"**{_rate(nom.success)}**; the goal is >= {100 * env.goal_success_rate:.0f} % (the issue asks "
            f"for it over >= 200 flights; {nom.success.trials} flown here): the 95 % interval {verdict} it.",
            "",
        ]
        if nom.reached is not None:
            lines += [
                f"Through to the goal without a crash, however long wedged on the way: "
                f"{_rate(nom.reached)} (success also needs wedged <= {params.metrics.max_stall_s:g} s).",
                "",
            ]
    paper = find(summaries, "envelope_nominal", "paper")
    if paper is not None and paper.success.trials:
        reached = f"; through to the goal {_rate(paper.reached)}" if paper.reached is not None else ""
        lines += [
            f"The paper's set-up on the first {paper.success.trials} of the same draws: "
            f"**{_rate(paper.success)}**{reached}.",
            "",
        ]
    if nom is not None or paper is not None:
        rows = _variant_rows(summaries, "envelope_nominal")
        lines += _table(VARIANT_HEADER, rows) if rows else []
    bounds = sweep_boundaries(params, summaries)
    if bounds:
        rows = []
        for d in env.dimensions:
            if d.name not in bounds:
                continue
            pts = sorted(
                (dict(s.point)[d.name], s)
                for s in summaries
                if s.experiment == "envelope_sweep" and s.variant == d.name
            )
            cells = ", ".join(f"{v:g}: {s.success.successes}/{s.success.trials}" for v, s in pts)
            b = bounds[d.name]
            rows.append([d.name, d.unit, cells, "beyond sweep" if b is None else f"{b:.3g}"])
        lines += [
            f"One-at-a-time sweeps (success below {100 * env.boundary_rate:.0f} % marks the boundary):",
            "",
        ]
        lines += _table(["dimension", "unit", "value: successes/flights", "boundary"], rows)
    else:
        lines += [f"Boundary sweeps: {NOT_RUN}.", ""]
    lines += _centring_limit_lines(params, bounds)
    return lines


@dataclass(frozen=True, slots=True)
class SameDraws:
    """Two variants of the nominal Monte Carlo on the draws both flew."""

    flights: int
    variant: Proportion
    improvement: Proportion
    gained: int  # draws the variant got through and the improvement did not
    lost: int


def _nominal_flown(
    trials: Sequence[Trial], records: Mapping[str, FlightRecord], variants: Sequence[str]
) -> list[tuple[Trial, FlightMetrics]]:
    """The nominal Monte Carlo's trials of ``variants`` that have a scored record."""
    return [
        (t, rec.metrics)
        for t in trials
        if t.experiment == "envelope_nominal"
        and t.variant in variants
        and (rec := records.get(t.job.key)) is not None
        and rec.metrics is not None
    ]


def _same_draws(
    trials: Sequence[Trial], records: Mapping[str, FlightRecord], variant: str
) -> SameDraws | None:
    outcome: dict[str, dict[int, bool]] = {"nominal": {}, variant: {}}
    for t, metrics in _nominal_flown(trials, records, tuple(outcome)):
        outcome[t.variant][t.job.seed] = metrics.success
    seeds = sorted(set(outcome[variant]) & set(outcome["nominal"]))
    if not seeds:
        return None
    ours, base = outcome[variant], outcome["nominal"]
    return SameDraws(
        len(seeds),
        wilson_interval(sum(ours[s] for s in seeds), len(seeds)),
        wilson_interval(sum(base[s] for s in seeds), len(seeds)),
        sum(ours[s] and not base[s] for s in seeds),
        sum(base[s] and not ours[s] for s in seeds),
    )


def _same_draws_lines(
    params: EvaluationParams, trials: Sequence[Trial], records: Mapping[str, FlightRecord]
) -> list[str]:
    """The paper's set-up and the candidate beside the improvement on the same draws (they fly only the
    first ones), with the draws each gained and lost."""
    f = params.flights
    lines = []
    for variant in ("paper", "candidate"):
        same = _same_draws(trials, records, variant)
        if same is None:
            continue
        if variant == "paper":
            who = "The paper's set-up"
        else:
            name = f" ({f.candidate_name})" if f.candidate_name else ""
            app = f"`{' '.join(f.candidate)}` on top of the improvement" if f.candidate else "the improvement"
            where = f" in the simulator with `{' '.join(f.candidate_sim)}`" if f.candidate_sim else ""
            who = f"Candidate under trial{name}, {app}{where},"
        lines += [
            f"{who} on the {same.flights} draws both flew: **{_rate(same.variant)}** against the "
            f"improvement's {_rate(same.improvement)} (draws: {same.gained} gained, {same.lost} lost).",
            "",
        ]
    return lines


NOMINAL_BINS = 5  # bins over each randomised dimension's nominal range in the nominal draws' tables


def _nominal_by_dimension(
    params: EvaluationParams, trials: Sequence[Trial], records: Mapping[str, FlightRecord]
) -> list[str]:
    """Success of the nominal draws binned along each randomised dimension (symmetric ranges by
    magnitude): where in the envelope the failures sit, e.g. the geometric lateral limit."""
    env = params.envelope
    variants = ("nominal", "paper", "candidate")
    flown = _nominal_flown(trials, records, variants)
    if not flown:
        return []
    lines: list[str] = []
    for dim in env.dimensions:
        if dim.nominal_high <= dim.nominal_low:
            continue
        symmetric = math.isclose(dim.nominal_low, -dim.nominal_high)
        low = 0.0 if symmetric else dim.nominal_low
        width = (dim.nominal_high - low) / NOMINAL_BINS
        counts = {(v, b): [0, 0] for v in variants for b in range(NOMINAL_BINS)}
        for t, metrics in flown:
            value = dict(t.point).get(dim.name, low)
            value = abs(value) if symmetric else value
            cell = counts[(t.variant, min(max(int((value - low) / width), 0), NOMINAL_BINS - 1))]
            cell[0] += int(metrics.success)
            cell[1] += 1
        rows = []
        shown = [v for v in variants if any(counts[(v, b)][1] for b in range(NOMINAL_BINS))]
        for b in range(NOMINAL_BINS):
            cells = [_rate(wilson_interval(*counts[(v, b)])) for v in shown]
            rows.append([f"{low + b * width:.3g} to {low + (b + 1) * width:.3g}", *cells])
        label = f"|{dim.name}|" if symmetric else dim.name
        unit = f" [{dim.unit}]" if dim.unit else ""
        heads = {"nominal": "the app (improvement)", "paper": "the paper's set-up", "candidate": "candidate"}
        lines += [
            f"The nominal draws by {label}{unit} (the other dimensions drawn as above):",
            "",
            *_table([f"{label}{unit}", *(heads[v] for v in shown)], rows),
        ]
    return lines


def _centring_limit_lines(params: EvaluationParams, bounds: Mapping[str, float | None]) -> list[str]:
    """The lateral tolerance the frame's geometry predicts, beside the measured lateral boundary."""
    env = params.envelope
    try:
        vehicle = load_vehicle(repo_root() / "config" / "squeeze.yaml")
        span = obstacle_span_of(load_world(env.world))
    except ConfigError:
        return []
    width = span.east_max_m - span.east_min_m
    limit = entrance_centring_limit_m(vehicle, width) if math.isfinite(width) else None
    if limit is None:
        return []
    name = env.lateral_dimension
    measured = bounds.get(name) if name else None
    beside = f"; the measured `{name}` boundary is {measured:.3g} m" if measured is not None else ""
    return [
        f"Geometry: in the {width:.3g} m opening an unfolded guard ring's centre (l = "
        f"{vehicle.arm_length_m:g} m from the hinges) is behind its wall end once the approach is more than "
        f"w/2 - l = **{limit:.3f} m** off-centre (`model.geometry.entrance_centring_limit_m`); beyond it "
        f"that arm folds fully while the far ring is pushed aside into the opening, the entrance "
        f"wedge{beside}.",
        "",
    ]


def _calibration_section(params: EvaluationParams, summaries: Sequence[VariantSummary]) -> list[str]:
    lines = ["## Calibration of the simulator against the paper's height losses", ""]
    rows = calibration_scores(params, summaries)
    if not rows:
        return [*lines, f"{NOT_RUN}.", ""]
    p = params.paper
    lines += [
        f"Grid over contact friction, contact stiffness and near-wall thrust loss, flown in mode "
        f"`{params.flights.baseline_mode}`; sorted by RMS distance to the paper's "
        f"{p.gap_height_loss_m:.2f} m (gap) and "
        f"{p.passageway_height_loss_m:.2f} m (passageway).",
        "",
    ]
    table = [
        [
            _fmt(r.get("friction"), 2),
            _fmt(r.get("stiffness_n_m"), 0),
            _fmt(r.get("wall_thrust_loss"), 2),
            _fmt(r.get("gap_height_loss_m")),
            _fmt(r.get("passageway_height_loss_m")),
            _fmt(r.get("rms_error_m"), 3),
        ]
        for r in rows
    ]
    return lines + _table(
        [
            "friction",
            "stiffness [N/m]",
            "wall thrust loss",
            "gap loss [m]",
            "passageway loss [m]",
            "RMS to paper [m]",
        ],
        table,
    )


# --- figures -----------------------------------------------------------------------------------------
def _first_flight(
    trials: Sequence[Trial], records: Mapping[str, FlightRecord], experiment: str, variant: str
) -> FlightRecord | None:
    for t in trials:
        if t.experiment == experiment and t.variant == variant:
            r = records.get(t.job.key)
            if r is not None and r.status == "ok" and r.series:
                return r
    return None


def _paper_sim_figure(
    params: EvaluationParams, sim_records: Sequence[tuple[str, FlightRecord]], out_dir: Path
) -> Path:
    """paper_sim.png: |x - x_d| against time per controller (log axis), each divergence marked."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for ctrl, rec in sim_records:
        t, err = rec.series["time_s"], rec.series["position_error_m"]
        (line,) = ax.semilogy(t, [max(e, PAPER_SIM_ERROR_FLOOR_M) for e in err], label=ctrl)
        diverged_at = dict(rec.values).get("diverged_at_s")
        if diverged_at is not None and not math.isnan(diverged_at):
            ax.axvline(diverged_at, color=line.get_color(), lw=0.8, ls=":")
            ax.plot([t[-1]], [max(err[-1], PAPER_SIM_ERROR_FLOOR_M)], "x", color=line.get_color(), ms=8,
                    label=f"{ctrl} diverged, t = {diverged_at:.2f} s")
    ax.axhline(params.paper_sim.divergence_position_error_m, color="k", lw=0.6, ls="--",
               label="divergence bound")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|x - x_d| [m]")
    ax.set_title("paper IV-A simulation: persistent morphing")
    ax.legend(loc="best", fontsize=8)
    ax.grid(True, lw=0.3)
    fig.tight_layout()
    path = out_dir / "paper_sim.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_figures(
    params: EvaluationParams,
    trials: Sequence[Trial],
    records: Mapping[str, FlightRecord],
    summaries: Sequence[VariantSummary],
    out_dir: Path,
) -> list[str]:
    """Write the PNGs that have data; return their paths."""
    from squeeze_onboard.extras import require

    matplotlib = require("matplotlib", "eval", "the evaluation's figures")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from squeeze_onboard.demo.plots import draw_trajectory_3d
    from squeeze_onboard.evaluation.runners import job_world

    out_dir.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:  # a figure without data this time must not linger from an older run
        (out_dir / name).unlink(missing_ok=True)
    written: list[str] = []
    candidates = [
        (name, _first_flight(trials, records, "paper_flights", name)) for name in ("gap", "passageway")
    ]
    flights: list[tuple[str, FlightRecord]] = [(n, r) for n, r in candidates if r is not None]
    if flights:
        fig = plt.figure(figsize=(5.0 * len(flights), 4.2))
        for i, (name, rec) in enumerate(flights, start=1):
            ax = fig.add_subplot(1, len(flights), i, projection="3d")
            s = rec.series
            draw_trajectory_3d(
                ax, job_world(rec.job), (s["east_m"], s["north_m"], [-d for d in s["down_m"]]), "SQUEEZE CG"
            )
            m = rec.metrics
            loss = "" if m is None else f", height loss {m.height_loss_m:.2f} m"
            ax.set_title(f"{name}{loss}")
        fig.tight_layout()
        path = out_dir / "trajectories_3d.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))

        fig, axes = plt.subplots(len(flights), 1, figsize=(6.4, 2.6 * len(flights)), squeeze=False)
        for ax, (name, rec) in zip(axes[:, 0], flights, strict=True):
            s = rec.series
            ax.plot(s["time_s"], [math.degrees(y) for y in s["yaw_rad"]], label="yaw")
            if "desired_yaw_rad" in s:
                ax.plot(
                    s["time_s"], [math.degrees(y) for y in s["desired_yaw_rad"]], "--", label="desired yaw"
                )
            ax.set_ylabel("yaw [deg]")
            ax.set_title(name)
            ax.legend(loc="best")
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        path = out_dir / "yaw.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))

        fig, axes = plt.subplots(len(flights), 1, figsize=(6.4, 2.6 * len(flights)), squeeze=False)
        for ax, (name, rec) in zip(axes[:, 0], flights, strict=True):
            s = rec.series
            ax.plot(s["time_s"], [math.degrees(b) for b in s["beta1_rad"]], label="beta1 (arm 2)")
            ax.plot(s["time_s"], [math.degrees(b) for b in s["beta2_rad"]], label="beta2 (arm 4)")
            ax.set_ylabel("arm angle [deg]")
            ax.set_title(name)
            ax.legend(loc="best")
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        path = out_dir / "arm_angles.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))

    sims = [
        (ctrl, _first_flight(trials, records, "controller_sim", ctrl))
        for ctrl in params.paper_sim.controllers
    ]
    sim_records = [(c, r) for c, r in sims if r is not None and "position_error_m" in r.series]
    if sim_records:
        written.append(str(_paper_sim_figure(params, sim_records, out_dir)))

    cells = [s for s in summaries if s.experiment == "envelope_heatmap" and s.success.trials]
    if cells:
        dx, xs, dy, ys = heatmap_axes(params)
        import numpy as np

        grid = np.full((len(ys), len(xs)), np.nan)
        for cell in cells:
            pt = dict(cell.point)
            ix = int(np.argmin([abs(x - pt[dx.name]) for x in xs]))
            iy = int(np.argmin([abs(y - pt[dy.name]) for y in ys]))
            grid[iy, ix] = 100.0 * cell.success.rate
        fig, ax = plt.subplots(figsize=(5.6, 4.4))
        im = ax.imshow(
            grid,
            origin="lower",
            aspect="auto",
            cmap="RdYlGn",
            vmin=0,
            vmax=100,
            extent=(xs[0], xs[-1], ys[0], ys[-1]),
        )
        fig.colorbar(im, ax=ax, label="success [%]")
        ax.set_xlabel(f"{dx.name} [{dx.unit}]")
        ax.set_ylabel(f"{dy.name} [{dy.unit}]")
        ax.set_title(f"success over the envelope ({params.envelope.world})")
        fig.tight_layout()
        path = out_dir / "envelope_heatmap.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(str(path))
    return written
