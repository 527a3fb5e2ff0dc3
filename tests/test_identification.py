"""Identification from designed excitation against systems with known eigenvalues.

Independent references: linear systems with analytic eigenvalues (diagonal blocks, a
rotation pair), a periodic system whose monodromy matrix is a product of known matrices
(the exact Floquet multipliers), and for the sweeps of the TINY Gamera (``shapes.TINY``)
the exact Floquet exponents of the same cells (the orbit solver and the jacfwd monodromy).
The full-size Da Vinci III and Gamera cases are in the ``regression`` tier.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_run import run_cli
from shapes import TINY, cli_sets

from hphjax import sweep
from hphjax.analysis import excitation, identification, orbit, stability, sysid, sysid_metrics
from hphjax.analysis.excitation import Excitation
from hphjax.analysis.identification import IdentifyOptions
from hphjax.model import api, rollout
from hphjax.sweep.grid import apply_values
from hphjax.vehicle import config

DT = 0.5
# eigenvalues: an unstable real mode 1.04, a stable pair 0.8 e^{+-0.6 i}
Z_TRUE = np.array([1.04, 0.8 * np.exp(0.6j), 0.8 * np.exp(-0.6j)])


def _system(seed=0):
    rng = np.random.default_rng(seed)
    r, th = 0.8, 0.6
    A0 = np.array([[1.04, 0, 0], [0, r * np.cos(th), -r * np.sin(th)],
                   [0, r * np.sin(th), r * np.cos(th)]])
    P = rng.normal(size=(3, 3)) + 3 * np.eye(3)
    A = P @ A0 @ np.linalg.inv(P)
    B = rng.normal(size=(3, 2))
    C = rng.normal(size=(4, 3))
    D = 0.1 * rng.normal(size=(4, 2))
    return A, B, C, D


def _records(A, B, C, D, R=5, S=40, seed=1):
    rng = np.random.default_rng(seed)
    u = np.where(rng.random((R, S, B.shape[1])) < 0.5, -1.0, 1.0)
    y = np.zeros((R, S, C.shape[0]))
    for r in range(R):
        x = np.zeros(A.shape[0])
        for k in range(S):
            y[r, k] = C @ x + D @ u[r, k]
            x = A @ x + B @ u[r, k]
    return u, y


OPTS = identification.IdentifyOptions(max_order=4, block_rows=3)


@pytest.fixture(scope="module")
def data():
    return _records(*_system())


@pytest.fixture(scope="module")
def ident(data):
    u, y = data
    return identification.identify_excited(u, y, DT, OPTS)


def _close_sets(a, b, tol):
    a, b = np.sort_complex(np.asarray(a)), np.sort_complex(np.asarray(b))
    return np.max(np.abs(a - b)) < tol


def test_multi_record_n4sid_recovers_analytic_eigenvalues(data):
    u, y = data
    ss = sysid.n4sid(u, y, order=3, block_rows=3)
    assert _close_sets(np.linalg.eigvals(np.asarray(ss.A)), Z_TRUE, 1e-8)
    # the true model predicts a record exactly
    A, B, C, D = _system()
    true = sysid.StateSpace(*(jnp.asarray(x) for x in (A, B, C, D)), jnp.zeros(1))
    assert float(sysid_metrics.prediction_error(true, u[0], y[0])) < 1e-20
    # the order from the singular-value gap (noise-free data: ~30 decades after s_3)
    assert sysid.select_order(u, y, block_rows=3, max_order=4) == 3


def test_identify_excited_order_exponents_and_verdict(ident):
    r = ident
    assert int(r["order_id"]) == 3  # held-out error: order 3 is the first within 5 % of best
    s_true = np.log(Z_TRUE) / DT
    s = np.asarray(r["s_id"])
    assert _close_sets(s[np.isfinite(s)], s_true, 1e-7)
    assert abs(float(r["sigma_id"]) - np.log(1.04) / DT) < 1e-8
    assert int(r["verdict_id"]) == 2  # unstable, band above zero
    assert float(r["sigma_lo"]) > 0
    assert np.isnan(np.asarray(r["z_id"])[3])  # padding beyond the order
    # mode matching against the exact exponents
    matched, dist, _ = stability.match_exponents(s, s_true)
    assert np.nanmax(dist) < 1e-7
    rows = stability.modes_matched(s, s_true, np.asarray(r["dominant_id"]))
    assert len(rows) == 2 and rows[0]["growth_per_s"] > 0 and rows[1]["freq_hz"] > 0


def test_identify_excited_batch_size_does_not_change_the_answer(data, ident):
    u, y = data
    A, B, C, D = _system(seed=3)
    u2, y2 = _records(A, B, C, D, seed=4)
    both = identification.identify_excited(np.stack([u, u2]), np.stack([y, y2]), DT, OPTS)
    assert abs(float(both["rho_id"][0]) - float(ident["rho_id"])) < 1e-10
    assert int(both["order_id"][1]) == 3


def test_sensor_noise_one_percent_keeps_the_verdict(data):
    u, y = data
    r = identification.identify_excited(u, y, DT, dataclasses.replace(OPTS, noise=0.01))
    assert int(r["verdict_id"]) == 2
    assert abs(float(r["sigma_id"]) - np.log(1.04) / DT) < 0.1 * np.log(1.04) / DT


def test_sensor_noise_does_not_depend_on_the_batch(data):
    """A cell's noisy answer is the same alone and in a batch (its noise draw is its own
    shape's, not a slice of the batch's), at either position."""
    u, y = data
    A, B, C, D = _system(seed=3)
    u2, y2 = _records(A, B, C, D, seed=4)
    opts = dataclasses.replace(OPTS, noise=0.01)
    alone = [identification.identify_excited(uu, yy, DT, opts) for uu, yy in ((u, y), (u2, y2))]
    both = identification.identify_excited(np.stack([u2, u]), np.stack([y2, y]), DT, opts)
    for k, i in ((0, 1), (1, 0)):
        assert abs(float(both["rho_id"][i]) - float(alone[k]["rho_id"])) < 1e-10
        assert int(both["order_id"][i]) == int(alone[k]["order_id"])
    assert float(alone[0]["rho_id"]) != float(identification.identify_excited(
        u, y, DT, OPTS)["rho_id"])  # the noise is there


def test_stroboscopic_sampling_of_a_periodic_system_gives_the_floquet_multipliers():
    """x_{k+1} = A_{k mod q} x_k + B_{k mod q} u, input held per period: sampled once per
    period at any phase, the identified z are eig(A_{q-1} ... A_0) (the monodromy)."""
    rng = np.random.default_rng(5)
    q, n = 4, 2
    As = [np.eye(n) + 0.3 * rng.normal(size=(n, n)) for _ in range(q)]
    As = [a / (1.1 * np.max(np.abs(np.linalg.eigvals(a)))) for a in As]
    Bs = [rng.normal(size=(n, 2)) for _ in range(q)]
    C = rng.normal(size=(3, n))
    M = np.linalg.multi_dot(As[::-1])
    mu = np.linalg.eigvals(M)
    R, P = 4, 30
    u = np.where(rng.random((R, P, 2)) < 0.5, -1.0, 1.0)
    y = np.zeros((R, P * q, 3))
    for r in range(R):
        x = np.zeros(n)
        for k in range(P * q):
            x = As[k % q] @ x + Bs[k % q] @ u[r, k // q]
            y[r, k] = C @ x  # sample at the end of sub-step k
    uq = np.repeat(u, q, axis=1)
    for phase in (q - 1, 1):
        opts = identification.IdentifyOptions(max_order=3, block_rows=3, samples_per_period=q,
                                              phase=phase)
        r = identification.identify_excited(uq, y, DT / q, opts)
        z = np.asarray(r["z_id"])
        assert _close_sets(z[np.isfinite(z)], mu, 1e-7), (phase, z, mu)
        assert abs(float(r["dt_id"]) - DT) < 1e-15


def _periodic_records(rng, q, n, m, l, h, R, P):
    """A periodic system x_{s+1} = A_s x_s + B_s u_s (s mod q), y_s = C_s x_{s+1} + D_s u_s,
    inputs held over h sub-steps, every record from x = 0; returns u, y and the exact
    multipliers eig(A_{q-1} ... A_0)."""
    As = [np.eye(n) + 0.4 * rng.normal(size=(n, n)) for _ in range(q)]
    As = [a / (0.9 * np.max(np.abs(np.linalg.eigvals(a)))) for a in As]
    Bs = [rng.normal(size=(n, m)) for _ in range(q)]
    Cs = [rng.normal(size=(l, n)) for _ in range(q)]
    Ds = [0.1 * rng.normal(size=(l, m)) for _ in range(q)]
    mu = np.linalg.eigvals(np.linalg.multi_dot(As[::-1]))
    u = np.repeat(np.where(rng.random((R, P * q // h, m)) < 0.5, -1.0, 1.0), h, axis=1)
    y = np.zeros((R, P * q, l))
    for r in range(R):
        x = np.zeros(n)
        for s in range(P * q):
            x = As[s % q] @ x + Bs[s % q] @ u[r, s]
            y[r, s] = Cs[s % q] @ x + Ds[s % q] @ u[r, s]
    return u, y, mu


def test_lifted_identification_of_a_periodic_system_gives_the_floquet_multipliers():
    """The input changes within the period (held over q / h = 2 sub-intervals) and the
    outputs of every sub-step are used: the system is not LTI at dt = T / q, nor is its
    once-per-period sampling with such inputs; the lifted system (step 3') is exactly LTI
    and its identified z are the monodromy's eigenvalues, from records only 4 periods long
    (an unstable multiplier included)."""
    rng = np.random.default_rng(7)
    q, n, m, l, h = 4, 3, 2, 2, 2
    u, y, mu = _periodic_records(rng, q, n, m, l, h, R=8, P=4)
    assert np.max(np.abs(mu)) > 1.0 and np.min(np.abs(mu)) < 1.0, mu  # both kinds in it
    opts = identification.IdentifyOptions(max_order=5, samples_per_period=q, hold=h,
                                          lifted=True)
    r = identification.identify_excited(u, y, DT / q, opts)
    assert int(r["order_id"]) == n
    z = np.asarray(r["z_id"])
    assert _close_sets(z[np.isfinite(z)], mu, 1e-8), (z, mu)
    assert abs(float(r["dt_id"]) - DT) < 1e-15
    sig = np.log(np.max(np.abs(mu))) / DT
    assert abs(float(r["sigma_id"]) - sig) < 1e-8
    assert float(r["sigma_lo"]) <= float(r["sigma_id"]) <= float(r["sigma_hi"])
    assert int(r["verdict_id"]) == 2  # unstable, band above zero
    # the same records fitted as an LTI system at T / q do not give the multipliers
    lti = identification.IdentifyOptions(max_order=5, samples_per_period=q,
                                         stroboscopic=False)
    r2 = identification.identify_excited(u, y, DT / q, lti)
    assert abs(float(r2["sigma_id"]) - sig) > 1e-3 * abs(sig)
    # batched (cells axis) gives the same answer
    rb = identification.identify_excited(np.stack([u, u]), np.stack([y, y]), DT / q, opts)
    assert np.allclose(np.asarray(rb["sigma_id"]), float(r["sigma_id"]), rtol=0, atol=1e-12)


def test_lifted_identified_radius_and_its_derivative_are_exact():
    """`identified_radius` with ``lifted`` (traced): for A_s -> (1 + e) A_s the monodromy is
    (1 + e)^q M, so rho(e) = (1 + e)^q rho(0) and d rho / d e = q rho(0) at e = 0."""
    rng = np.random.default_rng(9)
    q, n, m, l, h, R, P = 4, 3, 2, 2, 2, 8, 4
    As = [np.eye(n) + 0.4 * rng.normal(size=(n, n)) for _ in range(q)]
    As = [a / (0.9 * np.max(np.abs(np.linalg.eigvals(a)))) for a in As]
    Bs = [rng.normal(size=(n, m)) for _ in range(q)]
    Cs = [rng.normal(size=(l, n)) for _ in range(q)]
    u = np.repeat(np.where(rng.random((R, P * q // h, m)) < 0.5, -1.0, 1.0), h, axis=1)
    rho0 = np.max(np.abs(np.linalg.eigvals(np.linalg.multi_dot(As[::-1]))))

    def records(e):
        x, ys = jnp.zeros((R, n)), []
        for s in range(P * q):
            x = x @ ((1 + e) * As[s % q]).T + u[:, s] @ Bs[s % q].T
            ys.append(x @ Cs[s % q].T)
        return jnp.stack(ys, axis=1)

    opts = identification.IdentifyOptions(samples_per_period=q, hold=h, lifted=True)
    rad = jax.jit(lambda e: identification.identified_radius(u, records(e), DT / q, n, opts))
    assert abs(float(rad(0.0)) - rho0) < 1e-9
    assert abs(float(jax.jacfwd(rad)(0.0)) - q * rho0) < 1e-7 * q * rho0


def test_lifted_identification_refuses_too_few_records_or_periods():
    rng = np.random.default_rng(8)
    u, y, _ = _periodic_records(rng, 4, 2, 2, 2, 2, R=4, P=4)
    opts = identification.IdentifyOptions(max_order=3, samples_per_period=4, hold=2,
                                          lifted=True)
    with pytest.raises(ValueError, match=r"^records=4 is invalid: allowed "
                                         r">= \(q/hold\) m \+ 1 = 5 "):
        identification.identify_excited(u, y, DT / 4, opts)  # 4 records < 2 * 2 + 1
    u, y, _ = _periodic_records(rng, 4, 2, 2, 2, 2, R=6, P=2)
    with pytest.raises(ValueError, match=r"^periods=2 is invalid: allowed >= 3 per record"):
        identification.identify_excited(u, y, DT / 4, opts)
    with pytest.raises(ValueError, match=r"^hold=3 is invalid: allowed a divisor of "
                                         r"samples_per_period=4"):
        identification.identify_excited(u, y, DT / 4, dataclasses.replace(opts, hold=3))


@pytest.mark.regression  # full size: Da Vinci III rollout, orbit + Floquet, 48 records
def test_sweep_lifted_identification_of_the_da_vinci_matches_floquet(tmp_path):
    """The strongly unstable, strongly periodic Da Vinci III (a 5 s period, 500 steps of
    0.01 s; growth 12-65x per period): records of 3 periods from the periodic orbit, the input held
    over quarter periods, the lifted identification; its growth rate equals the exact
    Floquet exponent of the same cells (the monodromy by jacfwd in the same sweep) to 1 %,
    and the verdict is unstable with the band above zero."""
    v = config.load_vehicle(preset="da_vinci_iii", overrides=["ground.enabled=false", "sim.dt=0.01",
                                                              "sim.duration=12"])
    an = sweep.Analysis(t_start=1.0, thumb_samples=0, floquet=sweep.FloquetOptions(),
                        excitation=Excitation(periods=3, samples_per_period=20, hold=5,
                                              records=24, start="orbit", amplitude=1e-10),
                        identify=IdentifyOptions(lifted=True))
    res = sweep.run_sweep(v, sweep.make_grid(["carrier_z_m=-1:1:2"]), tmp_path / "s", an, batch=2)
    a = res.arrays
    exact = np.asarray(a["sigma_fl"], float)
    assert np.all(exact > 0.1), exact
    assert np.allclose(a["sigma_xid"], exact, rtol=1e-2, atol=0), (a["sigma_xid"], exact)
    assert np.all(a["verdict_xid"] == 2) and np.all(a["sigma_lo_xid"] > 0)
    assert np.allclose(a["dt_xid"], 5.0), a["dt_xid"]  # one period


# the TINY Gamera over 8 s: the sweep's free-response identification (order 3, from 1 s)
# needs 167 samples, TINY's 6 s at 40 ms hold 126
EXCITED_SETS = [*TINY, "sim.duration=8"]
# from a level start and from 5 deg roll; at each, level, +1 deg dihedral (stable; in one
# device step, in other lanes than in the sharded run below) and -4.5 deg (unstable)
EXCITED_GRID = ["roll_deg=0,5", "dihedral_deg=0,1,-4.5"]


@pytest.fixture(scope="module")
def excited_sweep(tmp_path_factory):
    """The TINY Gamera at 0, +1 and -4.5 deg dihedral, each from a level start and from
    5 deg roll, `Analysis(excitation=Excitation(), floquet=FloquetOptions())` (the default
    experiment), one
    device, 2 cells per step (the level start's 0 and +1 deg cells together): (analysis,
    result)."""
    v = config.load_vehicle(preset="gamera", overrides=EXCITED_SETS)
    an = sweep.Analysis(t_start=1.0, thumb_samples=0, excitation=Excitation(),
                        floquet=sweep.FloquetOptions())
    res = sweep.run_sweep(v, sweep.make_grid(EXCITED_GRID), tmp_path_factory.mktemp("xs") / "s",
                          an, batch=2)
    return an, res


def _level(res) -> dict:
    """The level start's cells (dihedral 0, +1, -4.5 deg) of the excited sweep's arrays."""
    shape = tuple(res.meta["shape"])
    return {k: (v[0] if not k.startswith("coord:") and v.shape[:2] == shape else v)
            for k, v in res.arrays.items()}


def test_sweep_stores_the_excited_identification(excited_sweep):
    """Analysis(excitation=Excitation()), the default experiment (4 channels, 4 records of 30 rotor
    periods, orders 1..12): the *_xid fields land in the store with the declared shapes, and
    the identified growth rate of the level and +1 deg Gamera (stable) and of the -4.5 deg
    one (unstable) equals the exact Floquet exponent ln max|mu| / T of the same cells
    (independent: the monodromy by jacfwd, the sweep's Floquet stage).

    (At full size a reduced experiment - 2 channels, order <= 4 - is not enough: the
    records' singular values show 10-12 states, the order-1 fit leaves 50 % held-out error
    and the band straddles zero: verdict "uncertain".)"""
    an, res = excited_sweep
    a = _level(res)
    for k in ("sigma_xid", "verdict_xid", "s_xid", "order_xid", "exc_u", "exc_y",
              "s_xid_match"):
        assert k in a
    assert a["exc_u"].shape[1:] == (an.excitation.records, an.excitation.periods, 4)
    assert a["s_xid"].shape[1:] == (an.identify.max_order,)
    np.testing.assert_array_equal(a["coord:dihedral_deg"], [0, 1, -4.5])
    exact = np.log(np.max(np.abs(a["floquet_mu"]), axis=-1)) / a["dt_xid"]
    assert np.all(exact[:2] < 0)  # the level and +1 deg cells
    assert np.all(a["verdict_xid"][:2] == 0), a["verdict_xid"]
    assert exact[2] > 0 and a["verdict_xid"][2] == 2, (exact, a["verdict_xid"])
    np.testing.assert_allclose(a["sigma_xid"], exact, rtol=5e-3)
    assert np.all(a["sigma_lo_xid"] <= a["sigma_xid"])
    assert np.all(a["sigma_xid"] <= a["sigma_hi_xid"])


def test_sweep_excited_identification_does_not_depend_on_sharding(excited_sweep, tmp_path):
    """Reproducibility: the level and +1 deg cells through the CLI in a fresh process, in a
    3-cell grid (-1, 0, 1 deg) sharded 2 per device over 2 forced host devices, so that they
    run on different devices beside other lanes than in the 1-device run, and without the
    Floquet stage (another compiled program end to end): the identified radius agrees with
    the 1-device run above to 1e-6, the growth rate to 1e-6 1/s, the order and the verdict
    exactly."""
    out = tmp_path / "sharded"
    args = ["--preset", "gamera", *cli_sets(EXCITED_SETS), "--grid", "dihedral_deg=-1:1:3",
            "--t-start", "1", "--thumbs", "0", "--excite", "--batch", "2", "--host-devices",
            "2", "--no-plot", "--json", "--out", str(out)]
    r = run_cli("sweep", *args, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "2 per device x 2 devices" in r.stderr
    sharded = sweep.load(out)
    assert sharded.meta["timing"]["local_devices"] == 2
    assert "floquet_mu" not in sharded.arrays  # not the same program as the reference
    ref = {k: v[:2] for k, v in _level(excited_sweep[1]).items()}  # the 0 and +1 deg cells
    a = {k: v[1:] for k, v in sharded.arrays.items()}
    np.testing.assert_allclose(a["coord:dihedral_deg"], ref["coord:dihedral_deg"], atol=1e-12)
    assert np.all(np.isfinite(a["rho_xid"]))
    np.testing.assert_allclose(a["rho_xid"], ref["rho_xid"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(a["sigma_xid"], ref["sigma_xid"], rtol=0, atol=1e-6)
    np.testing.assert_array_equal(a["order_xid"], ref["order_xid"])
    np.testing.assert_array_equal(a["verdict_xid"], ref["verdict_xid"])


def test_sweep_floquet_cells(tiny, excited_sweep):
    """The sweep's Floquet stage: multipliers per cell; the exact spectrum belongs to the
    hover orbit, so it does not change along the initial-roll axis, while the thesis's
    identified one does; and it is the public API's (``hphjax.floquet`` of the same vehicle,
    the session's TINY program) to Newton's tolerance."""
    _, res = excited_sweep
    a = res.arrays
    assert res.meta["dims"] == ["roll_deg", "dihedral_deg"]
    assert a["floquet_mu"].shape[:2] == (2, 3) and a["floquet_mu"].dtype == np.complex128
    np.testing.assert_array_equal(a["floquet_mu"][0], a["floquet_mu"][1])
    assert np.all(a["rho_id"][0] != a["rho_id"][1])
    assert np.all(np.isfinite(a["rho_fl"]))
    v = config.load_vehicle(preset="gamera", overrides=EXCITED_SETS)
    dt, dt_sample = v.sim.dt, v.sim.sample_dt
    assert (dt, dt_sample) == (0.02, 0.04)
    np.testing.assert_allclose(a["rho_fl_per_sample"],
                               a["rho_fl"] ** (dt_sample / (res.meta["floquet_steps"] * dt)))
    assert res.meta["floquet_steps"] == 75  # 2 pi / (2 x 20 rpm) = 1.5 s at dt = 0.02 s
    ref = np.sort(np.abs(np.asarray(tiny.floquet(tiny.design).multipliers)))[::-1]
    np.testing.assert_allclose(np.sort(np.abs(a["floquet_mu"][0, 0]))[::-1], ref, atol=1e-10)


def _pair_parts(sim, base, raw, N):
    """The raw experiment at -4.5 deg dihedral, amplitude +1, -1 and 0: (input of the +u
    rollout, odd part (y(+u) - y(-u)) / 2, excited minus reference y(u) - y(0), even part
    (y(+u) + y(-u)) / 2 - y(0))."""
    d = apply_values(sim, base, ("dihedral_deg",), jnp.array([-4.5]))
    f = jax.jit(jax.vmap(lambda s: excitation.excite(sim, d, raw, N, s)))
    u, y = (np.asarray(x) for x in f(jnp.array([1.0, -1.0, 0.0])))
    return u[0], 0.5 * (y[0] - y[1]), y[0] - y[2], 0.5 * (y[0] + y[1]) - y[2]


def _check_pairs(exact, s_odd, s_ref, odd, even, P, T):
    """The odd part identified within 1e-3 of the exact exponent; excited minus reference
    taken for the quadratic mode (> 1.5x); the even part O(a^2) and growing at about 2x.
    P: samples (periods) per record; T: the period (s)."""
    assert abs(s_odd - exact) < 1e-3 * exact, (s_odd, exact)
    assert s_ref > 1.5 * exact, (s_ref, exact)  # the quadratic mode at ~2 sigma
    # the even part is O(a^2): tiny next to the odd part, and it grows at about 2 sigma
    assert np.max(np.abs(even)) < 1e-4 * np.max(np.abs(odd))
    late = slice(2 * P // 3, P)
    g = np.polyfit(np.arange(P)[late] * T, np.log(np.max(np.abs(even[..., late, :]),
                                                         axis=(0, 2))), 1)[0]
    assert 1.6 * exact < g < 2.4 * exact, (g, exact)


def test_pairs_remove_the_quadratic_mode_of_an_unstable_tiny_gamera(tiny, excited_sweep):
    """The TINY Gamera at -4.5 deg dihedral (unstable): its exact Floquet exponent
    ln max|mu| / T is that cell's of the excited sweep (its Floquet stage: the orbit solver
    and the jacfwd monodromy). From the same +u / -u / unexcited rollouts: the odd part
    (y(+u) - y(-u)) / 2 (`Excitation.paired`, the default) is identified within 1e-3 of it;
    excited minus reference keeps the O(a^2) response (heave quadratic in roll and pitch),
    which grows at twice the rate and is taken for the least-stable mode, and the even part
    (y(+u) + y(-u)) / 2 - y(0) is that quadratic response: its fitted exponent is about 2x."""
    an, res = excited_sweep
    a = _level(res)
    k = int(np.argmin(np.abs(a["coord:dihedral_deg"] + 4.5)))
    assert a["coord:dihedral_deg"][k] == -4.5
    sim, base = tiny.sim, tiny.design
    N = orbit.period_steps(sim, base)
    T = N * sim.dt
    exact = float(np.log(np.max(np.abs(a["floquet_mu"][k]))) / T)
    assert exact > 0, exact
    opts = an.identify_options()
    raw = dataclasses.replace(an.excitation, paired=False, reference=False)
    u, odd, minus_ref, even = _pair_parts(sim, base, raw, N)
    # both as the two cells of a step of the excited sweep (its compiled identification)
    r = identification.identify_excited(np.stack([u, u]), np.stack([odd, minus_ref]), T, opts)
    s_odd, s_ref = (float(x) for x in np.asarray(r["sigma_id"]))
    _check_pairs(exact, s_odd, s_ref, odd, even, raw.periods, T)


@pytest.mark.regression  # the full-size Gamera's exponent, pinned from an H200 run
def test_pairs_remove_the_quadratic_mode_of_an_unstable_gamera():
    """Gamera at -4.5 deg dihedral (unstable): the exact Floquet exponent ln max|mu| / T is
    0.17456 /s (experiments/results/thesis_studies_gamera_h200.json, the orbit solver and
    jacfwd monodromy on an H200). From the same +u / -u / unexcited rollouts: the odd part
    (y(+u) - y(-u)) / 2 (`Excitation.paired`, the default) is identified within 1e-3 of it;
    excited minus reference keeps the O(a^2) response (heave quadratic in roll and pitch),
    which grows at twice the rate and is taken for the least-stable mode, and the even part
    (y(+u) + y(-u)) / 2 - y(0) is that quadratic response: its fitted exponent is about 2x."""
    api.configure(True)
    res = Path(__file__).resolve().parents[1] / "experiments/results"
    fine = json.loads((res / "thesis_studies_gamera_h200.json").read_text())[
        "studies"]["gamera_dihedral"]["grids"]["fine"]
    k = int(np.argmin(np.abs(np.asarray(fine["values"]) + 4.5)))
    exact = float(fine["sigma_fl"][k])
    assert abs(exact - 0.17456) < 1e-5
    v = config.load_vehicle(preset="gamera", overrides=["ground.enabled=false"])
    sim = rollout.make_simulator(v)
    base = sim.default_design()
    an = sweep.Analysis(excitation=Excitation())
    opts = an.identify_options()
    raw = dataclasses.replace(an.excitation, paired=False, reference=False)
    N = orbit.period_steps(sim, base)
    T = N * sim.dt
    u, odd, minus_ref, even = _pair_parts(sim, base, raw, N)
    s_odd = float(identification.identify_excited(u, odd, T, opts)["sigma_id"])
    s_ref = float(identification.identify_excited(u, minus_ref, T, opts)["sigma_id"])
    _check_pairs(exact, s_odd, s_ref, odd, even, raw.periods, T)


def test_thesis_io_is_the_channel_matrices_of_a_hand_built_reference():
    """`thesis_io` against numpy: u = torque, y = [vel, pos, rates] over the window and the
    static subsets, round-off channels (std <= NOISE_FLOOR) zeroed; the same under jit and
    vmap, and differentiable (a zeroed channel has zero derivative, the others one)."""
    rng = np.random.default_rng(0)
    S = 50
    tr = {"torque": rng.normal(size=(S, 4)), "vel": rng.normal(size=(S, 3)),
          "pos": rng.normal(size=(S, 3)), "rates": rng.normal(size=(S, 3))}
    tr["pos"][:, 0] = 3.0 + 1e-16 * rng.normal(size=S)  # constant + round-off: floored
    tr["rates"][:, 2] = 1e-17 * rng.normal(size=S)
    y_ref = np.concatenate([tr["vel"], tr["pos"], tr["rates"]], axis=1)[10:40]
    y_ref[:, [3, 8]] = 0.0
    u, y = identification.thesis_io(tr, (10, 40))
    np.testing.assert_array_equal(np.asarray(u), tr["torque"][10:40])
    np.testing.assert_array_equal(np.asarray(y), y_ref)
    u2, y2 = identification.thesis_io(tr, slice(10, 40), inputs=[1, 3], outputs=[2, 3, 8])
    np.testing.assert_array_equal(np.asarray(u2), tr["torque"][10:40, [1, 3]])
    np.testing.assert_array_equal(np.asarray(y2), y_ref[:, [2, 3, 8]])
    jt = {k: jnp.asarray(v) for k, v in tr.items()}
    yj = jax.jit(lambda t: identification.thesis_io(t, (10, 40))[1])(jt)
    np.testing.assert_array_equal(np.asarray(yj), y_ref)
    yv = jax.vmap(lambda t: identification.thesis_io(t, (10, 40))[1])(
        jax.tree.map(lambda a: jnp.stack([a, a]), jt))
    np.testing.assert_array_equal(np.asarray(yv[1]), y_ref)
    g = jax.grad(lambda t: jnp.sum(identification.thesis_io(t, (10, 40))[1]))(jt)
    np.testing.assert_array_equal(np.asarray(g["pos"])[10:40], [[0.0, 1.0, 1.0]] * 30)
    np.testing.assert_array_equal(np.asarray(g["rates"])[10:40], [[1.0, 1.0, 0.0]] * 30)
    assert np.all(np.asarray(g["vel"])[:10] == 0.0)  # outside the window


def test_active_channels_keep_one_of_each_duplicate_and_the_moving_outputs():
    """Inputs [a, a, b, a (1 + 1e-12 noise), a + b, constant]: Gram-Schmidt keeps a and b
    only (a duplicate, a near duplicate, a combination and a constant dropped); outputs at
    round-off are dropped."""
    rng = np.random.default_rng(1)
    S = 200
    a, b = rng.normal(size=S), rng.normal(size=S)
    u = np.column_stack([a, a, b, a * (1 + 1e-12 * rng.normal(size=S)), a + b,
                         np.full(S, 2.0)])
    y = np.column_stack([rng.normal(size=S), 1e-15 * rng.normal(size=S), 4.0 + 0 * a,
                         1e-3 * rng.normal(size=S)])
    assert identification.active_channels(u, y) == ((0, 2), (0, 3))
    with pytest.raises(ValueError, match="no excited"):
        identification.active_channels(u, 1e-15 * y)


@pytest.mark.parametrize("rel", [0.0, 1e-13])
def test_thesis_identify_of_a_symmetric_flight_fits_the_moving_channels_only(rel):
    """A known 2-state system driven through 4 identical inputs (``rel`` = 0: to the last
    bit, a symmetric vehicle with no upset; 1e-13: equal to round-off, as the torques of a
    vmapped and a plain rollout) into the heave channels (w, z), with every other output
    channel at round-off (1e-17): `identification.identify` returns its eigenvalues, B
    shared equally among the identical inputs (B u unchanged) and zero rows of C for the
    round-off channels, where fitting every channel at unit variance gave a NaN model."""
    rng = np.random.default_rng(3)
    A0 = np.array([[0.95, 0.1], [-0.1, 0.95]])  # z = 0.95 +- 0.1 i
    B0, C0 = np.array([[1.0], [0.5]]), np.array([[1.0, 0.0], [0.3, 1.0]])
    S = 400
    u = np.sign(rng.normal(size=S))  # PRBS-like
    x, ys = np.zeros(2), []
    for k in range(S):
        ys.append(C0 @ x)
        x = A0 @ x + B0[:, 0] * u[k]
    ys = np.array(ys)
    tiny = 1e-17 * rng.normal(size=(S, 9))
    tr = {"torque": np.repeat(u[:, None], 4, axis=1) * (1 + rel * rng.normal(size=(S, 4))),
          "vel": np.column_stack([tiny[:, 0], tiny[:, 1], ys[:, 0]]),
          "pos": np.column_stack([tiny[:, 3], tiny[:, 4], ys[:, 1]]),
          "rates": tiny[:, 6:9]}
    ss = identification.identify(tr, 0.02, order=2, t_start=0.0)
    z = np.sort_complex(np.linalg.eigvals(np.asarray(ss.A)))
    np.testing.assert_allclose(z, np.sort_complex(np.linalg.eigvals(A0)), atol=1e-8)
    B = np.asarray(ss.B)
    assert B.shape == (2, 4) and np.all(np.isfinite(B))
    np.testing.assert_allclose(B, np.repeat(B[:, :1], 4, axis=1), rtol=0, atol=0)
    np.testing.assert_allclose(B.sum(axis=1), np.linalg.solve(  # the one-input model's B
        np.asarray(ss.C)[[2, 5]], C0) @ B0[:, 0], rtol=1e-6)
    C = np.asarray(ss.C)
    moving = [2, 5]  # w, z
    assert np.abs(np.delete(C, moving, axis=0)).max() == 0.0
    # the model reproduces the heave response from the shared input: y = C x + D u
    x, err = np.zeros(2), 0.0
    for k in range(S):
        yk = C @ x + np.asarray(ss.D) @ tr["torque"][k]
        err = max(err, float(np.abs(yk[moving] - ys[k]).max()))
        x = np.asarray(ss.A) @ x + B @ tr["torque"][k]
    assert err < 1e-6 * np.abs(ys).max(), err
