"""Settings of the evaluation suite (config/evaluation.yaml): paper figures, variants, envelope, tolerances.

Override strings (``key.path=value``) are passed verbatim to the app (``--set``) or the simulator
(``--set``); a sweep dimension writes its value into its ``template`` at ``{value}``, in the unit of the
key it sets (so a ``*_deg`` key takes degrees: that is the other program's config edge, not ours).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.evaluation.envelopes import DrawSets, WideEnvelope
from squeeze_onboard.evaluation.metrics import MetricParams
from squeeze_onboard.settings.loader import build_dataclass, field_spec, load_yaml_mapping

SCHEMA_VERSION = 1


@dataclass(frozen=True, slots=True)
class PaperFigures:
    """What section V reports, printed beside our numbers."""

    gap_width_m: float = field_spec(0.30, unit="m", min=0.0, doc="V-B: beams 30 cm apart")
    vehicle_width_m: float = field_spec(0.41, unit="m", min=0.0, doc="II/V-B: guard tip to guard tip")
    folded_width_m: float = field_spec(0.28, unit="m", min=0.0, doc="II: folded width")
    gap_height_loss_m: float = field_spec(
        0.30, unit="m", min=0.0, doc="V-B: 'loss of height by approximately 30 cm'"
    )
    gap_interaction_time_s: float = field_spec(
        0.8, unit="s", min=0.0, doc="V-B: 'lasts for about 0.8 seconds'"
    )
    passageway_width_m: float = field_spec(0.29, unit="m", min=0.0, doc="V-C: 29 cm wide")
    passageway_length_m: float = field_spec(1.0, unit="m", min=0.0, doc="V-C: two 1 m acrylic sheets")
    passageway_height_loss_m: float = field_spec(0.15, unit="m", min=0.0, doc="V-C: 'lost height by 15 cm'")
    passageway_interaction_time_s: float = field_spec(
        1.0, unit="s", min=0.0, doc="V-C: 'remains in the passageway for 1 second'"
    )


@dataclass(frozen=True, slots=True)
class FlightDefaults:
    """How a flight job is flown: worlds, the modes compared, and the overrides of each variant."""

    gap_world: str = field_spec("gap", doc="config/worlds/gap.yaml: the paper's V-B set-up")
    passageway_world: str = field_spec(
        "passageway", doc="config/worlds/passageway.yaml: the paper's V-C set-up"
    )
    baseline_mode: str = field_spec(
        "px4", doc="mode of the headline flights: the app's default; experiment 'modes' flies every mode"
    )
    controller_mode: str = field_spec(
        "squeeze-firmware",
        doc="mode of the adaptive-vs-standard flights: the one that runs eq. (control_tau) with J(beta)",
    )
    modes: tuple[str, ...] = field_spec(("px4", "attitude", "squeeze-firmware"), doc="control.mode values")
    mode_key: str = field_spec("control.mode", doc="the app key that selects the mode")
    standard_controller: tuple[str, ...] = field_spec(
        ("control.adaptive=false",), doc="app overrides: the paper's non-adaptive controller"
    )
    admittance_off: tuple[str, ...] = field_spec(
        ('mission:admittance="off"',), doc="app overrides: yaw admittance disabled"
    )
    geometry_updates_off: tuple[str, ...] = field_spec(
        ("geometry_updates.enabled=false",), doc="app overrides: no CA_ROTOR*/MC_*RATE_K pushes"
    )
    improvement: tuple[str, ...] = field_spec(
        (),
        doc="app overrides on top of the shipped set-up for the app's variants (empty: the app as shipped)",
    )
    improvement_name: str = field_spec("", doc="what the improvement is, for the report")
    paper_setup: tuple[str, ...] = field_spec(
        (),
        doc="app overrides that turn the shipped set-up into the paper's (variant paper, the calibration "
        "and the improvement experiment's paper side)",
    )
    candidate: tuple[str, ...] = field_spec(
        (),
        doc="app overrides on top of the improvement, under trial: the nominal Monte Carlo flies them on "
        "its first envelope.nominal_candidate_flights_* draws (variant candidate) before they join it",
    )
    candidate_sim: tuple[str, ...] = field_spec(
        (),
        doc="simulator overrides the candidate flies under: a model change under trial (its effect on the "
        "same draws is measured before it becomes the simulator's default)",
    )
    candidate_name: str = field_spec("", doc="what the candidate adds, for the report")
    candidate_revision: str = field_spec(
        "",
        doc="a label carried by the candidate's jobs (option 'revision', part of their keys; '': none): "
        "a job's key hashes its spec, not the code, so after a change to the app's code the same "
        "candidate is flown again under a new label instead of being answered from the store",
    )
    improvement_sim: tuple[str, ...] = field_spec(
        (),
        doc="simulator overrides the improvement experiment flies under (the calibrated simulator, where "
        "the paper's set-up loses the paper's height)",
    )
    timeout_s: float = field_spec(
        180.0, unit="s", min=1.0, doc="kill a flight after this: ~6x a 30 s mission"
    )
    series_points: int = field_spec(
        400, min=10, max=100000, doc="samples kept per series in a record: enough for a smooth plot"
    )
    seeds_quick: int = field_spec(1, min=1, doc="seeds per variant in quick mode (CI)")
    seeds_full: int = field_spec(5, min=1, doc="seeds per variant in full mode")


@dataclass(frozen=True, slots=True)
class Dimension:
    """One randomised or swept quantity of the envelope, written into override templates at ``{value}``.

    A quantity may need several keys on both sides (a lateral start offset moves the simulator's spawn
    point and the app's mission), hence lists of templates.
    """

    name: str = field_spec(doc="short name used in tables and the heat map")
    app: tuple[str, ...] = field_spec(
        (), doc="app override templates, e.g. mission.start_enu_m=[{value}, 0, 0.8]"
    )
    sim: tuple[str, ...] = field_spec(
        (), doc="simulator override templates, e.g. physics.contact_friction={value}"
    )
    unit: str = field_spec("", doc="unit of the value as written into the templates")
    nominal_low: float = field_spec(0.0, doc="nominal envelope lower bound (Monte Carlo draws uniformly)")
    nominal_high: float = field_spec(0.0, doc="nominal envelope upper bound")
    sweep: tuple[float, ...] = field_spec((), doc="values of the one-at-a-time boundary sweep")
    decreasing: bool = field_spec(False, doc="success is expected to drop as the value decreases (gap width)")

    def __post_init__(self) -> None:
        templates = self.app + self.sim
        if not templates:
            raise ConfigError(f"dimension {self.name!r}: needs at least one app or sim template")
        for t in templates:
            if "{value}" not in t or "=" not in t:
                raise ConfigError(f"dimension {self.name!r}: template must be key=...{{value}}..., got {t!r}")
        if self.nominal_high < self.nominal_low:
            raise ConfigError(f"dimension {self.name!r}: nominal_high < nominal_low")

    def overrides(self, value: float) -> tuple[list[str], list[str]]:
        """(app overrides, sim overrides) for one value."""
        text = f"{value:.6g}"
        return [t.replace("{value}", text) for t in self.app], [t.replace("{value}", text) for t in self.sim]


@dataclass(frozen=True, slots=True)
class EnvelopeParams:
    """Monte Carlo of the nominal envelope and one-at-a-time sweeps to find the boundary.

    The nominal envelope is a tuning envelope: its draws are the draw set's (``draws``; 20201, the
    tuning seed, gives the draws every adoption so far was judged on), and its sweeps and heat map fly
    the tuning seed only."""

    world: str = field_spec("passageway", doc="the issue's goal is stated for the passageway")
    nominal_flights_full: int = field_spec(200, min=1, doc="the issue's goal: >= 200 randomised flights")
    nominal_flights_quick: int = field_spec(2, min=0, doc="CI: exercise the path, not the statistics")
    nominal_paper_flights_full: int = field_spec(
        50,
        min=0,
        doc="with flights.improvement set, the nominal flights fly the app with it; the first this many "
        "draws are flown again with the paper's set-up, side by side",
    )
    nominal_paper_flights_quick: int = field_spec(0, min=0, doc="CI flies no paper-set-up envelope")
    nominal_candidate_flights_full: int = field_spec(
        0, min=0, doc="with flights.candidate set, the first this many draws fly the improvement plus it"
    )
    nominal_candidate_flights_quick: int = field_spec(0, min=0, doc="CI flies no candidate")
    sweep_flights_full: int = field_spec(10, min=1, doc="per sweep point: a +-25 % Wilson half-width at 50 %")
    sweep_flights_quick: int = field_spec(0, min=0, doc="CI runs no sweep")
    sweep_only: tuple[str, ...] = field_spec(
        (), doc="sweep only these dimensions (names from dimensions; empty: all), to afford a partial run"
    )
    goal_success_rate: float = field_spec(
        0.99, min=0.0, max=1.0, doc="the issue's goal over the nominal envelope"
    )
    boundary_rate: float = field_spec(
        0.5, min=0.0, max=1.0, doc="the boundary is where success falls below this"
    )
    dimensions: tuple[Dimension, ...] = field_spec((), doc="nominal ranges and sweeps")
    heatmap: tuple[str, str] = field_spec(
        ("lateral_offset", "yaw"), doc="two dimension names for the heat map"
    )
    lateral_dimension: str = field_spec(
        "lateral_offset",
        doc="the dimension whose sweep boundary the report sets beside the geometric centring limit "
        "(model.geometry.entrance_centring_limit_m); '' for none",
    )
    heatmap_points: int = field_spec(5, min=2, max=20, doc="grid points per heat-map axis (full mode)")
    heatmap_flights: int = field_spec(4, min=1, doc="flights per heat-map cell (full mode)")


@dataclass(frozen=True, slots=True)
class CalibrationParams:
    """Grid over the simulator's unknowns, scored against the paper's height losses."""

    friction_key: str = field_spec("physics.contact_friction", doc="sim key")
    friction: tuple[float, ...] = field_spec((0.1, 0.3, 0.6), doc="Coulomb coefficients tried")
    stiffness_key: str = field_spec("physics.contact_stiffness_n_m", doc="sim key")
    stiffness_n_m: tuple[float, ...] = field_spec(
        (1000.0, 3000.0), unit="N/m", doc="contact stiffnesses tried"
    )
    wall_loss_key: str = field_spec("physics.wall_thrust_loss", doc="sim key")
    wall_thrust_loss: tuple[float, ...] = field_spec(
        (0.0, 0.15, 0.3), doc="near-wall thrust-loss fractions tried"
    )
    quick_points: int = field_spec(0, min=0, doc="grid points run in quick mode (0: none)")


@dataclass(frozen=True, slots=True)
class PaperSimParams:
    """The paper's persistent-morphing simulation (section IV-A, Fig. sim_control) in tools/paper_sim.py."""

    module_path: str = field_spec("tools/paper_sim.py", doc="relative to the repository root")
    controllers: tuple[str, ...] = field_spec(
        ("adaptive", "standard"), doc="the kinds paper_sim.simulate flies"
    )
    duration_s: float = field_spec(20.0, unit="s", min=0.1, max=600.0, doc="tools/paper_sim.py's default")
    settle_s: float = field_spec(
        10.0, unit="s", min=0.0, doc="start of the after-settle window the adaptive controller is held to"
    )
    report_times_s: tuple[float, ...] = field_spec(
        (1.0, 2.0, 5.0, 10.0), unit="s", doc="|x - x_d| of each controller reported at these times"
    )
    divergence_position_error_m: float = field_spec(
        16.0,
        unit="m",
        min=0.0,
        doc="a run whose |x - x_d| exceeds this has diverged and stops: twice the 8.1 m start-to-x_d "
        "distance, which a tracking loop from hover never exceeds",
    )
    divergence_tilt_deg: float = field_spec(
        90.0, unit="deg", min=0.0, max=180.0, doc="so has a run whose body z axis tilts this far from down"
    )


