"""Exact linearisation: monodromy by jacfwd against finite differences and nonlinear growth,
and the verdict thresholds.

On the ``shapes.TINY`` Gamera (the session fixture ``tiny`` shares its compiled programs);
the thesis-size baseline verdict is checked by the ``regression`` tier.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hphjax.analysis import linearize, orbit
from hphjax.model import rollout
from hphjax.vehicle import config

# float64 central differences of a smooth 75-step map: truncation + round-off ~1e-7
FD_TOL = 1e-5
# a perturbation of 1e-6 along an eigenvector grows like mu^k to second order in its size
GROWTH_TOL = 1e-3


@pytest.fixture(scope="module")
def fl_case(tiny):
    sim, design = tiny.sim, tiny.design
    fl = linearize.floquet(sim, design)  # the orbit from the hover trim
    phi = tiny.jitted(f"orbit.period_map(sim, design, {fl.steps})",
                      lambda: orbit.period_map(sim, design, fl.steps))
    pm = lambda x: phi(x)[0]  # noqa: E731
    return sim, design, fl, pm


def test_orbit_is_periodic(fl_case):
    sim, _, fl, pm = fl_case
    assert fl.steps == 75 and abs(fl.period - 1.5) < 1e-12  # 2 pi / (2 x 20 RPM)
    assert fl.residual < 1e-9
    x = jnp.asarray(fl.orbit_state)
    r = np.asarray(orbit.difference(sim, pm(x), x))
    keep = ~orbit.neutral_mask(sim)
    assert np.abs(r[keep]).max() < 1e-9
    assert fl.neutral_names == ["x", "y", "yaw_vec", "hub0_azimuth", "hub1_azimuth",
                                "hub2_azimuth", "hub3_azimuth", "pid0_prev_error",
                                "pid1_prev_error", "pid2_prev_error", "pid3_prev_error"]


def test_monodromy_matches_central_differences(fl_case):
    sim, _, fl, pm = fl_case
    x = jnp.asarray(fl.orbit_state)
    y = pm(x)
    n = fl.monodromy.shape[0]
    h = 1e-6
    names = orbit.tangent_names(sim)
    for name in ("z", "roll_vec", "u", "w", "p", "hub0_rate", "pid0_integral"):
        j = names.index(name)
        e = jnp.zeros(n).at[j].set(h)
        fp = orbit.difference(sim, pm(orbit.retract(sim, x, e)), y)
        fm = orbit.difference(sim, pm(orbit.retract(sim, x, -e)), y)
        col = np.asarray((fp - fm) / (2 * h))
        scale = max(np.abs(col).max(), 1.0)
        err = np.abs(col - fl.monodromy[:, j]).max()
        assert err < FD_TOL * scale, (name, err, scale)


def test_multipliers_predict_nonlinear_growth(fl_case):
    """A small perturbation along the slowest decaying real mode shrinks like mu^k."""
    sim, _, fl, pm = fl_case
    keep = ~orbit.neutral_mask(sim)
    Mr = fl.monodromy[np.ix_(keep, keep)]
    w, V = np.linalg.eig(Mr)
    # the heave mode: largest real multiplier clearly inside the circle
    cand = [i for i in range(len(w)) if abs(w[i].imag) < 1e-12 and 0.5 < abs(w[i]) < 0.999]
    i = max(cand, key=lambda k: abs(w[k]))
    v = np.real(V[:, i])
    d = np.zeros(fl.monodromy.shape[0])
    d[keep] = 1e-6 * v / np.abs(v).max()
    x = jnp.asarray(fl.orbit_state)
    ref, pert = x, orbit.retract(sim, x, jnp.asarray(d))
    k = 4
    for _ in range(k):
        ref, pert = pm(ref), pm(pert)
    grown = np.asarray(orbit.difference(sim, pert, ref))[keep]
    ratio = np.dot(grown, d[keep]) / np.dot(d[keep], d[keep])
    assert abs(ratio - w[i].real ** k) < GROWTH_TOL * abs(w[i].real ** k)


def test_verdict_thresholds():
    """linearize.verdict is relative to the unit circle with a neutral band of NEUTRAL_TOL
    on either side: above it unstable, below it stable, inside it neutral."""
    tol = orbit.NEUTRAL_TOL
    assert linearize.verdict(np.array([0.5, 1.01])) == "unstable"
    assert linearize.verdict(np.array([0.5, 1.0])) == "neutral"
    assert linearize.verdict(np.array([0.5, 1.0 + 0.5 * tol])) == "neutral"
    assert linearize.verdict(np.array([0.5, 1.0 - 0.5 * tol])) == "neutral"
    assert linearize.verdict(np.array([0.5, 1.0 + 2 * tol])) == "unstable"
    assert linearize.verdict(np.array([0.5, 1.0 - 2 * tol])) == "stable"


def test_orbit_verdict_is_relative_to_the_unit_circle(tiny, fl_case):
    """The orbit solver's verdict agrees with linearize.verdict of its multipliers: the
    baseline is stable just inside the circle, -2 deg dihedral is unstable."""
    tol = orbit.NEUTRAL_TOL
    _, design, fl, _ = fl_case
    a = np.sort(np.abs(fl.multipliers))[::-1]
    assert fl.verdict == "stable" and 0.9 < a[0] < 1.0 - tol
    assert linearize.verdict(fl.multipliers) == fl.verdict
    r = tiny.floquet(design.replace(dihedral=design.dihedral - np.deg2rad(2.0)))
    assert float(r.radius) > 1.0 + tol and float(r.residual) < 1e-9
    assert orbit.VERDICTS[int(r.verdict)] == "unstable"
    assert linearize.verdict(np.asarray(r.multipliers)) == "unstable"


@pytest.mark.regression
def test_baseline_verdict_matches_thesis():
    """Thesis ch. 4: the Gamera baseline is stable with eigenvalues just inside the circle."""
    v = config.load_vehicle("gamera", overrides=["sim.dt=0.01", "ground.enabled=false",
                                                 "sim.sample_dt=0.01"])
    fl = linearize.floquet(rollout.make_simulator(v))
    a = np.sort(np.abs(fl.multipliers))[::-1]
    assert fl.verdict == "stable" and 0.9 < a[0] < 1.0
    assert linearize.verdict(np.array([0.5, 1.01])) == "unstable"
    assert linearize.verdict(np.array([0.5, 1.0])) == "neutral"


def test_quaternion_integration_gradient_at_rest():
    """integrate_qpos == MuJoCo C's mj_integratePos, with the right gradient at omega = 0.

    MJX's own quat_integrate has a zero gradient for |omega| < 1e-8 (see hphjax.model.integrate).
    """
    import mujoco

    from hphjax.model.integrate import integrate_qpos

    m = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><freejoint/><geom size='.1'/>"
        "<body pos='1 0 0'><joint type='hinge'/><geom size='.1'/></body></body>"
        "</worldbody></mujoco>")
    rng = np.random.default_rng(0)
    q0 = rng.normal(size=m.nq)
    q0[3:7] /= np.linalg.norm(q0[3:7])
    for v in (rng.normal(size=m.nv), np.zeros(m.nv)):
        qc = q0.copy()
        mujoco.mj_integratePos(m, qc, v, 0.01)
        np.testing.assert_allclose(integrate_qpos(m, jnp.asarray(q0), jnp.asarray(v), 0.01), qc,
                                   atol=1e-14)
    jac = jax.jacfwd(lambda v: integrate_qpos(m, jnp.asarray(q0), v, 0.01))(jnp.zeros(m.nv))
    h = 1e-6
    fd = np.stack([(integrate_qpos(m, jnp.asarray(q0), jnp.eye(m.nv)[k] * h, 0.01)
                    - integrate_qpos(m, jnp.asarray(q0), -jnp.eye(m.nv)[k] * h, 0.01)) / (2 * h)
                   for k in range(m.nv)], axis=1)
    np.testing.assert_allclose(jac, fd, atol=1e-9)
    assert np.abs(np.asarray(jac)[3:7, 3:6]).max() > 1e-3  # dt/2 q x omega: not zero


def test_undriven_rotor_pid_integral_is_neutral():
    """Da Vinci III: the main rotor turns on a free bearing (driven = false); the integral of
    its unregulated speed error never feeds back, so every Floquet path holds it out (the
    driven tip propellers keep theirs)."""
    v = config.load_vehicle(preset="da_vinci_iii")
    sim = rollout.make_simulator(v)
    np.testing.assert_array_equal(sim.index.driven_mask(), [False, True, True])
    names = np.array(orbit.tangent_names(sim))
    held = set(names[orbit.neutral_mask(sim)])
    assert "pid0_integral" in held
    assert "pid1_integral" not in held and "pid2_integral" not in held
