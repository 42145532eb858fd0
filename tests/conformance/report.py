"""Write the conformance table (behaviour, mock, real PX4) into docs/SIMULATOR.md.

    python -m tests.conformance.report            # mock always; real PX4 when $PX4_SITL_DIR is set
    python -m tests.conformance.report --check    # exit 1 if the table in the file is stale (mock column)

Each cell is what the backend showed; a mock cell that differs from real PX4 is marked and its reason
(scenarios.KNOWN_DIFFERENCES) listed under the table. Without PX4 the PX4 column is what real PX4
showed when the suite was last run against it (scenarios.EXPECTED).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tests.conformance.harness import open_backend, px4_available
from tests.conformance.scenarios import EXPECTED, KNOWN_DIFFERENCES, SCENARIOS, Observations

DOC = Path(__file__).resolve().parents[2] / "docs" / "SIMULATOR.md"
BEGIN = "<!-- BEGIN CONFORMANCE TABLE (python -m tests.conformance.report) -->"
END = "<!-- END CONFORMANCE TABLE -->"


def run_all(backend: str) -> dict[str, Observations]:
    out = {}
    for scenario in SCENARIOS:
        h = open_backend(backend, scenario.params)
        try:
            out[scenario.name] = scenario.run(h)
        finally:
            h.close()
    return out


def table(mock: dict[str, Observations], px4: dict[str, Observations], px4_live: bool) -> str:
    source = "this run" if px4_live else "last run against PX4 SITL (scenarios.EXPECTED)"
    lines = [
        BEGIN,
        f"| scenario | behaviour | mock | real PX4 SITL ({source}) |",
        "| --- | --- | --- | --- |",
    ]
    notes = []
    for scenario in SCENARIOS:
        for key, real in px4[scenario.name].items():
            mine = mock[scenario.name].get(key, "(not observed)")
            mark = "" if mine == real else " **(differs)**"
            lines.append(f"| {scenario.name} | {key} | {mine}{mark} | {real} |")
            why = KNOWN_DIFFERENCES.get(scenario.name, {}).get(key)
            if mine != real and why is not None:
                notes.append(f"- *{key}*: {why[1]}.")
    lines += ["", *notes, END] if notes else [END]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.conformance.report", description=__doc__)
    parser.add_argument("--check", action="store_true", help="exit 1 if the table in the doc is stale")
    args = parser.parse_args(argv)
    mock = run_all("mock")
    live = px4_available()
    px4 = run_all("px4") if live else EXPECTED
    text = DOC.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        print(f"{DOC}: no {BEGIN} ... {END} block", file=sys.stderr)
        return 1
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    new = head + table(mock, px4, live) + tail
    if args.check:
        stale = new != text
        print(f"{DOC}: conformance table {'stale' if stale else 'up to date'}")
        return int(stale)
    DOC.write_text(new, encoding="utf-8")
    print(f"wrote the conformance table into {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
