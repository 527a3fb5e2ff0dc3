"""Designed excitation: the signals, the rollout's excitation input and the linearity check.

Independent references: the signals' defining properties (values, hold, peak, orthogonal
harmonics), Newton's second law for a short carrier force pulse (dw = F / m t before the
aerodynamics responds), and the exact amplitude scaling of a linear response.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from hphjax.analysis import excitation, orbit
from hphjax.vehicle import errors


def test_prbs_is_plus_minus_one_held_and_seeded_per_record():
    exc = excitation.Excitation(channels=("fz", "mx"), records=3, samples_per_period=4)
    s = np.asarray(excitation.signals(exc, 40))
    assert s.shape == (3, 40, 2)
    assert set(np.unique(s)) == {-1.0, 1.0}
    blocks = s.reshape(3, 10, 4, 2)
    assert np.all(blocks == blocks[:, :, :1])  # held over a period (hold = q)
    assert not np.array_equal(s[0], s[1])  # each record its own draw
    s2 = np.asarray(excitation.signals(dataclasses.replace(exc, seed=1), 40))
    assert not np.array_equal(s, s2)


def test_multisine_has_unit_peak_and_uncorrelated_channels():
    exc = excitation.Excitation(channels=("fz", "mx", "my"), signal="multisine", records=2)
    s = np.asarray(excitation.signals(exc, 64))
    assert np.allclose(np.max(np.abs(s), axis=1), 1.0)
    c = s[0].T @ s[0] / 64  # interleaved harmonics of the record: orthogonal channels
    assert np.max(np.abs(c - np.diag(np.diag(c)))) < 1e-12


def test_excitation_checks_are_one_line_errors():
    with pytest.raises(errors.ConfigError, match="channels"):
        excitation.Excitation(channels=("thrust",)).check()
    with pytest.raises(errors.ConfigError, match="amplitude"):
        excitation.Excitation(amplitude=0.5).check()


def test_carrier_force_pulse_obeys_newton(tiny):
    """A vertical force F on the carrier from the trim: after one step the vertical velocity
    differs by F dt / m_total (the loads at the common start state are identical; the
    force acts on the vertical through the system's centre of mass), and it is applied on
    every step of its sample block."""
    sim = tiny.sim
    d = excitation.start_design(sim, sim.default_design())
    F = 5.0
    nr = sim.index.n_rotors
    m = float(np.sum(sim.built.mj_model.body_mass))

    def run(n, every):
        e = jnp.zeros((2, n // every, 6 + nr)).at[1, :, 2].set(F)
        trs = jax.vmap(lambda ex: sim.rollout(d, n_steps=n, sample_every=every,
                                              excitation=ex))(e)
        return trs.vel[1, :, 2] - trs.vel[0, :, 2], trs.finite

    dw, finite = (np.asarray(x) for x in jax.jit(lambda: run(1, 1))())
    assert dw[0] == 0.0
    np.testing.assert_allclose(dw[1], F * sim.dt / m, rtol=1e-6)
    assert np.all(finite)


def test_response_scales_linearly_with_amplitude(tiny):
    """Half and double amplitude: y(s a) / s = y(a) within 1e-2 (the stated tolerance)."""
    sim = tiny.sim
    N = orbit.period_steps(sim, tiny.design)
    exc = excitation.Excitation(periods=6, records=1)
    lin = jax.jit(lambda d: excitation.linearity(sim, d, exc, N))(tiny.design)
    assert float(lin["half"]) < 1e-2 and float(lin["double"]) < 1e-2


def test_paired_records_are_the_odd_part_and_the_reference_the_difference(tiny):
    """``paired`` data = (y(+u) - y(-u)) / 2 and the reference data = y(u) - y(0), both
    against the raw outputs of the same experiment at amplitude scale +1, -1 and 0 (the
    three experiments in one compiled program)."""
    sim, d = tiny.sim, tiny.design
    raw = excitation.Excitation(periods=4, records=2, paired=False, reference=False)
    paired = dataclasses.replace(raw, paired=True)
    ref = dataclasses.replace(raw, reference=True)
    assert (raw.n_rollouts, paired.n_rollouts, ref.n_rollouts) == (2, 4, 3)
    N = 12

    def run():
        ys = jax.vmap(lambda s: excitation.excite(sim, d, raw, N, s)[1])(
            jnp.array([1.0, -1.0, 0.0]))
        u, yp = excitation.excite(sim, d, paired, N, 1.0)
        return ys, u, yp, excitation.excite(sim, d, ref, N, 1.0)[1]

    y3, u, yp, yr = (np.asarray(a) for a in jax.jit(run)())
    ys = dict(zip((1.0, -1.0, 0.0), y3))
    assert yp.shape == ys[1.0].shape == yr.shape == (2, 4, 6)
    np.testing.assert_array_equal(u, np.asarray(excitation.signals(raw, 4)))
    np.testing.assert_allclose(yp, 0.5 * (ys[1.0] - ys[-1.0]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(yr, ys[1.0] - ys[0.0], rtol=0, atol=1e-15)
    assert np.max(np.abs(yp)) > 0
