# SQUEEZE onboard configuration (schema 1). Units are in the key names; *_deg keys are degrees.
# Sections above the marker: the pure core (model/params.py, control/params.py, estimation/params.py).
schema_version: 1

vehicle:  # lumped-mass model of the paper, section III-B; actuator limits
  center_mass_kg: 0.71  # [kg] M, the centre piece modelled as a dense sphere (paper III-B)
  arm_mass_kg: 0.095  # [kg] m, one motor + propeller + arm lumped at the arm tip (paper III-B)
  center_diameter_m: 0.1  # [m] D, diameter of the centre sphere
  arm_length_m: 0.125  # [m] l, hinge centre to motor axis (paper III-B)
  arm_height_m: -0.03  # [m] h, q3 offset of motors 2 and 4 from motors 1 and 3 (paper III-B)
  spring_stiffness_nm_rad: 0.21  # [N m/rad] torsional spring at each folding hinge (paper II)
  spring_rest_deg: 90.0  # [deg] beta where the spring is relaxed: the unfolded arm (paper II)
  full_width_m: 0.41  # [m] guard tip to opposite guard tip, unfolded (paper II)
  folded_width_m: 0.28  # [m] width with arms 2 and 4 at their folded stop (paper II)
  guard_radius_m: 0.08  # [m] propeller guard radius: full width 0.41 m = 2 (l + r_guard)
  # [m] c_tau, rotor drag torque per newton of thrust; 0.01-0.02 m is typical of 5-inch propellers
  yaw_moment_coeff_m: 0.016
  motor_thrust_min_n: 0.15  # [N] idle thrust per motor: armed ESCs never stop the props
  motor_thrust_max_n: 6.0  # [N] per motor; 4 x 6 N = 24 N: thrust-to-weight 2.2 at 1.09 kg
  motor_time_constant_s: 0.03  # [s] first-order motor lag of a small brushless motor

control:  # control/params.py
  # px4: position set-points to stock PX4; attitude: R_d + thrust; squeeze-firmware: torque + thrust to a firmware running eq. (control_tau)
  mode: px4
  # J(beta) and the CAM follow the fold angles (False: the paper's standard controller with the unfolded J)
  adaptive: true
  # Gains of eq. (admittance), M psi_d'' + D psi_d' + K psi_d = K psi (see control/admittance.py).
  admittance:
    m_psi_s2: 0.01  # [s^2] M_psi, virtual inertia of the yaw set-point (paper V-A)
    d_psi_s: 0.2  # [s] D_psi, virtual damping (paper V-A); 2 sqrt(M K) is critical
    k_psi: 1.0  # [1] K_psi, virtual stiffness (paper V-A)
  # Gains of eq. (control_tau), per body axis (FRD x, y, z), as angular accelerations per unit error.
  attitude:
    # [1/s^2] k_R: roll/pitch natural frequency ~12 rad/s, well inside motor lag 1/0.03 s; yaw ~4.5 rad/s because c_tau makes yaw torque scarce
    k_r_1_s2: [150.0, 150.0, 20.0]
    k_omega_1_s: [20.0, 20.0, 8.0]  # [1/s] k_Omega: damping ratio ~0.8 on roll/pitch, ~0.9 on yaw
    k_omega_d: 0.0  # [1] k_Omega_d on d(e_Omega)/dt; the paper drops it in flight (noisy)
  position:  # P-PID position loop (position P to a velocity set-point, velocity PID to an acceleration).
    position_p_xy_1_s: 1.0  # [1/s] PX4's MPC_XY_P is 0.95; 1 s time constant to the set-point
    position_p_z_1_s: 1.0  # [1/s] as PX4's MPC_Z_P
    velocity_p_xy_1_s: 2.0  # [1/s] PX4's MPC_XY_VEL_P_ACC is 1.8
    velocity_i_xy_1_s2: 0.5  # [1/s^2] PX4's MPC_XY_VEL_I_ACC is 0.4
    velocity_d_xy: 0.1  # [1] on the measured acceleration; small: velocity is noisy
    velocity_p_z_1_s: 4.0  # [1/s] PX4's MPC_Z_VEL_P_ACC
    velocity_i_z_1_s2: 2.0  # [1/s^2] PX4's MPC_Z_VEL_I_ACC: learns the hover thrust
    velocity_d_z: 0.0  # [1] PX4's MPC_Z_VEL_D_ACC
    max_speed_xy_m_s: 2.0  # [m/s] indoor arena: 2 m/s crosses a 5 m room in a few seconds
    max_speed_z_m_s: 1.0  # [m/s] gentle vertical speed near the floor and the ceiling
    # [m/s^2] anti-windup bound; 3 m/s^2 = 17 deg of tilt, room for a folded CG shift
    integrator_limit_xy_m_s2: 3.0
    integrator_limit_z_m_s2: 4.0  # [m/s^2] anti-windup bound: +-40 % of the hover thrust
    max_tilt_deg: 35.0  # [deg] tilt of the desired thrust from vertical; PX4's MPC_TILTMAX_AIR=45
    # [1] lowest total thrust as a fraction of m_t g: keeps the props loaded so the attitude loop keeps authority
    min_thrust_fraction: 0.1

