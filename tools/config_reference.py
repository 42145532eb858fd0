#!/usr/bin/env python3
"""Generate the configuration reference from the config dataclasses, so it cannot drift from the code.

    tools/config_reference.py                    # markdown reference of every section of AppConfig
    tools/config_reference.py --yaml link ...    # YAML with defaults and comments for the named sections
    tools/config_reference.py --check docs/APP.md  # exit 1 if the reference block in the file is stale

The markdown lists every key (YAML spelling: ``*_deg`` for degree fields), its unit, default, range,
whether SIGHUP reloads it, and its one-line rationale.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import typing
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from squeeze_onboard.runtime.config import AppConfig
from squeeze_onboard.settings.loader import yaml_key

BEGIN = "<!-- BEGIN CONFIG REFERENCE (tools/config_reference.py) -->"
END = "<!-- END CONFIG REFERENCE -->"


def _default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return dataclasses.MISSING
    if f.metadata.get("degrees"):
        if isinstance(value, tuple):
            return tuple(round(math.degrees(v), 6) for v in value)
        return round(math.degrees(value), 6)
    return value


def _unit(f: dataclasses.Field[Any]) -> str:
    unit = str(f.metadata.get("unit", ""))
    if f.metadata.get("degrees"):
        return unit.replace("rad", "deg")
    return unit


def _range(f: dataclasses.Field[Any]) -> str:
    lo, hi = f.metadata.get("min"), f.metadata.get("max")
    if lo is None and hi is None:
        return ""
    lo_txt = "" if lo is None else (f"> {lo:g}" if f.metadata.get("min_exclusive") else f">= {lo:g}")
    hi_txt = "" if hi is None else f"<= {hi:g}"
    return ", ".join(t for t in (lo_txt, hi_txt) if t)


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin is typing.Literal:
        return " \\| ".join(repr(a) for a in typing.get_args(tp))
    return getattr(tp, "__name__", str(tp)).replace("|", "\\|")


def _fmt(value: Any) -> str:
    if value is dataclasses.MISSING:
        return "(required)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, tuple):
        if value and dataclasses.is_dataclass(value[0]):
            return "[...]"
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _is_section(tp: Any) -> bool:
    return dataclasses.is_dataclass(tp) and isinstance(tp, type)


def markdown(cls: type[Any] = AppConfig, prefix: str = "") -> list[str]:
    lines: list[str] = []
    hints = typing.get_type_hints(cls)
    scalars = []
    nested = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if _is_section(tp):
            nested.append((f, tp))
        else:
            scalars.append((f, tp))
    if scalars and prefix:
        doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
        lines += [
            f"### `{prefix}`",
            "",
            doc,
            "",
            "| key | type | unit | default | range | live | meaning |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for f, tp in scalars:
            lines.append(
                f"| `{yaml_key(f)}` | {_type_name(tp)} | {_unit(f)} | {_fmt(_default(f))} | "
                f"{_range(f)} | {'yes' if f.metadata.get('live') else ''} | {f.metadata.get('doc', '')} |"
            )
        lines.append("")
    for f, tp in nested:
        lines += markdown(tp, f"{prefix}.{f.name}" if prefix else f.name)
    return lines


def yaml_section(cls: type[Any], indent: int = 2) -> list[str]:
    lines: list[str] = []
    hints = typing.get_type_hints(cls)
    pad = " " * indent
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        unit = _unit(f)
        doc = f.metadata.get("doc", "")
        comment = f"[{unit}] {doc}" if unit else doc
        if _is_section(tp):
            lines.append(f"{pad}{f.name}:  # {(tp.__doc__ or '').strip().splitlines()[0]}")
            lines += yaml_section(tp, indent + 2)
            continue
        value = _default(f)
        if value is dataclasses.MISSING or (
            isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0])
        ):
            continue
        entry = f"{pad}{yaml_key(f)}: {_fmt(value)}"
        if len(entry) + len(comment) + 4 <= 110:
            lines.append(f"{entry}  # {comment}" if comment else entry)
        else:
            lines += [f"{pad}# {comment}", entry]
    return lines


def reference_block() -> str:
    body = "\n".join(markdown()).rstrip()
    return f"{BEGIN}\n\n{body}\n\n{END}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--yaml", nargs="+", metavar="SECTION", help="print YAML for these AppConfig sections"
    )
    parser.add_argument(
        "--check", metavar="FILE", help="fail if FILE's reference block differs from the code"
    )
    parser.add_argument("--write", metavar="FILE", help="replace FILE's reference block with a fresh one")
    args = parser.parse_args(argv)
    hints = typing.get_type_hints(AppConfig)
    if args.yaml:
        out: list[str] = []
        for name in args.yaml:
            if name not in hints or not _is_section(hints[name]):
                parser.error(f"unknown section {name!r}")
            tp = hints[name]
            out += [f"{name}:  # {(tp.__doc__ or '').strip().splitlines()[0]}", *yaml_section(tp), ""]
        print("\n".join(out).rstrip())
        return 0
    block = reference_block()
    target = args.check or args.write
    if target:
        text = Path(target).read_text(encoding="utf-8")
        if BEGIN not in text or END not in text:
            print(f"{target}: no reference block ({BEGIN} ... {END})", file=sys.stderr)
            return 1
        start = text.index(BEGIN)
        stop = text.index(END) + len(END)
        current = text[start:stop]
        if args.check:
            if current != block:
                print(
                    f"{target}: config reference is stale; run tools/config_reference.py --write {target}",
                    file=sys.stderr,
                )
                return 1
            print(f"{target}: config reference up to date")
            return 0
        Path(target).write_text(text[:start] + block + text[stop:], encoding="utf-8")
        print(f"{target}: config reference written")
        return 0
    print(block)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
