"""Mock PX4 autopilot for the simulator (issue 3): MAVLink 2 on the PX4 SITL endpoints, PX4's commander,
control cascade and allocation, an EKF2 stand-in fed by external vision, and the ``squeeze`` firmware
flavour (eq. control_tau, SQZGEOM). See docs/SIMULATOR.md, "Mock autopilot", and docs/SQZGEOM.md.

Public API: ``MockAutopilot`` (autopilot.py), ``AutopilotParams`` (params.py), ``ThrustModel``
(thrust_model.py, shared with the app), ``SimRunner`` (runner.py, the squeeze-sim loop),
``FlightMode`` (modes.py).
"""

from squeeze_onboard.mockpx4.autopilot import AutopilotStatus, MockAutopilot
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.params import AutopilotParams, StreamRates
from squeeze_onboard.mockpx4.thrust_model import ThrustModel

__all__ = ["AutopilotParams", "AutopilotStatus", "FlightMode", "MockAutopilot", "StreamRates", "ThrustModel"]
