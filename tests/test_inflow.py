"""Inflow models beyond the thesis: climb-consistent momentum (Leishman eq. 3.131) and the
1-state Pitt-Peters dynamic inflow, against formulas written here in plain numpy."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hphjax.model import aero, model, rollout
from hphjax.model.aero import inflow_dynamic
from hphjax.vehicle import config

# package vs numpy formula: same arithmetic, different order (round-off only)
REL_FORMULA = 1e-10
# two code paths of the package that must agree exactly at Vc = 0 (momentum vs eq. 2.50/2.53)
REL_SAME = 1e-12
# fixed points of iterations (24 damped steps, 4000 time steps): converged far below this
REL_STEADY = 1e-8
# time constant from the decay of the discrete update vs the linear ODE's: the frozen-V_m
# exponential step differs from exp(-dt/tau) by (dt/tau)^2 / 4 per step (~5e-4 relative),
# and the 0.1 % initial offset adds ~5e-4 of nonlinearity
REL_TAU = 2e-3

# Gamera rotor, thesis Table 4.1, written out independently of the preset
RHO, R, NB, CHORD, CLA, CD0, K = 1.225, 6.5, 2, 1.0, 6.45, 0.01216, 0.013
THETA = math.radians(5.0)
N_EL = 10
OMEGA = 20.0 * 2 * math.pi / 60
OGE = 10.0  # z/R, with ground_effect = none below


def ref_r():
    return (np.arange(N_EL) + 0.5) / N_EL


def ref_up_momentum(vc: float, kg: float = 1.0, mode: str = "none", F=1.0) -> np.ndarray:
    """UP (N_EL,) m/s from lambda = sqrt((sa/16F - lc/2)^2 + sa th r/8F) - (sa/16F - lc/2)."""
    r = ref_r()
    sigma = NB * CHORD / (math.pi * R)
    omr = OMEGA * R
    lc = vc / omr
    Fe = F / kg**2 if mode == "momentum" else F
    B = sigma * CLA / (16 * Fe) - lc / 2
    lam = np.sqrt(B**2 + sigma * CLA * THETA * r / (8 * Fe)) - B
    up = lam * omr
    if mode == "scale_inflow":
        up = vc + kg * (up - vc)
    return up


def ref_thrust(up: np.ndarray) -> float:
    """Rotor thrust (N) of the blade elements for normal velocity UP (N_EL,) (eq. 2.36-2.48)."""
    r = ref_r() * R
    ut = OMEGA * r
    phi = np.arctan2(up, ut)
    cl = CLA * (THETA - phi)
    cd = CD0 + K * cl**2
    q = 0.5 * RHO * (ut**2 + up**2) * CHORD * (R / N_EL)
    return float(NB * np.sum(q * (cl * np.cos(phi) - cd * np.sin(phi))))


def ref_kg(z_over_r: float) -> float:
    return 1.0 / (1.0 + (1.0 / (4.0 * z_over_r)) ** 2)


@functools.cache
def vehicle(inflow: str, extra: tuple[str, ...] = ()):
    v = config.load_vehicle("gamera", overrides=[f'aero.inflow="{inflow}"', *extra])
    b = model.build(v)
    return v, b.index, aero.element_props(v, b.index)


@functools.cache
def hover_fn(opts: aero.AeroOptions):
    _, idx, _ = vehicle("local")

    @jax.jit
    def f(props, z_over_r, climb):
        T, Q, P, diag = aero.hover_loads(props, opts, idx, jnp.full(idx.n_rotors, OMEGA),
                                         z_over_r, climb)
        return T, diag
    return f


def hover(inflow, *, climb=0.0, z_over_r=OGE, extra=(), tip_loss=False, state=None):
    """Rotor 0: thrust (N) and per-element UP (N_EL,) = vi + Vc of the package."""
    if z_over_r == OGE:
        extra = ('aero.ground_effect="none"', *extra)
    v, idx, props = vehicle(inflow, tuple(extra))
    opts = dataclasses.replace(aero.options(v), momentum_tip_loss=tip_loss)
    if state is not None:
        props = dataclasses.replace(props, inflow_state=jnp.full(idx.n_elements, state))
    T, diag = hover_fn(opts)(props, jnp.asarray(z_over_r, float), jnp.asarray(climb, float))
    sel = np.nonzero(idx.el_rotor == 0)[0][:N_EL]  # first blade of rotor 0
    return float(T[0]), np.asarray(diag["vi"])[sel] + climb, diag


# --------------------------------------------------------------------------- momentum


@pytest.mark.parametrize("climb", [-0.2, 0.0, 0.3, 0.6])
def test_momentum_inflow_matches_eq_3_131(climb):
    """Per-element UP and rotor thrust against the numpy closed form, OGE, with climb."""
    T, up, _ = hover("momentum", climb=climb)
    up_ref = ref_up_momentum(climb)
    np.testing.assert_allclose(up, up_ref, rtol=REL_FORMULA)
    np.testing.assert_allclose(T, ref_thrust(up_ref), rtol=REL_FORMULA)


@pytest.mark.parametrize("mode", ["scale_inflow", "momentum"])
def test_momentum_inflow_with_ground_effect(mode):
    """kG = 0.39 at z/R = 0.2: scale_inflow scales the induced part; momentum uses F / kG^2."""
    z, climb = 0.2, 0.3
    T, up, _ = hover("momentum", climb=climb, z_over_r=z,
                     extra=(f'aero.ground_effect_mode="{mode}"',))
    up_ref = ref_up_momentum(climb, kg=ref_kg(z), mode=mode)
    np.testing.assert_allclose(up, up_ref, rtol=REL_FORMULA)
    np.testing.assert_allclose(T, ref_thrust(up_ref), rtol=REL_FORMULA)


def test_climb_reduces_thrust_less_than_the_thesis_model():
    """Climb lowers thrust; momentum feedback on the inflow halves-or-better the sensitivity."""
    climbs = [0.0, 0.25, 0.5, 0.75]
    t_mom = np.array([hover("momentum", climb=c)[0] for c in climbs])
    t_loc = np.array([hover("local", climb=c)[0] for c in climbs])
    assert np.all(np.diff(t_mom) < 0) and np.all(np.diff(t_loc) < 0)
    # local (2.50 + Vc, thesis): UP = vi_hover + Vc; momentum: the induced part shrinks in climb
    s_mom = (t_mom[1] - t_mom[0]) / 0.25
    s_loc = (t_loc[1] - t_loc[0]) / 0.25
    print(f"dT/dVc at hover: momentum {s_mom:.2f} N s/m, local {s_loc:.2f} N s/m")
    assert abs(s_mom) < 0.5 * abs(s_loc)


@pytest.mark.parametrize("z_over_r", [OGE, 0.3])
def test_momentum_at_zero_climb_is_the_hover_closed_form(z_over_r):
    """Vc = 0: momentum == local (eq. 2.50); with Prandtl's F == tiploss (eq. 2.53)."""
    T_m, up_m, _ = hover("momentum", z_over_r=z_over_r)
    T_l, up_l, _ = hover("local", z_over_r=z_over_r)
    np.testing.assert_allclose(up_m, up_l, rtol=REL_SAME)
    np.testing.assert_allclose(T_m, T_l, rtol=REL_SAME)
    T_mf, up_mf, _ = hover("momentum", z_over_r=z_over_r, tip_loss=True)
    T_t, up_t, _ = hover("tiploss", z_over_r=z_over_r)
    np.testing.assert_allclose(up_mf, up_t, rtol=1e-10)
    np.testing.assert_allclose(T_mf, T_t, rtol=1e-10)
    assert T_t < T_l  # tip loss: more inflow near the tip, less thrust


