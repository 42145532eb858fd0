"""The squeeze-sim process: the physics (sim/), the mock PX4 (mockpx4/) and the sensor emulators
(emulators/) composed in one loop. It sits above all three; none of them imports it."""
