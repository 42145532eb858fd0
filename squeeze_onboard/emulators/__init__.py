"""Sensor emulators the simulator process runs: ``NatNetServer`` (an OptiTrack Motive on loopback,
natnet_server.py) and ``ArmImuPty`` (the arm-IMU hub on a pseudo-terminal, arm_imu_pty.py), configured
by ``SensorEmulationParams`` (params.py, the ``sensors`` section of config/sim.yaml)."""
