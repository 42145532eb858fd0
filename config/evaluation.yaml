# Evaluation suite settings (squeeze_onboard/evaluation/params.py: EvaluationParams).
# Every key is optional; the defaults in params.py are the paper's figures or carry a rationale.
# Overrides are passed verbatim as `--set key=value` to the app (side: app) or the simulator (side: sim).
schema_version: 1

metrics:
  contact_force_threshold_n: 0.05
  merge_gap_s: 0.05
  pre_window_s: 0.5
  recovery_window_s: 1.5
  goal_radius_m: 0.25
  settle_window_s: 1.0
  stall_speed_m_s: 0.05
  stall_smoothing_s: 0.2
  max_stall_s: 5.0
  clearance_margin_m: 0.21

paper:                      # section V, printed beside our numbers
  gap_width_m: 0.30
  vehicle_width_m: 0.41
  folded_width_m: 0.28
  gap_height_loss_m: 0.30
  gap_interaction_time_s: 0.8
  passageway_width_m: 0.29
  passageway_length_m: 1.0
  passageway_height_loss_m: 0.15
  passageway_interaction_time_s: 1.0

flights:
  gap_world: gap
  passageway_world: passageway
  baseline_mode: px4        # the app's default; the experiment "modes" flies all three
  controller_mode: squeeze-firmware   # adaptive vs standard: the mode that runs eq. (control_tau)
  modes: [px4, attitude, squeeze-firmware]
  standard_controller: ["control.adaptive=false"]
  admittance_off: ['mission:admittance="off"']   # quoted: bare off is YAML for false
  geometry_updates_off: ["geometry_updates.enabled=false"]
  # The contact strategy (docs/APP.md, "The contact strategy") is what config/squeeze.yaml and the missions
  # ship: the admittance engaged on contact and bounded, the push, the centring, the release and the exit,
  # PX4's rate integrals capped and its horizontal velocity gain raised, the geometry pushed at 20 Hz.
  # It was chosen on the first 96 tuning draws of the wide envelope (docs/EVALUATION.md, "How the contact
  # strategy was chosen"). flights.improvement: overrides on top of the shipped set-up for every flight of
  # the app's variants (empty: the app as shipped).
  improvement: []
  improvement_name: "the contact strategy as shipped"
  # The paper's set-up (section V), flown beside the app as variant "paper": the mission's setup: paper
  # (runtime/mission.PAPER_SETUP: the admittance always on and unbounded, no push, centring, release or
  # exit re-anchoring), PX4's own tuning and the geometry at 5 Hz one parameter at a time.
  paper_setup:
    - 'mission:setup="paper"'
    - "preflight.px4_tuning=[]"
    - "geometry_updates.burst=false"
    - "geometry_updates.min_period_s=0.2"
  # A change under trial, flown on top of the improvement on the same draws (variant "candidate"), so it is
  # judged on the tuning draws before it is adopted; empty: none. Earlier trials are in the git log.
  candidate: []
  # Job keys hash the job, not the code: a label here re-keys the candidate's jobs, so the same overrides
  # are flown again after a change to the app's code.
  candidate_revision: ""
  candidate_sim: []
  candidate_name: ""
  # flown in the calibrated simulator (the calibration point where the paper's set-up loses the paper's height)
  improvement_sim: ["physics.contact_friction=0.6", "physics.wall_thrust_loss=0.3"]
  timeout_s: 180.0
  series_points: 400
  seeds_quick: 1
  seeds_full: 3

# Named sets of randomised draws (squeeze_onboard/evaluation/envelopes.py; docs/EVALUATION.md, "Tuning and
# held-out draws"). Tune on `tuning` as much as you like; `heldout` is flown once, for the report, after a
# change was adopted on the tuning draws (`tools/evaluate.py --draws heldout`), and never for a decision.
# 20201 was the nominal seed every adoption so far was judged on: tuning only from now on. 640517 had
# never been used in this repository when it was picked.
draws:
  tuning:
    seed: 20201
  heldout:
    seed: 640517

