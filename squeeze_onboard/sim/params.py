"""Physics parameters of the SQUEEZE simulator (the ``physics`` section of config/sim.yaml).

The paper gives the airframe (those values live in ``model.VehicleParams``); it gives nothing about
contacts, hinge friction or drag, so every value here carries a one-line rationale instead.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from squeeze_onboard.model.params import GRAVITY_M_S2
from squeeze_onboard.settings.loader import field_spec


@dataclass(frozen=True, slots=True)
class PhysicsParams:
    """Integrator, hinge, contact, aerodynamic and crash-detection settings of ``Simulation``."""

    step_rate_hz: float = field_spec(
        1000.0, unit="Hz", min=500.0, max=20000.0,
        doc=(
            "fixed physics rate; 1 kHz resolves the stiffest mode (guard contact, ~290 rad/s) with "
            "omega*dt ~0.3"
        ),
    )
    gravity_m_s2: float = field_spec(
        GRAVITY_M_S2, unit="m/s^2", min=0.0, max=20.0, doc="the paper's g; 0 only for free-floating tests",
    )
    # --- folding hinges ---
    hinge_damping_nm_s_rad: float = field_spec(
        0.003, unit="N m s/rad", min=0.0,
        doc=(
            "hinge friction as viscous damping: damping ratio ~0.1 with the 0.21 N m/rad spring and m "
            "l^2"
        ),
    )
    hinge_stops: bool = field_spec(
        True,
        doc=(
            "hard stops at the unfolded (90 deg) and folded angles; false only to test the bare "
            "spring"
        ),
    )
    stop_stiffness_nm_rad: float = field_spec(
        50.0, unit="N m/rad", min=0.0, min_exclusive=True,
        doc=(
            "penalty stiffness of a hard stop: ~240x the spring, 0.1 deg per 0.1 N m held against it, "
            "omega*dt ~0.18 at 1 kHz"
        ),
    )
    stop_damping_nm_s_rad: float = field_spec(
        0.2, unit="N m s/rad", min=0.0, doc="stop damping: damping ratio ~0.35, arms do not rattle",
    )
    rotor_torque_on_arm: bool = field_spec(
        False,
        doc=(
            "apply rotor drag torque to its folding arm instead of the centre body; true folds arm 4 "
            "by c_tau f/k ~ 0.2 rad in hover, but the paper's arms fold only on contact"
        ),
    )
    # --- obstacle contacts (guards and centre body) ---
    contact_stiffness_n_m: float = field_spec(
        3000.0, unit="N/m", min=0.0, min_exclusive=True,
        doc="PLA guard ring against a beam or wall: 1 N squeezes 0.3 mm",
    )
    contact_damping_n_s_m: float = field_spec(
        0.0, unit="N s/m", min=0.0,
        doc="extra viscous contact damping on top of contact_damping_ratio; 0: the ratio alone sets it",
    )
    contact_damping_ratio: float = field_spec(
        0.8, unit="", min=0.0, max=1.5,
        doc=(
            "damping ratio of each obstacle contact at its effective mass (c = 2 zeta sqrt(k m_eff)): "
            "0.8 gives restitution ~0.18 (a never-pulling contact), a PLA guard on wood or acrylic"
        ),
    )
    contact_friction: float = field_spec(
        0.25, unit="", min=0.0, max=2.0,
        doc=(
            "Coulomb coefficient, printed PLA guard on wood or acrylic (typically 0.2-0.4); the low end, "
            "as the paper's guards are shaped for smooth transitions"
        ),
    )
    friction_velocity_m_s: float = field_spec(
        0.01, unit="m/s", min=0.0, min_exclusive=True,
        doc="regularisation speed of Coulomb friction: full friction above ~1 cm/s slip",
    )
    arm_link_radius_m: float = field_spec(
        0.02, unit="m", min=0.0, max=0.05,
        doc=(
            "half width of each arm link (hinge to guard, a capsule in the rotor plane): the 3D-printed "
            "arm root and hinge boss are ~4 cm wide; it also fills the 33 deg notch where the centre "
            "disc meets a guard ring, which could otherwise jam a wall end (docs/SIMULATOR.md)"
        ),
    )
    guard_band_height_m: float = field_spec(
        0.02, unit="m", min=0.0, max=0.1,
        doc=(
            "height of each guard ring along the rotor axis (a band round the propeller, ~2 cm on the "
            "printed guards, not a flat circle): a tilted band reaches further sideways by half of it "
            "times the tilt's sine, so a squeezed vehicle does not gain width by rolling; 0: the flat "
            "circle of the first evaluations (docs/SIMULATOR.md)"
        ),
    )
    # --- ground and landing gear ---
    gear_half_span_m: float = field_spec(
        0.05, unit="m", min=0.0, min_exclusive=True,
        doc="landing feet at (+-a, +-a) in the q frame: under the centre body",
    )
    gear_depth_m: float = field_spec(
        0.06, unit="m", min=0.0, min_exclusive=True,
        doc="feet below the hinge plane (FRD +z): the guards clear the floor",
    )
    ground_stiffness_n_m: float = field_spec(
        20000.0, unit="N/m", min=0.0, min_exclusive=True,
        doc="per foot: 0.13 mm static sink, omega*dt ~0.27 at 1 kHz",
    )
    ground_damping_n_s_m: float = field_spec(
        120.0, unit="N s/m", min=0.0,
        doc="per foot: damping ratio ~0.8 so the vehicle lands without bouncing",
    )
    ground_friction: float = field_spec(
        0.6, unit="", min=0.0, max=2.0, doc="rubber feet on a studio floor",
    )
    # --- aerodynamics ---
    drag_coeff_n_s2_m2: float = field_spec(
        0.03, unit="N s^2/m^2", min=0.0, doc="quadratic drag 1/2 rho C_d A with C_d A ~0.05 m^2",
    )
    angular_drag_nm_s_rad: float = field_spec(
        2e-4, unit="N m s/rad", min=0.0,
        doc="rotational air damping: small, a spin decays over J_zz / c ~ 30 s",
    )
    rotor_radius_m: float = field_spec(
        0.0635, unit="m", min=0.0, min_exclusive=True, doc="5-inch propeller; must fit inside the guard",
    )
    wall_thrust_loss: float = field_spec(
        0.0, unit="", min=0.0, max=0.5,
        doc=(
            "fraction of a rotor's thrust lost at the wall (linear over one rotor radius from the "
            "disc edge); the paper only suspects the effect, so it is off by default"
        ),
    )
    # --- crash detection ---
    crash_impact_speed_m_s: float = field_spec(
        2.5, unit="m/s", min=0.0, min_exclusive=True,
        doc="vertical speed at ground contact that breaks the airframe",
    )
    crash_tilt_rad: float = field_spec(
        math.radians(60.0), unit="rad", degrees=True, min=5.0, max=180.0,
        doc="tilt while touching the ground counted as tipped over",
    )
    # --- ground truth for the sensor emulators ---
    arm_imu_fraction: float = field_spec(
        0.5, unit="", min=0.0, max=1.0,
        doc=(
            "arm IMU position along its arm, hinge (0) to motor (1), at the motor height: the paper "
            "only says underneath each arm; the middle keeps it off the hinge and the motor"
        ),
    )
    # --- recording ---
    record_every_n_steps: int = field_spec(
        10, unit="steps", min=1, doc="ground-truth CSV row every N physics steps: 100 Hz at 1 kHz",
    )

    @property
    def dt_s(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.step_rate_hz

    @classmethod
    def from_yaml(cls, path: str | Path, section: str = "physics") -> PhysicsParams:
        """Load the ``physics`` section of a simulator config file (validated; see ``settings``)."""
        from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

        data = load_yaml_mapping(path)
        return build_dataclass(cls, data.get(section), section)
