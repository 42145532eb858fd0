#!/usr/bin/env python3
"""Benchmark the mock PX4 autopilot's step and the whole squeeze-sim tick (prints numbers; --json)."""

from squeeze_onboard.simulator.bench import main

if __name__ == "__main__":
    raise SystemExit(main())
