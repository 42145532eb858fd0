"""Configuration: YAML files loaded once into frozen, typed, validated dataclasses."""

from squeeze_onboard.settings.loader import (
    apply_overrides,
    build_dataclass,
    field_spec,
    load_yaml_mapping,
    parse_override,
)

__all__ = ["apply_overrides", "build_dataclass", "field_spec", "load_yaml_mapping", "parse_override"]
