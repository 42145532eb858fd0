# Simulator configuration (squeeze-sim). SI units; *_deg keys are degrees (converted at load).
# The airframe comes from the vehicle section of config/squeeze.yaml (or --vehicle FILE).
schema_version: 1

# Physics of the simulator (squeeze_onboard/sim/params.py: PhysicsParams; docs/SIMULATOR.md).
physics:
  step_rate_hz: 1000.0   # [Hz] fixed physics rate; 1 kHz resolves the stiffest mode (guard contact, ~290 rad/s) with omega*dt ~0.3
  gravity_m_s2: 9.81   # [m/s^2] the paper's g; 0 only for free-floating tests
  hinge_damping_nm_s_rad: 0.003   # [N m s/rad] hinge friction as viscous damping: damping ratio ~0.1 with the 0.21 N m/rad spring and m l^2
  hinge_stops: true   # hard stops at the unfolded (90 deg) and folded angles; false only to test the bare spring
  stop_stiffness_nm_rad: 50.0   # [N m/rad] penalty stiffness of a hard stop: ~240x the spring, 0.1 deg per 0.1 N m held against it, omega*dt ~0.18 at 1 kHz
  stop_damping_nm_s_rad: 0.2   # [N m s/rad] stop damping: damping ratio ~0.35, arms do not rattle
  rotor_torque_on_arm: false   # apply rotor drag torque to its folding arm instead of the centre body; true folds arm 4 by c_tau f/k ~ 0.2 rad in hover, but the paper's arms fold only on contact
  contact_stiffness_n_m: 3000.0   # [N/m] PLA guard ring against a beam or wall: 1 N squeezes 0.3 mm
  contact_damping_n_s_m: 0.0   # [N s/m] extra viscous contact damping on top of contact_damping_ratio; 0: the ratio alone sets it
  contact_damping_ratio: 0.8   # damping ratio of each obstacle contact at its effective mass (c = 2 zeta sqrt(k m_eff)): 0.8 gives restitution ~0.18 (a never-pulling contact), a PLA guard on wood or acrylic
  contact_friction: 0.25   # Coulomb coefficient, printed PLA guard on wood or acrylic (typically 0.2-0.4); the low end, as the paper's guards are shaped for smooth transitions
  friction_velocity_m_s: 0.01   # [m/s] regularisation speed of Coulomb friction: full friction above ~1 cm/s slip
  arm_link_radius_m: 0.02   # [m] half width of each arm link (hinge to guard, a capsule in the rotor plane): the 3D-printed arm root and hinge boss are ~4 cm wide; it also fills the 33 deg notch where the centre disc meets a guard ring, which could otherwise jam a wall end (docs/SIMULATOR.md)
  guard_band_height_m: 0.02   # [m] height of each guard ring along the rotor axis (a band round the propeller, ~2 cm on the printed guards, not a flat circle): a tilted band reaches further sideways by half of it times the tilt's sine, so a squeezed vehicle does not gain width by rolling; 0: the flat circle of the first evaluations (docs/SIMULATOR.md)
  gear_half_span_m: 0.05   # [m] landing feet at (+-a, +-a) in the q frame: under the centre body
  gear_depth_m: 0.06   # [m] feet below the hinge plane (FRD +z): the guards clear the floor
  ground_stiffness_n_m: 20000.0   # [N/m] per foot: 0.13 mm static sink, omega*dt ~0.27 at 1 kHz
  ground_damping_n_s_m: 120.0   # [N s/m] per foot: damping ratio ~0.8 so the vehicle lands without bouncing
  ground_friction: 0.6   # rubber feet on a studio floor
  drag_coeff_n_s2_m2: 0.03   # [N s^2/m^2] quadratic drag 1/2 rho C_d A with C_d A ~0.05 m^2
  angular_drag_nm_s_rad: 0.0002   # [N m s/rad] rotational air damping: small, a spin decays over J_zz / c ~ 30 s
  rotor_radius_m: 0.0635   # [m] 5-inch propeller; must fit inside the guard
  wall_thrust_loss: 0.0   # fraction of a rotor's thrust lost at the wall (linear over one rotor radius from the disc edge); the paper only suspects the effect, so it is off by default
  crash_impact_speed_m_s: 2.5   # [m/s] vertical speed at ground contact that breaks the airframe
  crash_tilt_deg: 60.0   # [deg] tilt while touching the ground counted as tipped over
  arm_imu_fraction: 0.5   # arm IMU position along its arm, hinge (0) to motor (1), at the motor height: the paper only says underneath each arm; the middle keeps it off the hinge and the motor
  record_every_n_steps: 10   # [steps] ground-truth CSV row every N physics steps: 100 Hz at 1 kHz

