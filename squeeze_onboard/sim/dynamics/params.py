"""The constants of one simulation as the kernels read them: derived once from the vehicle, physics and
world, before the first step (``kernel_params``, ``obstacle_table``)."""

from __future__ import annotations

import math
from typing import NamedTuple, cast

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model.geometry import ROTOR_YAW_SIGNS
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.sim.dynamics.jit import jit
from squeeze_onboard.sim.dynamics.vec import Vec3, Vec4
from squeeze_onboard.sim.params import PhysicsParams
from squeeze_onboard.sim.world import World

# Columns of the obstacle table (one row per obstacle, a vertical prism)
OB_CYLINDER = 0  # 1.0: a cylinder, 0.0: a box
OB_N_MIN, OB_N_MAX, OB_E_MIN, OB_E_MAX = 1, 2, 3, 4  # bounding box [m, NED] (a turned box's: larger)
OB_CENTER_N, OB_CENTER_E, OB_RADIUS = 5, 6, 7  # [m]; the radius of a cylinder
OB_Z_TOP, OB_Z_BOTTOM = 8, 9  # [m, NED]: z_top < z_bottom
OB_TURNED = 10  # 1.0: a box turned about its centre (contacts in its own axes), 0.0: axis-aligned
OB_COS, OB_SIN = 11, 12  # cos and sin of the box's yaw (its first axis from north, + towards east)
OB_HALF_N, OB_HALF_E = 13, 14  # [m] the box's half extents along its own axes
OB_COLUMNS = 15


class KernelParams(NamedTuple):
    """SI units throughout; body frame FRD, q frame at the hinge axis (docs/SIMULATOR.md).

    Floats first, then the flags, then the tuples: the order of ``params_array``'s flat layout.
    """

    dt: float  # [s] physics step
    g: float  # [m/s^2]
    m: float  # [kg] one arm's point mass
    mt: float  # [kg] total mass
    C: float  # m / m_t
    l: float  # [m] arm length
    h: float  # [m] height of arms 2 and 4 above arms 1 and 3 (q z)
    Js: float  # [kg m^2] the centre sphere's inertia
    k_spring: float  # [N m/rad] hinge spring
    rest: float  # [rad] spring rest angle
    c_hinge: float  # [N m s/rad] hinge friction
    k_stop: float  # [N m/rad]
    c_stop: float  # [N m s/rad]
    b_unf: float  # [rad] unfolded stop
    b_fold: float  # [rad] folded stop
    alpha: float  # motor lag per step: 1 - exp(-dt / tau)
    r_g: float  # [m] guard radius
    r_c: float  # [m] centre body radius
    r_p: float  # [m] rotor radius
    loss_frac: float  # thrust lost at the wall
    half_band: float  # [m] half the guard band's height
    margin: float  # [m] reach of a guard (and its rotor's wall effect) beyond its centre
    k_c: float  # [N/m] obstacle contact stiffness
    c_c: float  # [N s/m] extra obstacle contact damping
    mu_c: float  # obstacle friction coefficient
    zeta_sqrt_k: float  # [sqrt(N/m)] 2 zeta sqrt(k): c = zeta_sqrt_k sqrt(m_eff)
    r_link: float  # [m] arm link radius
    link_len: float  # [m] hinge to the guard ring's inner edge
    inv_mt: float  # [1/kg]
    v_eps2: float  # [m^2/s^2] friction regularisation speed squared
    k_gr: float  # [N/m] per foot
    c_gr: float  # [N s/m] per foot
    mu_gr: float  # ground friction coefficient
    crash_speed: float  # [m/s]
    cos_crash_tilt: float
    k_drag: float  # [N s^2/m^2]
    k_wdrag: float  # [N m s/rad]
    b11: float  # [kg m^2] m (1 - C) l^2: an arm's inertia about its hinge, the CG's shift removed
    inv_b11: float
    inv_arm_inertia: float  # [1/(kg m^2)] 1 / (m l^2)
    rigid: bool  # arms locked unfolded
    clamped: bool  # centre body held (test stand)
    stops: bool  # hinge hard stops active
    torque_on_arm: bool  # rotor drag torque of rotors 2, 4 on their arm
    ky: Vec4  # [m] signed yaw moment per newton of each rotor
    gear: tuple[Vec3, Vec3, Vec3, Vec3]  # [m] feet in the q frame


