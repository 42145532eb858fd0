"""The app's composite configuration (config/squeeze.yaml), loaded once into frozen dataclasses.

``load_app_config(path, overrides)`` reads the file, applies ``--set a.b=v`` overrides, checks the schema
version and builds every section; any error is a ConfigError naming the key path. ``live_update`` gives
the config a SIGHUP reload may switch to: the old one with only the ``live=True`` fields taken from the
new file, plus the list of changed keys that need a restart.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from squeeze_onboard.control.params import ControlParams
from squeeze_onboard.drivers.params import ArmImuParams, MocapParams
from squeeze_onboard.errors import ConfigError
from squeeze_onboard.estimation.params import EstimationParams
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.runtime.params import (
    AbortParams,
    FailsafeParams,
    FlightCheckParams,
    GeometryUpdateParams,
    LinkParams,
    LoggingParams,
    MissionParams,
    OffboardParams,
    PreflightParams,
)
from squeeze_onboard.settings.loader import apply_overrides, build_dataclass, load_yaml_mapping

SCHEMA_VERSION = 1


@dataclass(frozen=True, slots=True)
class AppConfig:
    """Every section of config/squeeze.yaml."""

    schema_version: int = SCHEMA_VERSION
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    control: ControlParams = field(default_factory=ControlParams)
    estimation: EstimationParams = field(default_factory=EstimationParams)
    mocap: MocapParams = field(default_factory=MocapParams)
    arm_imu: ArmImuParams = field(default_factory=ArmImuParams)
    link: LinkParams = field(default_factory=LinkParams)
    offboard: OffboardParams = field(default_factory=OffboardParams)
    preflight: PreflightParams = field(default_factory=PreflightParams)
    failsafe: FailsafeParams = field(default_factory=FailsafeParams)
    flight_checks: FlightCheckParams = field(default_factory=FlightCheckParams)
    abort: AbortParams = field(default_factory=AbortParams)
    geometry_updates: GeometryUpdateParams = field(default_factory=GeometryUpdateParams)
    mission: MissionParams = field(default_factory=MissionParams)
    logging: LoggingParams = field(default_factory=LoggingParams)


def build_app_config(data: dict[str, Any], source: str = "<config>") -> AppConfig:
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise ConfigError(f"{source}: schema_version must be {SCHEMA_VERSION}, got {version!r}")
    try:
        return build_dataclass(AppConfig, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc


def load_app_config(path: str | Path, overrides: Sequence[str] = ()) -> AppConfig:
    """Load and validate config/squeeze.yaml (or another file) with ``key.path=value`` overrides."""
    data = apply_overrides(load_yaml_mapping(path), overrides)
    return build_app_config(data, str(path))


def live_update(old: AppConfig, new: AppConfig) -> tuple[AppConfig, list[str], list[str]]:
    """(config to use, live keys changed, non-live keys changed and ignored until a restart)."""
    applied: list[str] = []
    ignored: list[str] = []
    merged = _merge(old, new, "", applied, ignored)
    assert isinstance(merged, AppConfig)
    return merged, applied, ignored


def _merge(old: Any, new: Any, path: str, applied: list[str], ignored: list[str]) -> Any:
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(old):
        a, b = getattr(old, f.name), getattr(new, f.name)
        key = f"{path}.{f.name}" if path else f.name
        if a == b:
            continue
        if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b) and type(a) is type(b):
            changes[f.name] = _merge(a, b, key, applied, ignored)
        elif f.metadata.get("live"):
            changes[f.name] = b
            applied.append(key)
        else:
            ignored.append(key)
    return dataclasses.replace(old, **changes) if changes else old