estimation:  # estimation/params.py
  attitude:  # Quaternion complementary filter (gyro integration corrected by gravity and the mocap heading).
    accel_gain_1_s: 1.0  # [1/s] tilt correction bandwidth: trusts the gyro above ~0.16 Hz
    yaw_gain_1_s: 2.0  # [1/s] heading correction from mocap; mocap yaw is precise, so faster
    bias_gain_1_s2: 0.05  # [1/s^2] gyro bias integral gain; learns a bias in ~20 s without chasing manoeuvres
    max_bias_rad_s: 0.1  # [rad/s] MEMS gyro bias stays below ~5 deg/s; bounds the estimate
    # [1] ignore the accelerometer when | |a| - g | > this g: it is then not a gravity reference
    accel_gate_fraction: 0.15
  mocap:  # Constant-velocity Kalman filter on mocap positions (per axis, shared covariance).
    # [m/s^2/sqrt(Hz)] white-acceleration density: velocity noise ~0.05 m/s per axis at 0.5 mm, lag ~0.01 m/s at 2.5 m/s^2
    accel_noise_m_s2: 1.0
    position_noise_m: 0.0005  # [m] OptiTrack rigid-body jitter is ~0.1-1 mm
    gate_sigma: 6.0  # [1] reject a frame whose innovation exceeds this many sigmas
    # [frames] after this many consecutive rejections (0.1 s at 120 Hz) trust the mocap and reset: the vehicle really is elsewhere
    max_rejections: 12
    max_gap_s: 0.5  # [s] a longer gap re-initialises instead of coasting a stale velocity
    initial_velocity_std_m_s: 1.0  # [m/s] prior on velocity at (re)initialisation
  arm_angles:  # Fold-angle estimator from the two arm IMUs and the body rate.
    # [s] the springs hold both arms on their stops at power-up: the first samples this long give each relative-rate bias (arm at 90 deg)
    calibration_s: 1
    # [deg/s] rest-filtered relative rate below which an arm may rest on its stop: below the slowest fold to see (0.5 deg/s), above the calibrated bias' drift
    rest_rate_deg_s: 0.3
    # [s] low-pass of the rate in rest detection: gyro noise to ~0.04 deg/s, well under rest_rate
    rest_filter_time_constant_s: 0.2
    # [s] low-pass of the reported beta rate: removes gyro noise, keeps 8 Hz
    rate_filter_time_constant_s: 0.02
    # [deg] estimated beta within this of 90 deg may be at the stop: a rest there pulls it at most this far
    rest_window_deg: 2
    rest_time_s: 0.3  # [s] quiet this long before treating the arm as resting on its stop
    rest_pull_time_constant_s: 0.5  # [s] how fast a resting arm is pulled to 90 deg
    # [s] low-pass of the relative-rate bias while pinned on the stop (the rate pushes past it)
    bias_time_constant_s: 2
    # [s] low-pass of the bias while quiet near the stop: a slow fold's first 0.3 s teach it ~1 % of its rate
    rest_bias_time_constant_s: 30
    max_bias_rad_s: 0.1  # [rad/s] bound on the learnt relative-rate bias (two MEMS gyros)
    imu_timeout_s: 0.05  # [s] an arm IMU (~200 Hz) older than this marks its beta invalid
    # [s] body rates (50-250 Hz) older than this: the relative rate is unknown, integration pauses
    body_rate_timeout_s: 0.1
    max_step_s: 0.05  # [s] a longer gap between IMU samples is not integrated across

