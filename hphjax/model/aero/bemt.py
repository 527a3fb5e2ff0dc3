"""Blade-element-momentum theory for one blade element, vectorised over elements.

Thesis sec. 2.4 (eq. 2.35-2.55), after Leishman, Principles of Helicopter Aerodynamics,
2nd ed., ch. 3. All functions take arrays of shape (ne,) (one entry per element) and are
pure JAX. Frames: the element frame has x along the element's direction of travel (leading
edge), z along the rotor axis (up, away from the ground), y = z x x (spanwise).

Kinematics of an element (given by `hphjax.model.aero.forces` from the MJX state):
  UT  (2.37) velocity of the element along x (positive when it moves leading edge first),
  UR  spanwise velocity (enters only the magnitude, 2.38),
  Vn  velocity of the element along z, i.e. the local climb velocity Vc of eq. 2.36,
  OmegaR  the rotor's tip speed from the element body's angular velocity about the axis.
Inflow:   UP = lambda(r) Omega R + Vc                           (2.36)
          U = sqrt(UT^2 + UR^2 + UP^2)                          (2.38)
          phi = atan2(UP, UT)  (2.39);  alpha = theta - phi     (2.40)
Attached: Cl = Cl_alpha (alpha - alpha0) (2.41, with the section's zero-lift angle alpha0;
          the thesis's symmetric section has alpha0 = 0), Cd = Cd0 + K Cl^2 (2.44), or a
          table Cl, Cd(alpha, Re)
          L, D = 1/2 rho U^2 S (Cl, Cd)                          (2.42-2.43)
          (Fx, Fz) = (-D cos phi - L sin phi, -D sin phi + L cos phi)   (2.46-2.48)
Using atan2 for phi makes (cos phi, sin phi) the direction of (UT, UP) in every quadrant
(computed as (UT, UP) / sqrt(UT^2 + UP^2), and sin alpha by the angle-difference formula:
no trigonometric call per element and step besides atan2; sin and cos of the pitch are
constant over a rollout), so drag always opposes the element's in-plane velocity: this
covers both of the thesis's rotation matrices (2.46 for forward, 2.47 for
counter-rotating/negative velocities).
Closed-form inflow (2.50, 2.53, Leishman 3.131): derived from the linear lift curve, so a
cambered section enters them with its pitch from zero lift, theta - alpha0 (eq. 2.50 as
printed is the symmetric-section case alpha0 = 0).
Stalled (reversed flow UT < 0, or |alpha - alpha0| beyond the attached range): no lift,
flat-plate drag Cd = Cd0 + cd90 sin^2(alpha), still opposing the local velocity (thesis sec. 2.4.2).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.model.aero.ground import ground_factor


@dataclasses.dataclass(frozen=True)
class AeroOptions:
    """Static aero options (hashable)."""

    inflow: str = "local"  # uniform | local | tiploss | momentum | pitt_peters
    iterations: int = 12
    momentum_tip_loss: bool = False  # momentum model: iterate Prandtl's F (2.51-2.53)
    ground_effect: str = "atlas"
    ground_effect_mode: str = "scale_inflow"
    ge_z_over_r: tuple[float, ...] = ()
    ge_kg: tuple[float, ...] = ()
    ge_min_height_ratio: float = 0.02
    ge_cb_floor: float = 0.1  # cheeseman_bennett floor (`hphjax.model.aero.ground`)
    rho: float = 1.225
    nu: float = 1.5236e-5


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class ElementProps:
    """Per-element blade properties, all (ne,). ``rotor`` is static (numpy ints)."""

    r: jax.Array  # r/R of the element centre
    dr: jax.Array  # element span, m
    chord: jax.Array  # m
    pitch: jax.Array  # rad
    cl_alpha: jax.Array  # 1/rad
    cd0: jax.Array
    k: jax.Array
    cl_max: jax.Array
    cd90: jax.Array
    radius: jax.Array  # m, rotor radius
    n_blades: jax.Array  # blades of the element's rotor
    table: tuple | None = dataclasses.field(default=None, metadata=dict(static=False))
    # (ne,) rad, the section's zero-lift angle (Cl = cl_alpha (alpha - alpha0)); None: 0
    alpha0: jax.Array | None = None
    # pitt_peters only: (ne,) m/s, the dynamic-inflow state of the element's rotor (the
    # rotor's OGE-equivalent uniform inflow nu, `hphjax.model.aero.inflow_dynamic`), set per step by
    # the rollout; None: the state's quasi-steady value is solved instead
    inflow_state: jax.Array | None = None


def zero_lift_pitch(props: ElementProps, theta: jax.Array) -> jax.Array:
    """theta - alpha0 (ne,): the pitch measured from the section's zero-lift line, which the
    closed forms of the linear lift curve (eq. 2.50, 2.53, Leishman 3.131) take as theta."""
    return theta if props.alpha0 is None else theta - props.alpha0


def solidity(props: ElementProps) -> jax.Array:
    """Whole-rotor solidity with the local chord, sigma = Nb c / (pi R) (used by 2.50)."""
    return props.n_blades * props.chord / (jnp.pi * props.radius)


def _lambda_closed_form(sigma: jax.Array, cla: jax.Array, theta: jax.Array, r: jax.Array,
                        F: jax.Array) -> jax.Array:
    """lambda(r) = sigma Cla / (16 F) [sqrt(1 + 32 F theta r / (sigma Cla)) - 1]  (2.50, 2.53)."""
    a = sigma * cla
    arg = jnp.maximum(1.0 + 32.0 * F * theta * r / a, 0.0)
    return a / (16.0 * F) * (jnp.sqrt(arg) - 1.0)


def prandtl_f(n_blades: jax.Array, r: jax.Array, lam: jax.Array) -> jax.Array:
    """Prandtl tip-loss factor F = (2/pi) arccos(exp(-f)), f = Nb/2 (1 - r)/lambda (2.51-2.52)."""
    f = 0.5 * n_blades * (1.0 - r) / jnp.maximum(jnp.abs(lam), 1e-6)
    return (2.0 / jnp.pi) * jnp.arccos(jnp.clip(jnp.exp(-f), 0.0, 1.0 - 1e-12))


def local_inflow(props: ElementProps, theta: jax.Array, kg: jax.Array,
                 opts: AeroOptions) -> jax.Array:
    """Inflow ratio lambda(r) of the local (2.50) or tip-loss (2.51-2.53) model, with kG.

    The tip-loss model is a fixed-point iteration on lambda, started from eq. 2.50. Both are
    evaluated at the pitch from zero lift, theta - alpha0 (`zero_lift_pitch`).
    """
    sigma = solidity(props)
    theta = zero_lift_pitch(props, theta)
    momentum = opts.ground_effect_mode == "momentum"
    ge = 1.0 / kg**2 if momentum else jnp.ones_like(kg)
    lam = _lambda_closed_form(sigma, props.cl_alpha, theta, props.r, ge)
    if opts.inflow == "tiploss":
        def body(lam: jax.Array, _: None) -> tuple[jax.Array, None]:
            F = prandtl_f(props.n_blades, props.r, lam)
            return _lambda_closed_form(sigma, props.cl_alpha, theta, props.r, F * ge), None
        lam, _ = jax.lax.scan(body, lam, None, length=opts.iterations)
    return lam if momentum else kg * lam


def _interp_table(table: tuple[jax.Array, jax.Array, jax.Array, jax.Array],
                  alpha_deg: jax.Array, re: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Bilinear interpolation of (Cl, Cd) in (alpha, Re); clamped at the table's edges."""
    a_tab, re_tab, cl_tab, cd_tab = table
    def rows(tab: jax.Array) -> jax.Array:
        return jax.vmap(lambda row: jnp.interp(alpha_deg, a_tab, row))(tab)  # (nRe, ne)
    if re_tab.shape[0] == 1:
        return rows(cl_tab)[0], rows(cd_tab)[0]
    j = jnp.clip(jnp.searchsorted(re_tab, re) - 1, 0, re_tab.shape[0] - 2)
    w = jnp.clip((re - re_tab[j]) / (re_tab[j + 1] - re_tab[j]), 0.0, 1.0)
    idx = jnp.arange(alpha_deg.shape[0])
    cl, cd = rows(cl_tab), rows(cd_tab)
    return ((1 - w) * cl[j, idx] + w * cl[j + 1, idx], (1 - w) * cd[j, idx] + w * cd[j + 1, idx])


