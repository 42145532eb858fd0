"""The abort latch and the app's exit codes: no flight after an abort without a person.

An abort (mocap or link loss, a stalled loop, a task that raised, an abort criterion, a stop while the
vehicle was armed) writes ``abort-latch.json`` into the state directory (systemd's ``StateDirectory=``,
handed to the app as ``$STATE_DIRECTORY``; ``failsafe.state_directory`` overrides it). A run also writes
``run-marker.json`` when it starts and removes it only when it ends cleanly, so a run that was killed
(SIGKILL, the watchdog, a power cut) leaves the marker behind: the next start counts that as an abort too.

While the latch is set, or the vehicle is found armed (or in the air) at start, the app never arms and
never switches the autopilot's mode: it streams vision (what PX4's position hold and landing need for a
pilot's recovery) and heartbeats, and nothing else. ``squeeze-onboard clear-abort`` removes both files
and prints what it removed.

The exit codes live here, once; systemd/squeeze-onboard.service lists the abort codes in
``RestartPreventExitStatus=`` (a test checks they agree).
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from dataclasses import asdict, dataclass
from enum import IntEnum
from pathlib import Path

log = logging.getLogger(__name__)

LATCH_FILE = "abort-latch.json"
RUN_MARKER_FILE = "run-marker.json"
STATE_DIRECTORY_ENV = "STATE_DIRECTORY"  # set by systemd for StateDirectory= (colon-separated if several)
FALLBACK_STATE_DIRECTORY = "state"  # relative to the working directory, outside systemd
BOOT_ID_PATH = Path("/proc/sys/kernel/random/boot_id")


class ExitCode(IntEnum):
    """The process exit status of ``squeeze-onboard run``."""

    OK = 0  # mission done (or stopped cleanly on the ground)
    MISSION_FAILED = 1  # the mission ended without reaching its goal, nothing aborted
    PREFLIGHT_FAILED = 2  # nothing armed: a restart may try again
    ABORTED = 3  # an in-flight abort (failsafe): never restarted by systemd
    TASK_FAILED = 4  # a task raised: failsafe flown, never restarted
    LATCHED = 5  # refused to fly: the abort latch is set or the vehicle was armed at start


# Exit codes after which systemd must not restart the service (RestartPreventExitStatus=).
ABORT_EXIT_CODES = (ExitCode.ABORTED, ExitCode.TASK_FAILED, ExitCode.LATCHED)


@dataclass(frozen=True, slots=True)
class LatchRecord:
    """What an abort left behind: why, when (wall clock, for a person), by which process, in which boot."""

    reason: str
    time_unix_s: float
    pid: int
    boot_id: str


def boot_id() -> str:
    """This boot's id (Linux), or '' where there is none."""
    try:
        return BOOT_ID_PATH.read_text().strip()
    except OSError:
        return ""


def state_directory(configured: str) -> Path:
    """The configured state directory, else systemd's ``$STATE_DIRECTORY`` (its first entry), else
    ``./state``."""
    if configured:
        return Path(configured)
    env = os.environ.get(STATE_DIRECTORY_ENV, "")
    if env:
        return Path(env.split(":")[0])
    return Path(FALLBACK_STATE_DIRECTORY)


class AbortLatch:
    """The latch and the run marker in one state directory. File errors are logged, never raised: a full
    disk must not stop a failsafe (the latch then holds in memory for this run)."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self._memory: LatchRecord | None = None

    @property
    def latch_path(self) -> Path:
        return self.directory / LATCH_FILE

    @property
    def marker_path(self) -> Path:
        return self.directory / RUN_MARKER_FILE

    def read(self) -> LatchRecord | None:
        """The latch as set (on disk or, if the disk failed, in memory), None when clear."""
        record = _read_record(self.latch_path)
        return record if record is not None else self._memory

    def set(self, reason: str) -> LatchRecord:
        """Latch ``reason``; an already set latch keeps its first reason (the cause, not the aftermath)."""
        existing = self.read()
        if existing is not None:
            return existing
        record = LatchRecord(reason, time.time(), os.getpid(), boot_id())
        self._memory = record
        _write_record(self.latch_path, record)
        log.error("abort latch set (%s): %s; `squeeze-onboard clear-abort` after a person has checked the "
                  "vehicle", self.latch_path, reason)
        return record

    def leftover_marker(self) -> LatchRecord | None:
        """The marker of a run that did not end cleanly, if there is one."""
        return _read_record(self.marker_path)

    def mark_running(self) -> None:
        _write_record(self.marker_path, LatchRecord("running", time.time(), os.getpid(), boot_id()))

    def mark_clean_end(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.marker_path.unlink()

    def clear(self) -> list[str]:
        """Remove the latch and a leftover marker; one line per thing removed (empty: nothing was set)."""
        cleared: list[str] = []
        for path, what in ((self.latch_path, "abort latch"), (self.marker_path, "unclean-end marker")):
            record = _read_record(path)
            if record is None and not path.exists():
                continue
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
            if record is None:
                cleared.append(f"{what} {path} (unreadable)")
            else:
                stamp = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(record.time_unix_s))
                cleared.append(f"{what} {path}: {record.reason} (pid {record.pid}, {stamp})")
        self._memory = None
        return cleared


def _read_record(path: Path) -> LatchRecord | None:
    try:
        data = json.loads(path.read_text())
        return LatchRecord(str(data["reason"]), float(data["time_unix_s"]), int(data["pid"]),
                           str(data["boot_id"]))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        # A latch that cannot be read is still a latch: something wrote it.
        return LatchRecord(f"unreadable {path.name} ({exc})", 0.0, 0, "") if path.exists() else None


def _write_record(path: Path, record: LatchRecord) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_text(json.dumps(asdict(record)))
        tmp.replace(path)  # atomic: a reader never sees half a latch
    except OSError as exc:
        log.error("cannot write %s: %s (the latch holds in memory only)", path, exc)