# --- app sections below (runtime/params.py, drivers/params.py) ---

# runtime/params.py (the onboard app)
link:  # The one MAVLink link to the autopilot, shared by MAVSDK (supervision) and pymavlink (streams).
  url: "udpin://127.0.0.1:14540"  # loopback: the simulator; on the vehicle serial:///dev/ttyS1:921600; udpin://HOST:PORT listens on HOST only (0.0.0.0: every network); udpout://HOST:PORT
  system_id: 1  # our MAVLink system id: the vehicle's (PX4 default 1)
  app_component_id: 196  # pymavlink streams go out under this component id
  mavsdk_component_id: 195  # MAVSDK's component id (MAV_COMP_ID_ONBOARD_COMPUTER)
  target_system_id: 1  # the autopilot's system id
  target_component_id: 1  # the autopilot is component 1 (PX4_FACTS)
  gcs_forward_url: ""  # udpout://HOST:PORT to mirror the link to a ground station; empty = off
  heartbeat_timeout_s: 3  # [s] link counted lost without an autopilot heartbeat; MAVSDK uses 3 s too
  heartbeat_period_s: 1  # [s] our own heartbeat as the onboard app (PX4 sends 1 Hz)
  reconnect_period_s: 1  # [s] retry period for a serial port that failed or vanished
  answer_timesync: true  # answer PX4's TIMESYNC requests (tc1 = our time in ns)
  vision_message: "odometry"  # ODOMETRY (estimator VISION) or VISION_POSITION_ESTIMATE
  vision_position_std_m: 0.01  # [m] reported mocap position noise; OptiTrack is ~mm
  vision_attitude_std_deg: 1  # [deg] reported mocap attitude noise
  command_timeout_s: 3  # [s] wait for a COMMAND_ACK / PARAM_VALUE echo (MAVSDK uses 2-3 s)
  signing:  # MAVLink 2 signing of the autopilot link (docs/APP.md, "Security"; runtime/signing.py).
    enabled: false  # sign all we send; refuse (and count) unsigned, forged or replayed MAVLink
    key_file: ""  # the 32-byte secret, mode 0600, owned by the service user (squeeze-onboard keygen PATH)
    link_id: 1  # our signing link id: one stream per (link id, system, component)
    # message names (or ids) taken unsigned; PX4 signs all it sends, so none on a wired link
    accept_unsigned: []
    # send the key to the autopilot (SETUP_SIGNING) at start, disarmed, until it signs with it
    provision: false
    provision_timeout_s: 10  # [s] wait for the autopilot's first frame signed with it

offboard:  # The control step's schedule and the thrust model of control.mode attitude.
  rate_hz: 120  # [Hz] control step rate: the paper's mocap rate (120 Hz); up to 500 Hz
  trigger: "mocap"  # mocap: one step per mocap frame (timer as backstop at 1.5 periods); timer: fixed rate
  thr_mdl_fac: 0.3  # PX4's THR_MDL_FAC, as set on the autopilot (mockpx4/thrust_model.py)
  motor_curve_factor: 0.3  # the motors' real thrust curve; equal to THR_MDL_FAC when tuned