def section_forces(props: ElementProps, theta: jax.Array, UT: jax.Array, UR: jax.Array,
                   UP: jax.Array, opts: AeroOptions
                   ) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
    """Element forces (Fx, Fz) in the element frame and diagnostics, given UT, UR, UP (ne,)."""
    U2 = UT**2 + UR**2 + UP**2  # (2.38)
    # (2.39); at UT = UP = 0 (rotor and air at rest) atan2's gradient is 0/0: evaluate it at
    # a safe point there (same value 0, zero gradient) so that rollouts from rest differentiate
    still = (UT == 0.0) & (UP == 0.0)
    phi = jnp.where(still, 0.0, jnp.arctan2(jnp.where(still, 0.0, UP), jnp.where(still, 1.0, UT)))
    alpha = theta - phi  # (2.40)
    # cos phi, sin phi of (2.46-2.48) as the direction of (UT, UP) (the same angle, without
    # two more transcendentals per element: with sin alpha, fused into and recomputed by every
    # force-assembly kernel, they were a third of the CPU step), (1, 0) at rest like phi = 0
    # there; sin alpha = sin theta cos phi - cos theta sin phi
    u_ip = jnp.sqrt(jnp.where(still, 1.0, UT * UT + UP * UP))
    cphi = jnp.where(still, 1.0, UT / u_ip)
    sphi = jnp.where(still, 0.0, UP / u_ip)
    S = props.chord * props.dr
    q = 0.5 * opts.rho * U2 * S
    if props.table is None:
        a_stall = props.cl_max / props.cl_alpha
        a_zl = alpha if props.alpha0 is None else alpha - props.alpha0  # from zero lift
        attached = (UT > 0.0) & (jnp.abs(a_zl) <= a_stall)
        cl_att = props.cl_alpha * a_zl  # (2.41)
        cd_att = props.cd0 + props.k * cl_att**2  # (2.44)
    else:
        a_tab = props.table[0]
        alpha_deg = jnp.degrees(alpha)
        attached = (UT > 0.0) & (alpha_deg >= a_tab[0]) & (alpha_deg <= a_tab[-1])
        re = jnp.sqrt(U2 + 1e-30) * props.chord / opts.nu
        cl_att, cd_att = _interp_table(props.table, alpha_deg, re)
    sin_alpha = jnp.sin(theta) * cphi - jnp.cos(theta) * sphi
    cd_stall = props.cd0 + props.cd90 * sin_alpha**2
    cl = jnp.where(attached, cl_att, 0.0)
    cd = jnp.where(attached, cd_att, cd_stall)
    L, D = q * cl, q * cd  # (2.42-2.43)
    Fx = -D * cphi - L * sphi  # (2.46-2.48)
    Fz = -D * sphi + L * cphi
    return Fx, Fz, dict(alpha=alpha, phi=phi, cl=cl, cd=cd, stalled=~attached)


