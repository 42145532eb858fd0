"""Physics simulator of SQUEEZE (issue 3): rigid body + two folding arms, rotors, contacts, worlds.

Public API (docs/ARCHITECTURE.md, "Simulator API"): ``Simulation``, ``SimState``, ``Contact``,
``PhysicsParams``, ``World`` / ``load_world``, ``GroundTruthRecorder``.
"""

from squeeze_onboard.sim.params import PhysicsParams
from squeeze_onboard.sim.recorder import GroundTruthRecorder
from squeeze_onboard.sim.simulation import MotorCommandError, Simulation
from squeeze_onboard.sim.state import Contact, SimState
from squeeze_onboard.sim.world import Obstacle, World, load_world

__all__ = [
    "Contact",
    "GroundTruthRecorder",
    "MotorCommandError",
    "Obstacle",
    "PhysicsParams",
    "SimState",
    "Simulation",
    "World",
    "load_world",
]
