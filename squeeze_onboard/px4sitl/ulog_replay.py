"""Real PX4's control allocation, replayed through the mock's: is the mock's allocator PX4's?

A PX4 ULog logged with the high-rate profile (``SDLOG_PROFILE`` bits 3 and 4: every
``vehicle_torque_setpoint``, ``vehicle_thrust_setpoint`` and ``actuator_motors``) holds what PX4's
control_allocator was given and what it put out, cycle by cycle, and the ``CA_ROTOR*`` changes with
their times. The replay feeds the mock's ControlAllocationModule (mockpx4/control_allocation.py) the same
parameter changes at the same times and the same setpoints, and compares its outputs with PX4's.

Used by tests/px4sitl/test_allocation_px4.py (a real PX4 flight) and tools/px4_allocation_replay.py.
Needs ``pyulog`` (the ``px4`` extra).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.autopilot import S_PER_US, boot_params
from squeeze_onboard.mockpx4.control_allocation import ControlAllocationModule
from squeeze_onboard.mockpx4.parameters import PARAMETER_UPDATE_INTERVAL_S
from squeeze_onboard.mockpx4.params import AutopilotParams

FloatArray = NDArray[np.float64]
HIGH_RATE_LOG_PROFILE = 1 | 8 | 16  # SDLOG_PROFILE: default, system identification, high rate
GEOMETRY_PREFIX = "CA_ROTOR"
MOTORS = 4


@dataclass(frozen=True, slots=True)
class AllocatorLog:
    """What PX4's allocator was given and put out, per cycle that has both setpoints logged."""

    time_s: FloatArray  # PX4's clock (its boot at 0)
    torque: FloatArray  # n x 3, normalised (vehicle_torque_setpoint.xyz)
    thrust: FloatArray  # n, collective, positive up (-vehicle_thrust_setpoint.xyz[2])
    outputs: FloatArray  # n x 4 (actuator_motors.control[0:4])
    initial_geometry: dict[str, float]
    geometry_changes: tuple[tuple[float, str, float], ...]  # (time [s], CA_ROTOR* name, value)


@dataclass(frozen=True, slots=True)
class ReplayResult:
    interval_s: float
    samples: int
    max_error: float
    p99_error: float
    fraction_above: float  # of samples off by more than ``tolerance``
    tolerance: float
    worst_time_s: float


def _topic(ulog: Any, name: str) -> dict[str, FloatArray]:
    for d in ulog.data_list:
        if d.name == name and d.multi_id == 0:
            return dict(d.data)
    raise ValueError(f"the log has no {name}: was it logged with SDLOG_PROFILE={HIGH_RATE_LOG_PROFILE}?")


def load_allocator_log(path: Path) -> AllocatorLog:
    """Read a ULog; ValueError naming what is missing when it was not logged at the allocator's rate."""
    from pyulog import ULog  # the px4 extra

    ulog = ULog(str(path))
    motors = _topic(ulog, "actuator_motors")
    torque = _topic(ulog, "vehicle_torque_setpoint")
    thrust = _topic(ulog, "vehicle_thrust_setpoint")
    torque_at = {int(s): i for i, s in enumerate(torque["timestamp_sample"])}
    thrust_at = {int(s): i for i, s in enumerate(thrust["timestamp_sample"])}
    rows = [
        (i, torque_at[int(s)], thrust_at[int(s)])
        for i, s in enumerate(motors["timestamp_sample"])
        if int(s) in torque_at and int(s) in thrust_at
    ]
    if len(rows) < motors["timestamp"].size // 2:
        raise ValueError(f"{path}: only {len(rows)} allocator cycles logged with both setpoints")
    i, j, k = (np.array(c, dtype=int) for c in zip(*rows, strict=True))
    return AllocatorLog(
        time_s=motors["timestamp"][i].astype(float) * S_PER_US,
        torque=np.stack([torque[f"xyz[{c}]"][j] for c in range(3)], axis=1).astype(float),
        thrust=-thrust["xyz[2]"][k].astype(float),
        outputs=np.stack([motors[f"control[{c}]"][i] for c in range(MOTORS)], axis=1).astype(float),
        initial_geometry={
            n: float(v) for n, v in ulog.initial_parameters.items() if n.startswith(GEOMETRY_PREFIX)
        },
        geometry_changes=tuple(
            (t * S_PER_US, n, float(v))
            for t, n, v in sorted(ulog.changed_parameters)
            if n.startswith(GEOMETRY_PREFIX)
        ),
    )


def replay(
    log: AllocatorLog, interval_s: float = PARAMETER_UPDATE_INTERVAL_S, tolerance: float = 1e-3
) -> ReplayResult:
    """The mock's allocation module on PX4's inputs. ``interval_s`` 0 is a module that sees every change
    on the next cycle (what the mock did before it followed PX4's parameter_update subscription).

    A change logged at time t reaches the cycle after t (PX4 publishes the change after that cycle's
    allocation). Cycles with a thrust of 0 or less, or outputs that are not all finite (stopped
    motors), are left out."""
    ap = AutopilotParams()
    store, _ = boot_params(ap, None)
    for name, value in log.initial_geometry.items():
        if name in store:
            store.set(name, value)
    module = ControlAllocationModule(ap, store, lambda *_: None, 0.0, interval_s)
    changes = iter(log.geometry_changes)
    pending = next(changes, None)
    errors: list[float] = []
    times: list[float] = []
    for t, torque, thrust, outputs in zip(log.time_s, log.torque, log.thrust, log.outputs, strict=True):
        while pending is not None and pending[0] < t:
            if pending[1] in store:
                store.set(pending[1], pending[2])
            pending = next(changes, None)
        module.apply_geometry(float(t))
        if not thrust > 0.0 or not np.all(np.isfinite(outputs)):
            continue
        errors.append(float(np.max(np.abs(module.allocate(torque, float(thrust)) - outputs))))
        times.append(float(t))
    if not errors:
        raise ValueError("no allocator cycle with thrust in the log")
    e = np.array(errors)
    return ReplayResult(
        interval_s,
        int(e.size),
        float(e.max()),
        float(np.percentile(e, 99)),
        float(np.mean(e > tolerance)),
        tolerance,
        times[int(np.argmax(e))],
    )
