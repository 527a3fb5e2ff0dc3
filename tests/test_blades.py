"""Blade and vehicle dynamics against theory: flap frequency (eq. 2.26), Lock damping
(eq. 2.33), elastic chain vs Euler-Bernoulli, coaxial torque balance, Da Vinci III divergence.

Every dynamic check runs the package's own MJX step (`Simulator.step`) in a ``lax.scan``;
shared compiled functions live in module fixtures. Frequencies are measured from the
simulated response (zero crossings with linear interpolation) in the rotating frame: the
flap joint angles are relative to the hub. Numbers worth reporting are printed (pytest -s).
"""

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
import scipy.linalg
from scipy.optimize import curve_fit

from hphjax.model import aero, model, rollout
from hphjax.model._mjx import mjx
from hphjax.vehicle import config

OMEGA = 20.0 * 2 * math.pi / 60  # rad/s, the test-stand speed (Gamera's 20 RPM)
K_BETA = 3000.0  # N m/rad: lambda_beta = 3.96 for the Gamera blade (I_beta = 46.7 kg m^2)
# Measured flap frequency vs eq. 2.26: the brief's 1 %. Sources of difference: the hub
# speed is PID-held (varies ~0.3 % over a flap cycle), the box element's own inertia makes
# the centrifugal stiffness (I_zz - I_yy) 1e-4 different from I_beta, Euler's O((w dt)^2).
FLAP_FREQ_TOL = 0.01
# Lock damping: linear theory (eq. 2.33 with the classic aerodynamic damping term gamma/8
# beta', zeta = gamma / (16 lambda_beta)) vs BEMT: the 10-element midpoint sum of r^3 is
# 0.5 % below 1/4 (corrected for explicitly), drag's share of dFz/dUP is Cd/Cl_alpha ~ 0.2 %,
# the inflow angle's cos(phi) and U^2 = UT^2 + UP^2 terms ~ phi^2 ~ 0.3 %: 2 % covers them.
LOCK_ZETA_TOL = 0.02
# Elastic chain (Hencky bar chain) vs Rayleigh-Ritz Euler-Bernoulli: error O(dr^2).
EB_N = (2, 4, 8, 16, 32)
EB_EI, EB_M, EB_L = 1156.0, 0.51, 6.5  # N m^2, kg/m, m: first flap mode 3.96 rad/s at rest
COAX_TOL = 1e-9  # counter-rotating rotors: equal and opposite to rounding


def _stand(overrides):
    return config.load_vehicle("test_stand", overrides=["env.g=0.0", *overrides])


def _runner(sim, n_steps, every):
    """jit (design, dqpos (nq,)) -> sampled qpos (S, nq), qvel (S, nv) after each block."""

    @jax.jit
    def run(design, dqpos):
        mx, props = sim.model(design)
        st = sim.init_state(mx, design)
        st = st._replace(data=st.data.replace(qpos=st.data.qpos + dqpos))

        def block(s, _):
            s, _ = jax.lax.scan(lambda s, _: (sim.step(mx, props, design, s), None), s, None,
                                length=every)
            return s, (s.data.qpos, s.data.qvel)

        _, out = jax.lax.scan(block, st, None, length=n_steps // every)
        return out

    return run


def _zero_crossing_freq(t, y):
    """Angular frequency (rad/s) from the mean spacing of interpolated zero crossings."""
    y = y - 0.5 * (y.max() + y.min())
    s = np.signbit(y)
    k = np.nonzero(s[1:] != s[:-1])[0]
    tz = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])
    assert len(tz) >= 4, "too few oscillations to measure a frequency"
    return math.pi / np.mean(np.diff(tz))


def _flap_inertia(m, idx):
    """I_beta (kg m^2) of blade 0 about its flap hinge: its diagonal mass-matrix entry."""
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    return M[idx.flap_dof[0], idx.flap_dof[0]]


# --------------------------------------------------------------------------- hinged blade


@pytest.fixture(scope="module")
def hinge_stand():
    """Test stand, one hinged 2-blade Gamera rotor at 20 RPM, aero off (rho tiny), no g."""
    sets = ['rotors.0.blade="hinge"', f"rotors.0.hinge.stiffness={K_BETA}",
            'aero.ground_effect="none"', "initial.rotor_speed_fraction=1.0", "env.rho=1e-12",
            "sim.dt=0.005"]
    sim = rollout.make_simulator(_stand(sets))
    return sim, _runner(sim, 2400, 2), sets


