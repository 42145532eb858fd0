"""The control-allocator module (PX4's control_allocator shell): the CA_ROTOR* geometry from the
parameters into allocator.ControlAllocator, the torque/thrust allocation with its saturation report,
and the motor thrust model.

PX4's allocator re-reads its parameters, armed or not (1.16 on), only when its parameter_update
subscription lets it: at most once a second, with the values of that instant, after a quiet second at
once and once more right after (parameters.ParameterUpdateSubscription). A geometry streamed faster
reaches the allocation in steps a second apart; the real-PX4 test tests/px4sitl/test_allocation_px4.py
replays PX4's own log through this module."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.allocator import NO_SATURATION, ControlAllocator, RotorGeometry
from squeeze_onboard.mockpx4.parameters import (
    PARAMETER_UPDATE_INTERVAL_S,
    ParameterUpdateSubscription,
    ParamStore,
)
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4_params import ROTOR_COUNT
from squeeze_onboard.mockpx4.thrust_model import ThrustModel

FloatArray = NDArray[np.float64]
Saturation = tuple[tuple[bool, bool, bool], tuple[bool, bool, bool]]

# Until an airframe gives a usable CA_ROTOR* geometry (PX4's defaults have none) the allocator keeps a
# placeholder "+" layout and arming is refused.
_PLACEHOLDER_ROTORS = tuple(
    RotorGeometry((x, y, 0.0), moment_ratio_m=km)
    for x, y, km in ((1.0, 0.0, -0.05), (0.0, -1.0, 0.05), (-1.0, 0.0, -0.05), (0.0, 1.0, 0.05))
)


class ControlAllocationModule:
    def __init__(
        self,
        p: AutopilotParams,
        params: ParamStore,
        tell: Callable[[int, str, float], None],
        boot_s: float = 0.0,
        parameter_update_interval_s: float = PARAMETER_UPDATE_INTERVAL_S,
    ) -> None:
        self.p = p
        self.params = params
        self._tell = tell
        self.allocator = ControlAllocator(_PLACEHOLDER_ROTORS)
        self.geometry_ok = False
        self._parameter_update = ParameterUpdateSubscription(params, boot_s, parameter_update_interval_s)
        # the (positive, negative) saturation per torque axis after the last allocation, read by the
        # next rate loop as PX4's mc_rate_control reads control_allocator_status
        self.saturation: Saturation = NO_SATURATION
        self.thrust_model = self._thrust_model()
        self._read_geometry(boot_s)  # PX4's constructor reads its parameters once

    def _thrust_model(self) -> ThrustModel:
        p = self.p
        return ThrustModel(
            ROTOR_COUNT,
            p.motor_thrust_idle_n,
            p.motor_thrust_max_n,
            self.params.get("THR_MDL_FAC"),
            p.motor_curve_factor,
        )

    def rotor_geometry(self) -> tuple[RotorGeometry, ...]:
        g = self.params.get
        return tuple(
            RotorGeometry(
                position_frd_m=(g(f"CA_ROTOR{i}_PX"), g(f"CA_ROTOR{i}_PY"), g(f"CA_ROTOR{i}_PZ")),
                axis_frd=(g(f"CA_ROTOR{i}_AX"), g(f"CA_ROTOR{i}_AY"), g(f"CA_ROTOR{i}_AZ")),
                thrust_coeff=g(f"CA_ROTOR{i}_CT"),
                moment_ratio_m=g(f"CA_ROTOR{i}_KM"),
            )
            for i in range(ROTOR_COUNT)
        )

    def apply_geometry(self, now_s: float) -> None:
        """Re-read the parameters (CA_ROTOR*, THR_MDL_FAC) when the parameter_update subscription lets."""
        if self._parameter_update.updated(now_s):
            self.thrust_model = self._thrust_model()
            self._read_geometry(now_s)

    def _read_geometry(self, now_s: float) -> None:
        if self.params.get_int("CA_ROTOR_COUNT") != ROTOR_COUNT:
            self.geometry_ok = False
            return
        try:
            self.allocator.update_geometry(self.rotor_geometry())
            self.geometry_ok = True
        except ValueError as exc:
            self._tell(mav.MAV_SEVERITY_ERROR, f"CA geometry rejected: {exc}", now_s)

    def allocate(self, torque: FloatArray, thrust: float) -> FloatArray:
        """Normalised motor commands for a torque [normalised] and collective thrust; updates saturation."""
        u = self.allocator.allocate(torque, thrust)
        self.saturation = self.allocator.saturation(torque, u)
        return u

    def reset(self) -> None:
        self.saturation = NO_SATURATION