def element_forces(props: ElementProps, theta: jax.Array, UT: jax.Array, UR: jax.Array,
                   Vn: jax.Array, omega_r: jax.Array, z_over_r: jax.Array, rotor: np.ndarray,
                   n_rotors: int, opts: AeroOptions,
                   ) -> tuple[jax.Array, jax.Array, dict[str, jax.Array]]:
    """BEMT forces on every element, in element frames.

    Args:
      props: per-element properties. theta: (ne,) pitch, rad. UT, UR, Vn: (ne,) element
        velocity components in the element frame, m/s. omega_r: (ne,) tip speed Omega R, m/s.
      z_over_r: (ne,) height of the element above ground / R. rotor: (ne,) static rotor ids.
    Returns:
      Fx, Fz (ne,) N and a dict of diagnostics (lambda, alpha, cl, cd, stalled, kg; all
      (ne,); ``lam`` and ``vi`` are the induced inflow ratio and velocity, UP - Vn). With
      ``pitt_peters`` also per rotor (nr,): ``rotor_vc`` the axial (climb) velocity, m/s,
      and ``inflow_thrust`` the thrust that drives the inflow state, N.
    """
    kg = ground_factor(z_over_r, opts.ground_effect, opts.ge_z_over_r or None,
                       opts.ge_kg or None, opts.ge_min_height_ratio, opts.ge_cb_floor)
    extra: dict[str, jax.Array] = {}
    if opts.inflow in ("local", "tiploss"):
        lam = local_inflow(props, theta, kg, opts)
        vi = lam * omega_r
    elif opts.inflow == "uniform":
        vi = _uniform_inflow(props, theta, UT, UR, Vn, kg, rotor, n_rotors, opts)
        lam = vi / jnp.maximum(omega_r, 1e-6)
    elif opts.inflow == "momentum":
        # UP = lambda Omega R already contains the climb velocity Vn (eq. 3.131): vi = UP - Vn
        vi = momentum_inflow(props, theta, Vn, omega_r, kg, opts) - Vn
        lam = vi / jnp.maximum(omega_r, 1e-6)
    elif opts.inflow == "pitt_peters":
        vi, extra = _pitt_peters_inflow(props, theta, UT, UR, Vn, kg, rotor, n_rotors, opts)
        lam = vi / jnp.maximum(omega_r, 1e-6)
    else:
        raise ValueError(f"aero.inflow={opts.inflow!r} is invalid: allowed uniform | local | "
                         "tiploss | momentum | pitt_peters")
    UP = vi + Vn  # (2.36)
    Fx, Fz, diag = section_forces(props, theta, UT, UR, UP, opts)
    diag.update(lam=lam, kg=kg, vi=vi, **extra)
    return Fx, Fz, diag


