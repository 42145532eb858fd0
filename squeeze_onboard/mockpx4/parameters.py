"""The PX4 parameters the mock implements, and PX4's parameter-protocol value encoding.

PX4 stores INT32 and FLOAT parameters only. On the wire (PARAM_VALUE / PARAM_SET, a float field) it
encodes ints *bytewise*: the four bytes of the int32 are sent as the float's bytes
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), not converted numerically.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from dataclasses import dataclass

PARAM_TYPE_INT32 = 6  # MAV_PARAM_TYPE_INT32
PARAM_TYPE_REAL32 = 9  # MAV_PARAM_TYPE_REAL32
PARAM_ID_LEN = 16  # PARAM_VALUE.param_id: 16 chars, not NUL-terminated when full
# PX4's flight modules (control_allocator, mc_rate_control, mc_att_control, mc_pos_control) subscribe to
# parameter_update as uORB::SubscriptionInterval{ORB_ID(parameter_update), 1_s}.
PARAMETER_UPDATE_INTERVAL_S = 1.0


def int32_to_wire(value: int) -> float:
    """An int32 parameter as PX4 puts it in PARAM_VALUE.param_value (bytewise)."""
    return float(struct.unpack("<f", struct.pack("<i", value))[0])


def wire_to_int32(value: float) -> int:
    """Inverse of ``int32_to_wire``."""
    return int(struct.unpack("<i", struct.pack("<f", value))[0])


def to_real32(value: float) -> float:
    """Round to what a float32 field carries (so echoes compare equal bit for bit)."""
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: name (<= 16 chars), type, default, unit and range (PX4's metadata)."""

    name: str
    param_type: int  # PARAM_TYPE_INT32 or PARAM_TYPE_REAL32
    default: float
    unit: str = ""
    min: float = -math.inf
    max: float = math.inf
    doc: str = ""

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= PARAM_ID_LEN:
            raise ValueError(f"parameter name {self.name!r} must have 1 to {PARAM_ID_LEN} characters")
        if self.param_type not in (PARAM_TYPE_INT32, PARAM_TYPE_REAL32):
            raise ValueError(f"{self.name}: type must be INT32 (6) or REAL32 (9), got {self.param_type}")
        if not self.min <= self.default <= self.max:
            raise ValueError(f"{self.name}: default {self.default} outside [{self.min}, {self.max}]")


class ParamRejectedError(ValueError):
    """A PARAM_SET that the mock refuses; the message says why (sent as STATUSTEXT)."""


class ParamStore:
    """Current parameter values, in a fixed order (PARAM_VALUE.param_index), with a change count."""

    def __init__(self, definitions: Iterable[ParamDef]) -> None:
        self._defs: dict[str, ParamDef] = {}
        for d in definitions:
            if d.name in self._defs:
                raise ValueError(f"parameter {d.name} declared twice")
            self._defs[d.name] = d
        self._names = list(self._defs)
        self._values: dict[str, float] = {n: self._coerce(d, d.default) for n, d in self._defs.items()}
        self.version = 0  # counts changes: what is derived from the values holds while this is unchanged

    @staticmethod
    def _coerce(d: ParamDef, value: float) -> float:
        return float(int(value)) if d.param_type == PARAM_TYPE_INT32 else to_real32(value)

    def __contains__(self, name: object) -> bool:
        return name in self._defs

    def __len__(self) -> int:
        return len(self._names)

    @property
    def names(self) -> list[str]:
        return list(self._names)

    def definition(self, name: str) -> ParamDef:
        return self._defs[name]

    def index(self, name: str) -> int:
        return self._names.index(name)

    def name_at(self, index: int) -> str | None:
        return self._names[index] if 0 <= index < len(self._names) else None

    def get(self, name: str) -> float:
        return self._values[name]

    def get_int(self, name: str) -> int:
        return int(self._values[name])

    def set(self, name: str, value: float) -> float:
        """Set a value after checking it (finite, in range, integral for INT32); returns the stored value."""
        d = self._defs.get(name)
        if d is None:
            raise ParamRejectedError(f"{name}: unknown parameter")
        if not math.isfinite(value):
            raise ParamRejectedError(f"{name}: value {value!r} is not finite")
        if d.param_type == PARAM_TYPE_INT32 and value != int(value):
            raise ParamRejectedError(f"{name}: INT32 parameter got non-integer {value!r}")
        if not d.min <= value <= d.max:
            raise ParamRejectedError(f"{name}: {value:g} outside [{d.min:g}, {d.max:g}] {d.unit}".rstrip())
        stored = self._coerce(d, value)
        changed = stored != self._values[name]
        self._values[name] = stored
        if changed:
            self.version += 1
        return stored

    def set_from_wire(self, name: str, wire_value: float, wire_type: int) -> float:
        """Apply a PARAM_SET payload: the type must be the parameter's own; ints decode bytewise."""
        d = self._defs.get(name)
        if d is None:
            raise ParamRejectedError(f"{name}: unknown parameter")
        if wire_type != d.param_type:
            expected = "INT32" if d.param_type == PARAM_TYPE_INT32 else "REAL32"
            raise ParamRejectedError(f"{name}: is {expected} ({d.param_type}), PARAM_SET type {wire_type}")
        value = float(wire_to_int32(wire_value)) if d.param_type == PARAM_TYPE_INT32 else float(wire_value)
        return self.set(name, value)

    def wire_value(self, name: str) -> float:
        """The value as it goes into PARAM_VALUE.param_value."""
        d = self._defs[name]
        v = self._values[name]
        return int32_to_wire(int(v)) if d.param_type == PARAM_TYPE_INT32 else v


class ParameterUpdateSubscription:
    """One module's view of parameter changes, as PX4's uORB::SubscriptionInterval on parameter_update.

    ``updated(now_s)`` is true when a parameter changed since the module last took an update and the
    interval allows it; the module then re-reads its parameters. After each update the next one is
    allowed an interval after the previous allowed instant, but never more than one interval behind
    ``now_s`` (PX4: ``_last_update = constrain(_last_update + interval, now - interval, now)``). So after
    a quiet interval a change is seen at once and one more right after it; a stream of changes is then
    seen once per interval, with the values of that instant. Times are on the autopilot's clock, which
    starts at ``boot_s`` (PX4's ``_last_update`` starts at 0: nothing is seen in the first interval).
    """

    def __init__(
        self, params: ParamStore, boot_s: float = 0.0, interval_s: float = PARAMETER_UPDATE_INTERVAL_S
    ) -> None:
        self._params = params
        self._boot_s = boot_s
        self._interval_s = interval_s
        self._seen_version = params.version
        self._last_update_s = boot_s

    def updated(self, now_s: float) -> bool:
        if self._params.version == self._seen_version or now_s - self._last_update_s < self._interval_s:
            return False
        self._seen_version = self._params.version
        if now_s - self._boot_s > self._interval_s:
            shifted = self._last_update_s + self._interval_s
            self._last_update_s = min(max(shifted, now_s - self._interval_s), now_s)
        else:
            self._last_update_s = now_s
        return True
