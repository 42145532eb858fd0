"""``jit``: compile a physics kernel with numba, its machine code cached on disk; plain Python without numba.

Why numba: the step is scalar arithmetic on a dozen small vectors with branches per contact, which
numpy cannot vectorise (arrays of 3 cost more to create than the arithmetic on them); compiled, the
split functions inline back into one loop (docs/SIMULATOR.md, "Speed").

The compiled code is cached so that a flight does not compile at its start (``cache=True``). numba keys
each cache entry on the source of the decorated function's own file only, so a kernel would keep
running the stale machine code of a function it calls from another file after that file changed. The
cache therefore goes into a folder named after a hash of every source file in this package (and the
numba version). The folder's parent is the first writable of: ``$NUMBA_CACHE_DIR``, systemd's
``$CACHE_DIRECTORY`` (a unit with ``CacheDirectory=``), ``__pycache__`` beside these files (a clone),
the user's cache folder (``$XDG_CACHE_HOME`` or ``~/.cache``). With none writable (a read-only install
under a user without a home) the kernels compile at every start, with one warning; without numba at
all (the lean flight-computer install: the ``sim`` extra is not installed) they run as plain Python,
slower, with the same arithmetic, also with one warning.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., Any])

PACKAGE_DIR = Path(__file__).resolve().parent
CACHE_SUBDIR = "squeeze-sim-kernels"


def source_digest(package_dir: Path = PACKAGE_DIR, numba_version: str = "") -> str:
    """A short hash of every ``*.py`` file in ``package_dir`` (names and contents) and numba's version."""
    h = hashlib.sha256(numba_version.encode())
    for path in sorted(package_dir.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def cache_dir(digest: str, environ: dict[str, str] | os._Environ[str] | None = None,
              package_dir: Path = PACKAGE_DIR) -> Path | None:
    """The folder the compiled kernels of source ``digest`` are cached in, or None if none is writable."""
    env = os.environ if environ is None else environ
    candidates = []
    for var in ("NUMBA_CACHE_DIR", "CACHE_DIRECTORY"):
        if env.get(var):
            # systemd may list several folders separated by colons: the first is this unit's own
            candidates.append(Path(env[var].split(":")[0]) / CACHE_SUBDIR)
    candidates.append(package_dir / "__pycache__" / CACHE_SUBDIR)
    user_cache = Path(env["XDG_CACHE_HOME"]) if env.get("XDG_CACHE_HOME") else Path.home() / ".cache"
    candidates.append(user_cache / "squeeze-onboard" / CACHE_SUBDIR)
    for parent in candidates:
        folder = parent / digest
        if _writable(folder):
            return folder
    return None


def _make_jit() -> Callable[[F], F]:
    try:
        import numba
        from numba.core import config as numba_config
    except ImportError:
        log.warning("numba is not installed: the simulator's physics runs as plain Python, much "
                    "slower (pip install 'squeeze-onboard[sim]')")
        return lambda func: func
    config: Any = numba_config  # module attributes set at import from NUMBA_* variables
    if config.DISABLE_JIT:  # NUMBA_DISABLE_JIT=1: the tests' plain-Python twin run
        return lambda func: func
    folder = cache_dir(source_digest(numba_version=numba.__version__))
    if folder is None:
        log.warning("no writable folder for the simulator's compiled physics (set NUMBA_CACHE_DIR): it "
                    "compiles at every start")

    def jit(func: F) -> F:
        if folder is None:
            return cast(F, numba.njit(cache=False)(func))
        saved = config.CACHE_DIR
        config.CACHE_DIR = str(folder)  # read once, when the dispatcher picks its cache locator
        try:
            return cast(F, numba.njit(cache=True)(func))
        except RuntimeError:  # "cannot cache function ...: no locator available": compile uncached
            return cast(F, numba.njit(cache=False)(func))
        finally:
            config.CACHE_DIR = saved

    return jit


jit = _make_jit()