# --------------------------------------------------------------------------- Pitt-Peters


def test_pitt_peters_fixed_thrust_converges_with_its_time_constant():
    """Fixed T: nu -> sqrt(T / (2 rho A)) (Vc = 0) or the climb root, tau = 2R / (3 pi nu)."""
    dt, n = 0.005, 16000  # 80 s: 35 time constants
    area = math.pi * R**2
    radius = jnp.array([R])
    for T, vc in ((120.0, 0.0), (120.0, 0.5)):
        nu_h = -vc / 2 + math.sqrt(vc**2 / 4 + T / (2 * RHO * area))

        def step(nu, _, T=T, vc=vc):
            new = inflow_dynamic.update(nu, jnp.array([T]), jnp.array([vc]), RHO, radius, dt)
            return new, new[0]

        _, nus = jax.lax.scan(step, jnp.array([0.999 * nu_h]), None, length=n)
        nus = np.asarray(nus)
        np.testing.assert_allclose(nus[-1], nu_h, rtol=REL_STEADY)
        err = nu_h - nus[:1000]
        mult = np.exp(np.polyfit(np.arange(200, 1000), np.log(err[200:1000]), 1)[0])
        tau_fit = -dt / math.log(mult)
        # linearised m_a dnu/dt = T - 2 rho A nu (nu + Vc):  tau = m_a / (2 rho A (2 nu + Vc))
        tau_ref = (8 / 3) * RHO * R**3 / (2 * RHO * area * (2 * nu_h + vc))
        if vc == 0.0:
            assert math.isclose(tau_ref, 2 * R / (3 * math.pi * nu_h), rel_tol=1e-12)
        print(f"T={T} Vc={vc}: nu={nu_h:.5f} m/s tau fit {tau_fit:.4f} s, ODE {tau_ref:.4f} s")
        assert abs(tau_fit / tau_ref - 1) < REL_TAU


