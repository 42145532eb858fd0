"""The flight log's durability: flushed and fsynced every period, bounded and rotated, a header that
says what flew, and a full disk that is reported without reaching the control loop."""

from __future__ import annotations

import csv
import errno
import io
import math
import os
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from squeeze_onboard.runtime import flightlog
from squeeze_onboard.runtime.config import AppConfig
from squeeze_onboard.runtime.flightlog import COLUMNS, FlightLog, read_flight_log, read_header

WAIT_S = 5.0  # [s] longest wait for the writer thread


def _row(t: float, value: float = 1.0) -> list[object]:
    row: list[object] = [value] * len(COLUMNS)
    row[0], row[1], row[2] = t, "leg", "px4"
    return row


def _wait(cond: Callable[[], bool], what: str) -> None:
    deadline = time.monotonic() + WAIT_S
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_rows_reach_the_disk_within_a_second_without_close(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    """A crash (no close) loses at most the last second: rows handed over by time, fsynced."""
    synced: list[int] = []
    real_fsync = os.fsync
    monkeypatch.setattr(flightlog.os, "fsync", lambda fd: (synced.append(fd), real_fsync(fd)))
    path = tmp_path / "flight.csv"
    log = FlightLog(path, flush_rows=10_000, flush_period_s=0.1)  # the row count alone would never flush
    t0 = time.monotonic()
    n = 0
    while time.monotonic() - t0 < 0.4:  # 120 Hz for 0.4 s
        log.row(_row(n / 120.0))
        n += 1
        time.sleep(1 / 120.0)
    # every row older than one hand-over period is written and fsynced, without close()
    _wait(lambda: log.rows_written >= n * 0.5 and bool(synced), "rows written and fsynced")
    on_disk = read_flight_log(path)  # read while the log is still open, as after a power cut
    assert len(on_disk["time_s"]) >= n * 0.5
    log.close()


def test_the_header_records_version_git_revision_and_config(tmp_path: Path,
                                                            monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SQUEEZE_GIT_REVISION", "0123abcd")
    path = tmp_path / "flight.csv"
    log = FlightLog(path, flush_rows=1, config=AppConfig())
    log.row(_row(0.0, math.inf))
    log.close()
    header = read_header(path)
    assert header["version"] == "0.1.0" and header["git_revision"] == "0123abcd"
    assert header["config"]["link"]["url"] == AppConfig().link.url
    assert header["config"]["offboard"]["rate_hz"] == AppConfig().offboard.rate_hz
    data = read_flight_log(path)
    assert math.isnan(data["pos_n_m"][0])  # inf is written as missing: no non-finite text in the log
    assert "inf" not in path.read_text().split("\n", 3)[-1]


def test_the_log_is_bounded_and_rotated_with_a_header_in_every_segment(tmp_path: Path) -> None:
    path = tmp_path / "flight.csv"
    log = FlightLog(path, flush_rows=10, max_bytes=4000, max_files=3)
    for i in range(400):
        log.row(_row(i / 120.0))
    log.close()
    files = sorted(tmp_path.glob("flight*.csv"))
    assert len(files) == 3
    assert sorted(log.status().files) == [str(f) for f in files]
    for f in files:
        assert f.stat().st_size < 4000 + 10 * 400  # one batch past the limit at most
        assert read_header(f)["version"] == "0.1.0"
        assert read_flight_log(f)["time_s"]
    by_part = sorted(files, key=lambda p: int(p.stem.rpartition("part")[2]))
    times = [t for f in by_part for t in read_flight_log(f)["time_s"]]
    assert times == sorted(times) and times[-1] == pytest.approx(399 / 120.0, abs=1e-4)
    assert not path.exists()  # the oldest segment went first


class FullDisk(io.StringIO):
    """A file whose writes fail with ENOSPC while ``full`` is set (as on a full SD card)."""

    def __init__(self, full: threading.Event) -> None:
        super().__init__()
        self.full = full

    def write(self, s: str) -> int:
        if self.full.is_set():
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return super().write(s)

    def close(self) -> None:  # keep the text readable after close
        pass


def test_a_full_disk_is_reported_and_never_reaches_the_loop(tmp_path: Path,
                                                            caplog: pytest.LogCaptureFixture) -> None:
    full = threading.Event()
    files: list[FullDisk] = []

    def opener(path: Path) -> IO[str]:
        files.append(FullDisk(full))
        return files[-1]

    log = FlightLog(tmp_path / "flight.csv", flush_rows=5, opener=opener)
    for i in range(5):
        log.row(_row(i))
    _wait(lambda: log.rows_written == 5, "the first batch")
    full.set()
    t0 = time.perf_counter()
    for i in range(5, 100):
        log.row(_row(i))  # never raises, never blocks
    loop_s = time.perf_counter() - t0
    _wait(lambda: "No space left" in log.status().last_error, "the error to be reported")
    status = log.status()
    assert status.rows_dropped > 0 and "No space left on device" in status.last_error
    assert any("No space left" in r.getMessage() for r in caplog.records if r.levelname == "ERROR")
    assert loop_s < 0.5
    full.clear()  # space is back: the log goes on
    for i in range(100, 105):
        log.row(_row(i))
    log.close()
    assert log.rows_written >= 10
    assert "\n104," in files[-1].getvalue()


def test_a_stuck_writer_drops_batches_instead_of_growing(tmp_path: Path) -> None:
    release = threading.Event()

    class Stuck(io.StringIO):
        def write(self, s: str) -> int:
            release.wait(WAIT_S)
            return super().write(s)

    log = FlightLog(tmp_path / "flight.csv", flush_rows=1, opener=lambda p: Stuck())
    t0 = time.perf_counter()
    for i in range(flightlog.QUEUE_BATCHES + 50):
        log.row(_row(i))
    assert time.perf_counter() - t0 < 0.5
    assert log.status().rows_dropped >= 40 and "queue full" in log.status().last_error
    release.set()
    log.close()


_CELL_VALUES = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.booleans(),
    st.integers(-(10**6), 10**6),
    st.sampled_from(["leg", "takeoff", "px4", "", "a,b", 'say "x"']),
    st.floats(allow_nan=True, allow_infinity=True).map(np.float64),
    st.none(),
)


@given(st.lists(st.lists(_CELL_VALUES, min_size=1, max_size=12), min_size=1, max_size=4))
def test_csv_text_is_what_one_cell_at_a_time_wrote(rows: list[list[object]]) -> None:
    buf = io.StringIO()
    writer = csv.writer(buf)
    for row in rows:
        writer.writerow([flightlog._cell(v) for v in row])  # the writer before it formatted rows at once
    assert flightlog._csv_text(rows) == buf.getvalue()
