#!/usr/bin/env python3
"""Print (or write) the SQUEEZE airframe file for PX4, generated from a vehicle config.

    tools/px4_airframe.py [--vehicle config/squeeze.yaml] [--sim-config config/sim.yaml] [--out FILE]

The file is what ``squeeze-sim --autopilot px4-sitl`` installs into its PX4's ROMFS copy
(etc/init.d-posix/airframes/22100_none_squeeze); docs/PX4_SITL.md says how to use it with your own
PX4 build.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.px4sitl.airframe import AIRFRAME_FILE_NAME, airframe_text
from squeeze_onboard.sim_config import load_sim_config, load_vehicle


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--vehicle", type=Path, default=Path("config/squeeze.yaml"))
    p.add_argument("--sim-config", type=Path, default=Path("config/sim.yaml"))
    p.add_argument("--out", type=Path, default=None, help=f"write here (a folder gets {AIRFRAME_FILE_NAME})")
    args = p.parse_args(argv)
    try:
        text = airframe_text(load_vehicle(args.vehicle), load_sim_config(args.sim_config).px4_sitl)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"px4_airframe: error: {exc}", file=sys.stderr)
        return 2
    if args.out is None:
        sys.stdout.write(text)
        return 0
    target = args.out / AIRFRAME_FILE_NAME if args.out.is_dir() else args.out
    target.write_text(text, encoding="utf-8")
    print(target)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