@dataclass(frozen=True, slots=True)
class Tolerances:
    """Headline results the CI test holds the quick suite to (see docs/EVALUATION.md)."""

    gap_must_succeed: bool = field_spec(True, doc="SQUEEZE passes the 0.30 m gap")
    passageway_must_succeed: bool = field_spec(True, doc="SQUEEZE passes the 0.29 m passageway")
    rigid_gap_must_fail: bool = field_spec(True, doc="a 0.41 m rigid frame cannot pass a 0.30 m gap")
    gap_height_loss_max_m: float = field_spec(0.45, unit="m", min=0.0, doc="paper 0.30 m + 50 %")
    passageway_height_loss_max_m: float = field_spec(0.25, unit="m", min=0.0, doc="paper 0.15 m + 0.10 m")
    interaction_time_max_s: float = field_spec(
        8.0,
        unit="s",
        min=0.0,
        doc="1 m of passageway at 0.5 m/s with a reference that waits for a held-back vehicle took up to "
        "5 s; a vehicle stuck in the passage takes far longer",
    )
    final_position_error_max_m: float = field_spec(0.25, unit="m", min=0.0, doc="one goal radius")
    paper_sim_adaptive_error_max_m: float = field_spec(
        0.25,
        unit="m",
        min=0.0,
        doc="the adaptive controller's largest |x - x_d| after paper_sim.settle_s (0.04 m from 10 s on)",
    )
    adaptive_must_beat_standard: bool = field_spec(
        True,
        doc="in the paper's simulation the adaptive controller does not diverge, and the standard one "
        "diverges or ends farther from x_d",
    )


