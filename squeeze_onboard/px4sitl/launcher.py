"""Find and run a real PX4 SITL build (the firmware, not our mock): one instance per ``Px4Sitl``.

A PX4 SITL build is found through a path it is given: the ``path`` argument, else the environment
variable ``PX4_SITL_DIR``. Two layouts are accepted: a prebuilt folder with ``bin/px4`` and ``etc/``
(the layout of ``../shared/px4-sitl``) and a PX4-Autopilot build folder (``build/px4_sitl_default``,
which has the same two entries). Nothing here looks anywhere else.

Each instance runs in a fresh working directory (PX4 writes parameters, ULogs and its dataman there)
with its own copy of the ROMFS ``etc/`` (so airframes of ours can be added, as PX4's docs describe) and
its own ``bin/`` of module links: PX4's startup scripts call ``px4-<module>``, which must be links to
the ``px4`` binary on ``PATH`` (a copied build may hold them as plain files).

Ports of instance N (PX4's rcS and px4-rc.mavlink): the onboard/API MAVLink link binds UDP 14580+N and
sends to 14540+N; the GCS link binds 18570+N and sends to 14550; an external simulator accepts PX4's
TCP connection on 4560+N. ``MAV_SYS_ID`` would be N+1: we pin it to ``system_id`` (1 by default).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import fcntl
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TextIO

from squeeze_onboard.errors import SqueezeError

PX4_SITL_DIR_ENV = "PX4_SITL_DIR"
API_BIND_PORT = 14580
API_REMOTE_PORT = 14540
GCS_BIND_PORT = 18570
SIMULATOR_TCP_PORT = 4560
MAX_INSTANCE = 60  # PX4 itself allows more; the port ranges above stay apart up to here
BOOT_DONE_PATTERN = "Startup script returned successfully"
BOOT_FAILED_PATTERN = "Startup script returned with return value"
STOP_TIMEOUT_S = 5.0


class Px4SitlError(SqueezeError, RuntimeError):
    """PX4 SITL could not be found, started, or did not reach the state waited for."""


class Px4NotFoundError(Px4SitlError, FileNotFoundError):
    """No PX4 SITL build at the given path (or none given)."""


@dataclass(frozen=True, slots=True)
class Px4Install:
    """A PX4 SITL build: the firmware binary and the ROMFS folder it boots from."""

    root: Path
    binary: Path
    etc_dir: Path

    def airframe_names(self) -> list[str]:
        folder = self.etc_dir / "init.d-posix" / "airframes"
        return sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []


def find_px4_sitl(path: str | Path | None = None) -> Px4Install:
    """The PX4 SITL build at ``path``, else at ``$PX4_SITL_DIR``; ``Px4NotFoundError`` if none."""
    where = path if path is not None else os.environ.get(PX4_SITL_DIR_ENV) or None
    if where is None:
        raise Px4NotFoundError(
            f"no PX4 SITL build given: pass its folder or set {PX4_SITL_DIR_ENV} to a folder holding "
            "bin/px4 and etc/ (a prebuilt SITL, or PX4-Autopilot/build/px4_sitl_default)"
        )
    root = Path(where).expanduser().resolve()
    binary, etc_dir = root / "bin" / "px4", root / "etc"
    if not binary.is_file() or not os.access(binary, os.X_OK):
        raise Px4NotFoundError(f"PX4 SITL at {root}: no executable bin/px4")
    if not (etc_dir / "init.d-posix" / "rcS").is_file():
        raise Px4NotFoundError(f"PX4 SITL at {root}: no etc/init.d-posix/rcS (the ROMFS PX4 boots from)")
    return Px4Install(root, binary, etc_dir)


def _px4_serving(instance: int) -> bool:
    """True if a PX4 of this instance number answers on its command socket (/tmp/px4-sock-N)."""
    path = f"/tmp/px4-sock-{instance}"
    if not os.path.exists(path):
        return False
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        try:
            s.connect(path)
        except OSError:
            return False
    return True


def _claim(instance: int) -> TextIO | None:
    """Our own lock on an instance number, held while the instance runs: two launchers never pick the
    same number in the seconds before PX4 binds its ports. None if another launcher holds it."""
    f = open(f"/tmp/squeeze-px4-instance-{instance}.lock", "a")  # noqa: SIM115 (held until release)
    try:
        fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.close()
        return None
    return f


def _port_free(kind: int, port: int) -> bool:
    with socket.socket(socket.AF_INET, kind) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def instance_ports(instance: int) -> dict[str, int]:
    return {
        "api_bind": API_BIND_PORT + instance,
        "api_remote": API_REMOTE_PORT + instance,
        "gcs_bind": GCS_BIND_PORT + instance,
        "simulator_tcp": SIMULATOR_TCP_PORT + instance,
    }


def claim_instance(first: int = 0) -> tuple[int, TextIO]:
    """The first instance number from ``first`` that no PX4 serves and whose ports are free, claimed
    (release the returned lock file by closing it)."""
    for i in range(first, MAX_INSTANCE):
        lock = _claim(i)
        if lock is None:
            continue
        ports = instance_ports(i)
        if (
            not _px4_serving(i)
            and _port_free(socket.SOCK_DGRAM, ports["api_bind"])
            and _port_free(socket.SOCK_DGRAM, ports["api_remote"])
            and _port_free(socket.SOCK_DGRAM, ports["gcs_bind"])
            and _port_free(socket.SOCK_STREAM, ports["simulator_tcp"])
        ):
            return i, lock
        lock.close()
    raise Px4SitlError(f"no free PX4 instance number in {first}..{MAX_INSTANCE - 1}")


PR_SET_PDEATHSIG = 1  # prctl(2): the signal the child gets when its parent dies


def _die_with_parent() -> None:
    """In the child before exec: SIGKILL when the launching process dies. PX4 in lockstep ignores
    SIGTERM while no simulator advances its clock, so an orphan would otherwise run forever."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)


