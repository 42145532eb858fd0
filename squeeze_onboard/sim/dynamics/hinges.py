"""The folding hinges: torsion spring to the rest angle, viscous friction, one-sided hard stops at the
unfolded and folded angles (penalty stiffness with damping that never pulls the arm into the stop)."""

from __future__ import annotations

from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.params import KernelParams
from squeeze_onboard.sim.dynamics.vec import Vec2


@jit
def stop_torque(p: KernelParams, beta: float, beta_rate: float) -> float:
    """[N m] of the hard stops on one arm at ``beta`` [rad] moving at ``beta_rate`` [rad/s]."""
    if beta > p.b_unf:
        return min(-p.k_stop * (beta - p.b_unf) - p.c_stop * beta_rate, 0.0)
    if beta < p.b_fold:
        return max(p.k_stop * (p.b_fold - beta) - p.c_stop * beta_rate, 0.0)
    return 0.0


@jit
def hinge_torques(p: KernelParams, beta: Vec2, beta_rate: Vec2, Q: Vec2) -> Vec2:
    """``Q`` [N m] (the generalised forces on beta1, beta2) plus the hinges' own torques."""
    if p.rigid:
        return Q
    b1, b2 = beta
    bd1, bd2 = beta_rate
    Q1 = Q[0] + (-p.k_spring * (b1 - p.rest) - p.c_hinge * bd1)
    Q2 = Q[1] + (-p.k_spring * (b2 - p.rest) - p.c_hinge * bd2)
    if p.stops:
        if b1 > p.b_unf or b1 < p.b_fold:
            Q1 += stop_torque(p, b1, bd1)
        if b2 > p.b_unf or b2 < p.b_fold:
            Q2 += stop_torque(p, b2, bd2)
    return (Q1, Q2)
