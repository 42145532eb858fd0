"""PX4 parameter assignments as an airframe file writes them, ``NAME=value`` (pure: no I/O).

The app's preflight checks or sets such a list over MAVLink (``preflight.px4_tuning``); the mock
autopilot applies one at boot (``autopilot.px4_params``). MAVLink names a parameter with at most
16 characters (PARAM_SET.param_id).
"""

from __future__ import annotations

import math
import re

PARAM_ID_MAX_LEN = 16
_NAME = re.compile(r"[A-Z][A-Z0-9_]*")


def parse_assignment(item: str, where: str) -> tuple[str, float]:
    """``"MC_RR_INT_LIM=0.1"`` -> ("MC_RR_INT_LIM", 0.1); ValueError naming ``where`` and the entry."""
    name, sep, raw = item.partition("=")
    name = name.strip()
    if not sep or not name or not raw.strip():
        raise ValueError(f"{where}: {item!r}: expected NAME=value")
    if not _NAME.fullmatch(name) or len(name) > PARAM_ID_MAX_LEN:
        raise ValueError(
            f"{where}: {item!r}: a PX4 parameter name is upper case letters, digits and _, at most "
            f"{PARAM_ID_MAX_LEN} characters"
        )
    try:
        value = float(raw)
    except ValueError:
        raise ValueError(f"{where}: {item!r}: value is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{where}: {item!r}: value must be finite")
    return name, value