def _param_text(value: float | int) -> str:
    """A parameter value as PX4's ``param set`` reads it: whole numbers without a decimal point."""
    if isinstance(value, float) and value.is_integer():
        return str(int(value))
    return str(value)


def _copy_tree_writable(src: Path, dst: Path) -> None:
    """Copy a (possibly read-only) tree so that the copy is writable: no modes are carried over."""
    for folder, _dirs, files in os.walk(src):
        target = dst / Path(folder).relative_to(src)
        target.mkdir(parents=True, exist_ok=True)
        for name in files:
            shutil.copyfile(Path(folder) / name, target / name)


class Px4Sitl:
    """One running PX4 SITL instance; ``start()``, ``wait_for_boot()``, ``stop()`` (or use ``with``).

    ``model`` is PX4_SIM_MODEL (an airframe name such as ``sihsim_quadx`` or ``none_squeeze``);
    ``airframes`` maps extra airframe file names (``22100_none_squeeze``) to their text, added to the
    ROMFS copy; ``params`` become ``PX4_PARAM_<NAME>`` overrides, applied by rcS after the airframe.
    ``instance`` None claims the first free number from ``first_instance`` (``claim_instance``).
    """

    def __init__(
        self,
        install: Px4Install,
        model: str,
        *,
        instance: int | None = None,
        first_instance: int = 0,
        work_dir: str | Path | None = None,
        airframes: Mapping[str, str] | None = None,
        params: Mapping[str, float | int] | None = None,
        system_id: int = 1,
        extra_env: Mapping[str, str] | None = None,
    ) -> None:
        if not re.fullmatch(r"[A-Za-z0-9_]+", model):
            raise Px4SitlError(f"PX4 model name {model!r}: letters, digits and '_' only")
        self.install = install
        self.model = model
        self._claim: TextIO | None = None
        if instance is None:
            self.instance, self._claim = claim_instance(first_instance)
        else:
            self.instance, self._claim = instance, _claim(instance)
        self.ports = instance_ports(self.instance)
        self._own_dir = work_dir is None
        self.work_dir = Path(tempfile.mkdtemp(prefix="px4sitl-")) if work_dir is None else Path(work_dir)
        self.airframes = dict(airframes or {})
        self.params: dict[str, float | int] = {"MAV_SYS_ID": system_id, **(params or {})}
        self.extra_env = dict(extra_env or {})
        self.log_path = self.work_dir / "px4.log"
        self.process: subprocess.Popen[bytes] | None = None

    # ------------------------------------------------------------ set-up
    def _prepare(self) -> tuple[Path, dict[str, str]]:
        self.work_dir.mkdir(parents=True, exist_ok=True)
        etc = self.work_dir / "romfs" / "etc"
        if etc.exists():
            shutil.rmtree(etc)
        _copy_tree_writable(self.install.etc_dir, etc)
        airframe_dir = etc / "init.d-posix" / "airframes"
        for name, text in self.airframes.items():
            if not re.fullmatch(r"\d+_[A-Za-z0-9_]+", name):
                raise Px4SitlError(f"airframe file name {name!r}: must be <autostart id>_<model>")
            (airframe_dir / name).write_text(text, encoding="utf-8")
        known = [n.split("_", 1)[1] for n in os.listdir(airframe_dir) if "_" in n and "." not in n]
        if self.model not in known:
            raise Px4SitlError(f"PX4 model {self.model!r}: no airframe file *_{self.model} in {airframe_dir}")
        bin_dir = self.work_dir / "bin"
        bin_dir.mkdir(exist_ok=True)
        for entry in self.install.binary.parent.iterdir():
            link = bin_dir / entry.name
            if link.exists() or link.is_symlink():
                continue
            if entry.name == "px4" or (entry.name.startswith("px4-") and not entry.name.endswith(".sh")):
                link.symlink_to(self.install.binary)
            else:
                shutil.copyfile(entry, link)
        env = {k: v for k, v in os.environ.items() if not k.startswith("PX4_")}
        env.update(
            PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}",
            PX4_SIM_MODEL=self.model,
            HEADLESS="1",
        )
        for name, value in self.params.items():
            env[f"PX4_PARAM_{name}"] = _param_text(value)
        env.update(self.extra_env)
        return etc, env

    def start(self) -> None:
        if self.process is not None:
            raise Px4SitlError("this PX4 instance was already started")
        etc, env = self._prepare()
        binary = str(self.work_dir / "bin" / "px4")
        cmd = [binary, "-d", str(etc), "-w", str(self.work_dir), "-i", str(self.instance)]
        log = self.log_path.open("wb")
        try:
            self.process = subprocess.Popen(
                cmd,
                cwd=self.work_dir,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
            )
        finally:
            log.close()

    # ------------------------------------------------------------ state
    def log_text(self) -> str:
        try:
            return self.log_path.read_text(encoding="utf-8", errors="replace")
        except FileNotFoundError:
            return ""

    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def wait_for(self, pattern: str, timeout_s: float) -> str:
        """Wait until the log holds a line matching ``pattern`` (a regex); returns the line."""
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while True:
            for line in self.log_text().splitlines():
                if rx.search(line):
                    return line
            if not self.running():
                raise Px4SitlError(f"PX4 exited before /{pattern}/; last log lines:\n{self.tail()}")
            if time.monotonic() > deadline:
                raise Px4SitlError(f"PX4 did not log /{pattern}/ within {timeout_s:g} s:\n{self.tail()}")
            time.sleep(0.05)

    def wait_for_boot(self, timeout_s: float = 30.0) -> None:
        """Wait for rcS to finish; an error if it failed (its last lines are in the message)."""
        line = self.wait_for(f"{BOOT_DONE_PATTERN}|{BOOT_FAILED_PATTERN}", timeout_s)
        if BOOT_FAILED_PATTERN in line:
            raise Px4SitlError(f"PX4's startup script failed:\n{self.tail()}")

    def tail(self, lines: int = 25) -> str:
        return "\n".join(self.log_text().splitlines()[-lines:])

    # ------------------------------------------------------------ stop
    def stop(self) -> int | None:
        """SIGTERM (then SIGKILL after 5 s: PX4 in lockstep cannot finish its shutdown once the simulator
        stopped stepping its clock) to PX4's process group; returns its exit code."""
        proc = self.process
        if proc is None:
            self._release()
            return None
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(STOP_TIMEOUT_S)
        self._release()
        return proc.returncode

    def _release(self) -> None:
        if self._claim is not None:
            self._claim.close()
            self._claim = None

    def cleanup(self) -> None:
        """Stop, and remove the working directory if this object made it."""
        self.stop()
        if self._own_dir:
            shutil.rmtree(self.work_dir, ignore_errors=True)

    def __enter__(self) -> Px4Sitl:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