def test_flap_frequency_matches_eq_2_26(hinge_stand):
    """Plucked hinged blade, aero off: beta oscillates at lambda_beta per rev,
    lambda_beta^2 = 1 + K_beta / (I_beta Omega^2) (eq. 2.26); three stiffnesses in one
    compiled vmap (K = 0 is the classic 1/rev flap of a centrally hinged blade)."""
    sim, run, _ = hinge_stand
    m, idx = sim.built.mj_model, sim.index
    i_beta = _flap_inertia(m, idx)
    base = sim.default_design()
    scales = jnp.array([0.0, 0.25, 1.0])
    designs = jax.vmap(lambda k: base.replace(stiffness_scale=jnp.array([k])))(scales)
    dq = jnp.zeros(m.nq).at[idx.flap_qpos].set(math.radians(2.0))
    qpos, qvel = jax.vmap(run, in_axes=(0, None))(designs, dq)
    t = (np.arange(qpos.shape[1]) + 1) * 2 * sim.dt
    for k, scale in enumerate(np.asarray(scales)):
        beta = np.asarray(qpos[k][:, idx.flap_qpos[0]])
        omega = np.asarray(qvel[k][:, idx.hub_dof[0]]).mean()
        lam = _zero_crossing_freq(t, beta) / omega
        lam_th = math.sqrt(1 + scale * K_BETA / (i_beta * omega**2))
        err = lam / lam_th - 1
        print(f"K_beta={scale * K_BETA:7.1f}: lambda_beta measured {lam:.5f}, eq. 2.26 "
              f"{lam_th:.5f}, error {err:+.2e}")
        assert abs(err) < FLAP_FREQ_TOL
        # both blades flap alike (the pluck was symmetric) and the hub speed is held
        np.testing.assert_allclose(qpos[k][:, idx.flap_qpos[1]], beta, atol=1e-9)
        assert abs(omega / OMEGA - 1) < 5e-3


@pytest.fixture(scope="module")
def lock_stand(hinge_stand):
    """The same stand with aero on; rho set for a Lock number gamma = 8."""
    sim0, _, sets = hinge_stand
    i_beta = _flap_inertia(sim0.built.mj_model, sim0.index)
    r = sim0.vehicle.rotors[0]
    gamma = 8.0
    rho = float(gamma * i_beta / (r.chord * r.airfoil.cl_alpha * r.radius**4))
    sets = [s for s in sets if not s.startswith("env.rho")] + [f"env.rho={rho!r}"]
    sim = rollout.make_simulator(_stand(sets))
    return sim, _runner(sim, 2400, 2), gamma, i_beta


def test_lock_number_damping_matches_eq_2_33(lock_stand):
    """Aero on: the plucked flap decays with zeta = gamma / (16 lambda_beta) (hover, central
    hinge, eq. 2.33 with the aerodynamic damping gamma/8 beta'), at the undamped frequency
    lambda_beta Omega (a centrally hinged blade in hover has no aerodynamic spring)."""
    sim, run, gamma, i_beta = lock_stand
    idx = sim.index
    dq = jnp.zeros(sim.built.mj_model.nq).at[idx.flap_qpos].set(math.radians(2.0))
    qpos, qvel = run(sim.default_design(), dq)
    beta = np.asarray(qpos[:, idx.flap_qpos[0]])
    omega = float(np.asarray(qvel[:, idx.hub_dof[0]]).mean())
    t = (np.arange(len(beta)) + 1) * 2 * sim.dt
    lam = math.sqrt(1 + K_BETA / (i_beta * omega**2))
    zeta_th = gamma / (16 * lam)
    # the BEMT integrates r^3 by the 10-element midpoint rule: 4 sum(x^3 dx) = 0.995
    x = np.asarray(idx.el_r[: sim.vehicle.rotors[0].n_elements])
    quad = 4 * np.sum(x**3) / len(x)

    def decay(t, b0, a, zeta, wn, ph):
        return b0 + a * np.exp(-zeta * wn * t) * np.cos(wn * math.sqrt(1 - zeta**2) * t + ph)

    p, _ = curve_fit(decay, t, beta, p0=[beta[-1], beta[0] - beta[-1], zeta_th, lam * omega,
                                         0.0])
    zeta, wn = p[2], p[3]
    print(f"gamma={gamma}: zeta fitted {zeta:.5f}, gamma/(16 lambda) {zeta_th:.5f} "
          f"({zeta / zeta_th - 1:+.2%}), with the quadrature factor {quad:.4f}: "
          f"{zeta / (zeta_th * quad) - 1:+.2%}; lambda fitted {wn / omega:.4f} vs {lam:.4f}")
    assert abs(zeta / (zeta_th * quad) - 1) < LOCK_ZETA_TOL
    assert abs(zeta / zeta_th - 1) < LOCK_ZETA_TOL
    assert abs(wn / (lam * omega) - 1) < FLAP_FREQ_TOL
    # the coning equilibrium is up (thrust) and the fit explains the response
    assert p[0] > 0
    assert np.abs(decay(t, *p) - beta).max() < 0.02 * abs(beta[0] - p[0])