# --- autopilot and sensors sections below ---

autopilot:  # mockpx4/params.py: the mock PX4 (docs/SIMULATOR.md, "Mock autopilot"); PX4 tuning is PX4 parameters, see px4_params
  firmware: "px4"   # px4: stock PX4 cascade; squeeze: the paper's modified Pixhawk with the adaptive attitude loop of eq. (control_tau)
  system_id: 1   # MAV_SYS_ID; MAVSDK looks for 1
  component_id: 1   # MAVSDK treats only compid 1 as the autopilot
  bind_host: "127.0.0.1"   # PX4 SITL binds 0.0.0.0; loopback keeps the sim local
  remote_host: "127.0.0.1"   # where PX4 SITL sends its UDP streams
  api_bind_port: 14580   # PX4 SITL offboard/API link: binds 14580
  api_remote_port: 14540   # ... and sends to 14540
  gcs_enabled: true   # also serve the ground-station link (QGroundControl)
  gcs_bind_port: 18570   # PX4 SITL GCS link: binds 18570
  gcs_remote_port: 14550   # ... and sends to 14550
  serial_device: ""   # '' = no serial link; 'pty' = open a pseudo-terminal (its path goes to the info file); else a device path
  serial_baud: 921600   # for a real device; a pty ignores it
  signing_key_file: ""   # MAVLink 2 signing, one key for all links as PX4 keeps it: its mavlink-signing-key.bin (32-byte key, 8-byte timestamp), read at start (signing on if it holds a key) and written when SETUP_SIGNING sets one; '' = none (signing only after a SETUP_SIGNING, kept in memory)
  loop_rate_hz: 250.0   # [Hz] PX4's rate loop on SIH runs at 250 Hz
  home_lat_deg: 33.4213   # [deg] fixed home: Arizona State University, Tempe (the paper's lab)
  home_lon_deg: -111.9313   # [deg] see home_lat_deg
  home_alt_amsl_m: 360.0   # [m] Tempe elevation
  airframe_file: ""   # PX4 airframe shell file whose 'param set-default' / 'param set' lines are applied at boot (as PX4's rcS); '' = the SQUEEZE airframe squeeze-sim generates from the vehicle, the one real PX4 boots (px4sitl/airframe.py); 'none' = PX4's defaults only
  motor_thrust_idle_n: 0.15   # [N] simulated motors: thrust of an armed motor at zero output
  motor_thrust_max_n: 6.0   # [N] simulated motors: thrust of one motor at full output
  motor_curve_factor: 0.3   # the simulated motor's thrust curve (mockpx4/thrust_model.py); 0.3 is typical of small props; THR_MDL_FAC defaults to it
  gyro_noise_std_rad_s: 0.002   # [rad/s] flight-controller gyro white noise per loop sample
  accel_noise_std_m_s2: 0.03   # [m/s^2] flight-controller accelerometer white noise per sample
  mag_heading_noise_std_rad: 0.02   # [rad] heading noise of the simulated compass
  ekf_tilt_gain_rad_s: 0.05   # [1/s] accelerometer tilt correction: slow (20 s) as manoeuvres bias the accelerometer; 0.5 gave 6 deg tilt error in 20 deg manoeuvres, 0.05 gives 0.6 deg
  ekf_yaw_gain_rad_s: 1.0   # [1/s] heading correction from vision yaw or compass
  ekf_pos_omega_rad_s: 8.0   # [rad/s] position observer bandwidth: tracks 30-120 Hz vision tightly yet smooths its noise
  ekf_baro_omega_rad_s: 2.0   # [rad/s] baro height observer bandwidth (height fallback only)
  baro_noise_std_m: 0.05   # [m] baro height noise per sample
  ev_reset_gap_s: 0.2   # [s] EKF2 resets vision fusion after a 200 ms gap (PX4_FACTS)
  ev_startup_s: 1.0   # [s] after vision fusion starts, EKF2 reports 'horizontal position unstable' this long (PX4 SITL: about 1 s); arming is refused meanwhile
  land_detect_time_s: 1.0   # [s] PX4's land detector needs its criteria about 1 s
  takeoff_detect_height_m: 0.15   # [m] height over the arming point that counts as in air
  geometry_stale_s: 0.2   # [s] squeeze firmware: SQZGEOM older than this -> nominal J
  squeeze_attitude:  # squeeze firmware: k_R, k_Omega of eq. (control_tau)
    k_r_1_s2: [150.0, 150.0, 20.0]   # [1/s^2] k_R: roll/pitch natural frequency ~12 rad/s, well inside motor lag 1/0.03 s; yaw ~4.5 rad/s because c_tau makes yaw torque scarce
    k_omega_1_s: [20.0, 20.0, 8.0]   # [1/s] k_Omega: damping ratio ~0.8 on roll/pitch, ~0.9 on yaw
    k_omega_d: 0.0   # [1] k_Omega_d on d(e_Omega)/dt; the paper drops it in flight (noisy)
  squeeze_arm_length_m: 0.125   # [m] squeeze firmware: l of Fig. 4, motor distance from the centre, to place the folded rotors
  squeeze_arm_height_m: -0.03   # [m] squeeze firmware: h of Fig. 4, height of the folding arms' rotors
  squeeze_nominal_inertia_kg_m2: [0.00382, 0.00382, 0.006648]   # [kg m^2] squeeze firmware: J about the unfolded CG (diagonal), used while SQZGEOM is stale
  squeeze_integral_1_s: [5.0, 5.0, 1.0]   # [1/s] squeeze firmware: integral of the PD term of eq. (control_tau) per axis (Goodarzi, Lee, Leok 2013); 5/s on roll/pitch holds the tilt through a 0.2 to 0.5 s arm strike on a wall (PX4's MC_PITCHRATE_I/P = 1.3/s is tuned for wind and CG drift); 0 = the paper's law
  squeeze_integral_limit_rad_s2: 30.0   # [rad/s^2] squeeze firmware: the integral's angular acceleration is clipped here (PX4's MC_*_INT_LIM 0.3 of full torque: about 0.12 N m on J_xx ~ 0.004 kg m^2)
  battery_voltage_v: 12.0   # [V] 3S pack, constant
  battery_remaining_percent: 80   # [%] constant
  px4_params: ["EKF2_EV_CTRL=15", "EKF2_HGT_REF=3", "EKF2_GPS_CTRL=0", "SYS_HAS_GPS=0", "COM_RC_IN_MODE=4", "COM_OBL_RC_ACT=5"]   # NAME=value PX4 parameters set at boot after the airframe file (PX4_PARAM_* on SITL): the indoor mocap set-up (PX4_FACTS) and no-RC failsafes
  streams:  # StreamRates
    heartbeat_hz: 1.0   # [Hz] PX4 sends 1 Hz
    sys_status_hz: 5.0   # [Hz] PX4 onboard link: 5 Hz
    extended_sys_state_hz: 5.0   # [Hz] PX4 onboard: 5 Hz
    attitude_hz: 20.0   # [Hz] PX4 onboard: 20 Hz
    attitude_quaternion_hz: 50.0   # [Hz] PX4 onboard link: 50 Hz (PX4_FACTS)
    local_position_ned_hz: 30.0   # [Hz] PX4 onboard: 30 Hz
    global_position_int_hz: 50.0   # [Hz] PX4 onboard: 50 Hz
    home_position_hz: 0.5   # [Hz] PX4: 0.5 Hz
    odometry_hz: 30.0   # [Hz] PX4 onboard: 30 Hz (PX4_FACTS)
    altitude_hz: 10.0   # [Hz] PX4 onboard: 10 Hz
    battery_status_hz: 0.5   # [Hz] PX4: 0.5 Hz
    highres_imu_hz: 50.0   # [Hz] PX4 onboard: 50 Hz
    vfr_hud_hz: 10.0   # [Hz] PX4 onboard: 10 Hz
    timesync_hz: 10.0   # [Hz] PX4 sends TIMESYNC at 10 Hz
    estimator_status_hz: 1.0   # [Hz] PX4 SITL onboard: 1 Hz

