# Empty arena: the floor only. Arena coordinates ENU (x east, y north, z up), metres.
schema_version: 1
name: open
description: empty arena for hover and tracking tests
start_enu_m: [0.0, 0.0, 0.8]
goal_enu_m: [0.0, 1.5, 0.8]
start_yaw_deg: 0.0
