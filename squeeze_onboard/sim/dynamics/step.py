"""One physics step of SQUEEZE from its parts, and ``advance``, the loop of n steps."""

from __future__ import annotations

from typing import NamedTuple

from squeeze_onboard.sim.dynamics.contact_force import contact_wrench
from squeeze_onboard.sim.dynamics.contacts import FloatTable, link_contacts, part_contacts
from squeeze_onboard.sim.dynamics.drag import drag_force, drag_torque
from squeeze_onboard.sim.dynamics.geometry import arm_geometry, readout_geometry, rotation
from squeeze_onboard.sim.dynamics.ground import floor_contacts
from squeeze_onboard.sim.dynamics.hinges import hinge_torques
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.motors import motor_lag, thrust_wrench
from squeeze_onboard.sim.dynamics.params import KernelParams, params_from_array
from squeeze_onboard.sim.dynamics.rigid_body import accelerations, body_rate, clamped_base, integrate
from squeeze_onboard.sim.dynamics.state import (
    U_CMD,
    U_FORCE,
    U_ORIGIN,
    U_TORQUE,
    Y_BETA_ACC,
    Y_CRASHED,
    Y_N_CONTACTS,
    Y_OMEGA,
    Y_OMEGA_DOT,
    Y_ON_GROUND,
    Y_SPECIFIC_FORCE,
    Y_TIME,
    Body,
    FloatArray,
    load_body,
    store_body,
    vec3,
)
from squeeze_onboard.sim.dynamics.vec import Vec2, Vec3, Vec4, rotate_back


class Inputs(NamedTuple):
    """What acts on the vehicle from outside, constant over an ``advance``."""

    cmd: Vec4  # [N] commanded thrusts of motors 1..4
    force_ned: Vec3  # [N] external force at the CG
    torque_frd: Vec3  # [N m] external torque
    origin: Vec3  # [m, NED] the held hinge point of the test stand (``clamped``)


class Outputs(NamedTuple):
    """What the last step measured besides the state (the sensors' ground truth)."""

    n_contacts: int  # rows of the contact table that are active
    on_ground: bool
    crashed: bool  # sticky
    specific_force: Vec3  # [m/s^2, body] at the CG
    omega_dot: Vec3  # [rad/s^2]
    beta_acc: Vec2  # [rad/s^2]


@jit
def physics_step(p: KernelParams, obstacles: FloatTable, body: Body, inputs: Inputs, crashed: bool,
                 was_on_ground: bool, found: FloatTable, contacts: FloatTable) -> tuple[Body, Outputs]:
    """Advance ``body`` by one step of ``p.dt``: the forces at the step's start, then semi-implicit
    Euler. ``found`` and ``contacts`` are scratch and output tables (state.table_rows rows)."""
    f = motor_lag(body.f, inputs.cmd, p.alpha)
    R = rotation(body.q)
    geo = arm_geometry(p, body.beta, body.beta_rate)
    x, v = body.x, body.v
    if p.clamped:
        x, v = clamped_base(geo, R, inputs.origin)
        w, H = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    else:
        w, H = body_rate(R, body.L, geo, body.beta_rate)

    n, crashed, loss = part_contacts(p, obstacles, R, x, geo, found, 0, crashed)
    n, crashed = link_contacts(p, obstacles, R, x, geo, found, n, crashed)
    n, on_ground, crashed = floor_contacts(p, R, x, geo, found, n, crashed)
    n_contacts, impact, contact_force, tau, Q = contact_wrench(
        p, geo, R, x, v, w, body.beta_rate, found, n, was_on_ground, contacts, inputs.torque_frd)
    crashed = crashed or impact

    thrust_z, tau, Q = thrust_wrench(p, geo, f, loss, tau, Q)
    drag = drag_force(p, v)
    ef = inputs.force_ned
    world_force = (contact_force[0] + (ef[0] + drag[0]), contact_force[1] + (ef[1] + drag[1]),
                   contact_force[2] + (ef[2] + drag[2]))
    Fw = rotate_back(R, world_force)
    force = (0.0 + Fw[0], 0.0 + Fw[1], thrust_z + Fw[2])  # body, gravity excluded
    wdrag = drag_torque(p, w)
    tau = (tau[0] + wdrag[0], tau[1] + wdrag[1], tau[2] + wdrag[2])
    Q = hinge_torques(p, body.beta, body.beta_rate, Q)

    sf = (force[0] / p.mt, force[1] / p.mt, force[2] / p.mt)  # what an accelerometer at the CG reads
    w_dot, beta_acc = accelerations(p, geo, R, tau, sf, w, H, body.beta_rate, Q)
    body = integrate(p, geo, R, Body(x, v, body.q, body.L, body.beta, body.beta_rate, f), force, tau,
                     beta_acc)
    return body, Outputs(n_contacts, on_ground, crashed, sf, w_dot, beta_acc)


