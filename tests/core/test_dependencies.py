"""The dependency rule both ways (docs/ARCHITECTURE.md): the flight app does not import the simulator or
the mock autopilot, and the mock imports nothing of the app but the wire-level helpers both sides share.

Imports are read from the source (every ``import``/``from`` statement, module level or inside a
function; only ``if TYPE_CHECKING:`` blocks are skipped, as they never run).
"""

from __future__ import annotations

import ast
from pathlib import Path

import squeeze_onboard

PACKAGE_DIR = Path(squeeze_onboard.__file__).parent

# package -> the squeeze_onboard packages it must not import
FORBIDDEN = {
    "runtime": ("mockpx4", "sim", "simulator", "emulators"),
    "drivers": ("mockpx4", "sim", "simulator", "emulators"),
    "mockpx4": ("model", "control", "estimation", "runtime", "drivers", "sim", "simulator", "emulators"),
}
# What the mock may import of the project: the wire and config helpers both sides legitimately share.
MOCK_ALLOWED = ("mockpx4", "protocol", "frames", "settings.loader", "errors")


def imported_modules(path: Path, base: Path = PACKAGE_DIR) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    found = []
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the file's package
                package = path.relative_to(base.parent).with_suffix("").parts[: -node.level]
                found.append((node.lineno, ".".join((*package, node.module or ""))))
            else:
                found.append((node.lineno, node.module or ""))
    return found


def _project_part(module: str) -> str | None:
    parts = module.split(".")
    return ".".join(parts[1:]) if parts[0] == "squeeze_onboard" and len(parts) > 1 else None


def violations(package: str, base: Path = PACKAGE_DIR) -> list[str]:
    problems = []
    for path in sorted((base / package).rglob("*.py")):
        for line, module in sorted(imported_modules(path, base)):
            part = _project_part(module)
            if part is None:
                continue
            top = part.split(".")[0]
            where = f"{path.relative_to(base)}:{line} imports {module}"
            if top in FORBIDDEN[package]:
                problems.append(where)
            elif package == "mockpx4" and not any(
                part == a or part.startswith(a + ".") for a in MOCK_ALLOWED
            ):
                problems.append(where + " (not a shared wire-level helper)")
    return problems


def test_the_flight_app_imports_neither_the_mock_nor_the_simulator() -> None:
    assert len(list((PACKAGE_DIR / "runtime").rglob("*.py"))) >= 10
    assert violations("runtime") == []
    assert violations("drivers") == []


def test_the_mock_imports_only_the_shared_wire_level_helpers() -> None:
    assert len(list((PACKAGE_DIR / "mockpx4").rglob("*.py"))) >= 10
    assert violations("mockpx4") == []


def test_the_checker_sees_function_level_and_relative_imports(tmp_path: Path) -> None:
    base = tmp_path / "squeeze_onboard"
    (base / "mockpx4").mkdir(parents=True)
    (base / "mockpx4" / "probe.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "def f():\n    from squeeze_onboard.model.params import VehicleParams\n"
        "from ..control import attitude\n"
        "from squeeze_onboard.protocol.px4_param import parse_assignment\n"
        "if TYPE_CHECKING:\n    from squeeze_onboard.sim.state import SimState\n",
        encoding="utf-8",
    )
    found = violations("mockpx4", base)
    assert [v.split(" imports ")[1].split(" ")[0] for v in found] == [
        "squeeze_onboard.model.params",
        "squeeze_onboard.control",
    ], found
