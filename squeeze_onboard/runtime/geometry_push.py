"""What the app pushes to the autopilot when the arms fold (control.mode px4).

Stock PX4 >= 1.16 re-reads ``CA_ROTOR{i}_PX/PY`` while armed (rotor positions from the CG, FRD) and the
rate-loop gains ``MC_{ROLL,PITCH,YAW}RATE_K`` at any time; scaling those by J_ii(beta) / J_ii(nominal)
follows the inertia change of eq. (moi) (PX4_FACTS, "Geometry and inertia on stock PX4"). This module
decides *what* to send: it is pure (time passed in); the app's geometry task does the sending.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model import MassProperties
from squeeze_onboard.runtime.params import GeometryUpdateParams

FloatArray = NDArray[np.float64]

RATE_GAIN_PARAMS = ("MC_ROLLRATE_K", "MC_PITCHRATE_K", "MC_YAWRATE_K")


def rotor_param_names(rotor: int) -> tuple[str, str]:
    return f"CA_ROTOR{rotor}_PX", f"CA_ROTOR{rotor}_PY"


@dataclass(frozen=True, slots=True)
class GeometryTarget:
    """The parameter values for one fold state: rotor x, y from the CG [m] (PX4 rotors 0..3), gains [1]."""

    rotor_xy_m: tuple[tuple[float, float], ...]
    rate_k: tuple[float, float, float]

    def as_params(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for i, (x, y) in enumerate(self.rotor_xy_m):
            px, py = rotor_param_names(i)
            out[px], out[py] = x, y
        out.update(zip(RATE_GAIN_PARAMS, self.rate_k, strict=True))
        return out


def geometry_target(
    props: MassProperties, nominal: MassProperties, params: GeometryUpdateParams
) -> GeometryTarget:
    """Rotor positions relative to the moving CG and rate gains scaled by J_ii / J_ii(nominal).

    PX4's rotors are numbered from 0 in the order of the paper's motors 1..4 (our airframe file maps them so).
    """
    rel = props.rotor_positions_cg_m
    ratio = np.diag(props.inertia_kg_m2) / np.diag(nominal.inertia_kg_m2)
    gains = np.clip(np.asarray(params.nominal_rate_k) * ratio, params.rate_gain_min, params.rate_gain_max)
    return GeometryTarget(
        tuple((float(r[0]), float(r[1])) for r in rel), (float(gains[0]), float(gains[1]), float(gains[2]))
    )


class GeometryPushPolicy:
    """Rate limit plus deadband: a new target is due only when it moved enough and enough time passed.

    What the autopilot has is tracked per parameter (the values it echoed): a parameter that has never
    been echoed is due in every batch until it is, whatever the deadband.
    """

    def __init__(self, params: GeometryUpdateParams) -> None:
        self.params = params
        self._confirmed: dict[str, float] = {}
        self._last_time_s = -float("inf")

    @property
    def confirmed(self) -> dict[str, float]:
        """The values the autopilot echoed, by parameter name."""
        return dict(self._confirmed)

    def due(self, target: GeometryTarget, now_s: float) -> dict[str, float]:
        """The parameters to send now (never echoed, or changed beyond the deadband); {} if none."""
        p = self.params
        if not p.enabled or now_s - self._last_time_s < p.min_period_s:
            return {}
        changed: dict[str, float] = {}
        for name, value in target.as_params().items():
            old = self._confirmed.get(name)
            limit = p.gain_deadband if name in RATE_GAIN_PARAMS else p.position_deadband_m
            if old is None or abs(value - old) > limit:
                changed[name] = value
        return changed

    def sent(self, target: GeometryTarget, names: set[str], now_s: float) -> None:
        """Record what went out and was echoed (``names``): the next deadband compares against it."""
        self._last_time_s = now_s
        values = target.as_params()
        for name in names:
            self._confirmed[name] = values[name]
