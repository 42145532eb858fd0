"""The pure core (model/, control/, estimation/) imports numpy, a few stdlib modules and its own kind only."""

from __future__ import annotations

import ast
from pathlib import Path

import squeeze_onboard

PACKAGE_DIR = Path(squeeze_onboard.__file__).parent
PURE_PACKAGES = ("model", "control", "estimation")
ALLOWED_TOP = {"numpy", "math", "dataclasses", "typing", "__future__", "enum", "collections.abc",
               "functools", "warnings", "collections"}  # collections: deque, a data structure (no I/O)
ALLOWED_PACKAGES = {f"squeeze_onboard.{p}" for p in ("model", "control", "estimation")} | {
    "squeeze_onboard.topics",
    "squeeze_onboard.errors",
}
# settings.loader is allowed only for field_spec at module level; model/params.py may import the builder
# lazily inside VehicleParams.from_yaml (reading files is the loader's job, not the model's).
LAZY_LOADER_NAMES = {"build_dataclass", "load_yaml_mapping"}


def _allowed(module: str) -> bool:
    if module in ALLOWED_TOP or module.split(".")[0] == "numpy":
        return True
    return any(module == p or module.startswith(p + ".") for p in ALLOWED_PACKAGES)


def _violations(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    module_level = set(map(id, tree.body))
    # Imports under ``if TYPE_CHECKING:`` never run; they exist for annotations only.
    typing_only = {
        id(n)
        for block in ast.walk(tree)
        if isinstance(block, ast.If) and "TYPE_CHECKING" in ast.unparse(block.test)
        for stmt in block.body
        for n in ast.walk(stmt)
    }
    problems = []
    for node in ast.walk(tree):
        if id(node) in typing_only:
            continue
        if isinstance(node, ast.Import):
            bad = [a.name for a in node.names if not _allowed(a.name)]
            problems += [f"{path.name}:{node.lineno} import {name}" for name in bad]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                problems.append(f"{path.name}:{node.lineno} relative import")
                continue
            mod = node.module or ""
            if mod == "squeeze_onboard.settings.loader":
                names = {a.name for a in node.names}
                if id(node) in module_level and names == {"field_spec"}:
                    continue
                if id(node) not in module_level and path.name == "params.py" and names <= LAZY_LOADER_NAMES:
                    continue
                problems.append(f"{path.name}:{node.lineno} from {mod} import {sorted(names)}")
            elif not _allowed(mod):
                problems.append(f"{path.name}:{node.lineno} from {mod} import ...")
    return problems


def test_pure_core_imports_only_numpy_and_stdlib() -> None:
    files = [f for p in PURE_PACKAGES for f in sorted((PACKAGE_DIR / p).rglob("*.py"))]
    assert len(files) >= 10, files  # the scan really found the modules
    problems = [v for f in files for v in _violations(f)]
    assert problems == []


def test_checker_catches_a_forbidden_import(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text(
        "from typing import TYPE_CHECKING\nimport time\n"
        "from squeeze_onboard.settings.loader import build_dataclass\nimport socket\n"
        "if TYPE_CHECKING:\n    from pathlib import Path\n"
    )
    found = _violations(bad)
    expected = [["import", "time"], ["from", "squeeze_onboard.settings.loader"], ["import", "socket"]]
    assert [f.split()[1:3] for f in found] == expected, found
