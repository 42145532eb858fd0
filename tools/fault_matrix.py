#!/usr/bin/env python3
"""The fault matrix of issue 22 (squeeze_onboard/evaluation/faults.py): fly app + squeeze-sim with each
fault injected mid-flight and judge the outcome from ground truth.

  tools/fault_matrix.py                 # every row, 2 flights at once; prints the table
  tools/fault_matrix.py --quick         # the CI subset (3 rows)
  tools/fault_matrix.py --row "link"    # rows whose name contains the text (repeatable)
  tools/fault_matrix.py --json          # the results as JSON on stdout
  tools/fault_matrix.py --write-docs    # fill docs/SAFETY.md's measured table between its markers
  tools/fault_matrix.py --from-json A.json B.json --write-docs   # no flight: the stored results of earlier
                                        # runs (their out/fault_matrix.json), merged by row, later wins

Exit status 0 when every row passes, 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from squeeze_onboard.evaluation import faults

SAFETY_MD = Path(__file__).resolve().parents[1] / "docs" / "SAFETY.md"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="only the CI subset")
    p.add_argument("--row", action="append", default=[], help="rows whose name contains this (repeatable)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--write-docs", action="store_true", help="write the table into docs/SAFETY.md")
    p.add_argument("--jobs", type=int, default=2, help="flights at once (2)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: a temporary one)")
    p.add_argument("--from-json", type=Path, nargs="+", default=None, help="stored results: fly nothing")
    args = p.parse_args(argv)
    if args.from_json:
        results = faults.merge_results([json.loads(f.read_text()) for f in args.from_json])
        return report(results, args, " ".join(["--from-json", *(f.name for f in args.from_json)]))
    rows = faults.select(args.quick, args.row)
    if not rows:
        print("fault_matrix: no row matches", file=sys.stderr)
        return 2
    out = args.out or Path(tempfile.mkdtemp(prefix="fault-matrix-"))
    out.mkdir(parents=True, exist_ok=True)

    def progress(r: dict[str, object]) -> None:
        print(f"  {r['row']}: {'pass' if r['passed'] else 'FAIL'} ({r['output_dir']})", file=sys.stderr)

    print(f"fault matrix: {len(rows)} rows into {out}", file=sys.stderr)
    results = faults.run_matrix(rows, out, args.jobs, progress)
    faults.write_json(results, out / "fault_matrix.json")
    return report(results, args, "--quick" if args.quick else "")


def report(results: list[dict[str, object]], args: argparse.Namespace, how: str) -> int:
    if args.json:
        print(json.dumps(results, indent=2, default=str))
    else:
        print(faults.text_table(results))
    if args.write_docs:
        command = f"tools/fault_matrix.py {how} --write-docs".replace("  ", " ")
        text = faults.replace_between_markers(SAFETY_MD.read_text(), faults.docs_body(results, command))
        SAFETY_MD.write_text(text)
        print(f"wrote {SAFETY_MD}", file=sys.stderr)
    return 0 if all(r["passed"] for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