preflight:  # What must be true before the app arms the vehicle.
  autopilot_timeout_s: 30  # [s] wait for the autopilot's heartbeat
  sensors_timeout_s: 15  # [s] wait for live mocap and both arm IMUs
  param_policy: "set"  # check: refuse on mismatch; set: write the expected values; ignore: skip
  ev_ctrl: 15  # EKF2_EV_CTRL: hpos+vpos+vel+yaw from vision
  hgt_ref: 3  # EKF2_HGT_REF: 3 = vision height (PX4 applies it live: never set with a GPS origin)
  offboard_loss_timeout_s: 0.5  # [s] COM_OF_LOSS_T: short indoors, so PX4 acts fast
  offboard_loss_action: 4  # COM_OBL_RC_ACT: 4 = Land (no RC indoors)
  # [s] EKF2_NOAID_TOUT: PX4 dead-reckons this long without vision before it gives up its position (PX4's default); a mocap dropout then still lands in place. The blind stop shortens it in flight (failsafe.blind_noaid_timeout_s), so every preflight sets it back
  noaid_timeout_s: 5
  rc_in_mode: 4  # COM_RC_IN_MODE: 4 = no RC checks
  # [ms] EKF2_EV_DELAY: PX4 reads it only at boot, so it is checked, never set (0: PX4's default; the vision samples carry their own time through TIMESYNC)
  ev_delay_ms: 0
  estimate_max_error_m: 0.1  # [m] PX4's local position must agree with mocap this well
  # [deg] PX4's heading (ATTITUDE_QUATERNION) must agree with the mocap heading this well: the yaw is from vision, not a free gyro yaw
  estimate_max_heading_error_deg: 10
  # wait for PX4's estimate (ESTIMATOR_STATUS flags, position and heading) to agree with mocap
  require_estimate: true
  # ESTIMATOR_STATUS flags that must all be set (47: attitude, horizontal and vertical velocity, horizontal position, vertical position); 0: an autopilot without ESTIMATOR_STATUS, checked by LOCAL_POSITION_NED alone (which PX4 sends while invalid)
  estimator_flags_required: 47
  # [Hz] ESTIMATOR_STATUS asked at this rate (PX4's onboard link sends it at 1 Hz)
  estimator_status_rate_hz: 5
  # [s] wait for PX4's estimate after the parameters are applied (SITL reports 'horizontal position unstable' / 'no heading reference' for a while after vision starts)
  estimate_timeout_s: 30
  # [s] the estimate must agree with mocap this long, counted from the first ESTIMATOR_STATUS after the last parameter write (PX4 echoes a write before EKF2 has acted on it)
  estimate_settle_s: 1
  # refuse an airframe whose CA_ROTOR* layout is not the vehicle's (before any geometry push)
  airframe_check: true
  # [m] CA_ROTOR{i}_PX/PY within this of the unfolded geometry (a quarter of the 0.125 m arm): PX4 SIH's X quad at +-1 m, or a '+' of another size, is refused
  airframe_position_tolerance_m: 0.03
  # [m] CA_ROTOR{i}_KM within this of +-vehicle.yaw_moment_coeff_m (sign: the rotor's spin)
  airframe_km_tolerance_m: 0.005
  # [s] setpoints stream this long before OFFBOARD is asked (PX4 wants them within COM_OF_LOSS_T)
  offboard_prestream_s: 0.5
  arm_attempts: 5  # OFFBOARD switch and arm requests, each tried this many times
  arm_retry_period_s: 2  # [s] between refused requests (PX4's checks clear within seconds of vision settling)
  # NAME=value PX4 parameters of the airframe's tuning, checked or set as param_policy says, with the type PX4 reports (docs/APP.md, 'PX4 tuning for contact'):
  # the roll and pitch rate integrals capped at 0.1 of full torque (PX4: 0.3), so what a held contact winds up there cannot throw the freed frame sideways; the horizontal velocity gain at 3.0 (PX4: 1.8), so a frame leaving a wall end sideways is caught before it crosses to the other. The paper's set-up (mission setup: paper) flies [] beside it in the evaluation.
  px4_tuning: [MC_RR_INT_LIM=0.1, MC_PR_INT_LIM=0.1, MPC_XY_VEL_P_ACC=3.0]

