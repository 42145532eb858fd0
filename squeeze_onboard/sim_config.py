"""The simulator's composite configuration (config/sim.yaml), loaded once into frozen dataclasses.

Sections: ``schema_version``, ``physics`` (sim/params.py: PhysicsParams), ``autopilot``
(mockpx4/params.py: AutopilotParams), ``sensors`` (emulators/params.py: SensorEmulationParams).
``load_sim_config(path, overrides)`` applies ``--set a.b=v`` overrides; errors are ConfigErrors with
the key path. The vehicle comes from the ``vehicle`` section of config/squeeze.yaml (or --vehicle)
so the simulator and the app fly the same airframe.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from squeeze_onboard.emulators.params import SensorEmulationParams
from squeeze_onboard.errors import ConfigError
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.px4sitl.params import Px4SitlParams
from squeeze_onboard.settings.loader import apply_overrides, build_dataclass, load_yaml_mapping
from squeeze_onboard.sim.params import PhysicsParams

SIM_SCHEMA_VERSION = 1


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Every section of config/sim.yaml."""

    schema_version: int = SIM_SCHEMA_VERSION
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    autopilot: AutopilotParams = field(default_factory=AutopilotParams)
    sensors: SensorEmulationParams = field(default_factory=SensorEmulationParams)
    px4_sitl: Px4SitlParams = field(default_factory=Px4SitlParams)


def build_sim_config(data: dict[str, Any], source: str = "<sim config>") -> SimConfig:
    version = data.get("schema_version", SIM_SCHEMA_VERSION)
    if version != SIM_SCHEMA_VERSION:
        raise ConfigError(f"{source}: schema_version must be {SIM_SCHEMA_VERSION}, got {version!r}")
    try:
        return build_dataclass(SimConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def load_sim_config(path: str | Path | None, overrides: Sequence[str] = ()) -> SimConfig:
    """Load config/sim.yaml (None = built-in defaults) with ``key.path=value`` overrides applied."""
    data = load_yaml_mapping(path) if path is not None else {}
    return build_sim_config(apply_overrides(data, overrides), str(path or "<defaults>"))


def load_vehicle(path: str | Path | None, overrides: Sequence[str] = ()) -> VehicleParams:
    """The ``vehicle`` section of an app config file (None = built-in defaults), with overrides
    written ``vehicle.key=value``."""
    data = load_yaml_mapping(path) if path is not None else {}
    data = apply_overrides({"vehicle": data.get("vehicle") or {}}, overrides)
    return build_dataclass(VehicleParams, data["vehicle"], "vehicle")
