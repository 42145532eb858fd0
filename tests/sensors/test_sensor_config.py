"""The sensor sections of the two YAML files load, agree with each other, and reject bad values."""

from __future__ import annotations

from pathlib import Path

import pytest

from squeeze_onboard.drivers.params import ArmImuParams, MocapParams
from squeeze_onboard.emulators.params import SensorEmulationParams
from squeeze_onboard.errors import ConfigError
from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

CONFIG = Path(__file__).resolve().parents[2] / "config"


def load() -> tuple[SensorEmulationParams, MocapParams, ArmImuParams]:
    sim = load_yaml_mapping(CONFIG / "sim.yaml")
    app = load_yaml_mapping(CONFIG / "squeeze.yaml")
    return (build_dataclass(SensorEmulationParams, sim["sensors"], "sensors"),
            build_dataclass(MocapParams, app["mocap"], "mocap"),
            build_dataclass(ArmImuParams, app["arm_imu"], "arm_imu"))


def test_simulator_and_app_sections_describe_the_same_sensors() -> None:
    sensors, mocap, arm_imu = load()
    # the app finds the simulator's rigid body and ports, and expects the rate the hub sends
    assert mocap.rigid_body_name in ("", sensors.natnet.rigid_body_name)
    assert mocap.rigid_body_id in (-1, sensors.natnet.rigid_body_id)
    assert (mocap.command_port, mocap.multicast) == (sensors.natnet.command_port, sensors.natnet.multicast)
    assert mocap.expected_rate_min_hz <= sensors.natnet.rate_hz <= mocap.expected_rate_max_hz
    assert arm_imu.expected_rate_hz == sensors.arm_imu.rate_hz


@pytest.mark.parametrize(("cls", "data", "message"), [
    (SensorEmulationParams, {"natnet": {"dropout_probability": 1.5}}, "sensors.natnet.dropout_probability"),
    (SensorEmulationParams, {"arm_imu": {"outage_windows_s": [[3.0, 1.0]]}}, "window end"),
    (SensorEmulationParams, {"natnet": {"multicast": True, "data_port": 0}}, "fixed data_port"),
    (MocapParams, {"rigid_body_id": 4}, "exactly one of rigid_body_name"),
    (MocapParams, {"rigid_body_nam": "x"}, "unknown key"),
    (ArmImuParams, {"reconnect_backoff_initial_s": 5.0, "reconnect_backoff_max_s": 1.0}, "backoff"),
])
def test_bad_sensor_config_is_rejected_with_its_path(cls: type, data: dict[str, object],
                                                     message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        build_dataclass(cls, data, "sensors" if cls is SensorEmulationParams else "x")
