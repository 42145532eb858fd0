"""Real PX4 SITL in the loop: find and start the firmware, and be its simulator (HIL over TCP 4560).

Simulator-side tooling, like squeeze-sim: the flight app (runtime/, drivers/) never imports it.
"""
