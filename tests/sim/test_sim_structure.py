"""Size limits of the simulator's code (issue 23, "readable, fast physics"): no function in
squeeze_onboard/sim longer than MAX_FUNCTION_LINES (the 600-line hand-unrolled step it replaced is the
smell this guards against)."""

from __future__ import annotations

import ast
from pathlib import Path

import squeeze_onboard.sim

SIM_DIR = Path(squeeze_onboard.sim.__file__).parent
MAX_FUNCTION_LINES = 80  # issue 23: every function of the simulator at most about 80 lines


def long_functions(source: str, name: str, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``name:function (lines)`` of every function or method in ``source`` longer than ``limit`` lines
    (decorators excluded, docstring included)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            assert node.end_lineno is not None
            lines = node.end_lineno - node.lineno + 1
            if lines > limit:
                found.append(f"{name}:{node.name} ({lines} lines)")
    return found


def test_the_walker_finds_a_long_function_and_a_long_method() -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    method_body = body.replace("    ", "        ")
    source = (f"def short():\n    return 1\n\ndef long():\n{body}\n"
              f"class C:\n    def method(self):\n{method_body}")
    assert long_functions(source, "m.py") == [f"m.py:long ({MAX_FUNCTION_LINES + 1} lines)",
                                              f"m.py:method ({MAX_FUNCTION_LINES + 1} lines)"]


def test_no_function_in_the_simulator_is_longer_than_the_limit() -> None:
    paths = sorted(SIM_DIR.rglob("*.py"))
    assert any(p.parent.name == "dynamics" for p in paths)  # the kernels are walked too
    too_long = [f for p in paths for f in long_functions(p.read_text(encoding="utf-8"),
                                                         str(p.relative_to(SIM_DIR)))]
    assert not too_long, f"functions over {MAX_FUNCTION_LINES} lines: {', '.join(too_long)}"