sensors:  # emulators/params.py: the simulator's NatNet server and arm-IMU pty (docs/NATNET.md, docs/arm_imu_protocol.md)
  natnet:  # What the emulated Motive streams, and how it fails.
    rate_hz: 120.0   # [Hz] the paper's mocap rate (section V: 120 Hz)
    command_port: 1510   # Motive's default; 0 = any free port
    data_port: 1511   # Motive's default; 0 = any free port (multicast needs a fixed port)
    local_address: "127.0.0.1"   # interface the server binds and multicasts on
    multicast: false   # true: frames to the multicast group; false: unicast to each client that sent NAT_CONNECT
    multicast_address: "239.255.42.99"   # Motive's default group
    client_timeout_s: 5.0   # [s] a unicast client that sent nothing for this long is dropped; the natnet client sends keep-alives many times a second
    rigid_body_name: "squeeze"   # the name of the rigid body asset in Motive
    rigid_body_id: 1   # the streaming id of the rigid body
    rigid_body_origin: "cg"   # cg: stream the true CG; unfolded_cg: stream a point fixed to the centre piece at the unfolded CG, as a real marker set does (the CG moves when arms fold)
    motive_clock_hz: 10000000.0   # [Hz] tick rate of the high-resolution stamps; Windows' QueryPerformanceCounter runs at 10 MHz
    position_noise_std_m: 0.0003   # [m] per axis; OptiTrack quotes sub-millimetre rigid-body precision
    attitude_noise_std_rad: 0.001   # [rad] per axis, small-angle; about 0.06 deg
    latency_s: 0.004   # [s] mid-exposure to transmit; Motive typically reports 3 to 6 ms
    latency_jitter_s: 0.0005   # [s] uniform 0..jitter added to each frame's latency
    dropout_probability: 0.0   # probability a frame is never sent (UDP loss)
    outage_windows_s: []   # [s] [start, end) sim-time windows with no frames at all (Motive stopped)
    untracked_windows_s: []   # [s] [start, end) windows where frames arrive with tracking_valid false (occlusion)
    seed: 1   # noise and dropout generator seed
  arm_imu:  # The two arm IMUs and their hub, as they appear on one serial line (docs/arm_imu_protocol.md).
    rate_hz: 200.0   # [Hz] per IMU; fast enough to integrate fold rates of a few rad/s
    link_path: ""   # if set, a symlink to the pty kept pointing at the current device (like /dev/serial/by-id); empty = none
    gyro_noise_std_rad_s: 0.003   # [rad/s] white noise per sample and axis; MEMS gyro at 200 Hz
    accel_noise_std_m_s2: 0.02   # [m/s^2] white noise per sample and axis
    gyro_bias_std_rad_s: 0.005   # [rad/s] turn-on bias drawn once per IMU and axis
    accel_bias_std_m_s2: 0.05   # [m/s^2] turn-on bias drawn once per IMU and axis
    gyro_bias_walk_rad_s_sqrt_s: 0.0002   # [rad/s/sqrt(s)] bias random walk (drift)
    accel_bias_walk_m_s2_sqrt_s: 0.001   # [m/s^2/sqrt(s)] bias random walk (drift)
    gyro_range_rad_s: 34.9   # [rad/s] 2000 deg/s full scale: readings clip and flag saturation
    accel_range_m_s2: 156.9   # [m/s^2] 16 g full scale
    latency_s: 0.001   # [s] sampling to the first byte on the line (hub processing)
    dropout_probability: 0.0   # probability one frame is lost on the line
    outage_windows_s: []   # [s] [start, end) sim-time windows where the hub sends nothing
    board_clock_offset_s: 12.5   # [s] hub clock at sim time 0: not zero, so nobody mistakes it for the sim clock
    board_clock_drift_ppm: 20.0   # [ppm] hub crystal error; a cheap crystal is 10 to 50 ppm
    seed: 2   # noise, bias and dropout generator seed
