"""A small, strict dataclass builder for YAML configuration.

Every configuration section is a ``@dataclass(frozen=True, slots=True)`` whose fields carry their
default (the paper's value where the paper gives one), unit and range in ``field_spec(...)``. The
builder rejects unknown keys, wrong types and out-of-range values with the dotted key path and the
expected value in the message (``ConfigError``, a ``ValueError``).

Degrees exist only at this edge: a field declared ``field_spec(..., degrees=True)`` must be named
``*_rad`` (or ``*_rad_s``) and is written in YAML as ``*_deg`` (or ``*_deg_s``); the builder converts.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import re
import types
import typing
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, TypeVar, get_args, get_origin, get_type_hints

import yaml

from squeeze_onboard.errors import ConfigError

T = TypeVar("T")

_RAD_SUFFIXES = (("_rad_s", "_deg_s"), ("_rad", "_deg"))
# libyaml's safe loader where PyYAML was built with it (same documents, same errors; the pure-Python one
# took 70 ms for config/squeeze.yaml)
_YAML_LOADER: Any = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


def field_spec(
    default: Any = dataclasses.MISSING,
    *,
    unit: str = "",
    doc: str = "",
    min: float | None = None,
    max: float | None = None,
    min_exclusive: bool = False,
    degrees: bool = False,
    live: bool = False,
    default_factory: Any = dataclasses.MISSING,
) -> Any:
    """Declare a config field: default, unit, one-line rationale/doc, range, degree edge, live-reloadable."""
    metadata = {
        "unit": unit,
        "doc": doc,
        "min": min,
        "max": max,
        "min_exclusive": min_exclusive,
        "degrees": degrees,
        "live": live,
    }
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    if isinstance(default, list | dict):
        raise TypeError("use a tuple or default_factory for mutable defaults")
    return dataclasses.field(default=default, metadata=metadata)


def yaml_key(field: dataclasses.Field[Any]) -> str:
    """The key a field is written under in YAML (``*_deg`` for degree-edge fields)."""
    if field.metadata.get("degrees"):
        for rad, deg in _RAD_SUFFIXES:
            if field.name.endswith(rad):
                return field.name[: -len(rad)] + deg
        raise TypeError(f"degree field {field.name!r} must end in _rad or _rad_s")
    return field.name


def load_yaml_mapping(path: str | Path) -> dict[str, Any]:
    """Read a YAML file whose top level is a mapping; errors name the file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read config file: {exc.strerror or exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{p}: not UTF-8 text (byte {exc.object[exc.start]:#04x} at {exc.start})") from exc
    try:
        data = yaml.load(text, Loader=_YAML_LOADER)  # a safe loader (no Python objects)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{p}: not valid YAML: {exc}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: top level must be a mapping, got {type(data).__name__}")
    return data


def parse_override(text: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value`` (value in YAML syntax) into (["a", "b", "c"], value)."""
    if "=" not in text:
        raise ConfigError(f"override {text!r}: expected key.path=value")
    key, raw = text.split("=", 1)
    parts = [p for p in key.strip().split(".") if p]
    if not parts:
        raise ConfigError(f"override {text!r}: empty key path")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML: {exc}") from exc
    return parts, value


def add_override_argument(parser: argparse.ArgumentParser, help_text: str) -> None:
    """The ``--set KEY=VALUE`` option every command line of the project takes (into ``overrides``)."""
    parser.add_argument(
        "--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help=help_text
    )


def apply_overrides(data: Mapping[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Return a deep copy of ``data`` with each ``key.path=value`` override applied."""
    result: dict[str, Any] = _deep_copy(data)
    for text in overrides:
        parts, value = parse_override(text)
        node = result
        for i, part in enumerate(parts[:-1]):
            child = node.get(part)
            if child is None:
                child = {}
                node[part] = child
            if not isinstance(child, dict):
                raise ConfigError(f"override {text!r}: {'.'.join(parts[: i + 1])} is not a section")
            node = child
        node[parts[-1]] = value
    return result


def _deep_copy(data: Any) -> Any:
    if isinstance(data, Mapping):
        return {k: _deep_copy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deep_copy(v) for v in data]
    return data


@functools.cache
def _schema(cls: type) -> tuple[dict[str, Any], dict[str, dataclasses.Field[Any]]]:
    """A section's resolved type hints and its fields by YAML key, once per class (resolving the string
    annotations was most of the time of building a config)."""
    return get_type_hints(cls), {yaml_key(f): f for f in dataclasses.fields(cls)}


def build_dataclass(cls: type[T], data: Mapping[str, Any] | None, path: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a mapping, validating every key (see module doc)."""
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"{path or '<root>'}: expected a mapping (section), got {_describe(data)}")
    hints, fields = _schema(cls)  # type: ignore[arg-type]  # a class is hashable
    unknown = [k for k in data if k not in fields]
    if unknown:
        expected = ", ".join(sorted(fields))
        raise ConfigError(f"{_join(path, unknown[0])}: unknown key (expected one of: {expected})")
    kwargs: dict[str, Any] = {}
    for key, field in fields.items():
        key_path = _join(path, key)
        if key not in data:
            if field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{key_path}: required key is missing")
            continue
        value = _convert(hints[field.name], data[key], key_path)
        value = _check_range(field, value, key_path)
        if field.metadata.get("degrees"):
            value = _to_radians(value)
        kwargs[field.name] = value
    try:
        obj = cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{path or '<root>'}: {exc}") from exc
    return obj


_PLAIN_KEY = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*\Z")


def _join(path: str, key: Any) -> str:
    """``path.key``; a key that is not a plain name is quoted (``path['a: b']``), so a key holding a
    colon, a space or a newline cannot blur where the path ends in an error message (found by the fuzzer)."""
    if isinstance(key, str) and _PLAIN_KEY.match(key):
        return f"{path}.{key}" if path else key
    return f"{path}[{key!r}]"


def _describe(value: Any) -> str:
    return f"{type(value).__name__} {value!r}"


def _to_radians(value: Any) -> Any:
    if isinstance(value, tuple):
        return tuple(math.radians(v) for v in value)
    return math.radians(value)


def _check_range(field: dataclasses.Field[Any], value: Any, key_path: str) -> Any:
    lo = field.metadata.get("min")
    hi = field.metadata.get("max")
    unit = field.metadata.get("unit") or ""
    unit_txt = f" {unit}" if unit else ""
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        if not isinstance(v, int | float) or isinstance(v, bool):
            continue
        if not math.isfinite(v):
            raise ConfigError(f"{key_path}: must be a finite number, got {v!r}")
        if lo is not None:
            if field.metadata.get("min_exclusive") and not v > lo:
                raise ConfigError(f"{key_path}: must be > {lo}{unit_txt}, got {v!r}")
            if v < lo:
                raise ConfigError(f"{key_path}: must be >= {lo}{unit_txt}, got {v!r}")
        if hi is not None and v > hi:
            raise ConfigError(f"{key_path}: must be <= {hi}{unit_txt}, got {v!r}")
    return value


def _convert(tp: Any, value: Any, key_path: str) -> Any:
    origin = get_origin(tp)
    if origin is typing.Union or origin is types.UnionType:
        args = get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return _convert(arg, value, key_path)
            except ConfigError as exc:
                errors.append(str(exc))
        if len(errors) == 1:
            raise ConfigError(errors[0])
        raise ConfigError(f"{key_path}: no accepted form matched {value!r}")
    if origin is Literal:
        choices = get_args(tp)
        if value not in choices:
            raise ConfigError(f"{key_path}: must be one of {', '.join(map(repr, choices))}, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key_path}: expected a list, got {_describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, f"{key_path}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key_path}: expected a list of {len(args)} values, got {len(value)}")
        pairs = enumerate(zip(args, value, strict=True))
        return tuple(_convert(a, v, f"{key_path}[{i}]") for i, (a, v) in pairs)
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return build_dataclass(tp, value, key_path)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key_path}: expected true or false, got {_describe(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key_path}: expected an integer, got {_describe(value)}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key_path}: expected a number, got {_describe(value)}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key_path}: expected a string, got {_describe(value)}")
        return value
    raise TypeError(f"{key_path}: unsupported config field type {tp!r}")


def live_field_names(cls: type[Any]) -> set[str]:
    """Names of the fields of ``cls`` marked ``live=True`` (reloadable without restart)."""
    return {f.name for f in dataclasses.fields(cls) if f.metadata.get("live")}