failsafe:  # Input age limits and what the app does when one is exceeded.
  mocap_timeout_s: 0.1  # [s] 12 frames at 120 Hz: no setpoint from older mocap
  arm_imu_timeout_s: 0.1  # [s] older arm angles: that arm holds its last good angle, its contact unknown
  # after mocap loss, ask PX4 for hold or land; PX4's offboard-loss action covers the rest
  mocap_loss_action: "land"
  mocap_loss_grace_s: 0.3  # [s] mocap must be gone this long before the action is sent
  mocap_frozen_s: 0.1  # [s] while armed, a pose repeated bit for bit this long is no mocap (Motive resending a lost body with fresh stamps): as mocap loss; 0 = off
  mocap_jump_m: 0.05  # [m] while armed, a position this much farther from the last one than its speed, full thrust and gravity move it in the frame interval is a jump: mocap lost for the flight; 0 = off
  # [s] a still pose (frozen with noise on it): over this window PX4's IMU tilt turned mocap_still_turn while the mocap's tilt turned less than mocap_still_ratio of that; 0 = off
  mocap_still_window_s: 0.5
  mocap_still_turn_deg: 3  # [deg] PX4's tilt must turn this much within the window (a hover wobbles ~1 deg: says nothing)
  mocap_still_ratio: 0.25  # the mocap's tilt turned less than this fraction of PX4's: still (a live pose turns alike)
  # [deg] the blind brake's tilt limit (3.6 m/s^2 at 20 deg: 1 m/s stops in about 0.5 s)
  blind_stop_tilt_max_deg: 20
  blind_stop_velocity_gain_1_s: 4  # [1/s] blind brake: a = -k v (dead-reckoned v)
  blind_stop_vertical_gain_1_s: 2  # [1/s] blind brake: thrust change per m/s of PX4's vertical speed, in g
  blind_stop_stopped_m_s: 0.05  # [m/s] below this dead-reckoned speed the brake ends
  blind_stop_max_s: 2  # [s] the brake ends after this, whatever the dead reckoning says
  # [m] a bad pose began where the positions stopped leaving this ball about the last one (twice the 5 mm mocap noise the evaluation allows; a frame at 0.1 m/s leaves it in 0.1 s)
  blind_stop_still_radius_m: 0.01
  # [m] the blind stop flies only if PX4's estimate may be off by this much (the speed when the pose stood still times how long it was sent); less, PX4's own landing is used (a frozen pose is caught in 0.1 s, a still one in 0.5-1.1 s)
  blind_stop_min_error_m: 0.1
  # [s] how far back the blind stop looks for where the pose went wrong (the still-pose check took 1.1 s after a pose stopped in the passage)
  blind_stop_history_s: 2
  # [s] EKF2_NOAID_TOUT set when the blind stop begins (PX4's minimum): PX4 gives up the position it fused from the bad pose this long after the last vision, and the app holds level until then, so PX4's landing is a level descent, not a hold of a wrong point
  blind_noaid_timeout_s: 0.5
  # [m] PX4's position estimate farther than this from the mocap for estimate_reset_hold_s: EKF2 is reset to the vision (ODOMETRY reset_counter). EKF2's own innovation gate (EKF2_EVP_GATE 5 x EKF2_EVP_NOISE 0.1 m, its floor on the vision's variance): nearer, EKF2 still fuses the vision and pulls itself back; beyond, it rejects every sample and dead-reckons, as after a hard touchdown on real PX4; 0 = off
  estimate_reset_m: 0.5
  estimate_reset_hold_s: 0.1  # [s] how long the estimate must stay beyond estimate_reset_m before a reset, and between resets
  loop_overrun_warn_s: 0.02  # [s] warn when a control step starts this late
  # where the abort latch lives (runtime/latch.py); empty: systemd's $STATE_DIRECTORY (StateDirectory=), else ./state
  state_directory: ""
  # [s] after a task raised: PX4 holds (AUTO_LOITER) this long, then lands; below WatchdogSec/2 so the land command goes out before systemd's watchdog ends the process
  task_failure_hold_s: 0.5

