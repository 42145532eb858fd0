"""Physical constants of the mock, as PX4 uses them (lib/geo: CONSTANTS_ONE_G, CONSTANTS_RADIUS_OF_EARTH)."""

from __future__ import annotations

ONE_G_M_S2 = 9.80665  # PX4's CONSTANTS_ONE_G (the standard gravity), not the physics' value
EARTH_RADIUS_M = 6371000.0  # PX4's CONSTANTS_RADIUS_OF_EARTH, used by its map projection
