"""Contact altitude assist: a stiffer altitude hold while the arms are folded against an obstacle.

Beyond the paper. In the gap and the passageway the paper's vehicle loses 0.15 to 0.30 m of height
(section V): wall friction and the rotors' loss of thrust next to a wall pull it down, and the height
loop, tuned for free flight, takes seconds to learn the missing thrust. Folded arms are the app's own
contact signal (the arm IMUs), so while they are folded this adds a PI correction on the altitude error
to the acceleration feed-forward that goes with the position set-point (PX4 adds it to its velocity
loop's output; the attitude mode's P-PID loop does the same). It acts only on an error, so it changes
nothing when nothing pulls the vehicle down, and it adds no thrust the position loop would not ask for
later. After the contact it fades out with ``release_s`` instead of dropping the thrust at the exit.

Pure: the caller passes the fold, the altitude error and the time step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from squeeze_onboard.settings.loader import field_spec


@dataclass(frozen=True, slots=True)
class ContactAssistParams:
    """The ``control.contact_assist`` section (off by default: the paper's flights run without it)."""

    enabled: bool = field_spec(False, doc="add the altitude PI correction while the arms are folded")
    fold_engage_rad: float = field_spec(
        math.radians(8.0),
        unit="rad",
        degrees=True,
        min=0.0,
        max=90.0,
        doc="arm fold from the unfolded angle that counts as contact (the admittance's contact rule)",
    )
    p_1_s2: float = field_spec(
        8.0,
        unit="1/s^2",
        min=0.0,
        doc="upward acceleration per metre below the set-point; with PX4's MPC_Z_P * MPC_Z_VEL_P_ACC = 4 "
        "the altitude stiffness triples and stays damped (ratio ~0.6)",
    )
    i_1_s3: float = field_spec(
        6.0,
        unit="1/s^3",
        min=0.0,
        doc="integral of the altitude error: learns the thrust lost at the wall within ~0.5 s",
    )
    release_s: float = field_spec(
        0.5,
        unit="s",
        min=0.0,
        min_exclusive=True,
        doc="time constant of the fade-out after the arms unfold: PX4's integrator takes over smoothly",
    )
    max_accel_m_s2: float = field_spec(
        3.0,
        unit="m/s^2",
        min=0.0,
        doc="bound on the correction: 30 % of the hover thrust, the most the guards' friction and the "
        "near-wall loss took in the calibrated simulator",
    )


class ContactAssist:
    """State of the assist: the integral and the last output (for the fade-out)."""

    def __init__(self, params: ContactAssistParams) -> None:
        self.params = params
        self._integral_m_s = 0.0
        self._output_m_s2 = 0.0

    @property
    def output_m_s2(self) -> float:
        """The last upward acceleration correction [m/s^2] (positive up)."""
        return self._output_m_s2

    def reset(self) -> None:
        self._integral_m_s = 0.0
        self._output_m_s2 = 0.0

    def update(self, fold_rad: float, height_error_m: float, dt_s: float) -> float:
        """Upward acceleration [m/s^2] to add; ``height_error_m`` > 0 below the set-point."""
        p = self.params
        if not p.enabled:
            return 0.0
        limit = p.max_accel_m_s2
        if fold_rad > p.fold_engage_rad:
            # Anti-windup: the integral alone never exceeds the output bound.
            bound = limit / p.i_1_s3 if p.i_1_s3 > 0.0 else 0.0
            self._integral_m_s = min(max(self._integral_m_s + height_error_m * dt_s, -bound), bound)
            raw = p.p_1_s2 * height_error_m + p.i_1_s3 * self._integral_m_s
            self._output_m_s2 = min(max(raw, -limit), limit)
        else:
            decay = math.exp(-dt_s / p.release_s)
            self._integral_m_s *= decay
            self._output_m_s2 *= decay
        return self._output_m_s2