abort:  # When the app gives up on a mission in flight and how it gets clear (runtime/abort.py).
  enabled: true  # watch the abort criteria while the mission flies
  # [deg] 0: acos(weight / full thrust), past which the motors cannot hold height (64 deg at TWR 2.2)
  max_tilt_deg: 0
  # [deg/s] roll/pitch rate beyond PX4's MC_ROLLRATE_MAX/MC_PITCHRATE_MAX default (220 deg/s): a tumble
  max_body_rate_deg_s: 220
  limit_time_s: 0.1  # [s] tilt or rate beyond its limit this long aborts
  # [s] arms folded this long with less than no_progress_m along the leg: give up (tipped in ~15 s)
  no_progress_s: 15
  no_progress_m: 0.05  # [m] progress along the leg that resets the no-progress budget
  max_fold_held_s: 30  # [s] arms folded longer than this in one contact aborts
  clearance_m: 0  # [m] 0: the unfolded frame's full width; how far before the first fold the back-out hovers
  back_out_speed_m_s: 0.2  # [m/s] speed of the back-out along the approach
  back_out_hover_s: 1  # [s] hover at the back-out point before landing there
  # [m] the back-out reference runs at most this far ahead of the vehicle: a frame held by a wall end is not pulled free (it broke free at 1.67 m/s into the floor)
  back_out_lead_m: 0.1
  # [s] a back-out that moves the vehicle less than no_progress_m in this long is held (wedged in the entrance at a 30-39 deg tilt, in the narrow-passage fault): the vehicle is lowered where it is on the back_out_lead_m leash to the floor, then lands (PX4's Land would take the held frame for landed in the air and disarm it); held that long on the way down too, it lands where it is
  back_out_held_s: 3
  crash_tilt_deg: 0  # [deg] 0: max_tilt's value; tilt of a crashed frame
  # [m] 0: the unfolded frame's half span: a CG this low over the take-off point at crash tilt is on the ground
  crash_height_m: 0
  crash_time_s: 0.3  # [s] a crash posture held this long: the app kills the motors

flight_checks:  # In-flight checks of PX4's estimate, and what makes the mission's verdict a failure.
  # [m] PX4's local position this far from mocap (an EKF2 reset, a height-reference jump) ...
  estimate_divergence_m: 0.25
  # [s] ... for this long stops the setpoints and asks PX4 to land (so do lost ESTIMATOR_STATUS flags)
  estimate_divergence_s: 0.3
  # [m] the vehicle (mocap) further above or below its reference than this at any time fails the flight
  max_height_error_m: 0.5

geometry_updates:  # Geometry and inertia pushed to the autopilot (control.mode px4 and squeeze-firmware).
  enabled: true  # push CA_ROTOR*_PX/PY and MC_*RATE_K in px4 mode
  min_period_s: 0.05  # [s] how often the push looks: at most one batch per period, and only one PX4 takes at once of a fold that has held for settle_s
  px4_param_interval_s: 1  # [s] PX4's flight modules take a parameter change at most once per this (their parameter_update subscription; 1 s on PX4 main); after a quiet interval, twice at once
  settle_s: 0.1  # [s] a fold's geometry is pushed once it has held within the deadbands this long (and only with a take left in hand for the opening, which goes at once): PX4 takes one change a second, so each should be one that holds
  burst: true  # send a batch's PARAM_SETs at once, echoes awaited together: PX4 rebuilds its allocation after each CA_ROTOR* set (docs/APP.md, 'Geometry batches')
  position_deadband_m: 0.002  # [m] rotor moves below this are not pushed (2 mm ~ 1 deg fold)
  gain_deadband: 0.01  # MC_*RATE_K changes below this ratio are not pushed
  sqzgeom_rate_hz: 120  # [Hz] SQZGEOM stream rate in squeeze-firmware mode: the mocap rate
  rate_gain_min: 0.01  # PX4's MC_*RATE_K lower limit
  rate_gain_max: 5  # PX4's MC_*RATE_K upper limit
  nominal_rate_k: [1, 1, 1]  # MC_ROLL/PITCH/YAWRATE_K tuned for the unfolded vehicle

