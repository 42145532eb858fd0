"""Backend factory: the config's ``backend`` key picks the implementation (real or mock)."""

from __future__ import annotations

import time

from squeeze_onboard.drivers.base import ArmImuSource, Clock, MocapSource
from squeeze_onboard.drivers.params import ArmImuParams, MocapParams


def make_mocap_source(params: MocapParams, *, clock: Clock = time.monotonic) -> MocapSource:
    if params.backend == "natnet":
        from squeeze_onboard.drivers.natnet_source import NatNetMocapSource

        return NatNetMocapSource(params, clock=clock)
    from squeeze_onboard.drivers.mock_sources import MockMocapSource

    return MockMocapSource(params, clock=clock)


def make_arm_imu_source(params: ArmImuParams, *, clock: Clock = time.monotonic) -> ArmImuSource:
    if params.backend == "serial":
        from squeeze_onboard.drivers.arm_imu_serial import SerialArmImuSource

        return SerialArmImuSource(params, clock=clock)
    from squeeze_onboard.drivers.mock_sources import MockArmImuSource

    return MockArmImuSource(params, clock=clock)