# --------------------------------------------------------------------------- elastic chain


def eb_first_flap_frequency(ei, m, length, omega, n_terms=10):
    """First bending frequency (rad/s) of a uniform cantilever rotating about its root
    (Euler-Bernoulli beam, centrifugal tension T(x) = m Omega^2 (L^2 - x^2) / 2), by
    Rayleigh-Ritz with the polynomials (x/L)^k, k = 2 .. n_terms + 1 (exact integrals)."""
    p = np.arange(2, n_terms + 2, dtype=float)
    a, b = p[:, None], p[None, :]
    K = ei / length**3 * a * (a - 1) * b * (b - 1) / (a + b - 3)
    K += m * omega**2 * length / 2 * a * b * (1 / (a + b - 1) - 1 / (a + b + 1))
    M = m * length / (a + b + 1)
    # symmetric-definite solver: M is Hilbert-like (condition ~1e13 at 10 terms), and
    # eig(M^-1 K) lost 2e-5 of the frequency to round-off with numpy 2.4's LAPACK
    return math.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)[0])


def _elastic_stand(n, omega):
    return _stand(['rotors.0.blade="elastic"', f"rotors.0.n_elements={n}",
                   f"rotors.0.elastic.ei_flap={EB_EI}", f"rotors.0.element_mass={EB_M * EB_L / n}",
                   f"rotors.0.radius={EB_L}", "rotors.0.chord=0.2", "env.rho=1e-12",
                   f"powerplant.rpm={omega * 60 / (2 * math.pi)!r}"])


def linearized_modes(m, idx, omega):
    """Eigenvalues (2nv,) and vectors of the MuJoCo model linearised (central differences of
    mj_forward's qacc) about steady rotation at ``omega`` with the blades straight."""
    d = mujoco.MjData(m)
    q0 = m.qpos0.copy()
    v0 = np.zeros(m.nv)
    v0[idx.hub_dof] = omega
    nv, eps = m.nv, 1e-6

    def acc(q, v):
        d.qpos[:], d.qvel[:] = q, v
        mujoco.mj_forward(m, d)
        return d.qacc.copy()

    A = np.zeros((2 * nv, 2 * nv))
    A[:nv, nv:] = np.eye(nv)
    for k in range(nv):
        e = np.zeros(nv)
        e[k] = eps
        A[nv:, k] = (acc(q0 + e, v0) - acc(q0 - e, v0)) / (2 * eps)
        A[nv:, nv + k] = (acc(q0, v0 + e) - acc(q0, v0 - e)) / (2 * eps)
    return np.linalg.eig(A)


def _first_flap(s):
    osc = np.abs(s.imag) > 1e-6
    return np.min(np.abs(s.imag[osc]))


@pytest.mark.parametrize("omega", [0.0, OMEGA])
def test_elastic_chain_converges_to_euler_bernoulli(omega):
    """First flap frequency of the element chain -> the rotating-beam value, O(dr^2)."""
    ref = eb_first_flap_frequency(EB_EI, EB_M, EB_L, omega)
    if omega == 0.0:  # the reference itself: 1.87510^2 sqrt(EI / (m L^4))
        assert ref == pytest.approx(1.875104**2 * math.sqrt(EB_EI / (EB_M * EB_L**4)),
                                    rel=1e-5)
    errs = []
    for n in EB_N:
        b = model.build(_elastic_stand(n, omega))
        s, _ = linearized_modes(b.mj_model, b.index, omega)
        w = _first_flap(s)
        errs.append(w / ref - 1)
        print(f"Omega={omega:.3f} N={n:3d}: first flap {w:.5f} rad/s, EB {ref:.5f}, "
              f"error {errs[-1]:+.3e}")
    errs = np.array(errs)
    assert np.all(errs < 0) and abs(errs[-1]) < 1e-3
    order = np.log2(errs[:-1] / errs[1:])
    print(f"observed order {np.round(order, 2)}")
    assert np.all(order > 1.8)  # second order: springs at the bays' centres


