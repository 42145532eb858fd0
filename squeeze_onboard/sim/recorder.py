"""CSV ground-truth recorder: one row of ``SimState`` every N physics steps (pandas/csv readable).

Columns are SI with the unit in the name (plots convert to degrees at their edge). Contacts are
summarised as a count and the largest force magnitude of that step.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from types import TracebackType
from typing import TextIO

from squeeze_onboard.sim.state import SimState

COLUMNS: tuple[str, ...] = (
    "time_s",
    "north_m", "east_m", "down_m",
    "v_north_m_s", "v_east_m_s", "v_down_m_s",
    "qw", "qx", "qy", "qz",
    "omega_x_rad_s", "omega_y_rad_s", "omega_z_rad_s",
    "beta1_rad", "beta2_rad", "beta1_rate_rad_s", "beta2_rate_rad_s",
    "thrust1_n", "thrust2_n", "thrust3_n", "thrust4_n",
    "contact_count", "contact_max_force_n",
    "on_ground", "crashed",
)


def state_row(state: SimState) -> list[float | int]:
    """The CSV row of one state, in ``COLUMNS`` order."""
    max_force = max((math.sqrt(sum(f * f for f in c.force_ned_n)) for c in state.contacts), default=0.0)
    return [
        state.time_s,
        *(float(v) for v in state.position_ned_m),
        *(float(v) for v in state.velocity_ned_m_s),
        *(float(v) for v in state.quat_wxyz),
        *(float(v) for v in state.omega_frd_rad_s),
        *(float(v) for v in state.beta_rad),
        *(float(v) for v in state.beta_rate_rad_s),
        *(float(v) for v in state.motor_thrust_n),
        len(state.contacts),
        max_force,
        int(state.on_ground),
        int(state.crashed),
    ]


class GroundTruthRecorder:
    """Write ``SimState`` rows to a CSV file: ``record(state)`` always, ``offer(state, step)`` every N steps.

    Use as a context manager or call ``close()``; the header is written on open.
    """

    def __init__(self, path: str | Path | TextIO, *, every_n_steps: int = 1) -> None:
        if every_n_steps < 1:
            raise ValueError(f"every_n_steps must be >= 1, got {every_n_steps}")
        self.every_n_steps = every_n_steps
        if isinstance(path, str | Path):
            self._file: TextIO = open(path, "w", newline="", encoding="utf-8")  # noqa: SIM115 - closed in close()
            self._owns_file = True
        else:
            self._file = path
            self._owns_file = False
        self._writer = csv.writer(self._file)
        self._writer.writerow(COLUMNS)
        self.rows_written = 0

    def record(self, state: SimState) -> None:
        """Write one row now."""
        self._writer.writerow([repr(v) if isinstance(v, float) else v for v in state_row(state)])
        self.rows_written += 1

    def offer(self, state: SimState, step_count: int) -> bool:
        """Write a row if ``step_count`` (``Simulation.step_count``) is a multiple of N; True if written."""
        if step_count % self.every_n_steps:
            return False
        self.record(state)
        return True

    def close(self) -> None:
        self._file.flush()
        if self._owns_file:
            self._file.close()

    def __enter__(self) -> GroundTruthRecorder:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
