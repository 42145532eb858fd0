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
  # The app's own improvement beyond the paper (docs/APP.md, "Beyond the paper"; each rule's flights in
  # docs/EVALUATION.md): the admittance engaged on contact only (the leg's heading until then), its yaw
  # kept within 25 deg of the heading and turned back at 20 deg/s after the contact; the reference
  # re-anchored 0.2 m ahead when the arms open; the goal hover counted only once the vehicle is there;
  # then, adopted from the candidate trials: the contact push (a folded entry at least 0.8 m/s at once,
  # its lead at the leg's 1 m max_lead_m: a 0.4 m cap loses walls as rough as the calibrated simulator's),
  # the fold centring (0.15 m/s per rad of fold asymmetry, the reference 2 cm behind the vehicle
  # meanwhile, at entrances only: within 0.2 m of the first fold, where a frame held off-centre on a wall
  # end stands 0.09 to 0.12 m in), the hook retry (2 s standing 4.5 cm beside the line at an entrance, no
  # arm folded beyond 35 deg: back off, try again), the entry speed (0.6 m/s within 0.5 m of the
  # entrance), the entrance search (the wedge retry after 2 s, up to 3 retries, each flying the middle of
  # where the touches put the passage's centre, within 6 cm of the line) and the release brake (a folded
  # frame held 1 s that then moves on is followed 0.1 m ahead at 0.3 m/s until its arms open); and PX4's
  # roll and pitch rate integrals capped at 0.1 of full torque instead of 0.3 (MC_RR_INT_LIM,
  # MC_PR_INT_LIM, set by the app's preflight: what a stalled contact winds up there throws the freed
  # frame sideways, docs/EVALUATION.md as of 5cb5191 (its trial history, flown before the simulator's friction fix), "PX4's rate integral") and PX4's horizontal velocity gain at 3.0
  # instead of 1.8 (MPC_XY_VEL_P_ACC, the same preflight: a frame backing out of a wedge leaves its wall end
  # at 0.2 to 0.3 m/s sideways, and PX4 at 1.8 lets it cross to the other wall end; docs/EVALUATION.md,
  # "PX4's horizontal velocity gain"); and the geometry pushed to PX4 as one burst per batch at 20 Hz
  # instead of one parameter at a time at 5 Hz (geometry_updates: PX4 rebuilds its allocation after every
  # CA_ROTOR* set; docs/APP.md, "Geometry batches"). The contact altitude assist is not in it: in our
  # ablation flights it did not help (removed from the app since, with the other unadopted mechanisms).
  improvement:
    - 'mission:admittance="contact"'
    - "mission:max_yaw_deviation_deg=25"
    - "mission:yaw_return_rate_deg_s=20"
    - "mission:exit_lead_m=0.2"
    - "mission:hover_settled=true"
    - "mission:contact_speed_m_s=0.8"
    - "mission:contact_max_lead_m=1.0"
    - "mission:centring_rate_m_s_rad=0.15"
    - "mission:centring_max_lead_m=-0.02"
    - "mission:centring_max_depth_m=0.2"
    - "mission:hook_stall_s=2.0"
    - "mission:hook_max_fold_deg=35"
    - "mission:entry_speed_m_s=0.6"
    - "mission:entrance_bracket_m=0.06"
    - "mission:retry_stall_s=2.0"
    - "mission:max_retries=3"
    - "mission:release_hold_s=1.0"
    - "preflight.px4_tuning=[MC_RR_INT_LIM=0.1,MC_PR_INT_LIM=0.1,MPC_XY_VEL_P_ACC=3.0]"
    - "geometry_updates.burst=true"
    - "geometry_updates.min_period_s=0.05"
  improvement_name: "contact-engaged bounded yaw admittance, exit re-anchoring, settled goal hover, contact push, fold centring, hook retry, entry speed, entrance search, release brake, PX4's rate integrals capped and its horizontal velocity gain raised, geometry pushed as a burst at 20 Hz"
  # A change under trial, flown on top of the improvement on the first envelope.nominal_candidate_flights_full
  # nominal draws (variant "candidate"), so it is judged on the same draws before it joins the improvement;
  # empty: none. The trials so far, each on the same 200 draws (docs/EVALUATION.md): the rebound retry, the
  # guards as 2 cm bands (now the simulator's default) with the contact push, the fold centring, the hook
  # retry, the entry speed, the entrance search (all adopted above: 185/200 and 184/200 flown twice); the
  # opening's yaw bound (180/200), the force push (180/200 twice), the yaw bound from the first fold
  # (189/200, then 84/96 on a second flight of the first 96 draws), the retry depth at 0.2 m (133/145,
  # stopped), the release brake alone (186/200 with 2 crashes, but 0/10 in the calibrated passageway), the
  # brake with the contact push uncapped (185/200 with 5 crashes, 10/10 calibrated): not adopted alone.
  # Adopted above: those two with the centring to 0.2 m of the first fold (195/200 twice, 10/10
  # calibrated; docs/EVALUATION.md as of 5cb5191 (its trial history, flown before the simulator's friction fix), "The centring's depth"), and then PX4's horizontal velocity gain at 3.0
  # (198/200 on each of two flights as a candidate; "PX4's horizontal velocity gain"), and then the
  # geometry pushed as a burst at 20 Hz (200/200 as a candidate, 198/200 flown again; "Geometry
  # batches"). None under trial now.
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
