"""Shared fixtures of the simulator tests."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from squeeze_onboard.model import VehicleParams
from squeeze_onboard.sim import PhysicsParams

# the helper modules beside the tests (_helpers, _flight) import as plain modules
sys.path.insert(0, str(Path(__file__).parent))


@pytest.fixture
def vehicle() -> VehicleParams:
    return VehicleParams()


@pytest.fixture
def physics() -> PhysicsParams:
    return PhysicsParams()


@pytest.fixture
def free_physics() -> PhysicsParams:
    """No gravity, no dissipation, no stops: a free, conservative swing."""
    return PhysicsParams(
        gravity_m_s2=0.0,
        hinge_damping_nm_s_rad=0.0,
        hinge_stops=False,
        drag_coeff_n_s2_m2=0.0,
        angular_drag_nm_s_rad=0.0,
    )