@jit
def load_inputs(u: FloatArray) -> Inputs:
    return Inputs((u[U_CMD], u[U_CMD + 1], u[U_CMD + 2], u[U_CMD + 3]), vec3(u, U_FORCE), vec3(u, U_TORQUE),
                  vec3(u, U_ORIGIN))


@jit
def load_outputs(y: FloatArray) -> Outputs:
    return Outputs(int(y[Y_N_CONTACTS]), y[Y_ON_GROUND] != 0.0, y[Y_CRASHED] != 0.0,
                   vec3(y, Y_SPECIFIC_FORCE), vec3(y, Y_OMEGA_DOT), (y[Y_BETA_ACC], y[Y_BETA_ACC + 1]))


@jit
def store_outputs(y: FloatArray, out: Outputs) -> None:
    y[Y_N_CONTACTS], y[Y_ON_GROUND], y[Y_CRASHED] = out.n_contacts, out.on_ground, out.crashed
    y[Y_SPECIFIC_FORCE], y[Y_SPECIFIC_FORCE + 1], y[Y_SPECIFIC_FORCE + 2] = out.specific_force
    y[Y_OMEGA_DOT], y[Y_OMEGA_DOT + 1], y[Y_OMEGA_DOT + 2] = out.omega_dot
    y[Y_BETA_ACC], y[Y_BETA_ACC + 1] = out.beta_acc


@jit
def body_rate_of(p: KernelParams, body: Body) -> Vec3:
    """[rad/s, body] of the body's angular momentum at its fold (zero on the test stand): the state's
    readout (``readout_geometry``)."""
    if p.clamped:
        return (0.0, 0.0, 0.0)
    w, _ = body_rate(rotation(body.q), body.L, readout_geometry(p, body.beta, body.beta_rate), body.beta_rate)
    return w


@jit
def advance(params: FloatArray, obstacles: FloatTable, n_steps: int, y: FloatArray, u: FloatArray,
            found: FloatTable, contacts: FloatTable) -> None:
    """``n_steps`` physics steps of the state ``y`` (state.Y_*, updated in place) under the inputs ``u``
    (state.U_*), with the ``params_array`` of the vehicle and physics. The last step's active contacts
    are the first ``y[Y_N_CONTACTS]`` rows of ``contacts``; ``found`` is scratch."""
    p = params_from_array(params)
    body, inputs, outputs = load_body(y), load_inputs(u), load_outputs(y)
    time_s = y[Y_TIME]
    for _ in range(n_steps):
        body, outputs = physics_step(p, obstacles, body, inputs, outputs.crashed, outputs.on_ground, found,
                                     contacts)
        time_s += p.dt
    store_body(y, body)
    store_outputs(y, outputs)
    y[Y_TIME] = time_s
    y[Y_OMEGA], y[Y_OMEGA + 1], y[Y_OMEGA + 2] = body_rate_of(p, body)
