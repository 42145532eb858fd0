"""PX4 airframe files for the mock: the ``param set-default NAME VALUE`` / ``param set NAME VALUE`` lines.

PX4's rcS sources the airframe named by SYS_AUTOSTART; its parameter lines set the airframe's defaults
(``set-default``) or values (``set``). The mock reads the same file format and applies those two kinds
of lines at boot, in file order, before the ``px4_params`` overrides (PX4_PARAM_* on SITL); the rest of a
shell file (comments, ``. ${R}etc/init.d/rc.mc_defaults``, variables) is not PX4 parameters and is
skipped. An unknown parameter name is reported, as PX4's ``param`` prints "Parameter X not found".
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True, slots=True)
class AirframeParam:
    name: str
    value: float
    line: int  # 1-based line number in the file, for messages


def parse_airframe(text: str, source: str = "airframe") -> list[AirframeParam]:
    """The parameter assignments of an airframe shell file; ValueError names a malformed line."""
    out = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line.startswith("param "):
            continue
        words = shlex.split(line)
        if len(words) < 2 or words[1] not in ("set", "set-default"):
            continue  # param show / param reset / ...: not an assignment
        args = words[2:]
        while args and args[0].startswith("-"):  # options before the name: `param set-default -s NAME V`
            args = args[1:]
        if len(args) != 2:
            raise ValueError(
                f"{source}:{number}: expected 'param {words[1]} NAME VALUE', got {raw.strip()!r}"
            )
        name, value_text = args
        try:
            value = float(value_text)
        except ValueError:
            raise ValueError(f"{source}:{number}: value {value_text!r} of {name} is not a number") from None
        out.append(AirframeParam(name, value, number))
    return out


def load_airframe(path: str | Path) -> list[AirframeParam]:
    p = Path(path).expanduser()
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"airframe file {p}: {exc.strerror or exc}") from None
    return parse_airframe(text, str(p))
