#!/usr/bin/env python3
"""Replay real PX4's control allocation (a ULog) through the mock's, and print how far apart they are.

    tools/px4_allocation_replay.py LOG.ulg [LOG.ulg ...] [--json]

For each log: the mock as it is (PX4's parameter_update subscription: a geometry change reaches the
allocation at most once a second) and, beside it, a mock that takes every change on the next cycle.
The log needs the allocator's topics at full rate: fly with ``--px4-param SDLOG_PROFILE=25``
(squeeze_onboard/px4sitl/ulog_replay.py). Exit status 1 if a log cannot be read.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from squeeze_onboard.mockpx4.parameters import PARAMETER_UPDATE_INTERVAL_S
from squeeze_onboard.px4sitl.ulog_replay import load_allocator_log, replay

MODELS = (("as PX4 (1 s)", PARAMETER_UPDATE_INTERVAL_S), ("every change", 0.0))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("logs", nargs="+", type=Path)
    p.add_argument("--json", action="store_true")
    args = p.parse_args(argv)
    out = []
    for path in args.logs:
        try:
            log = load_allocator_log(path)
        except (OSError, ValueError) as exc:
            print(f"{path}: {exc}", file=sys.stderr)
            return 1
        for name, interval in MODELS:
            out.append({"log": str(path), "model": name, **asdict(replay(log, interval))})
    if args.json:
        print(json.dumps(out, indent=1))
        return 0
    print(f"{'model':14s} {'cycles':>7s} {'max':>7s} {'p99':>8s} {'>1e-3':>7s} {'worst at s':>10s}  log")
    for r in out:
        print(
            f"{r['model']:14s} {r['samples']:7d} {r['max_error']:7.4f} {r['p99_error']:8.5f} "
            f"{r['fraction_above']:7.4f} {r['worst_time_s']:10.3f}  {r['log']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
