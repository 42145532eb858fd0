#!/usr/bin/env python3
"""``squeeze-onboard run`` with its supervisor made to raise once mid-flight: the fault matrix's "a task
raises" row (squeeze_onboard/evaluation/faults.py). Test-only, outside the package: the app has no hook
for it, and none is added to normal use.

usage: _raising_app.py DEADLINE_MONOTONIC_S run --config ... (the arguments of ``squeeze-onboard``)

The supervisor's arm-IMU check raises ``RuntimeError`` at its first call after ``time.monotonic()`` has
passed DEADLINE (system-wide CLOCK_MONOTONIC, so the parent can pass its own clock) while the app streams
setpoints (in flight).
"""

from __future__ import annotations

import sys
import time

from squeeze_onboard import cli
from squeeze_onboard.runtime.app import OnboardApp


def main(argv: list[str]) -> int:
    deadline = float(argv[0])
    original = OnboardApp._check_arm_imus
    raised = False

    def check_arm_imus(self: OnboardApp) -> None:
        nonlocal raised
        if not raised and self.streaming and time.monotonic() >= deadline:
            raised = True
            raise RuntimeError("injected by the fault matrix: the supervisor raises")
        original(self)

    OnboardApp._check_arm_imus = check_arm_imus  # type: ignore[method-assign]
    return cli.main(argv[1:])


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
