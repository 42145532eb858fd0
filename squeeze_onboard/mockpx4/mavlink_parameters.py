"""The parameter protocol (PX4's mavlink_parameters): PARAM_REQUEST_LIST / _READ / PARAM_SET."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.mavlink_links import MavlinkLinks
from squeeze_onboard.mockpx4.parameters import (
    PARAM_TYPE_INT32,
    PARAM_TYPE_REAL32,
    ParamRejectedError,
    ParamStore,
)


def param_name(raw: Any) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\0", 1)[0]


class MavlinkParameters:
    def __init__(self, params: ParamStore, system_id: int, links: MavlinkLinks) -> None:
        self.params = params
        self.system_id = system_id
        self.links = links

    def param_value(self, name: str) -> Any:
        d = self.params.definition(name)
        return mav.MAVLink_param_value_message(
            name.encode(),
            self.params.wire_value(name),
            d.param_type,
            len(self.params),
            self.params.index(name),
        )

    def param_value_at(self, index: int) -> Any:
        return self.param_value(self.params.name_at(index) or "")

    def on_request_list(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        queue = self.links.links[link_id].param_queue
        queue.clear()
        queue.extend(range(len(self.params)))

    def on_request_read(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system != self.system_id:
            return
        name = param_name(msg.param_id) if msg.param_index < 0 else self.params.name_at(msg.param_index)
        if name is None or name not in self.params:
            return
        self.links.send(link_id, self.param_value(name))

    def on_set(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system != self.system_id:
            return
        name = param_name(msg.param_id)
        tell = self.links.statustext
        if name not in self.params:
            # PX4 ignores unknown names (no PARAM_VALUE; MAVSDK then times out).
            tell(mav.MAV_SEVERITY_WARNING, f"unknown param {name}", now_s)
            return
        if msg.param_type not in (PARAM_TYPE_INT32, PARAM_TYPE_REAL32):
            tell(mav.MAV_SEVERITY_ERROR, f"param {name}: only INT32/REAL32 supported", now_s)
            return
        if msg.param_type != self.params.definition(name).param_type:
            # Seen on PX4 SITL: a set with the other type is dropped without an echo.
            tell(mav.MAV_SEVERITY_WARNING, f"param {name}: type mismatch, not set", now_s)
            return
        try:
            self.params.set_from_wire(name, float(msg.param_value), int(msg.param_type))
        except ParamRejectedError as exc:
            tell(mav.MAV_SEVERITY_WARNING, f"param rejected: {exc}", now_s)
        # PX4 echoes the (possibly unchanged) value on every link, so all clients see it.
        self.links.broadcast(self.param_value(name))
