# Flight through a passageway (paper section V-C): two acrylic sheets 1 m long, 29 cm apart,
# the entrance 80 cm north of the origin. Arena coordinates ENU (x east, y north, z up), metres.
schema_version: 1
name: passageway
description: two walls 1 m long, 0.29 m apart, from y = 0.8 m (paper V-C)
start_enu_m: [0.0, 0.0, 0.8]
goal_enu_m: [0.0, 3.0, 0.8]
start_yaw_deg: 0.0
passageway:
  width_m: 0.29
  length_m: 1.0
  start_y_m: 0.8
  wall_thickness_m: 0.01   # thicker than the real sheet so no guard can tunnel through
  height_m: 1.5            # not given in the paper; well above the flight height
  center_x_m: 0.0
