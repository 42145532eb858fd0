# The paper's flight through a passageway (section V-C): two 1 m walls 0.29 m apart starting 0.8 m north
# of the origin, start (0, 0, 0.8), target (0, 3.0, 0.8); ENU arena coordinates.
schema_version: 1
name: passageway
world: passageway
start_enu_m: [0.0, 0.0, 0.8]
takeoff_method: offboard
takeoff_speed_m_s: 0.4
contact_fold_deg: 8.0
contact_hold_s: 1.5
segments:
  - to_enu_m: [0.0, 3.0, 0.8]
    speed_m_s: 0.5
    admittance: true
    entry_enu_m: [0.0, 0.8, 0.8]   # the obstacle's entrance (the world's), for the record and the tools
hover_s: 2.0
goal_tolerance_m: 0.15
accel_limit_m_s2: 0.5    # trapezoidal legs: 1 s to reach 0.5 m/s, 0.25 m to stop
max_lead_m: 1.0          # the reference waits for a vehicle held back by contacts
max_overrun_m: 0.15      # ... and for a vehicle that surges past it after the exit
land: true
