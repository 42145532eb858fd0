"""What the app pushes to the autopilot when the arms fold (control.mode px4), and when.

Stock PX4 >= 1.16 re-reads ``CA_ROTOR{i}_PX/PY`` while armed (rotor positions from the CG, FRD) and the
rate-loop gains ``MC_{ROLL,PITCH,YAW}RATE_K`` at any time; scaling those by J_ii(beta) / J_ii(nominal)
follows the inertia change of eq. (moi) (PX4_FACTS, "Geometry and inertia on stock PX4"). But its flight
modules take a parameter change at most once a second (their uORB::SubscriptionInterval on
parameter_update, modelled by Px4ParameterTakes): a geometry streamed while the arms move reaches the
allocation as the values of two instants at the start and one a second later. So a fold's batch is sent
only once it has held still for ``settle_s`` (a geometry that will hold) and only when PX4 takes it at
once; a correction of a fold only with a take left in hand for the arms' opening, which goes out as soon
as it begins (GeometryPushPolicy). This module is pure (time passed in); the app's geometry task does the
sending (docs/APP.md, "Geometry batches").
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model import MassProperties, VehicleParams, mass_properties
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


class Px4ParameterTakes:
    """When PX4's flight modules take a parameter change: uORB::SubscriptionInterval on parameter_update.

    A module looks each cycle; it takes a change when ``interval_s`` has passed since its last take
    instant ``L``, and then ``L`` becomes ``L + interval_s`` but never further behind the take than one
    interval (PX4: ``_last_update = constrain(_last_update + interval, now - interval, now)``). Hence after
    a quiet interval two changes are taken at once, and then one an interval. ``takes_now`` is how many
    batches sent one after the other from ``now_s`` PX4 takes at once (0, 1 or 2).
    """

    def __init__(self, interval_s: float) -> None:
        self.interval_s = interval_s
        self._last_take_s = -math.inf

    def takes_now(self, now_s: float) -> int:
        since = now_s - self._last_take_s
        return 2 if since >= 2.0 * self.interval_s else 1 if since >= self.interval_s else 0

    def took(self, now_s: float) -> None:
        """A change went out at ``now_s`` while ``takes_now`` was at least 1: PX4 took it."""
        shifted = self._last_take_s + self.interval_s
        self._last_take_s = min(max(shifted, now_s - self.interval_s), now_s)


class GeometryPushPolicy:
    """When a batch goes out: PX4 takes one change a second, so the policy spends its takes.

    A fold is due once it moved beyond the deadbands from what the autopilot has, has held within them
    for ``settle_s``, ``min_period_s`` has passed and PX4 takes a change at once; a correction of a fold
    PX4 already holds only when PX4 would take *two* changes at once, so that it leaves PX4 a take in
    hand. That take is the opening's. An arm springs open in a tenth of a second, and PX4 flying a folded
    geometry on an open frame turns its yaw and thrust demands into pitch torque (the folded side rotors
    sit behind the CG, the open ones beside it): on real PX4 SITL the frame pitched to 37 deg and flew 2 m
    back while the open geometry waited a second for its take. So once every arm is nearer its open stop
    than the angle PX4 holds for it, the open geometry (the stops', where the springs bring the arms)
    goes out at once, without waiting to settle, whenever PX4 takes a change. One arm open and the other
    still folded is a fold like any other (a frame yawed in a passage holds it for seconds).

    What the autopilot has is tracked per parameter (the values it echoed): a parameter that has never
    been echoed is due in every batch until it is, whatever the deadband.
    """

    def __init__(self, params: GeometryUpdateParams, vehicle: VehicleParams) -> None:
        self.params = params  # the app's reload replaces them
        self._vehicle = vehicle
        self._nominal = mass_properties(vehicle, vehicle.beta_unfolded_rad, vehicle.beta_unfolded_rad)
        # the open frame's rotor positions: the vehicle's alone (the reloadable params set only the gains)
        self._open_rotors = {
            n: v for n, v in self.target((vehicle.beta_unfolded_rad,) * 2).as_params().items()
            if n not in RATE_GAIN_PARAMS
        }
        self._confirmed: dict[str, float] = {}
        self._last_time_s = -float("inf")
        self._takes = Px4ParameterTakes(params.px4_param_interval_s)
        self._held: dict[str, float] = {}  # the target the fold has held still at ...
        self._held_since_s = -math.inf  # ... since this time
        self._px4_beta: tuple[float, float] | None = None  # the fold angles of the geometry PX4 holds
        self._due_beta: tuple[float, float] | None = None  # ... of the batch ``due`` last gave

    @property
    def confirmed(self) -> dict[str, float]:
        """The values the autopilot echoed, by parameter name."""
        return dict(self._confirmed)

    def target(self, beta_rad: tuple[float, float]) -> GeometryTarget:
        """The parameters for arms at ``beta_rad``."""
        props = mass_properties(self._vehicle, beta_rad[0], beta_rad[1])
        return geometry_target(props, self._nominal, self.params)

    def _beyond(self, values: dict[str, float], reference: dict[str, float]) -> dict[str, float]:
        p = self.params
        out: dict[str, float] = {}
        for name, value in values.items():
            old = reference.get(name)
            limit = p.gain_deadband if name in RATE_GAIN_PARAMS else p.position_deadband_m
            if old is None or abs(value - old) > limit:
                out[name] = value
        return out

    def _opening(self, beta_rad: tuple[float, float]) -> bool:
        """PX4 holds a fold and every arm is nearer its open stop than the fold PX4 holds for it (for an
        arm PX4 holds open: than the other arm's fold, so an arm folding while the other opens is no
        opening)."""
        stop, held = self._vehicle.beta_unfolded_rad, self._px4_beta
        if held is None:
            return False
        # the rotor deadband as an arm angle: a held arm within it of the stop is open
        open_within_rad = self.params.position_deadband_m / self._vehicle.arm_length_m
        deepest = max(held, key=lambda h: abs(h - stop))
        if abs(deepest - stop) <= open_within_rad:
            return False
        refs = [h if abs(h - stop) > open_within_rad else deepest for h in held]
        return all(abs(b - stop) < abs(b - r) for b, r in zip(beta_rad, refs, strict=True))

    def _holds_fold(self) -> bool:
        """PX4's rotor positions are a fold (beyond the deadband from the open ones)."""
        rotors = {n: v for n, v in self._open_rotors.items() if n in self._confirmed}
        return bool(self._beyond(rotors, self._confirmed))  # one never echoed is resent, not a fold

    def due(self, beta_rad: tuple[float, float], now_s: float) -> dict[str, float]:
        """The parameters to send now (never echoed, or changed beyond the deadband); {} if none."""
        p = self.params
        opening = self._opening(beta_rad)
        stop = self._vehicle.beta_unfolded_rad
        self._due_beta = (stop, stop) if opening else beta_rad
        values = self.target(self._due_beta).as_params()
        if self._beyond(values, self._held):
            self._held, self._held_since_s = values, now_s
        if not p.enabled or now_s - self._last_time_s < p.min_period_s:
            return {}
        takes = self._takes.takes_now(now_s)
        if opening:  # the open geometry at once
            return self._beyond(values, self._confirmed) if takes >= 1 else {}
        if now_s - self._held_since_s < p.settle_s or takes == 0:
            return {}
        if takes == 1 and self._holds_fold():
            return {}  # a correction of the fold PX4 holds: the last take is the opening's
        return self._beyond(values, self._confirmed)

    def sent(self, batch: dict[str, float], names: set[str], now_s: float) -> None:
        """Record what went out (``batch``, the last ``due``) and was echoed (``names``): the next deadband
        compares against it."""
        self._last_time_s = now_s
        for name in names:
            self._confirmed[name] = batch[name]
        if names:
            self._takes.took(now_s)
            self._px4_beta = self._due_beta
