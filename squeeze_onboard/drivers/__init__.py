"""Sensor drivers of the onboard app: backends behind ``MocapSource`` / ``ArmImuSource`` (base.py).

Real: ``NatNetMocapSource`` (natnet_source.py), ``SerialArmImuSource`` (arm_imu_serial.py); simulated:
``MockMocapSource``, ``MockArmImuSource`` (mock_sources.py); ``make_mocap_source`` /
``make_arm_imu_source`` (factory.py) pick one from the config's ``backend`` key. Implementations are
imported from their modules so that importing the package does not pull in pyserial or natnet.
"""

from squeeze_onboard.drivers.base import ArmImuSource, MocapSource, SourceHealth
from squeeze_onboard.drivers.factory import make_arm_imu_source, make_mocap_source
from squeeze_onboard.drivers.params import ArmImuParams, MocapParams

__all__ = [
    "ArmImuParams",
    "ArmImuSource",
    "MocapParams",
    "MocapSource",
    "SourceHealth",
    "make_arm_imu_source",
    "make_mocap_source",
]
