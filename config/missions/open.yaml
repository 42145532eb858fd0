# No obstacles: the same legs as the passageway flight, for tuning and for the failsafe tests.
schema_version: 1
name: open
world: open
start_enu_m: [0.0, 0.0, 0.8]
takeoff_method: offboard
takeoff_speed_m_s: 0.4
admittance: "off"        # no obstacle: the heading of the flight throughout
segments:
  - to_enu_m: [0.0, 1.5, 0.8]
    speed_m_s: 0.5
hover_s: 1.0
goal_tolerance_m: 0.15
accel_limit_m_s2: 0.5    # trapezoidal legs: 1 s to reach 0.5 m/s, 0.25 m to stop
max_lead_m: 1.0          # the reference waits for a vehicle held back by contacts
max_overrun_m: 0.15      # ... and for a vehicle that surges past it after the exit
land: true