mission:  # Which mission ``run`` flies: a file (relative paths from the config file's folder) or inline.
  file: "missions/passageway.yaml"  # mission YAML; empty to use 'inline'
  inline: null  # a mission written in place (used when file is empty)
  autostart: true  # fly the mission once preflight passes; false: supervise only

logging:  # Flight log (CSV) and console logging.
  level: "INFO"  # python logging level
  directory: "logs"  # flight logs go here (relative to the working directory)
  flight_log: true  # write one CSV row per control step
  flush_rows: 240  # rows per hand-over to the writer thread (2 s at 120 Hz)

mocap:  # drivers/params.py: OptiTrack Motive over NatNet (docs/NATNET.md)
  backend: "natnet"   # natnet: a Motive server (or the simulator's); mock: in-process poses (tests)
  server_address: "127.0.0.1"   # Motive's IP (the simulator runs on loopback)
  local_address: "127.0.0.1"   # this computer's IP on the mocap network (multicast joins on it)
  multicast: false   # must match Motive's Transmission Type; unicast survives Wi-Fi better
  multicast_address: "239.255.42.99"   # Motive's default group
  command_port: 1510   # Motive's default
  data_port: 1511   # Motive's default (used in multicast)
  rigid_body_name: "squeeze"   # the asset's name in Motive; resolved to its id from the model definitions; empty = use rigid_body_id
  rigid_body_id: -1   # streaming id; -1 = resolve from rigid_body_name
  stale_timeout_s: 0.1   # [s] 12 frames at 120 Hz; EKF2 resets vision fusion after 0.2 s
  expected_rate_min_hz: 100.0   # [Hz] 120 Hz nominal (paper V)
  expected_rate_max_hz: 140.0   # [Hz] 120 Hz nominal (paper V)
  rate_window_s: 1.0   # [s] rate measured over this
  connect_timeout_s: 2.0   # [s] one NAT_CONNECT attempt; retried until stop
  reconnect_backoff_s: 1.0   # [s] pause between connect attempts
  reconnect_after_stale_s: 2.0   # [s] no pose for this long: send NAT_CONNECT again (a restarted Motive may forget unicast clients)
  modeldef_retry_s: 0.5   # [s] re-request model definitions until the body is found
  poll_interval_s: 0.05   # [s] longest wait for a datagram: bounds stop() and keep-alives
  motive_clock_hz: 10000000.0   # [Hz] tick rate of Motive's hi-res stamps (10 MHz QueryPerformanceCounter); natnet 0.3.0 does not expose the server's value
  mock_rate_hz: 120.0   # [Hz] mock backend only: frame rate
  mock_jitter_m: 1.0e-05   # [m] mock backend only: the position jitter every frame, as a tracked body has (a pose repeated bit for bit is a frozen solver: the app treats it as mocap loss); 0 = frozen

arm_imu:  # drivers/params.py: the arm-IMU hub on one serial line (docs/arm_imu_protocol.md)
  backend: "serial"   # serial: the hub (or the simulator's pty); mock: samples generated in-process (tests)
  port: "/dev/ttyACM0"   # serial device; prefer a /dev/serial/by-id/ path, or the path the simulator prints
  baud: 460800   # 2 x 200 Hz x 38-byte frames use 33 % of 460800 baud (8N1)
  read_timeout_s: 0.02   # [s] longest blocking read: bounds stop() latency
  stale_timeout_s: 0.05   # [s] 10 samples at 200 Hz: an arm older than this is not valid
  expected_rate_hz: 200.0   # [Hz] per IMU
  rate_tolerance: 0.2   # measured rate within expected_rate_hz x (1 +- this)
  rate_window_s: 1.0   # [s] rate measured over this
  reconnect_backoff_initial_s: 0.05   # [s] first retry after the port vanished
  reconnect_backoff_max_s: 1.0   # [s] the retry interval doubles up to this
  max_line_load: 0.8   # reject a baud rate the stream would fill beyond this