@pytest.mark.parametrize("mode", ["momentum", "scale_inflow"])
def test_pitt_peters_with_bemt_converges_to_momentum_steady_inflow(mode):
    """State driven by BEMT thrust: steady nu = uniform momentum inflow; tau with dT/dnu."""
    dt, n = 0.005, 8000
    z = OGE if mode == "momentum" else 0.3
    extra = (f'aero.ground_effect_mode="{mode}"',)
    if z == OGE:
        extra = ('aero.ground_effect="none"', *extra)
    v, idx, props = vehicle("pitt_peters", extra)
    opts = aero.options(v)
    om = jnp.full(idx.n_rotors, OMEGA)
    radius = jnp.asarray(idx.radius)

    def thrust(nu):  # (nr,) state -> (nr,) driving thrust
        p = dataclasses.replace(props, inflow_state=nu[idx.el_rotor])
        _, _, _, diag = aero.hover_loads(p, opts, idx, om, z)
        return diag["inflow_thrust"]

    @jax.jit
    def run(nu0):
        def step(nu, _):
            new = inflow_dynamic.update(nu, thrust(nu), jnp.zeros_like(nu), RHO, radius, dt)
            return new, new[0]
        return jax.lax.scan(step, nu0, None, length=n)

    nu_end, _ = run(jnp.full(idx.n_rotors, 0.3))
    nu_ss = float(nu_end[0])
    _, hist = run(jnp.full(idx.n_rotors, 0.999 * nu_ss))  # small offset: linear decay
    # the state's quasi-steady solution (no state given: hover_loads, performance)
    _, _, diag_qs = hover("pitt_peters", z_over_r=z, extra=extra[1:] if z == OGE else extra)
    np.testing.assert_allclose(np.asarray(diag_qs["vi"])[0], ref_kg(z) ** (z != OGE) * nu_ss,
                               rtol=REL_STEADY)
    if mode == "momentum":
        # OGE: the package's uniform model (eq. 2.49 solved with the BEMT thrust)
        _, _, diag_u = hover("uniform")
        np.testing.assert_allclose(nu_ss, np.asarray(diag_u["vi"])[0], rtol=REL_STEADY)
    else:
        # eq. 2.55: the state is the OGE inflow, kG scales it at the elements
        _, _, diag_o = hover("pitt_peters", extra=extra[1:])
        np.testing.assert_allclose(nu_ss, np.asarray(diag_o["vi"])[0], rtol=REL_STEADY)
    # linear time constant with the thrust feedback: m_a / (4 rho A nu - dT/dnu)
    dT = float(jax.grad(lambda x: thrust(jnp.full(idx.n_rotors, x))[0])(nu_ss))
    area = math.pi * R**2
    tau_ref = (8 / 3) * RHO * R**3 / (4 * RHO * area * nu_ss - dT)
    err = np.abs(nu_ss - np.asarray(hist))
    k = np.arange(100, 600)
    tau_fit = -dt / np.polyfit(k, np.log(err[k]), 1)[0]
    print(f"{mode}: nu = {nu_ss:.5f} m/s, dT/dnu = {dT:.1f} N s/m, tau fit {tau_fit:.4f} s, "
          f"linear {tau_ref:.4f} s (fixed-thrust {2 * R / (3 * math.pi * nu_ss):.3f} s)")
    assert abs(tau_fit / tau_ref - 1) < REL_TAU


def test_pitt_peters_rollout_carries_the_state():
    """In a rollout the state starts at 0, grows with the thrust, and stays finite."""
    v = config.load_vehicle("gamera", overrides=['aero.inflow="pitt_peters"',
                                                 "rotors.all.n_elements=3",
                                                 "sim.duration=2.0", "ground.enabled=false"])
    sim = rollout.make_simulator(v)
    d = sim.default_design()
    mx, props = sim.model(d)
    st = sim.init_state(mx, d)
    assert st.inflow.shape == (4,) and float(jnp.abs(st.inflow).max()) == 0.0
    step = jax.jit(lambda s: sim.step(mx, props, d, s))
    for _ in range(200):
        st = step(st)
    nu = np.asarray(st.inflow)
    assert np.all(np.isfinite(nu)) and np.all(nu > 0)
    np.testing.assert_allclose(nu, nu[0], rtol=1e-6)  # symmetric vehicle