def _uniform_inflow(props: ElementProps, theta: jax.Array, UT: jax.Array, UR: jax.Array,
                    Vn: jax.Array, kg: jax.Array, rotor: np.ndarray, n_rotors: int,
                    opts: AeroOptions) -> jax.Array:
    """Uniform inflow of each rotor from momentum theory, lambda = sqrt(CT/2) (2.49).

    Dimensional form v = sqrt(T / (2 rho A)), with T the rotor's thrust from its elements;
    solved by a damped fixed-point iteration (0.5 relaxation) started from the thrust at
    zero inflow. ``scale_inflow`` (eq. 2.55): the out-of-ground-effect inflow is solved
    (thrust evaluated at the unscaled inflow) and then scaled by kG at each element.
    ``momentum``: v = kG sqrt(T / (2 rho A)) with T evaluated at the scaled inflow itself.
    """
    area = jnp.pi * props.radius**2
    kg_in = kg if opts.ground_effect_mode == "momentum" else jnp.ones_like(kg)
    def thrust(vi_rotor: jax.Array) -> jax.Array:
        vi = kg_in * vi_rotor[rotor]
        _, Fz, _ = section_forces(props, theta, UT, UR, vi + Vn, opts)
        return jax.ops.segment_sum(Fz, rotor, num_segments=n_rotors)
    a_rotor = jax.ops.segment_max(area, rotor, num_segments=n_rotors)
    def v_of(T: jax.Array) -> jax.Array:
        # floor > 0: sqrt'(0) = inf would turn a clipped (negative-thrust) iterate into NaN
        # gradients even though the forward iteration recovers from it
        return jnp.sqrt(jnp.maximum(T, 1e-12) / (2.0 * opts.rho * a_rotor))
    v0 = v_of(thrust(jnp.zeros(n_rotors, UT.dtype)))
    def body(v: jax.Array, _: None) -> tuple[jax.Array, None]:
        return 0.5 * v + 0.5 * v_of(thrust(v)), None
    v, _ = jax.lax.scan(body, v0, None, length=opts.iterations * 2)
    return kg * v[rotor]


