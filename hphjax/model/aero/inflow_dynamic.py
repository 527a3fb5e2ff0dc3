"""Dynamic inflow: the uniform (1-state) Pitt-Peters model of each rotor, axial flight.

Pitt & Peters (Vertica 5, 1981) and Peters & HaQuang (J. AHS 33(4), 1988); Leishman,
Principles of Helicopter Aerodynamics, 2nd ed., ch. 10 (dynamic inflow). For the uniform
component, with nondimensional time psi = Omega t and lambda_0 = nu / (Omega R):

    (8 / (3 pi)) d lambda_0 / d psi + 2 V_T lambda_0 = C_T                 (Pitt-Peters, M_11)

M_11 = 8/(3 pi) is the apparent mass of an impermeable disc (8/3 rho R^3 dimensional, i.e.
(8/(3 pi)) rho A R), L_11 = 1/(2 V_T) its static gain, V_T the mass-flow parameter: in axial
flight V_T = |lambda_c + lambda_0| (total flow through the disc). Dimensional form, per rotor:

    m_a d nu/dt + 2 rho A nu V_m = T,   m_a = (8/3) rho R^3,  V_m = |Vc + nu|
    tau-form: tau d nu/dt + nu = nu_qs,  tau = m_a / (2 rho A V_m) = 4 R / (3 pi V_m),
              nu_qs = T / (2 rho A V_m)

Around a steady state with the thrust held fixed the linear time constant is
tau_lin = m_a / (4 rho A nu) = 2 R / (3 pi nu) at Vc = 0 (V_m varies with nu too); with the
blade-element thrust T(nu), which falls as nu grows, tau_lin = m_a / (4 rho A nu - dT/dnu).
nu is the rotor's OGE-equivalent uniform inflow; each element gets kG nu (see
`hphjax.model.aero.bemt._pitt_peters_inflow` for which thrust drives nu in each ground-effect
mode). In-plane (edgewise) hub velocity is not in V_m: HPH hover has advance ratio ~ 0.

Integration (`update`): V_m is frozen over a step and the linear tau-form is advanced
exactly, nu+ = nu + dt phi1(dt / tau) (T - 2 rho A V_m nu) / m_a, phi1(x) = (1 - e^-x) / x,
which is unconditionally stable and equals explicit Euler to O(dt / tau).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

APPARENT_MASS = 8.0 / (3.0 * jnp.pi)  # M_11 of the uniform Pitt-Peters component
V_MIN = 1e-5  # m/s: V_m = sqrt((Vc + nu)^2 + V_MIN^2), smooth and nonzero at rest


def apparent_mass(rho: float, radius: jax.Array) -> jax.Array:
    """m_a = (8/3) rho R^3 = (8 / (3 pi)) rho A R, kg; radius (nr,) m -> (nr,)."""
    return (8.0 / 3.0) * rho * radius**3


def mass_flow_velocity(nu: jax.Array, vc: jax.Array) -> jax.Array:
    """V_m = |Vc + nu| (smoothed by V_MIN), m/s; (nr,) -> (nr,)."""
    return jnp.sqrt((vc + nu) ** 2 + V_MIN**2)


def time_constant(nu: jax.Array, vc: jax.Array, radius: jax.Array) -> jax.Array:
    """tau = 4 R / (3 pi V_m), s (the tau-form coefficient); (nr,) -> (nr,)."""
    return 4.0 * radius / (3.0 * jnp.pi * mass_flow_velocity(nu, vc))


def rate(nu: jax.Array, thrust: jax.Array, vc: jax.Array, rho: float,
         radius: jax.Array) -> jax.Array:
    """d nu / dt = (T - 2 rho A nu V_m) / m_a, m/s^2; all (nr,)."""
    area = jnp.pi * radius**2
    return (thrust - 2.0 * rho * area * nu * mass_flow_velocity(nu, vc)) / apparent_mass(
        rho, radius)


def _phi1(x: jax.Array) -> jax.Array:
    """(1 - exp(-x)) / x, smooth at x = 0."""
    small = x < 1e-6
    xs = jnp.where(small, 1.0, x)
    return jnp.where(small, 1.0 - 0.5 * x, -jnp.expm1(-xs) / xs)


def update(nu: jax.Array, thrust: jax.Array, vc: jax.Array, rho: float, radius: jax.Array,
           dt: float) -> jax.Array:
    """One step of the tau-form with V_m frozen (exact for the linear ODE over dt).

    Args:
      nu: (nr,) m/s inflow state. thrust: (nr,) N, the thrust driving the state.
      vc: (nr,) m/s axial (climb) velocity of each rotor. radius: (nr,) m. dt: s.
    Returns:
      (nr,) the state after dt.
    """
    tau = time_constant(nu, vc, radius)
    return nu + dt * _phi1(dt / tau) * rate(nu, thrust, vc, rho, radius)
