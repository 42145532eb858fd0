# Flight through a gap (paper section V-B): two wooden beams 90 cm tall, 30 cm apart, at y = 0.5 m.
# Arena coordinates ENU (x east, y north, z up), metres. The vehicle flies north (+y), yaw 0.
schema_version: 1
name: gap
description: two beams 0.30 m apart at y = 0.5 m (paper V-B)
start_enu_m: [0.0, 0.0, 0.8]
goal_enu_m: [0.0, 1.5, 0.8]
start_yaw_deg: 0.0
gap:
  width_m: 0.30        # clear width between the beams' inner faces
  beam_width_m: 0.04   # along x (paper figure caption: 0.29 m x 0.04 m)
  beam_depth_m: 0.04   # along y; square section assumed
  height_m: 0.90
  y_m: 0.5
  center_x_m: 0.0
