"""Wire protocols we define, as pure codecs (no I/O): arm_imu.py is the arm-IMU serial frame format
(docs/arm_imu_protocol.md)."""