# --------------------------------------------------------------------------- beyond the thesis


def _root_momentum(B: jax.Array, C: jax.Array) -> jax.Array:
    """Positive root UP = sqrt(B^2 + C) - B of UP^2 + 2 B UP - C = 0, cancellation-free.

    For B > 0 the rationalised form C / (sqrt(B^2 + C) + B) is used; both branches are
    evaluated at safe arguments so that gradients stay finite (double-where).
    """
    tiny = 1e-20  # (m/s)^2: keeps sqrt differentiable at B = C = 0
    S2 = jnp.maximum(B * B + C, 0.0) + tiny
    pos = B > 0.0
    Bp = jnp.where(pos, B, 1.0)
    Sp = jnp.sqrt(jnp.maximum(Bp * Bp + C, 0.0) + tiny)
    up_pos = jnp.maximum(C, -Bp * Bp) / (Sp + Bp)
    up_neg = jnp.sqrt(S2) - B
    return jnp.where(pos, up_pos, up_neg)


def momentum_inflow(props: ElementProps, theta: jax.Array, Vn: jax.Array, omega_r: jax.Array,
                    kg: jax.Array, opts: AeroOptions) -> jax.Array:
    """Climb-consistent annulus inflow: UP (ne,) m/s, the total normal flow lambda Omega R.

    Blade element dCT = (sigma a / 2)(theta r - lambda) r dr against annulus momentum with the
    climb ratio lambda_c = Vc / (Omega R), dCT = 4 F lambda (lambda - lambda_c) r dr, gives
    (Leishman, Principles of Helicopter Aerodynamics, 2nd ed., eq. 3.131):

        lambda(r, lambda_c) = sqrt((sigma a / 16F - lambda_c / 2)^2 + sigma a theta r / 8F)
                              - (sigma a / 16F - lambda_c / 2)

    evaluated here in dimensional form (finite at Omega R -> 0): with b = sigma a Omega R /
    (16 F), B = b - Vc / 2, C = 2 b theta r Omega R, UP = sqrt(B^2 + C) - B. At Vc = 0 this is
    eq. 2.50 (F = 1) or 2.53 (with tip loss). Vc is the element's own axial velocity Vn (climb
    positive), so UP already contains it: the caller must not add Vn again. Tip loss
    (``opts.momentum_tip_loss``): F = F(lambda) (2.51-2.52) by ``opts.iterations`` fixed-point
    iterations. Ground effect (`hphjax.model.aero.ground`): ``momentum`` mode replaces F by
    F / kG^2; ``scale_inflow`` (2.55) scales the induced part, UP = Vc + kG (UP_OGE - Vc).

    Validity: the normal working state (climb, hover, slow descent). In descent faster than
    about twice the local induced velocity (vortex ring, windmill brake) momentum theory has
    no valid solution and this root keeps UP >= 0; a stopped rotor (Omega R -> 0) in descent
    sees UP -> 0 there, i.e. no through-flow. A cambered section (zero-lift angle alpha0) enters
    with theta - alpha0 in place of theta (the blade element's lift is a (theta - alpha0 - phi)).
    """
    sigma = solidity(props)
    theta = zero_lift_pitch(props, theta)
    a = sigma * props.cl_alpha
    om = jnp.maximum(omega_r, 0.0)
    momentum = opts.ground_effect_mode == "momentum"
    ge = 1.0 / kg**2 if momentum else jnp.ones_like(kg)

    def up_of(F: jax.Array) -> jax.Array:
        b = a * om / (16.0 * F * ge)
        return _root_momentum(b - 0.5 * Vn, 2.0 * b * theta * props.r * om)

    up = up_of(jnp.ones_like(Vn))
    if opts.momentum_tip_loss:
        def body(up: jax.Array, _: None) -> tuple[jax.Array, None]:
            F = prandtl_f(props.n_blades, props.r, up / jnp.maximum(om, 1e-6))
            return up_of(jnp.maximum(F, 1e-6)), None
        up, _ = jax.lax.scan(body, up, None, length=opts.iterations)
    return up if momentum else Vn + kg * (up - Vn)