@dataclass(frozen=True, slots=True)
class EvaluationParams:
    """The whole of config/evaluation.yaml."""

    schema_version: int = field_spec(
        SCHEMA_VERSION, min=SCHEMA_VERSION, max=SCHEMA_VERSION, doc="bumped when a key changes meaning"
    )
    metrics: MetricParams = field(default_factory=MetricParams)
    paper: PaperFigures = field(default_factory=PaperFigures)
    flights: FlightDefaults = field(default_factory=FlightDefaults)
    envelope: EnvelopeParams = field(default_factory=EnvelopeParams)
    draws: DrawSets = field(default_factory=DrawSets)
    wide: WideEnvelope = field(default_factory=WideEnvelope)
    calibration: CalibrationParams = field(default_factory=CalibrationParams)
    paper_sim: PaperSimParams = field(default_factory=PaperSimParams)
    tolerances: Tolerances = field(default_factory=Tolerances)


def repo_root() -> Path:
    """The source checkout this package runs from (config/ and tools/ live there)."""
    return Path(__file__).resolve().parents[2]


def default_config_path() -> Path:
    return repo_root() / "config" / "evaluation.yaml"


def load_evaluation_params(
    path: str | Path | None = None, overrides: tuple[str, ...] = ()
) -> EvaluationParams:
    """Load and validate config/evaluation.yaml (or ``path``), then apply ``key.path=value`` overrides."""
    from squeeze_onboard.settings.loader import apply_overrides

    data = load_yaml_mapping(path or default_config_path())
    return build_dataclass(EvaluationParams, apply_overrides(data, overrides))
