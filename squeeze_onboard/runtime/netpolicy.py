"""The IP allow-list of the systemd unit, from the config: who the app may exchange datagrams with.

The unit (systemd/squeeze-onboard.service) allows loopback only (``IPAddressDeny=any``,
``IPAddressAllow=localhost``). tools/install-service writes the drop-in
``squeeze-onboard.service.d/network.conf`` with ``python -m squeeze_onboard.runtime.netpolicy CONFIG
[NETWORK ...]``: the mocap server (and its multicast group when ``mocap.multicast``), the autopilot's
host of a ``udpout`` link, the ground station of ``link.gcs_forward_url``, and the extra networks given
(``SQUEEZE_ALLOW_NETWORKS`` at install time: e.g. the ground-station subnet ``192.168.10.0/24``, or the
autopilot's network of a ``udpin`` link bound to a non-loopback address, whose peer is not in the config).
"""

from __future__ import annotations

import ipaddress
import sys
from collections.abc import Sequence
from urllib.parse import urlparse

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.runtime.config import AppConfig, load_app_config

DROPIN_HEADER = (
    "# Written by tools/install-service from {config}: the hosts the config names, plus\n"
    "# SQUEEZE_ALLOW_NETWORKS. The unit allows loopback itself. Re-run the installer after changing\n"
    "# addresses in the config.\n"
    "[Service]\n"
)


def _network(text: str, what: str) -> str:
    try:
        return str(ipaddress.ip_network(text, strict=False))
    except ValueError as exc:
        raise ConfigError(f"{what}: {text!r} is not an IP address or network (CIDR)") from exc


def allowed_networks(config: AppConfig, extra: Sequence[str] = ()) -> list[str]:
    """Non-loopback addresses and networks the app needs, deduplicated, in a stable order."""
    wanted: list[tuple[str, str]] = [(config.mocap.server_address, "mocap.server_address")]
    if config.mocap.multicast:
        wanted.append((config.mocap.multicast_address, "mocap.multicast_address"))
    link = urlparse(config.link.url)
    if link.scheme == "udpout" and link.hostname:
        wanted.append((link.hostname, "link.url"))
    if config.link.gcs_forward_url:
        gcs = urlparse(config.link.gcs_forward_url)
        if gcs.hostname:
            wanted.append((gcs.hostname, "link.gcs_forward_url"))
    wanted += [(net, "SQUEEZE_ALLOW_NETWORKS") for net in extra]
    out: list[str] = []
    for text, what in wanted:
        net = _network(text, what)
        if ipaddress.ip_network(net).is_loopback or net in out:
            continue
        out.append(net)
    return out


def dropin(config: AppConfig, config_name: str, extra: Sequence[str] = ()) -> str:
    """The drop-in's text: one IPAddressAllow= line per network (none: loopback only)."""
    lines = [f"IPAddressAllow={net}\n" for net in allowed_networks(config, extra)]
    return DROPIN_HEADER.format(config=config_name) + "".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m squeeze_onboard.runtime.netpolicy CONFIG [NETWORK ...]", file=sys.stderr)
        return 2
    try:
        text = dropin(load_app_config(args[0]), args[0], [a for arg in args[1:] for a in arg.split()])
    except ConfigError as exc:
        print(f"netpolicy: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
