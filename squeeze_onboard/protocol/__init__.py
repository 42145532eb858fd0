"""Wire protocols and formats, as pure codecs (no I/O): arm_imu.py is the arm-IMU serial frame format
(docs/arm_imu_protocol.md); px4_param.py the NAME=value PX4 parameter assignments of an airframe file."""