def test_elastic_chain_rotating_stiffening_southwell():
    """omega_1^2 = omega_0^2 + K Omega^2 with Southwell's K ~ 1.19 for the first flap mode of
    a uniform cantilever rotating about its root (Bramwell; K = 1.193 at small Omega)."""
    w0 = eb_first_flap_frequency(EB_EI, EB_M, EB_L, 0.0)
    w1 = eb_first_flap_frequency(EB_EI, EB_M, EB_L, OMEGA)
    k = (w1**2 - w0**2) / OMEGA**2
    assert k == pytest.approx(1.193, rel=0.01)


def test_elastic_chain_simulated_response_matches_linearization():
    """MJX rollout of an 8-element chain at 20 RPM, plucked in its first mode shape:
    the measured frequency equals the linearised one and is near the beam's."""
    n = 8
    v = _elastic_stand(n, OMEGA)
    v = config.load_vehicle("test_stand", overrides=[
        "env.g=0.0", 'rotors.0.blade="elastic"', f"rotors.0.n_elements={n}",
        f"rotors.0.elastic.ei_flap={EB_EI}", f"rotors.0.element_mass={EB_M * EB_L / n}",
        f"rotors.0.radius={EB_L}", "rotors.0.chord=0.2", "env.rho=1e-12",
        "initial.rotor_speed_fraction=1.0", "sim.dt=0.002", 'aero.ground_effect="none"'])
    sim = rollout.make_simulator(v)
    m, idx = sim.built.mj_model, sim.index
    s, vec = linearized_modes(m, idx, OMEGA)
    w_lin = _first_flap(s)
    assert np.max(np.abs(s)) * sim.dt < 1.0  # the stiffest chain mode is resolved by dt
    k = np.argmin(np.where(np.abs(s.imag) > 1e-6, np.abs(s.imag), np.inf))
    shape = np.real(vec[: m.nv, k] / vec[idx.flap_dof[n - 1], k])  # tip joint = 1
    dq = np.zeros(m.nq)
    dq[idx.flap_qpos] = 0.002 * np.tile(shape[idx.flap_dof[:n]], 2)
    qpos, _ = _runner(sim, 2500, 5)(sim.default_design(), jnp.asarray(dq))
    t = (np.arange(qpos.shape[0]) + 1) * 5 * sim.dt
    tip_deflection = np.asarray(qpos[:, idx.flap_qpos[:n]]).sum(1)
    w_sim = _zero_crossing_freq(t, tip_deflection)
    ref = eb_first_flap_frequency(EB_EI, EB_M, EB_L, OMEGA)
    print(f"N={n}: simulated {w_sim:.5f}, linearised {w_lin:.5f}, EB {ref:.5f} rad/s")
    assert w_sim == pytest.approx(w_lin, rel=2e-3)
    assert w_sim == pytest.approx(ref, rel=0.01)


# --------------------------------------------------------------------------- coaxial


@pytest.fixture(scope="module")
def coaxial_sim():
    v = config.load_vehicle("coaxial", overrides=['aero.ground_effect="none"', "sim.duration=2.0"])
    sim = rollout.make_simulator(v)
    return sim, jax.jit(sim.rollout)


def test_coaxial_counter_rotation_cancels_yaw_torque(coaxial_sim):
    """At equal speeds (and no ground effect, so equal aero) the drives' reactions on the
    carrier, -sum(spin_i Q_i) about the axis, cancel to rounding: the carrier does not yaw."""
    sim, f = coaxial_sim
    tr = f(sim.default_design()).to_numpy()
    q = tr["torque"]  # (S, 2) drive torque in each rotor's spin sense
    spin = np.asarray(sim.index.spin)
    net = (q * spin).sum(1)
    scale = np.abs(q).max()
    print(f"coaxial: max |net yaw torque| = {np.abs(net).max():.3e} N m of {scale:.1f} N m "
          f"drive; max |yaw rate| = {np.abs(tr['rates'][:, 2]).max():.3e} rad/s")
    assert scale > 10.0 and np.all(np.isfinite(tr["pos"]))
    assert np.abs(net).max() < COAX_TOL * scale
    np.testing.assert_allclose(tr["omega"][:, 0], tr["omega"][:, 1], rtol=COAX_TOL)
    assert np.abs(tr["rates"][:, 2]).max() < 1e-10
    assert np.abs(tr["euler"][:, 2]).max() < 1e-10


