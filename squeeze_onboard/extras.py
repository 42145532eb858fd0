"""Optional dependencies: the flight app installs without them, the commands that need one say which extra.

``pip install squeeze-onboard`` (and tools/install-service) installs what flies: numpy, PyYAML, pymavlink,
MAVSDK, pyserial, natnet. Plots need ``[plots]`` (matplotlib); the evaluation suite needs ``[eval]``
(tqdm, Dask distributed, matplotlib for its figures); ``[test]`` pulls both and the test tools.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from squeeze_onboard.errors import SqueezeError


class MissingExtraError(SqueezeError, ImportError):
    """A command needs a package of an optional extra that is not installed; the message says which."""


def require(module: str, extra: str, what: str) -> ModuleType:
    """Import ``module`` or raise MissingExtraError naming the ``extra`` that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        package = module.split(".")[0]
        raise MissingExtraError(
            f"{what} needs {package}, which the flight install leaves out: "
            f"pip install 'squeeze-onboard[{extra}]' (or tools/_venv.sh, which installs [test])"
        ) from exc
