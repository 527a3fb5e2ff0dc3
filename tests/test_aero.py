"""BEMT aerodynamics (hphjax.model.aero, thesis sec. 2.4, eq. 2.35-2.55) against independent checks.

The reference is a textbook blade-element-momentum model written here in plain numpy
(Leishman, Principles of Helicopter Aerodynamics, 2nd ed., ch. 3; thesis eq. 2.36-2.55): the
midpoint rule over N elements per blade, exact element velocity geometry, and the three
inflow models (uniform momentum 2.49, local closed form 2.50, Prandtl tip loss 2.51-2.53),
each solved to convergence. Nothing in the reference calls ``hphjax.model.aero``.
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from hphjax.model import aero, model
from hphjax.vehicle import config, errors

# --------------------------------------------------------------------------- tolerances
# package vs independent numpy BEMT: the acceptance bound asked for (same discretisation, so
# only iteration residuals and round-off remain; measured <= 7e-8, see the report)
REL_BEMT = 5e-3
# one quantity along two exact code paths (spin flipped, MJX vs hover_loads, force algebra)
REL_SAME = 1e-10
# kG at the "out of ground effect" height z/R = 1e3 is 1 - 6.25e-8: effectively no ground effect
OGE_KG_DEFICIT = 1e-6
# kG(z/R) = 1/(1+(R/4z)^2) evaluated by two implementations: round-off only
REL_KG = 1e-12
# the published kG = 0.138 at z/R = 0.1 has three significant figures
ABS_KG_PUBLISHED = 5e-4
# "ground effect negligible by z/R = 2" (thesis sec. 2.4.2): within 2 % of 1
KG_FAR = 0.02
# jax.grad vs central finite differences in float64 (h = 1e-6 rad: truncation ~h^2, rounding
# ~1e-16 |T| / h, both far below this)
REL_GRAD = 1e-6
FD_STEP = 1e-6
# numpy reference fixed-point iterations stop below this change in lambda or v (m/s)
REF_CONVERGED = 1e-14

# --------------------------------------------------------------------------- Gamera rotor
# thesis Table 4.1, written out independently of the preset
RHO = 1.225
RADIUS = 6.5
N_BLADES = 2
CHORD = 1.0
CL_ALPHA = 6.45
CD0 = 0.01216
K_POLAR = 0.013
CD90 = 1.98  # flat-plate broadside drag of the stall model (hphjax.vehicle.schema.Airfoil)
CL_MAX = 1.4  # gamera preset
OGE = 1e3  # z/R "out of ground effect"
NO_STALL = "rotors.all.airfoil.cl_max=100.0"  # stall angle 15.5 rad: linear Cl everywhere
MODELS = ("uniform", "local", "tiploss")


def rpm_to_rad(rpm: float) -> float:
    return rpm * 2.0 * math.pi / 60.0


# --------------------------------------------------------------------------- numpy reference


def ref_kg(z_over_r: float) -> float:
    """Atlas ground-effect factor kG = 1/(1 + (R/4z)^2) (thearn/Atlas)."""
    return 1.0 / (1.0 + (1.0 / (4.0 * z_over_r)) ** 2)


def ref_lambda_closed(sigma, theta, r, F):
    """Leishman eq. 3.126 / thesis 2.50 (F = 1) and 2.53."""
    s = sigma * CL_ALPHA
    return s / (16.0 * F) * (np.sqrt(1.0 + 32.0 * F * theta * r / s) - 1.0)


def ref_loads(n_el, omega, theta, vi, stall=False):
    """Rotor thrust (N) and torque (N m) of the blade elements for inflow velocity vi (m/s)."""
    r = (np.arange(n_el) + 0.5) / n_el  # midpoint rule, r/R
    dr = RADIUS / n_el
    ut = omega * r * RADIUS
    up = np.broadcast_to(vi, r.shape)
    phi = np.arctan2(up, ut)
    u2 = ut**2 + up**2
    alpha = theta - phi
    cl = CL_ALPHA * alpha
    cd = CD0 + K_POLAR * cl**2
    if stall:  # thesis sec. 2.4.2: stalled sections lift nothing, flat-plate drag
        stalled = (np.abs(alpha) > CL_MAX / CL_ALPHA) | (ut <= 0.0)
        cl = np.where(stalled, 0.0, cl)
        cd = np.where(stalled, CD0 + CD90 * np.sin(alpha) ** 2, cd)
    q = 0.5 * RHO * u2
    dT = N_BLADES * q * CHORD * dr * (cl * np.cos(phi) - cd * np.sin(phi))
    dQ = N_BLADES * q * CHORD * dr * r * RADIUS * (cd * np.cos(phi) + cl * np.sin(phi))
    return dT.sum(), dQ.sum()


def ref_uniform_v(n_el, omega, theta, kg_eff=1.0, stall=False):
    """Root of T(kg_eff v) = 2 rho A v^2 by bisection (momentum theory, eq. 2.49)."""
    area = math.pi * RADIUS**2
    lo, hi = 0.0, omega * RADIUS
    def g(v):
        return ref_loads(n_el, omega, theta, kg_eff * v, stall)[0] - 2.0 * RHO * area * v**2
    assert g(lo) > 0.0 > g(hi)
    while hi - lo > REF_CONVERGED:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if g(mid) > 0.0 else (lo, mid)
    return 0.5 * (lo + hi)


def ref_tiploss_lambda(n_el, theta):
    """Fixed point of eq. 2.51-2.53, started from eq. 2.50."""
    r = (np.arange(n_el) + 0.5) / n_el
    sigma = N_BLADES * CHORD / (math.pi * RADIUS)
    lam = ref_lambda_closed(sigma, theta, r, 1.0)
    for _ in range(1000):
        f = 0.5 * N_BLADES * (1.0 - r) / lam
        F = 2.0 / math.pi * np.arccos(np.exp(-f))
        new = ref_lambda_closed(sigma, theta, r, F)
        if np.max(np.abs(new - lam)) < REF_CONVERGED:
            return new
        lam = new
    raise AssertionError("tip-loss reference did not converge")


def ref_bemt(inflow, *, n_el=10, rpm=20.0, pitch_deg=5.0, z_over_r=OGE, stall=False):
    """(thrust N, torque N m, power W) of one rotor in hover; kG scales the inflow (2.55)."""
    omega = rpm_to_rad(rpm)
    theta = np.full(n_el, math.radians(pitch_deg))
    r = (np.arange(n_el) + 0.5) / n_el
    kg = ref_kg(z_over_r)
    if inflow == "uniform":
        vi = kg * ref_uniform_v(n_el, omega, theta, stall=stall)
    elif inflow == "local":
        sigma = N_BLADES * CHORD / (math.pi * RADIUS)  # whole-rotor solidity, local chord
        vi = kg * ref_lambda_closed(sigma, theta, r, 1.0) * omega * RADIUS
    else:
        vi = kg * ref_tiploss_lambda(n_el, theta) * omega * RADIUS
    T, Q = ref_loads(n_el, omega, theta, vi, stall)
    return T, Q, Q * omega


# --------------------------------------------------------------------------- package helpers


@functools.cache
def built(overrides: tuple[str, ...] = ()):
    v = config.load_vehicle("gamera", overrides=list(overrides))
    return v, model.build(v)


@functools.cache
def hover_fn(opts: aero.AeroOptions, n_elements: int):
    """Jitted (props, omega, z/R) -> per-rotor (T, Q, P) of aero.hover_loads.

    Element properties are traced, so one compilation serves every vehicle with the same
    static options and element count (only index.el_rotor and n_rotors are read statically).
    """
    idx = built((f"rotors.all.n_elements={n_elements}",))[1].index

    @jax.jit
    def f(props, omega, z_over_r):
        return aero.hover_loads(props, opts, idx, omega=omega, height_ratio=z_over_r)[:3]

    return f


def package_hover(inflow, *, extra=(), rpm=20.0, pitch_deg=None, z_over_r=OGE):
    """Per-rotor (T, Q, P) numpy arrays from aero.hover_loads (pitch_deg None: the preset's)."""
    v, b = built((f'aero.inflow="{inflow}"', *extra))
    idx = b.index
    pitch = (None if pitch_deg is None
             else jnp.full(idx.n_elements, math.radians(pitch_deg), dtype=float))
    props = aero.element_props(v, idx, pitch=pitch)
    assert len({r.n_elements for r in v.rotors}) == 1
    f = hover_fn(aero.options(v), v.rotors[0].n_elements)
    T, Q, P = f(props, jnp.full(idx.n_rotors, rpm_to_rad(rpm)), jnp.asarray(z_over_r, float))
    return np.asarray(T), np.asarray(Q), np.asarray(P)


def rel(a, b):
    return np.max(np.abs(np.asarray(a) - b) / np.abs(b))


# --------------------------------------------------------------------------- 1. BEMT vs numpy

CASES = {
    "20rpm_5deg_10el": dict(rpm=20.0, pitch_deg=5.0, n_el=10),
    "18rpm_7deg_10el": dict(rpm=18.0, pitch_deg=7.0, n_el=10),
    "20rpm_5deg_30el": dict(rpm=20.0, pitch_deg=5.0, n_el=30),
}


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("inflow", MODELS)
def test_hover_matches_numpy_bemt(inflow, case):
    c = CASES[case]
    extra = (NO_STALL,) + (("rotors.all.n_elements=30",) if c["n_el"] == 30 else ())
    pitch = None if c["pitch_deg"] == 5.0 else c["pitch_deg"]  # 5 deg from the preset itself
    T, Q, P = package_hover(inflow, extra=extra, rpm=c["rpm"], pitch_deg=pitch)
    T_ref, Q_ref, P_ref = ref_bemt(inflow, n_el=c["n_el"], rpm=c["rpm"],
                                   pitch_deg=c["pitch_deg"])
    assert rel(T, T_ref) < REL_BEMT, (T, T_ref)
    assert rel(Q, Q_ref) < REL_BEMT, (Q, Q_ref)
    assert rel(P, P_ref) < REL_BEMT, (P, P_ref)


@pytest.mark.parametrize("inflow", MODELS)
def test_hover_with_default_stall_matches_numpy(inflow):
    """Preset cl_max = 1.4: the root element of the uniform model stalls (alpha ~ -33 deg)."""
    T, Q, P = package_hover(inflow)
    T_ref, Q_ref, P_ref = ref_bemt(inflow, stall=True)
    assert rel(T, T_ref) < REL_BEMT and rel(P, P_ref) < REL_BEMT, (T, T_ref, P, P_ref)


def test_local_inflow_scaled_by_atlas_kg_in_ground_effect():
    """scale_inflow mode, eq. 2.55: lambda_IGE = kG lambda_OGE, kG(0.5) = 0.8."""
    T, Q, P = package_hover("local", extra=(NO_STALL,), z_over_r=0.5)
    T_ref, Q_ref, P_ref = ref_bemt("local", z_over_r=0.5)
    assert rel(T, T_ref) < REL_BEMT and rel(P, P_ref) < REL_BEMT, (T, T_ref, P, P_ref)
    T_oge = package_hover("local", extra=(NO_STALL,))[0]
    assert np.all(T > T_oge)  # less inflow, more angle of attack, more thrust


@pytest.mark.parametrize("inflow", ("local", "tiploss"))
def test_table_ground_effect_curve(inflow):
    """A user kG(z/R) curve is interpolated linearly and scales the inflow (eq. 2.55)."""
    zs, kgs = (0.1, 0.5, 1.0, 2.0), (0.3, 0.7, 0.9, 1.0)
    extra = (NO_STALL, 'aero.ground_effect="table"', f"aero.ge_z_over_r={list(zs)}",
             f"aero.ge_kg={list(kgs)}")
    z = 0.3  # halfway between the first two points: kG = 0.5
    T, _, P = package_hover(inflow, extra=extra, z_over_r=z)
    kg_want = float(np.interp(z, zs, kgs))
    assert kg_want == pytest.approx(0.5, rel=REL_KG)
    omega, theta = rpm_to_rad(20.0), np.full(10, math.radians(5.0))
    r = (np.arange(10) + 0.5) / 10
    if inflow == "local":
        lam = ref_lambda_closed(N_BLADES * CHORD / (math.pi * RADIUS), theta, r, 1.0)
    else:
        lam = ref_tiploss_lambda(10, theta)
    T_ref, Q_ref = ref_loads(10, omega, theta, kg_want * lam * omega * RADIUS)
    assert rel(T, T_ref) < REL_BEMT and rel(P, Q_ref * omega) < REL_BEMT


# --------------------------------------------------------------------------- 2. momentum limits


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("inflow", MODELS)
def test_figure_of_merit_below_one_and_ideal_power(inflow, case):
    c = CASES[case]
    extra = ("rotors.all.n_elements=30",) if c["n_el"] == 30 else ()
    pitch = None if c["pitch_deg"] == 5.0 else c["pitch_deg"]
    T, _, P = package_hover(inflow, extra=extra, rpm=c["rpm"], pitch_deg=pitch)
    area = math.pi * RADIUS**2
    tip = rpm_to_rad(c["rpm"]) * RADIUS
    CT = T / (RHO * area * tip**2)
    CP = P / (RHO * area * tip**3)
    FM = CT**1.5 / (math.sqrt(2.0) * CP)
    assert np.all((FM > 0.0) & (FM < 1.0)), FM
    # ideal (momentum-theory) induced power is a lower bound out of ground effect
    assert np.all(P >= T**1.5 / math.sqrt(2.0 * RHO * area)), (P, T)


# --------------------------------------------------------------------------- 3. ground effect


def test_kg_atlas_curve():
    z = np.linspace(0.05, 5.0, 400)
    kg = np.asarray(aero.kg_atlas(jnp.asarray(z)))
    np.testing.assert_allclose(kg, [ref_kg(x) for x in z], rtol=REL_KG)
    assert np.all(np.diff(kg) > 0.0)  # monotone: closer to the ground, less inflow
    assert np.all(np.abs(1.0 - kg[z >= 2.0]) < KG_FAR)
    assert 0.0 < 1.0 - float(aero.kg_atlas(OGE)) < OGE_KG_DEFICIT
    assert float(aero.kg_atlas(0.1)) == pytest.approx(0.138, abs=ABS_KG_PUBLISHED)


def test_ground_factor_options():
    z = jnp.asarray([0.0, 0.01, 0.1, 0.3, 0.75, 2.0, 10.0])
    # atlas, clamped below at min_ratio (z/R = 0 stays finite and positive)
    kg = np.asarray(aero.ground_factor(z, "atlas", min_ratio=0.02))
    assert np.all(np.isfinite(kg)) and np.all(kg > 0.0)
    assert kg[0] == pytest.approx(ref_kg(0.02), rel=REL_KG)
    assert kg[1] == pytest.approx(ref_kg(0.02), rel=REL_KG)
    np.testing.assert_allclose(kg[2:], [ref_kg(float(x)) for x in z[2:]], rtol=REL_KG)
    np.testing.assert_array_equal(np.asarray(aero.ground_factor(z, "none")), 1.0)
    # table: linear between points, held constant outside
    zs, kgs = (0.1, 0.5, 1.0, 2.0), (0.3, 0.7, 0.9, 1.0)
    kt = np.asarray(aero.ground_factor(z, "table", zs, kgs))
    np.testing.assert_allclose(kt, [0.3, 0.3, 0.3, 0.5, 0.8, 1.0, 1.0], rtol=REL_KG)
    with pytest.raises(ValueError, match="ground_effect"):
        aero.ground_factor(z, "cheeseman")


# Why OGE < momentum < scale_inflow: with scale_inflow (eq. 2.55) the OGE inflow is solved and
# then multiplied by kG, ignoring that the extra thrust this produces needs more inflow. In the
# momentum mode the inflow is consistent with the thrust, dCT = 4 F lambda^2 r dr / kG^2: with
# c = sigma Cla / 8 it solves lambda^2 / kG^2 + c lambda = c theta r. At lambda = kG lambda_OGE
# the left side minus the right is c lambda_OGE (kG - 1) < 0 and at lambda_OGE it is
# lambda_OGE^2 (1/kG^2 - 1) > 0, so kG lambda_OGE < lambda_mom < lambda_OGE: the momentum
# inflow lies between the two, and the thrust (falling with inflow) lies between OGE and
# scale_inflow. The same holds for uniform inflow with v^2 = kG^2 T / (2 rho A).
@pytest.mark.parametrize("inflow", ["uniform", "local", "tiploss"])
@pytest.mark.parametrize("z_over_r", (0.1, 0.5))
def test_momentum_ground_effect_between_oge_and_scaled(inflow, z_over_r):
    T_oge = package_hover(inflow, z_over_r=OGE)[0]
    T_scale = package_hover(inflow, z_over_r=z_over_r)[0]
    T_mom = package_hover(inflow, extra=('aero.ground_effect_mode="momentum"',),
                          z_over_r=z_over_r)[0]
    assert np.all((T_oge < T_mom) & (T_mom < T_scale)), (T_oge, T_mom, T_scale)


def test_uniform_scale_inflow_is_eq_2_55():
    """Thesis eq. 2.55 for the uniform model: v_IGE = kG v_OGE with v_OGE from momentum."""
    T_ref, _, P_ref = ref_bemt("uniform", z_over_r=0.5, stall=True)
    T, _, P = package_hover("uniform", z_over_r=0.5)
    assert rel(T, T_ref) < REL_BEMT and rel(P, P_ref) < REL_BEMT, (T, T_ref)


# --------------------------------------------------------------------------- 4. reversed flow


section_forces = jax.jit(aero.section_forces, static_argnums=5)


def _props(n, pitch_deg=5.0):
    one = jnp.ones(n)
    return aero.ElementProps(r=0.5 * one, dr=0.65 * one, chord=CHORD * one,
                             pitch=math.radians(pitch_deg) * one, cl_alpha=CL_ALPHA * one,
                             cd0=CD0 * one, k=K_POLAR * one, cl_max=CL_MAX * one,
                             cd90=CD90 * one, radius=RADIUS * one, n_blades=N_BLADES * one)


def test_reversed_flow_is_stalled_drag_opposing_velocity():
    UT = jnp.asarray([-5.0, -5.0, -5.0, -0.1, -8.0])
    UP = jnp.asarray([0.0, 1.0, -1.0, 0.5, 3.0])
    UR = jnp.asarray([0.0, 0.0, 0.5, 0.0, 0.0])
    props = _props(UT.shape[0])
    opts = aero.AeroOptions()
    Fx, Fz, d = section_forces(props, props.pitch, UT, UR, UP, opts)
    Fx, Fz, UT, UP, UR = map(np.asarray, (Fx, Fz, UT, UP, UR))
    assert np.all(np.asarray(d["stalled"])) and np.all(np.asarray(d["cl"]) == 0.0)
    assert np.all(Fx > 0.0)  # in-plane force opposes the (negative) element velocity
    # pure drag: antiparallel to (UT, UP), magnitude 1/2 rho U^2 S (Cd0 + cd90 sin^2 alpha)
    u = np.hypot(UT, UP)
    np.testing.assert_allclose((Fx * UP - Fz * UT) / (u * np.hypot(Fx, Fz)), 0.0, atol=REL_SAME)
    alpha = math.radians(5.0) - np.arctan2(UP, UT)
    drag = 0.5 * RHO * (UT**2 + UR**2 + UP**2) * CHORD * 0.65 * (CD0 + CD90 * np.sin(alpha) ** 2)
    np.testing.assert_allclose(-(Fx * UT + Fz * UP) / u, drag, rtol=REL_SAME)


def test_forward_flow_lift_drag_rotation_and_stall():
    UT = jnp.asarray([10.0, 10.0, 10.0])
    UP = jnp.asarray([0.5, -0.5, 4.0])  # the last: alpha = 5 - 21.8 deg, beyond cl_max/cl_alpha
    props = _props(3)
    Fx, Fz, d = section_forces(props, props.pitch, UT, jnp.zeros(3), UP, aero.AeroOptions())
    Fx, Fz, UT, UP = map(np.asarray, (Fx, Fz, UT, UP))
    u = np.hypot(UT, UP)
    alpha = math.radians(5.0) - np.arctan2(UP, UT)
    q = 0.5 * RHO * u**2 * CHORD * 0.65
    cl = CL_ALPHA * alpha[:2]
    # lift: 90 deg from the element velocity towards +z; drag: against it (eq. 2.46-2.48)
    lift = (Fz * UT - Fx * UP) / u
    drag = -(Fx * UT + Fz * UP) / u
    np.testing.assert_allclose(lift[:2], q[:2] * cl, rtol=REL_SAME)
    np.testing.assert_allclose(drag[:2], q[:2] * (CD0 + K_POLAR * cl**2), rtol=REL_SAME)
    stalled = np.asarray(d["stalled"])
    assert not stalled[0] and not stalled[1] and stalled[2]
    assert abs(lift[2]) <= REL_SAME * drag[2] and drag[2] > 0.0


def test_counter_rotation_symmetry_hover_loads():
    """Rotor 0 spin flipped: hover_loads unchanged (note: hover_loads never reads spin)."""
    om = jnp.full(4, rpm_to_rad(20.0))
    out = []
    for ov in ((), ("rotors.0.spin=-1",)):
        v, b = built(ov)
        assert b.index.spin[0] == (-1.0 if ov else 1.0)
        opts, idx = aero.options(v), b.index
        f = jax.jit(lambda p, opts=opts, idx=idx: aero.hover_loads(p, opts, idx, om, 2.0)[:2])
        out.append(tuple(map(np.asarray, f(aero.element_props(v, idx)))))
    np.testing.assert_allclose(np.abs(out[1][0]), np.abs(out[0][0]), rtol=REL_SAME)
    np.testing.assert_allclose(np.abs(out[1][1]), np.abs(out[0][1]), rtol=REL_SAME)


@pytest.mark.parametrize("spin0", (1, -1))
def test_counter_rotation_symmetry_mjx_state(spin0):
    """The same check through aero_loads on a real MuJoCo state: the element frames and the
    hub velocity sign follow ``spin``; thrust and drag torque keep their magnitude, and the
    aerodynamic moment about the hub axis opposes the rotation."""
    v, b = built(() if spin0 == 1 else ("rotors.0.spin=-1",))  # the preset's rotor 0: spin 1
    m, idx = b.mj_model, b.index
    omega = rpm_to_rad(20.0)
    d = mujoco.MjData(m)
    d.qpos[2] = OGE * RADIUS
    d.qvel[idx.hub_dof] = idx.spin * omega
    mujoco.mj_forward(m, d)
    props, opts = aero.element_props(v, idx), aero.options(v)
    loads = jax.jit(lambda p, dx: aero.aero_loads(b.mjx_model, idx, p, opts, dx))
    xfrc, out = loads(props, mjx.put_data(m, d))
    T, Q, _ = package_hover("local", extra=() if spin0 == 1 else ("rotors.0.spin=-1",))
    np.testing.assert_allclose(out["thrust"], T, rtol=REL_SAME)
    np.testing.assert_allclose(out["aero_torque"], Q, rtol=REL_SAME)
    T_ref, Q_ref, _ = ref_bemt("local")  # preset inflow model; kG(OGE) in both
    assert rel(out["thrust"], T_ref) < REL_BEMT and rel(out["aero_torque"], Q_ref) < REL_BEMT
    # moment of rotor 0's element forces about its hub, along the hub axis (+z): -spin Q
    body = int(idx.rotor_body[0])
    xfrc = np.asarray(xfrc)
    moment = xfrc[body, 3:] + np.cross(d.xipos[body] - d.xpos[body], xfrc[body, :3])
    assert moment[2] == pytest.approx(-spin0 * float(Q[0]), rel=REL_SAME)


# --------------------------------------------------------------------------- 5. gradients


@pytest.mark.parametrize("inflow", MODELS)
def test_grad_thrust_wrt_pitch_matches_central_differences(inflow):
    v, b = built((f'aero.inflow="{inflow}"',))
    idx, opts = b.index, aero.options(v)
    om = jnp.full(idx.n_rotors, rpm_to_rad(20.0))

    def total_thrust(pitch):
        props = aero.element_props(v, idx, pitch=pitch)
        return jnp.sum(aero.hover_loads(props, opts, idx, omega=om, height_ratio=0.5)[0])

    @jax.jit
    def grad_and_fd(p0):  # one compilation for both
        eye = FD_STEP * jnp.eye(idx.n_elements)
        t = jax.vmap(total_thrust)(jnp.concatenate([p0 + eye, p0 - eye]))
        return jax.grad(total_thrust)(p0), (t[: idx.n_elements] - t[idx.n_elements:]) / (
            2.0 * FD_STEP)

    p0 = jnp.asarray(idx.pitch) + 0.01 * jnp.sin(jnp.arange(idx.n_elements))  # break symmetry
    g, fd = map(np.asarray, grad_and_fd(p0))
    assert np.max(np.abs(g)) > 1.0  # N/rad: a real dependence, not an identically zero gradient
    assert np.max(np.abs(g - fd)) / np.max(np.abs(g)) < REL_GRAD


# --------------------------------------------------------------------------- ground-effect family
# each curve against its published closed form, written out here; the reference
# numbers at the HPH height z/R = 0.15: Atlas 0.265, Hayden about 0.13, Cheeseman-Bennett
# undefined (negative) below z/R = 0.25, held at its floor


def ref_kg_cb(z: float, floor: float) -> float:
    """Cheeseman & Bennett (ARC R&M 3021, 1955): v_IGE / v_OGE = 1 - (R/4z)^2, floored."""
    return max(1.0 - (1.0 / (4.0 * z)) ** 2, floor)


def ref_kg_hayden(z: float) -> float:
    """Hayden (AHS 32nd Forum, 1976): P_IGE/P_OGE = 1/(0.9926 + 0.0379 (2R/z)^2), capped at 1."""
    return min(1.0 / (0.9926 + 0.0379 * (2.0 / z) ** 2), 1.0)


def test_ground_effect_family_closed_forms():
    z = np.linspace(0.05, 8.0, 300)
    for floor in (0.1, 0.3):
        kg = np.asarray(aero.ground_factor(jnp.asarray(z), "cheeseman_bennett", cb_floor=floor))
        np.testing.assert_allclose(kg, [ref_kg_cb(x, floor) for x in z], rtol=REL_KG)
        # the floor is reached at z/R = 1 / (4 sqrt(1 - floor))
        z_floor = 1.0 / (4.0 * math.sqrt(1.0 - floor))
        assert np.all(kg[z < z_floor] == floor) and np.all(kg[z > z_floor * 1.001] > floor)
    kh = np.asarray(aero.ground_factor(jnp.asarray(z), "hayden"))
    np.testing.assert_allclose(kh, [ref_kg_hayden(x) for x in z], rtol=REL_KG)
    # the fit crosses 1 at z/R = 2 / sqrt((1 - 0.9926) / 0.0379) = 4.53: capped there
    z_one = 2.0 / math.sqrt((1.0 - 0.9926) / 0.0379)
    assert np.all(kh[z >= z_one] == 1.0) and np.all(kh[z < z_one] < 1.0)
    assert np.all(np.diff(kh[z < z_one]) > 0)
    assert float(aero.ground_factor(0.15, "atlas")) == pytest.approx(0.265, abs=ABS_KG_PUBLISHED)
    assert float(aero.ground_factor(0.15, "hayden")) == pytest.approx(0.13, abs=0.002)
    assert 1.0 - (1.0 / (4 * 0.15)) ** 2 < 0.0  # CB itself is negative there: the floor
    assert float(aero.ground_factor(0.15, "cheeseman_bennett")) == 0.1
    for m in ("atlas", "cheeseman_bennett", "hayden"):  # none is OGE at z/R = 2
        assert float(aero.ground_factor(2.0, m)) < 1.0


def test_ground_effect_choice_reaches_the_force_function():
    """config -> AeroOptions -> element_forces: the floor and the curve name travel."""
    v = config.load_vehicle("test_stand", overrides=['aero.ground_effect="cheeseman_bennett"',
                                                     "aero.ge_cb_floor=0.25"])
    o = aero.options(v)
    assert (o.ground_effect, o.ge_cb_floor) == ("cheeseman_bennett", 0.25)
    with pytest.raises(errors.ConfigError, match=r"^aero\.ground_effect='cb' is invalid: "
                                                 r"allowed atlas \| cheeseman_bennett \| "
                                                 r"hayden \| none \| table$"):
        config.load_vehicle("test_stand", overrides=['aero.ground_effect="cb"'])


def test_performance_labels_the_height_and_reports_oge_beside_ige():
    """z/R = 2 is in ground effect (kG < 1); the *_oge values equal a run with kG = 1, the
    figure of merit is ideal (OGE momentum) power / shaft power, and kG P_ideal beside it."""
    from hphjax.analysis import performance

    v = config.load_vehicle("test_stand")
    res = performance.hover_performance(v, height_ratio=2.0)
    assert res["hub_height_m"] == pytest.approx(2.0 * 6.5) and res["regime"].startswith("IGE")
    assert res["kG_hub"] == pytest.approx(ref_kg(2.0), rel=REL_KG)
    oge = performance.hover_performance(config.load_vehicle(
        "test_stand", overrides=['aero.ground_effect="none"']), height_ratio=2.0)
    assert oge["regime"].startswith("OGE")
    pairs = {"thrust_oge_N": "thrust_N", "power_oge_W": "power_W", "CT_oge": "CT",
             "CP_oge": "CP", "figure_of_merit_oge": "figure_of_merit"}
    for k_oge, k in pairs.items():
        assert res[k_oge] == pytest.approx(oge[k], rel=1e-12), k
    assert res["thrust_N"] > res["thrust_oge_N"]  # ground effect: more thrust, same pitch
    rho, A = 1.225, math.pi * 6.5**2
    ideal = res["thrust_N"] ** 1.5 / math.sqrt(2 * rho * A)
    assert res["figure_of_merit"] == pytest.approx(ideal / res["power_W"], rel=1e-10)
    assert res["ideal_power_ige_W"] == pytest.approx(res["kG_hub"] * ideal, rel=1e-12)
    low = performance.hover_performance(v, height_ratio=0.1)  # deep in ground effect
    assert low["figure_of_merit"] > 1.0 > low["figure_of_merit_oge"]


# --------------------------------------------------------------------------- 6. element kinematics


@pytest.mark.parametrize("preset, sets", [
    ("gamera", ()),  # rigid blades: every element on its hub body
    ("coaxial", ('rotors.0.blade="hinge"',)),  # hinged: outboard elements on the blade bodies
    ("test_stand", ('rotors.0.blade="elastic"', "rotors.0.elastic.ei_flap=50.0")),  # chains
])
def test_element_kinematics_equal_mujoco_site_velocities(preset, sets, random_pose):
    """`element_kinematics` (the static per-body -> per-element map of `ElementMaps`) at a
    random pose and velocity (tilted, moving, rotors turned and spinning, hinges and chain
    joints deflected and moving) == MuJoCo C of the same model: ``mj_objectVelocity`` of each
    element site in its own frame (the element-frame velocity of its centre, and its spin
    about its z axis) and ``site_xpos`` (its height), for rigid, hinged and elastic blades."""
    b = model.build(config.load_vehicle(preset, overrides=list(sets)))
    m, idx = b.mj_model, b.index
    d = random_pose(m, 7)
    rng = np.random.default_rng(8)
    d.qvel[:] = rng.normal(0.0, 0.5, m.nv)
    d.qvel[idx.hub_dof] = np.asarray(idx.spin) * 2.0  # rad/s
    mujoco.mj_forward(m, d)
    on_blades = set(np.asarray(idx.el_body).tolist()) - set(np.asarray(idx.rotor_body).tolist())
    assert bool(on_blades) == bool(sets)  # hinged / elastic: elements on the blade bodies
    mx = mjx.put_model(m)

    def kin(dx):
        dx = mjx.fwd_velocity(mx, mjx.fwd_position(mx, dx))
        return aero.forces.element_kinematics(mx, idx, dx)[:3]

    vl, wz, pz = (np.asarray(a) for a in jax.jit(kin)(mjx.put_data(m, d)))
    ref = np.empty((len(idx.el_site), 6))
    for e, sid in enumerate(idx.el_site):  # [angular, linear], site frame
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, int(sid), ref[e], 1)
    scale = np.abs(ref[:, 3:]).max()
    assert scale > 1.0  # the elements move
    np.testing.assert_allclose(vl, ref[:, 3:], rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(wz, ref[:, 2], rtol=0, atol=1e-13)
    np.testing.assert_allclose(pz, d.site_xpos[idx.el_site, 2], rtol=0, atol=1e-12)
