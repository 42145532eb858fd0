"""The flight log: one CSV row per control step, written by a thread off the control loop's critical path.

The loop appends a tuple of numbers to an in-memory batch (a list append); every ``flush_rows`` rows the
batch goes to a writer thread through a queue. The file is plain CSV with a header, so PlotJuggler and
pandas read it directly; booleans are 0/1 and missing values are empty.
"""

from __future__ import annotations

import csv
import math
import queue
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

WRITER_JOIN_TIMEOUT_S = 5.0

COLUMNS: tuple[str, ...] = (
    "time_s",
    "phase",
    "mode",
    "sent",
    "pos_n_m",
    "pos_e_m",
    "pos_d_m",
    "q_w",
    "q_x",
    "q_y",
    "q_z",
    "yaw_rad",
    "yaw_d_rad",
    "heading_ref_rad",
    "admittance_on",
    "ref_n_m",
    "ref_e_m",
    "ref_d_m",
    "ref_vn_m_s",
    "ref_ve_m_s",
    "ref_vd_m_s",
    "beta1_rad",
    "beta2_rad",
    "cg_x_m",
    "cg_y_m",
    "cg_z_m",
    "j_xx_kg_m2",
    "j_yy_kg_m2",
    "j_zz_kg_m2",
    "sp_q_w",
    "sp_q_x",
    "sp_q_y",
    "sp_q_z",
    "sp_thrust",
    "contact_assist_up_m_s2",
    "mocap_age_s",
    "arm0_age_s",
    "arm1_age_s",
    "mocap_ok",
    "arm0_ok",
    "arm1_ok",
    "link_up",
    "armed",
    "step_duration_s",
)

_SENTINEL: Any = object()


class FlightLog:
    """Buffered CSV writer; ``row(...)`` is cheap and never blocks on disk."""

    def __init__(self, path: str | Path, flush_rows: int) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._flush_rows = flush_rows
        self._batch: list[Sequence[Any]] = []
        self._queue: queue.Queue[Any] = queue.Queue()
        self._thread = threading.Thread(target=self._writer, name="flightlog-writer", daemon=True)
        self._thread.start()
        self.rows_written = 0

    def row(self, values: Sequence[Any]) -> None:
        if len(values) != len(COLUMNS):
            raise ValueError(f"flight log row has {len(values)} values, expected {len(COLUMNS)}")
        self._batch.append(values)
        if len(self._batch) >= self._flush_rows:
            self.flush()

    def flush(self) -> None:
        if self._batch:
            self._queue.put(self._batch)
            self._batch = []

    def close(self) -> None:
        self.flush()
        self._queue.put(_SENTINEL)
        self._thread.join(WRITER_JOIN_TIMEOUT_S)

    def _writer(self) -> None:
        with self.path.open("w", newline="", encoding="utf-8") as fh:
            writer = csv.writer(fh)
            writer.writerow(COLUMNS)
            while True:
                batch = self._queue.get()
                if batch is _SENTINEL:
                    break
                for row in batch:  # row by row: the GIL goes back to the control loop between rows
                    writer.writerow([_cell(v) for v in row])
                self.rows_written += len(batch)
                fh.flush()


def _cell(value: Any) -> Any:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return "" if math.isnan(value) else f"{value:.6g}"
    return value


def read_flight_log(path: str | Path) -> dict[str, list[Any]]:
    """Columns of a flight log as lists (numbers as floats, empty as NaN, text as text)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        out: dict[str, list[Any]] = {name: [] for name in reader.fieldnames or ()}
        for row in reader:
            for key, text in row.items():
                out[key].append(_parse(text))
    return out


def _parse(text: str | None) -> Any:
    if text is None or text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text