def kernel_params(vehicle: VehicleParams, physics: PhysicsParams, *, rigid: bool, clamped: bool
                  ) -> KernelParams:
    ph, vp = physics, vehicle
    m, mt = vp.arm_mass_kg, vp.total_mass_kg
    C, l = m / mt, vp.arm_length_m
    tau = vp.motor_time_constant_s
    r_g, r_p = vp.guard_radius_m, ph.rotor_radius_m
    half_band = 0.5 * ph.guard_band_height_m
    a, d = ph.gear_half_span_m, ph.gear_depth_m
    b11 = m * (1.0 - C) * l * l
    ky = tuple(float(s) * vp.yaw_moment_coeff_m for s in ROTOR_YAW_SIGNS)
    return KernelParams(
        dt=ph.dt_s, g=ph.gravity_m_s2, m=m, mt=mt, C=C, l=l, h=vp.arm_height_m,
        Js=0.4 * vp.center_mass_kg * (vp.center_diameter_m / 2.0) ** 2,
        rigid=rigid, clamped=clamped, stops=ph.hinge_stops and not rigid,
        k_spring=vp.spring_stiffness_nm_rad, rest=vp.spring_rest_rad, c_hinge=ph.hinge_damping_nm_s_rad,
        k_stop=ph.stop_stiffness_nm_rad, c_stop=ph.stop_damping_nm_s_rad,
        b_unf=vp.beta_unfolded_rad, b_fold=vp.beta_folded_rad,
        alpha=1.0 if tau <= 0.0 else 1.0 - math.exp(-ph.dt_s / tau),
        ky=(ky[0], ky[1], ky[2], ky[3]), torque_on_arm=ph.rotor_torque_on_arm,
        r_g=r_g, r_c=vp.center_diameter_m / 2.0, r_p=r_p, loss_frac=ph.wall_thrust_loss,
        half_band=half_band,
        margin=max(r_g + half_band, 2.0 * r_p) if ph.wall_thrust_loss > 0.0 else r_g + half_band,
        k_c=ph.contact_stiffness_n_m, c_c=ph.contact_damping_n_s_m, mu_c=ph.contact_friction,
        zeta_sqrt_k=2.0 * ph.contact_damping_ratio * math.sqrt(ph.contact_stiffness_n_m),
        r_link=ph.arm_link_radius_m, link_len=max(l - r_g, 0.0), inv_mt=1.0 / mt,
        v_eps2=ph.friction_velocity_m_s**2,
        k_gr=ph.ground_stiffness_n_m, c_gr=ph.ground_damping_n_s_m, mu_gr=ph.ground_friction,
        crash_speed=ph.crash_impact_speed_m_s, cos_crash_tilt=math.cos(ph.crash_tilt_rad),
        k_drag=ph.drag_coeff_n_s2_m2, k_wdrag=ph.angular_drag_nm_s_rad,
        gear=((a, a, d), (a, -a, d), (-a, -a, d), (-a, a, d)),
        b11=b11, inv_b11=1.0 / b11, inv_arm_inertia=1.0 / (m * l * l),
    )


N_FLOATS = 40  # the leading float fields
ARRAY_SIZE = N_FLOATS + 4 + 4 + 12  # flags, ky, gear


def params_array(kp: KernelParams) -> NDArray[np.float64]:
    """``kp`` flattened into floats (flags as 0.0 / 1.0): a numba call takes an array far faster than a
    named tuple of 48 fields (``params_from_array`` rebuilds it inside the kernel)."""
    scalars = cast(tuple[float, ...], kp[:N_FLOATS + 4])
    flat = [float(v) for v in scalars] + list(kp.ky) + [c for foot in kp.gear for c in foot]
    return np.array(flat, dtype=float)


@jit
def params_from_array(a: NDArray[np.float64]) -> KernelParams:
    """The inverse of ``params_array``."""
    b, k, f = N_FLOATS, N_FLOATS + 4, N_FLOATS + 8
    return KernelParams(
        a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9],
        a[10], a[11], a[12], a[13], a[14], a[15], a[16], a[17], a[18], a[19],
        a[20], a[21], a[22], a[23], a[24], a[25], a[26], a[27], a[28], a[29],
        a[30], a[31], a[32], a[33], a[34], a[35], a[36], a[37], a[38], a[39],
        a[b] != 0.0, a[b + 1] != 0.0, a[b + 2] != 0.0, a[b + 3] != 0.0,
        (a[k], a[k + 1], a[k + 2], a[k + 3]),
        ((a[f], a[f + 1], a[f + 2]), (a[f + 3], a[f + 4], a[f + 5]), (a[f + 6], a[f + 7], a[f + 8]),
         (a[f + 9], a[f + 10], a[f + 11])),
    )


def obstacle_table(world: World) -> NDArray[np.float64]:
    """The world's obstacles as rows of ``OB_COLUMNS`` floats, in the world's order (shape (n, 15))."""
    rows = [
        (1.0 if o.shape == "cylinder" else 0.0,
         o.min_ned_m[0], o.max_ned_m[0], o.min_ned_m[1], o.max_ned_m[1],
         o.center_ne_m[0], o.center_ne_m[1], o.radius_m, o.z_top_ned_m, o.z_bottom_ned_m,
         1.0 if o.shape == "box" and o.yaw_rad != 0.0 else 0.0, math.cos(o.yaw_rad), math.sin(o.yaw_rad),
         o.half_size_ne_m[0], o.half_size_ne_m[1])
        for o in world.obstacles
    ]
    return np.array(rows, dtype=float).reshape(len(rows), OB_COLUMNS)
