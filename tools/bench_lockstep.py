#!/usr/bin/env python3
"""Full-stack lockstep flights (docs/LOCKSTEP.md): speed against real time, and bit-reproducibility.

Flies ``--runs`` demo flights (squeeze-sim and ``squeeze-onboard run`` as two processes, the mock
autopilot, ``demo.launcher.run_demo(lockstep=True)``) of one world and one simulator seed, and reports
for each the simulated time (the ground truth's last row), the wall time, their ratio (the real-time
factor) and the SHA-256 of its ground-truth CSV. ``--load`` runs that many busy loops beside the
flights (``--load 2`` loads both cores of this machine): a lockstep flight must then be slower but the
same file.

    tools/bench_lockstep.py [--world passageway] [--seed 0] [--runs 2] [--load 0] [--json]

Goal (issue 23): a passageway flight at 10x real time or more on this 2-core machine; the ground truth
of every run identical, loaded or not. Exit status 1 when the runs' ground truths differ or a flight
failed.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from squeeze_onboard.demo.launcher import run_demo

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "config" / "squeeze.yaml"
FLIGHT_TIMEOUT_S = 600.0  # wall s: a lockstep flight on a loaded host may run slower than real time


@contextlib.contextmanager
def busy_loops(count: int) -> Iterator[None]:
    """``count`` processes spinning in Python for as long as the block runs."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(count)]
    try:
        yield
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def last_sim_time_s(csv_path: Path) -> float:
    """The ``time_s`` of the ground truth's last row (the first column)."""
    last = ""
    with csv_path.open() as fh:
        for line in fh:
            if line.strip() and not line.startswith("#"):
                last = line
    return float(last.split(",", 1)[0])


def fly_once(world: str, seed: int, out_dir: Path) -> dict[str, Any]:
    summary = run_demo(
        world=world,
        mode=None,
        config_path=CONFIG,
        out_dir=out_dir,
        overrides=[],
        timeout_s=FLIGHT_TIMEOUT_S,
        plots=False,
        sim_extra=["--seed", str(seed)],
        lockstep=True,
    )
    truth = Path(summary["ground_truth_csv"]) if summary.get("ground_truth_csv") else None
    if truth is None or not truth.is_file():
        return {"success": False, "reason": summary.get("reason", "no ground truth")}
    sim_s = last_sim_time_s(truth)
    wall_s = float(summary["wall_time_s"])
    return {
        "success": bool(summary["success"]),
        "app_exit_status": summary.get("app_exit_status"),
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        "realtime_factor": sim_s / wall_s,
        "ground_truth_sha256": hashlib.sha256(truth.read_bytes()).hexdigest(),
        "ground_truth_rows": truth.read_text().count("\n"),
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--world", default="passageway")
    p.add_argument("--seed", type=int, default=0, help="the simulator's seed (0)")
    p.add_argument("--runs", type=int, default=2, help="flights of the same seed (2)")
    p.add_argument("--load", type=int, default=0, help="busy loops running beside the flights (0)")
    p.add_argument("--json", action="store_true", help="print the results as JSON")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: a temporary one)")
    args = p.parse_args(argv)
    if args.runs < 1 or args.load < 0:
        p.error("--runs must be at least 1 and --load at least 0")
    out = args.out or Path(tempfile.mkdtemp(prefix="bench-lockstep-"))
    runs = []
    with busy_loops(args.load):
        for i in range(args.runs):
            runs.append(fly_once(args.world, args.seed, out / f"run{i}"))
    digests = {r.get("ground_truth_sha256") for r in runs}
    result = {
        "world": args.world,
        "seed": args.seed,
        "load_processes": args.load,
        "runs": runs,
        "identical_ground_truth": len(digests) == 1 and None not in digests,
        "all_succeeded": all(r["success"] for r in runs),
        "output_dir": str(out),
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"lockstep {args.world}, seed {args.seed}, {args.load} busy loops beside it")
        print(" run  success  sim s   wall s  x real time  ground truth")
        for i, r in enumerate(runs):
            if "sim_time_s" not in r:
                print(f"{i:4d}  FAILED   {r.get('reason')}")
                continue
            print(
                f"{i:4d}  {r['success']!s:7s} {r['sim_time_s']:6.1f}  {r['wall_time_s']:7.1f}  "
                f"{r['realtime_factor']:11.2f}  {r['ground_truth_sha256'][:16]}"
            )
        print(f"identical ground truth: {result['identical_ground_truth']}")
    return 0 if result["identical_ground_truth"] and result["all_succeeded"] else 1


if __name__ == "__main__":
    sys.exit(main())
