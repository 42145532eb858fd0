"""The bounded fuzz run of CI (tools/fuzz.py --quick) and regression tests of what the full run found."""

from __future__ import annotations

import importlib.util
import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from natnet.packet_buffer import PacketBuffer

from squeeze_onboard import cli
from squeeze_onboard.drivers.natnet_source import NatNetMocapSource
from squeeze_onboard.drivers.params import MocapParams

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("squeeze_fuzz_tool", ROOT / "tools" / "fuzz.py")
assert _spec is not None and _spec.loader is not None
fuzz = importlib.util.module_from_spec(_spec)
sys.modules["squeeze_fuzz_tool"] = fuzz  # dataclasses look their module up
_spec.loader.exec_module(fuzz)


def test_quick_fuzz_run_finds_nothing_in_any_target() -> None:
    proc = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "fuzz.py"), "--quick", "--cases", "200", "--json"],
        capture_output=True, text=True, timeout=300, check=False,
    )
    report = json.loads(proc.stdout)
    by_name = {t["target"]: t for t in report["targets"]}
    assert set(by_name) == set(fuzz.ALL_TARGETS)
    for name, t in by_name.items():
        assert t["cases"] >= 200, name
        assert t["crashes"] == 0, (name, t["exceptions"])
    assert proc.returncode == 0


def test_the_oracles_catch_what_they_are_for() -> None:
    """A fuzzer whose oracle cannot fail finds nothing: feed each one a violation."""
    with pytest.raises(fuzz.OracleViolationError):
        fuzz.finite("setpoint", (0.0, float("nan")))
    with pytest.raises(fuzz.OracleViolationError, match="not the value"):
        fuzz.check_config_error("squeeze.yaml: link.system_id: must be >= 1",
                                [(("link", "system_id"), "set", 0)])
    with pytest.raises(fuzz.OracleViolationError, match="none of the changed keys"):
        fuzz.check_config_error("squeeze.yaml: vehicle.arm_mass_kg: expected a number, got str 'x'",
                                [(("link", "url"), "set", "x")])
    fuzz.check_config_error("squeeze.yaml: link.system_id: must be >= 1, got 0",
                            [(("link", "system_id"), "set", 0)])


def _modeldef_with_marker_count(count: int) -> bytes:
    payload = struct.pack("<I", 1) + struct.pack("<I", 0) + b"squeeze\0" + struct.pack("<I", count)
    return struct.pack("<HH", 5, len(payload)) + payload


def _frame_with_force_plate_channels(channels: int) -> bytes:
    payload = (struct.pack("<I", 1) + struct.pack("<I", 0) + struct.pack("<I", 0) + struct.pack("<I", 0)
               + struct.pack("<I", 0) + struct.pack("<I", 0) + struct.pack("<I", 1)  # one force plate
               + struct.pack("<II", 1, 1) + struct.pack("<I", channels))
    return struct.pack("<HH", 7, len(payload)) + payload


@pytest.mark.parametrize("datagram", [_modeldef_with_marker_count(2**32 - 1),
                                      _frame_with_force_plate_channels(2**32 - 1)])
def test_a_huge_count_in_a_natnet_datagram_is_refused_at_once(datagram: bytes) -> None:
    """Found by the fuzzer: natnet 0.3.0 spent minutes (and gigabytes) on one 40-byte datagram."""
    source = NatNetMocapSource(MocapParams(rigid_body_name="squeeze", rigid_body_id=-1))
    client = source._make_client()
    process = client._NatNetClient__process_message  # type: ignore[attr-defined]
    process(PacketBuffer(fuzz.natnet_server_info()))
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"past the end|does not fit"):
        process(PacketBuffer(datagram))
    assert time.perf_counter() - t0 < 0.5


def test_natnet_datagrams_from_another_host_are_dropped_and_counted() -> None:
    """Only the configured server may talk to the mocap client: 127.0.0.2 is loopback but not it."""
    source = NatNetMocapSource(MocapParams(server_address="127.0.0.1", local_address="127.0.0.1"))
    client = source._make_client()
    sock = client._NatNetClient__create_socket("127.0.0.1", 0)  # type: ignore[attr-defined]
    port = sock.getsockname()[1]
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as server:
            intruder.bind(("127.0.0.2", 0))
            server.bind(("127.0.0.1", 0))
            intruder.sendto(fuzz.natnet_server_info((4, 1, 0, 0)), ("127.0.0.1", port))
            server.sendto(b"from the server", ("127.0.0.1", port))
            sock.settimeout(2.0)
            data, addr = sock.recvfrom(65536)
        assert data == b"from the server" and addr[0] == "127.0.0.1"
        assert source.health().counter("foreign_datagrams") == 1
    finally:
        sock.close()


def test_cli_names_a_missing_file_instead_of_a_traceback(tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Found by the fuzzer: ``squeeze-onboard plot missing.csv`` raised FileNotFoundError."""
    missing = tmp_path / "missing.csv"
    assert cli.main(["plot", str(missing)]) == 1
    assert str(missing) in capsys.readouterr().err
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00garbage")
    assert cli.main(["check-config", str(binary)]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err


# odd keys a config can hold; the last three found by the full run (a key's repr ending in a backslash)
ODD_KEYS = [
    "a: b", "0/0", "ok\nERROR forged", "trailing ", "backslash at the end\\", "it's \"both\"", "\\': x",
]


@pytest.mark.parametrize("key", ODD_KEYS)
def test_an_odd_key_is_quoted_in_the_error_so_the_path_is_unambiguous(key: str) -> None:
    """Found by the fuzzer: ``geometry_updates.x: y: unknown key`` did not say where the key path ended.
    The full run (100,000 config cases) then found the oracle's own parser losing a key that ends in a
    backslash (``mission['\\x\\\\']``: the quote after an escaped backslash closes it)."""
    from squeeze_onboard.errors import ConfigError
    from squeeze_onboard.runtime.config import build_app_config

    with pytest.raises(ConfigError) as info:
        build_app_config({"schema_version": 1, "geometry_updates": {key: 1.5}}, "squeeze.yaml")
    message = str(info.value)
    assert message.startswith(f"squeeze.yaml: geometry_updates[{key!r}]: unknown key")
    assert "\n" not in message
    assert fuzz.reported_path(message) == f"geometry_updates[{key!r}]"


@pytest.mark.parametrize("name", ["config", "mission"])
def test_a_mutated_case_leaves_the_shared_parsed_base_unchanged(name: str) -> None:
    """The structured targets parse their base once and copy only the sections a case changes: a case
    that wrote through to the base would leak into every later case."""
    import copy
    import random

    target = fuzz.make_target(name)
    before = copy.deepcopy(target._base)
    rng = random.Random(3)
    for _ in range(200):
        mutations = fuzz._random_mutations(target._paths, rng)
        data, applied = fuzz._mutated(target._base, mutations)
        assert applied and data is not target._base
    assert target._base == before