# The nominal envelope: a tuning envelope (the draws every adoption so far was judged on; its sweeps and
# heat map fly the tuning seed only). The wide envelope below is what the issue's goal is stated for.
envelope:
  world: passageway
  nominal_flights_full: 200
  nominal_flights_quick: 0
  nominal_paper_flights_full: 50   # the same first 50 draws with the paper's set-up, beside the improvement
  nominal_paper_flights_quick: 0
  nominal_candidate_flights_full: 200   # all the draws: the candidate is judged on the same 200
  nominal_candidate_flights_quick: 0
  sweep_flights_full: 10
  sweep_flights_quick: 0
  goal_success_rate: 0.99
  boundary_rate: 0.5
  heatmap: [lateral_offset, yaw]
  lateral_dimension: lateral_offset   # its sweep boundary is printed beside the geometric centring limit w/2 - l
  heatmap_points: 5
  heatmap_flights: 4
  # Values are in the unit of the key each template sets. Templates: app = the app's --set, sim = the
  # simulator's --set (world.* keys edit the world file), app entries starting "mission:" edit the
  # mission file (list indices and * allowed).
  dimensions:
    - name: lateral_offset
      sim: ["world.passageway.center_x_m={value}"]   # the passage moves, the path stays on x = 0
      unit: m
      nominal_low: -0.05
      nominal_high: 0.05
      sweep: [0.0, 0.01, 0.02, 0.03, 0.05, 0.10, 0.15, 0.20]
    - name: yaw    # the approach yaw: the start heading (the paper's admittance keeps it) and the leg's heading offset
      sim: ["world.start_yaw_deg={value}"]
      app: ["mission:segments.*.heading_offset_deg={value}"]
      unit: deg
      nominal_low: -10.0
      nominal_high: 10.0
      sweep: [0.0, 10.0, 20.0, 30.0, 45.0]
    - name: speed
      app: ["mission:segments.*.speed_m_s={value}"]   # edits the mission file's legs
      unit: m/s
      nominal_low: 0.3
      nominal_high: 1.0
      sweep: [0.3, 0.6, 1.0, 1.5, 2.0]
    - name: width
      sim: ["world.passageway.width_m={value}"]
      unit: m
      nominal_low: 0.29
      nominal_high: 0.29
      sweep: [0.36, 0.32, 0.30, 0.29, 0.285, 0.28]
      decreasing: true
    - name: friction
      sim: ["physics.contact_friction={value}"]
      unit: ""
      nominal_low: 0.3
      nominal_high: 0.3
      sweep: [0.0, 0.3, 0.6, 1.0, 1.5]
    - name: mocap_noise
      sim: ["sensors.natnet.position_noise_std_m={value}"]
      unit: m
      nominal_low: 0.0003
      nominal_high: 0.0003
      sweep: [0.0003, 0.002, 0.005, 0.01, 0.02]
    - name: mocap_latency
      sim: ["sensors.natnet.latency_s={value}"]
      unit: s
      nominal_low: 0.004
      nominal_high: 0.004
      sweep: [0.004, 0.02, 0.05, 0.1, 0.2]

# The wide envelope of issue 25 (experiment envelope_wide; envelope_narrow: the openings narrower than the
# folded frame, where a safe abort is the correct outcome). Each flight draws: the world kind; the
# opening's width from the vehicle's folded width (config/squeeze.yaml) + width_over_folded_m to its
# unfolded width; a passage's length (a gap keeps its beams' depth); the entrance's distance from the
# start; the opening's axis turned from the flight line (about the entrance's centre; a gap's about its
# centre); the opening moved across the line; the approach yaw; the leg's speed; wall friction; mocap noise
# and latency; the control mode. The mission is the world's own mission file written for the draw: one
# leg along the flight line to a goal goal_beyond_exit_m past the exit, its entry_enu_m on the line at
# the entrance's distance. Each quantity has its own random stream: `--set wide.modes=[px4]` flies a
# per-mode set of the same draws.
wide:
  flights_full: 400
  flights_quick: 0
  paper_flights_full: 400     # the paper's set-up beside the app on the same draws (the issue's goal)
  paper_flights_quick: 0
  candidate_flights_full: 0
  worlds: [gap, passageway]
  modes: [px4, attitude, squeeze-firmware]
  width_over_folded_m: 0.005
  length_m: [0.3, 1.5]
  entrance_distance_m: [0.5, 1.5]
  axis_yaw_deg: [-10.0, 10.0]
  lateral_offset_m: [-0.08, 0.08]
  approach_yaw_deg: [-10.0, 10.0]
  speed_m_s: [0.3, 1.0]
  friction: [0.1, 0.6]
  mocap_noise_m: [0.0003, 0.005]    # the simulator's default (config/sim.yaml) to 5 mm
  mocap_latency_s: [0.004, 0.05]    # the simulator's default to 50 ms
  goal_beyond_exit_m: 1.2           # the paper's passageway: exit at y = 1.8 m, target at 3.0 m
  narrow_flights_full: 20
  narrow_flights_quick: 0
  narrow_below_folded_m: [0.01, 0.08]   # 0.20 to 0.27 m for the 0.28 m frame (the fault matrix flies 0.20 m)

calibration:
  friction_key: physics.contact_friction
  friction: [0.1, 0.3, 0.6]
  stiffness_key: physics.contact_stiffness_n_m
  stiffness_n_m: [1000.0, 3000.0]
  wall_loss_key: physics.wall_thrust_loss
  wall_thrust_loss: [0.0, 0.15, 0.3]
  quick_points: 0

paper_sim:
  module_path: tools/paper_sim.py
  controllers: [adaptive, standard]
  duration_s: 20.0
  settle_s: 10.0                     # s; the adaptive controller's tracking bound holds from here on
  report_times_s: [1.0, 2.0, 5.0, 10.0]   # s; |x - x_d| of each controller at these times (and at its end)
  # Divergence: a run stops at the first state that is not finite, is farther than this from x_d (m; twice
  # the 8.1 m start-to-x_d distance, which a tracking loop from hover never exceeds) or tilts farther
  # than this from down (deg; past 90 the thrust points up). The report gives the time it happened.
  divergence_position_error_m: 16.0
  divergence_tilt_deg: 90.0

tolerances:                 # the CI test (tests/evaluation/test_quick_suite.py) holds the quick suite to these
  gap_must_succeed: true
  passageway_must_succeed: true
  rigid_gap_must_fail: true
  gap_height_loss_max_m: 0.45
  passageway_height_loss_max_m: 0.25
  interaction_time_max_s: 8.0
  final_position_error_max_m: 0.25
  paper_sim_adaptive_error_max_m: 0.25   # m; the adaptive controller's largest |x - x_d| after paper_sim.settle_s
  adaptive_must_beat_standard: true      # adaptive does not diverge; standard diverges or ends farther from x_d