def test_reversing_a_rotor_flips_its_drag_moment():
    """aero_loads on a spinning MuJoCo state: the lower rotor's aerodynamic moment about the
    world vertical flips sign with its spin, same magnitude; counter-rotating rotors cancel."""
    moments = {}
    for spin in (-1, 1):
        v = config.load_vehicle("coaxial", overrides=['aero.ground_effect="none"',
                                                      f"rotors.1.spin={spin}"])
        b = model.build(v)
        m, idx = b.mj_model, b.index
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0
        d.qpos[2] = v.initial.height
        d.qvel[idx.hub_dof] = idx.spin * OMEGA
        mujoco.mj_forward(m, d)
        props = aero.element_props(v, idx)
        xfrc, out = jax.jit(lambda dx, b=b, v=v, props=props: aero.aero_loads(
            b.mjx_model, b.index, props, aero.options(v), dx))(mjx.put_data(m, d))
        xfrc = np.asarray(xfrc)
        rb = idx.rotor_body
        mz = xfrc[rb, 5] + np.cross(d.xipos[rb] - d.xpos[rb], xfrc[rb, :3])[:, 2]
        moments[spin] = mz
        np.testing.assert_allclose(np.asarray(out["aero_torque"]), np.abs(mz), rtol=1e-10)
        assert np.all(np.sign(mz) == -idx.spin)  # drag opposes each rotor's rotation
    np.testing.assert_allclose(moments[1][1], -moments[-1][1], rtol=1e-12)
    np.testing.assert_allclose(moments[1][0], moments[-1][0], rtol=1e-12)
    assert abs(moments[-1].sum()) < 1e-10 * abs(moments[-1][0])  # counter-rotating: cancel
    assert moments[1].sum() == pytest.approx(2 * moments[1][0], rel=1e-12)  # co-rotating: add


# --------------------------------------------------------------------------- Da Vinci III


def test_da_vinci_iii_base_case_diverges():
    """fig. 4.5: the tip-propeller-driven rotor with the rider slung below is unstable.

    The preset is exactly axisymmetric (it would hover in trim forever), so the base case is
    excited by an initial roll of 0.1 deg. What diverges: an oscillation of the carrier's tilt
    (roll and pitch together) that grows with e-folding time tau (fitted to the envelope of
    the tilt between 0.3 and 15 deg), with a growing lateral drift; the yaw rate stays zero
    (free bearing: no reaction torque reaches the carrier about the axis)."""
    v = config.load_vehicle("da_vinci_iii", overrides=["initial.roll_deg=0.1", "sim.duration=16.0"])
    sim = rollout.make_simulator(v)
    tr = jax.jit(sim.rollout)(sim.default_design()).to_numpy()
    t, e = tr["time"], tr["euler"]
    tilt = np.degrees(np.hypot(e[:, 0], e[:, 1]))
    w = int(round(2.0 / v.sim.sample_dt))  # 2 s running max: the envelope
    env = np.array([tilt[max(0, k - w): k + 1].max() for k in range(len(t))])
    sel = (env > 0.3) & (env < 15.0)
    sigma, _ = np.polyfit(t[sel], np.log(env[sel]), 1)
    tau = 1 / sigma
    drift = np.hypot(tr["pos"][:, 0], tr["pos"][:, 1])
    k10 = np.searchsorted(t, 10.0)
    print(f"Da Vinci III: tilt envelope e-folding time {tau:.2f} s (sigma {sigma:.3f} 1/s) "
          f"over t = {t[sel][0]:.1f}..{t[sel][-1]:.1f} s; tilt {tilt[k10]:.2f} deg and drift "
          f"{drift[k10]:.2f} m at 10 s, {tilt[-1]:.1f} deg and {drift[-1]:.1f} m at "
          f"{t[-1]:.0f} s; max |yaw rate| {np.abs(tr['rates'][:, 2]).max():.1e} rad/s")
    assert np.all(tr["finite"])
    assert 0.1 < sigma < 2.0 and sel.sum() > 40  # unstable, a clean exponential window
    assert tilt[-1] > 10.0 and drift[-1] > 1.0
    assert np.abs(tr["rates"][:, 2]).max() < 1e-6
    # until the divergence the tip propellers hold the main rotor near its 0.6283 rad/s
    early = (t > 1.0) & (t < 8.0)  # after the first second's coning transient
    assert np.abs(tr["omega"][early, 0] / 0.6283 - 1).max() < 0.02
    np.testing.assert_allclose(tr["omega"][early, 1:], 372 * 2 * math.pi / 60, rtol=0.01)
