"""The mock PX4's MAVLink module (PX4's mavlink): links, receiver, streams and parameters together."""

from __future__ import annotations

from typing import Any

from squeeze_onboard.mockpx4.commander import Commander
from squeeze_onboard.mockpx4.estimator import Estimator
from squeeze_onboard.mockpx4.mavlink_links import MavlinkLinks
from squeeze_onboard.mockpx4.mavlink_parameters import MavlinkParameters
from squeeze_onboard.mockpx4.mavlink_receiver import MavlinkReceiver
from squeeze_onboard.mockpx4.mavlink_streams import MavlinkStreams, StreamSource
from squeeze_onboard.mockpx4.parameters import ParamStore
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop


class MavlinkHandler:
    def __init__(
        self,
        p: AutopilotParams,
        params: ParamStore,
        links: MavlinkLinks,
        src: StreamSource,
        commander: Commander,
        estimator: Estimator,
        squeeze: SqueezeAttitudeLoop | None,
        boot_s: float,
    ) -> None:
        self.links = links
        self.streams = MavlinkStreams(p, links, src, boot_s)
        self.parameters = MavlinkParameters(params, p.system_id, links)
        self.receiver = MavlinkReceiver(
            p, links, self.streams, self.parameters, commander, estimator, squeeze
        )

    def add_link(self, name: str) -> int:
        """Register a link; its streams start at the configured default rates."""
        return self.links.add(name, self.streams.default_intervals())

    def stream_interval_s(self, link_id: int, msg_id: int) -> float:
        return self.links.links[link_id].intervals_s.get(msg_id, 0.0)

    def handle(self, link_id: int, msg: Any, now_s: float) -> None:
        self.receiver.handle(link_id, msg, now_s)

    def emit(self, now_s: float) -> None:
        self.streams.emit(now_s)

    def drain(self, link_id: int) -> list[Any]:
        return self.links.drain(link_id, self.parameters.param_value_at)