def _rotor_mean(x: jax.Array, rotor: np.ndarray, n_rotors: int) -> jax.Array:
    """Mean of an (ne,) array over each rotor's elements -> (nr,)."""
    s = jax.ops.segment_sum(x, rotor, num_segments=n_rotors)
    n = jax.ops.segment_sum(jnp.ones_like(x), rotor, num_segments=n_rotors)
    return s / n


def _pitt_peters_inflow(props: ElementProps, theta: jax.Array, UT: jax.Array, UR: jax.Array,
                        Vn: jax.Array, kg: jax.Array, rotor: np.ndarray, n_rotors: int,
                        opts: AeroOptions) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Element induced velocity (ne,) of the 1-state Pitt-Peters model and per-rotor drivers.

    The rotor's state nu (OGE-equivalent uniform inflow, `hphjax.model.aero.inflow_dynamic`) gives
    vi = kG nu at each element (like the uniform model). The thrust that drives nu depends on
    how kG enters (`hphjax.model.aero.ground`): ``momentum``: the rotor's actual thrust (then the
    steady state is T = 2 rho A nu |Vc + nu| with vi = kG nu, momentum-consistent);
    ``scale_inflow`` (2.55): the thrust the rotor would give out of ground effect,
    T_OGE(nu) (the state is the OGE inflow, and kG scales it). Without a state
    (``props.inflow_state`` None: hover_loads, performance) the state's steady value is
    solved: nu = -Vc/2 + sqrt(Vc^2/4 + T/(2 rho A)) (Leishman ch. 2, axial climb momentum theory),
    by a damped fixed-point iteration.
    """
    vc = _rotor_mean(Vn, rotor, n_rotors)  # (nr,) axial velocity of each rotor
    scale = opts.ground_effect_mode != "momentum"

    def drive_thrust(nu_el: jax.Array) -> jax.Array:
        up = (nu_el if scale else kg * nu_el) + Vn
        _, Fz, _ = section_forces(props, theta, UT, UR, up, opts)
        return jax.ops.segment_sum(Fz, rotor, num_segments=n_rotors)

    if props.inflow_state is None:
        area = jax.ops.segment_max(jnp.pi * props.radius**2, rotor, num_segments=n_rotors)

        def nu_of(T: jax.Array) -> jax.Array:
            return -0.5 * vc + jnp.sqrt(0.25 * vc**2 + jnp.maximum(T, 0.0) / (2 * opts.rho
                                                                               * area))
        nu = nu_of(drive_thrust(jnp.zeros_like(Vn)))

        def body(nu: jax.Array, _: None) -> tuple[jax.Array, None]:
            return 0.5 * nu + 0.5 * nu_of(drive_thrust(nu[rotor])), None
        nu, _ = jax.lax.scan(body, nu, None, length=opts.iterations * 2)
        nu_el = nu[rotor]
    else:
        nu_el = props.inflow_state
    return kg * nu_el, dict(rotor_vc=vc, inflow_thrust=drive_thrust(nu_el))
