"""The flight log: one CSV row per control step, written by a thread off the control loop's critical path.

The loop appends a tuple of numbers to an in-memory batch (a list append); every ``flush_rows`` rows, and
at least every ``FLUSH_PERIOD_S``, the batch goes to a writer thread through a bounded queue. The writer
writes it, flushes and ``fsync``s at most ``FLUSH_PERIOD_S`` later, so a crash or a power cut loses at
most the last second of rows (two periods).

Each file starts with ``#`` comment lines (the app's version, the git revision, the config as JSON) and
the CSV header; pandas reads it with ``comment="#"``, ``read_flight_log`` and the evaluation skip them.
Booleans are 0/1, missing and non-finite values are empty. A file that reaches ``max_bytes`` is closed and
the log goes on in ``NAME.part1.csv``, ``NAME.part2.csv`` ... (each with the header); beyond
``max_files`` segments the oldest is deleted, so the log never holds more than ``max_bytes x max_files``.

A full disk (or any write error) never reaches the control loop: the writer counts it (``status()``),
logs it (the first few, then one in a hundred) and drops that batch; the next batch tries again. If the
writer falls behind, batches beyond ``QUEUE_BATCHES`` are dropped and counted, so memory stays bounded
and ``row`` never blocks.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import logging
import math
import os
import queue
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import squeeze_onboard

log = logging.getLogger(__name__)

WRITER_JOIN_TIMEOUT_S = 5.0
FLUSH_PERIOD_S = 0.5  # [s] hand-over and fsync period: a power cut loses at most 2 periods = 1 s
MAX_FILE_BYTES = 64 * 1024 * 1024  # [B] ~40 min at 120 Hz (~230 B a row): one flight per file
MAX_FILES = 8  # segments kept: the log holds at most 512 MiB
QUEUE_BATCHES = 64  # batches waiting for the writer (>= 32 s at 120 Hz) before new ones are dropped
_LOG_FIRST_ERRORS = 3
_LOG_EVERY_N_ERRORS = 100
_GIT_TIMEOUT_S = 2.0
REVISION_FILE = Path(squeeze_onboard.__file__).with_name("REVISION")  # written by tools/install-service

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

Opener = Callable[[Path], IO[str]]


def _open_text(path: Path) -> IO[str]:
    return path.open("w", newline="", encoding="utf-8")


@dataclass(frozen=True, slots=True)
class FlightLogStatus:
    """What the writer did so far (readable from any thread)."""

    rows_written: int
    rows_dropped: int  # lost to write errors or a full queue
    write_errors: int
    last_error: str  # empty while nothing failed
    files: tuple[str, ...]  # the segments on disk now, oldest first


def git_revision() -> str:
    """The source's git revision: $SQUEEZE_GIT_REVISION, the REVISION file of an install, or git."""
    env = os.environ.get("SQUEEZE_GIT_REVISION")
    if env:
        return env.strip()
    with contextlib.suppress(OSError):
        return REVISION_FILE.read_text(encoding="utf-8").strip()
    try:
        proc = subprocess.run(["git", "rev-parse", "HEAD"], cwd=REVISION_FILE.parent, capture_output=True,
                              text=True, timeout=_GIT_TIMEOUT_S, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    return proc.stdout.strip() if proc.returncode == 0 and proc.stdout.strip() else "unknown"


def _jsonable(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, tuple | list):
        return [_jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, bool | int | float | str):
        return value
    return repr(value)


def header_lines(config: Any = None) -> list[str]:
    """The ``#`` lines that open every segment: version, git revision, config (JSON, one line)."""
    lines = [f"# squeeze-onboard {squeeze_onboard.__version__} git {git_revision()}",
             f"# started {time.strftime('%Y-%m-%dT%H:%M:%S%z')}"]
    if config is not None:
        lines.append("# config " + json.dumps(_jsonable(config), sort_keys=True, separators=(",", ":")))
    return lines


class FlightLog:
    """Buffered CSV writer; ``row(...)`` is cheap and never blocks on disk (see the module doc)."""

    def __init__(
        self,
        path: str | Path,
        flush_rows: int,
        *,
        config: Any = None,
        clock: Callable[[], float] = time.monotonic,
        flush_period_s: float = FLUSH_PERIOD_S,
        max_bytes: int = MAX_FILE_BYTES,
        max_files: int = MAX_FILES,
        opener: Opener = _open_text,
    ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._flush_rows = flush_rows
        self._clock = clock
        self._flush_period_s = flush_period_s
        self._max_bytes = max_bytes
        self._max_files = max(1, max_files)
        self._opener = opener
        self._config = config
        self._header: list[str] | None = None  # built by the writer: git may take a moment
        self._batch: list[Sequence[Any]] = []
        self._handed_over_s = clock()
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=QUEUE_BATCHES)
        self._lock = threading.Lock()
        self._rows_written = 0
        self._rows_dropped = 0
        self._write_errors = 0
        self._last_error = ""
        self._segments: list[Path] = []
        self._thread = threading.Thread(target=self._writer, name="flightlog-writer", daemon=True)
        self._thread.start()

    # -- loop side ---------------------------------------------------------------------------------
    def row(self, values: Sequence[Any]) -> None:
        if len(values) != len(COLUMNS):
            raise ValueError(f"flight log row has {len(values)} values, expected {len(COLUMNS)}")
        self._batch.append(values)
        due = self._clock() - self._handed_over_s >= self._flush_period_s
        if due or len(self._batch) >= self._flush_rows:
            self.flush()

    def flush(self) -> None:
        self._handed_over_s = self._clock()
        if not self._batch:
            return
        batch, self._batch = self._batch, []
        try:
            self._queue.put_nowait(batch)
        except queue.Full:  # the writer is stuck (a dying disk): drop, count, never block the loop
            self._error(len(batch), "writer behind: queue full")

    def close(self) -> None:
        self.flush()
        with contextlib.suppress(queue.Full):
            self._queue.put(_SENTINEL, timeout=WRITER_JOIN_TIMEOUT_S)
        self._thread.join(WRITER_JOIN_TIMEOUT_S)

    @property
    def rows_written(self) -> int:
        return self.status().rows_written

    def status(self) -> FlightLogStatus:
        with self._lock:
            return FlightLogStatus(self._rows_written, self._rows_dropped, self._write_errors,
                                   self._last_error, tuple(str(p) for p in self._segments))

    def _error(self, rows: int, what: str) -> None:
        with self._lock:
            self._rows_dropped += rows
            self._write_errors += 1
            self._last_error = what
            n = self._write_errors
        if n <= _LOG_FIRST_ERRORS or n % _LOG_EVERY_N_ERRORS == 0:
            log.error("flight log %s: %s; %d rows dropped so far (%d errors)", self.path, what,
                      self._rows_dropped, n)

    # -- writer thread -----------------------------------------------------------------------------
    def _segment_path(self, index: int) -> Path:
        if index == 0:
            return self.path
        return self.path.with_name(f"{self.path.stem}.part{index}{self.path.suffix}")

    def _writer(self) -> None:
        fh: IO[str] | None = None
        size = 0
        index = 0
        synced_s = self._clock()
        dirty = False
        while True:
            try:
                batch = self._queue.get(timeout=self._flush_period_s)
            except queue.Empty:
                batch = None
            if batch is _SENTINEL:
                break
            try:
                if batch:
                    if fh is None or size >= self._max_bytes:
                        if fh is not None:
                            self._sync(fh)
                            fh.close()
                            index += 1
                        fh = None
                        fh, size = self._open_segment(index)
                    text = _csv_text(batch)
                    fh.write(text)
                    size += len(text.encode("utf-8"))
                    dirty = True
                    with self._lock:
                        self._rows_written += len(batch)
                if fh is not None and dirty and self._clock() - synced_s >= self._flush_period_s:
                    self._sync(fh)
                    synced_s = self._clock()
                    dirty = False
            except (OSError, ValueError) as exc:  # ENOSPC, EIO, a file closed under us
                self._error(len(batch) if batch else 0, _describe(exc))
        if fh is not None:
            with contextlib.suppress(OSError, ValueError):
                self._sync(fh)
            with contextlib.suppress(OSError, ValueError):
                fh.close()

    def _open_segment(self, index: int) -> tuple[IO[str], int]:
        path = self._segment_path(index)
        fh = self._opener(path)
        with self._lock:
            self._segments.append(path)
            old = self._segments[: -self._max_files]
            self._segments = self._segments[-self._max_files :]
        for p in old:
            with contextlib.suppress(OSError):
                p.unlink()
        if self._header is None:
            self._header = header_lines(self._config)
        text = "".join(line + "\n" for line in self._header) + _csv_text([COLUMNS])
        fh.write(text)
        return fh, len(text.encode("utf-8"))

    @staticmethod
    def _sync(fh: IO[str]) -> None:
        fh.flush()
        try:
            fd = fh.fileno()
        except (OSError, ValueError, io.UnsupportedOperation):
            return  # not a real file (tests)
        os.fsync(fd)


def _describe(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.errno is not None:
        return f"{os.strerror(exc.errno)} ({exc.__class__.__name__}, errno {exc.errno})"
    return f"{exc.__class__.__name__}: {exc}"


def _csv_text(rows: Sequence[Sequence[Any]]) -> str:
    buf = io.StringIO()
    csv.writer(buf).writerows(map(_cells, rows))
    return buf.getvalue()


def _cells(row: Sequence[Any]) -> list[Any]:
    """``[_cell(v) for v in row]``, the row's floats (most of its cells) formatted without the call."""
    isfinite = math.isfinite
    return [
        (f"{v:.6g}" if isfinite(v) else "") if type(v) is float else _cell(v)  # numpy floats: _cell
        for v in row
    ]


def _cell(value: Any) -> Any:
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, float):
        return f"{value:.6g}" if math.isfinite(value) else ""
    return value


def read_flight_log(path: str | Path) -> dict[str, list[Any]]:
    """Columns of a flight log as lists (numbers as floats, empty as NaN, text as text; ``#`` skipped)."""
    with Path(path).open(newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(line for line in fh if not line.startswith("#"))
        out: dict[str, list[Any]] = {name: [] for name in reader.fieldnames or ()}
        for row in reader:
            for key, text in row.items():
                if key in out:
                    out[key].append(_parse(text))
    return out


def read_header(path: str | Path) -> dict[str, Any]:
    """The ``#`` header of a flight log: version, git revision and (when recorded) the config."""
    out: dict[str, Any] = {}
    with Path(path).open(encoding="utf-8") as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            text = line[1:].strip()
            if text.startswith("squeeze-onboard "):
                parts = text.split()
                out["version"] = parts[1]
                out["git_revision"] = parts[3] if len(parts) > 3 else "unknown"
            elif text.startswith("config "):
                out["config"] = json.loads(text[len("config ") :])
            elif text.startswith("started "):
                out["started"] = text[len("started ") :]
    return out


def _parse(text: str | None) -> Any:
    if text is None or text == "":
        return math.nan
    try:
        return float(text)
    except ValueError:
        return text
