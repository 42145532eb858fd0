"""Vehicle parameters of SQUEEZE: the lumped-mass model of section III-B and the actuator limits.

Defaults are the paper's values where the paper gives them (section II, III-B, V-A); the others
carry a one-line rationale. Every field has its unit in its name.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

from squeeze_onboard.settings.loader import field_spec

if TYPE_CHECKING:  # annotations only: the model never touches files itself
    from pathlib import Path

GRAVITY_M_S2 = 9.81  # the paper's g (section III-D)


@dataclass(frozen=True, slots=True)
class VehicleParams:
    """Physical description of one SQUEEZE airframe (paper section III-B, Fig. 4)."""

    center_mass_kg: float = field_spec(0.710, unit="kg", min=0.0, min_exclusive=True,
                                       doc="M, the centre piece modelled as a dense sphere (paper III-B)")
    arm_mass_kg: float = field_spec(0.095, unit="kg", min=0.0, min_exclusive=True,
                                    doc="m, one motor + propeller + arm lumped at the arm tip (paper III-B)")
    center_diameter_m: float = field_spec(0.10, unit="m", min=0.0, doc="D, diameter of the centre sphere")
    arm_length_m: float = field_spec(0.125, unit="m", min=0.0, min_exclusive=True,
                                     doc="l, hinge centre to motor axis (paper III-B)")
    arm_height_m: float = field_spec(-0.03, unit="m", min=-0.2, max=0.2,
                                     doc="h, q3 offset of motors 2 and 4 from motors 1 and 3 (paper III-B)")
    spring_stiffness_nm_rad: float = field_spec(0.21, unit="N m/rad", min=0.0, min_exclusive=True,
                                                doc="torsional spring at each folding hinge (paper II)")
    spring_rest_rad: float = field_spec(math.pi / 2, unit="rad", degrees=True, min=0.0, max=180.0,
                                        doc="beta where the spring is relaxed: the unfolded arm (paper II)")
    full_width_m: float = field_spec(0.41, unit="m", min=0.0, min_exclusive=True,
                                     doc="guard tip to opposite guard tip, unfolded (paper II)")
    folded_width_m: float = field_spec(0.28, unit="m", min=0.0, min_exclusive=True,
                                       doc="width with arms 2 and 4 at their folded stop (paper II)")
    guard_radius_m: float = field_spec(0.08, unit="m", min=0.0, min_exclusive=True,
                                       doc="propeller guard radius: full width 0.41 m = 2 (l + r_guard)")
    yaw_moment_coeff_m: float = field_spec(0.016, unit="m", min=0.0, min_exclusive=True,
                                           doc="c_tau, rotor drag torque per newton of thrust; "
                                               "0.01-0.02 m is typical of 5-inch propellers")
    motor_thrust_min_n: float = field_spec(0.15, unit="N", min=0.0,
                                           doc="idle thrust per motor: armed ESCs never stop the props")
    motor_thrust_max_n: float = field_spec(6.0, unit="N", min=0.0, min_exclusive=True,
                                           doc="per motor; 4 x 6 N = 24 N: thrust-to-weight 2.2 at 1.09 kg")
    motor_time_constant_s: float = field_spec(0.03, unit="s", min=0.0,
                                              doc="first-order motor lag of a small brushless motor")

    def __post_init__(self) -> None:
        if self.motor_thrust_min_n >= self.motor_thrust_max_n:
            raise ValueError(
                f"motor_thrust_min_n ({self.motor_thrust_min_n} N) must be below "
                f"motor_thrust_max_n ({self.motor_thrust_max_n} N)"
            )
        reach = self.folded_width_m / 2.0 - self.guard_radius_m
        if not 0.0 < reach < self.arm_length_m:
            raise ValueError(
                f"folded_width_m ({self.folded_width_m} m) needs 2 guard_radius_m < folded width < "
                f"2 (arm_length_m + guard_radius_m) = {2 * (self.arm_length_m + self.guard_radius_m):.3f} m"
            )
        if self.folded_width_m >= self.full_width_m:
            raise ValueError("folded_width_m must be smaller than full_width_m")

    @property
    def total_mass_kg(self) -> float:
        """m_t = M + 4 m (paper Table I)."""
        return self.center_mass_kg + 4.0 * self.arm_mass_kg

    @property
    def beta_unfolded_rad(self) -> float:
        """Hard stop of an unfolded arm: beta = 90 deg, arms 2 and 4 on the q2 axis."""
        return math.pi / 2

    @property
    def beta_folded_rad(self) -> float:
        """Hard stop of a folded arm, from the folded width: l sin(beta) + r_guard = w_folded / 2."""
        return math.asin((self.folded_width_m / 2.0 - self.guard_radius_m) / self.arm_length_m)

    @property
    def arm_hinge_inertia_kg_m2(self) -> float:
        """Inertia of one folding arm about its hinge in the lumped model: m l^2."""
        return self.arm_mass_kg * self.arm_length_m**2

    @classmethod
    def from_yaml(cls, path: str | Path, section: str = "vehicle") -> VehicleParams:
        """Load the ``vehicle`` section of a squeeze config file (validated; see ``settings``)."""
        # Imported here: the model stays free of file I/O at import time; reading files is the loader's job.
        from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

        data = load_yaml_mapping(path)
        return build_dataclass(cls, data.get(section), section)
