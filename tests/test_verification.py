"""`hphjax.analysis.verification.richardson` against analytic sequences f(h) = f0 + c h^p (exact for
Richardson extrapolation: the order, the extrapolated value and the GCI follow in closed
form), for constant and non-constant refinement ratios."""

from __future__ import annotations

import math

import pytest

from hphjax.analysis.verification import FS, ladder, richardson

TOL = 1e-9  # the fixed point of (R1) converges to 1e-14; the rest is round-off of f


@pytest.mark.parametrize("p, c", [(2.0, 0.3), (1.0, -2.0), (1.37, 5.0), (4.0, 1e-2)])
def test_constant_ratio_recovers_order_and_limit(p, c):
    f0, r = 1.2345, 2.0
    hs = [0.4, 0.2, 0.1]
    f = [f0 + c * h**p for h in hs]
    res = richardson(f, r)
    assert res.order == pytest.approx(p, rel=TOL)
    assert res.extrapolated == pytest.approx(f0, rel=TOL)
    # GCI_fine written out: Fs |(f1 - f2)/f1| / (r^p - 1); here the true error of f1 is
    # |c h1^p| and (f2 - f1)/(r^p - 1) = c h1^p exactly, so GCI = Fs |f1 - f0| / |f1|
    assert res.gci_fine == pytest.approx(FS * abs(f[2] - f0) / abs(f[2]), rel=TOL)
    # (R5): e32 = r^p e21 exactly, so GCI_coarse / (r^p GCI_fine) = f1 / f2
    assert res.asymptotic == pytest.approx(f[2] / f[1], rel=TOL) and not res.oscillatory


def test_non_constant_ratio_the_thesis_ladder():
    """N = 10, 30, 45 elements (h = 1/N): ratios (3, 1.5); the iterative order (R1)."""
    f0, c, p = 0.00123, 0.05, 2.0
    hs = [1 / 10, 1 / 30, 1 / 45]
    f = [f0 + c * h**p for h in hs]
    res = richardson(f, (3.0, 1.5))
    assert res.order == pytest.approx(p, rel=TOL)
    assert res.extrapolated == pytest.approx(f0, rel=TOL)
    # a wrong constant-ratio assumption gives a different (wrong) order
    assert abs(richardson(f, 1.5).order - p) > 0.5


def test_oscillatory_and_converged_cases():
    res = richardson([1.0, 0.9, 0.95], 2.0)  # e32 = 0.1, e21 = -0.05: oscillatory
    assert res.oscillatory and res.order == pytest.approx(1.0)
    flat = richardson([1.0, 1.0, 1.0], 2.0)
    assert math.isnan(flat.order) and flat.extrapolated == 1.0
    with pytest.raises(ValueError, match="ratio"):
        richardson([1.0, 2.0, 3.0], 1.0)


def test_ladder_uses_every_triple():
    f = [2.0 + 0.7 * h**2 for h in (1.6, 0.8, 0.4, 0.2, 0.1)]
    res = ladder(f, 2.0)
    assert len(res) == 3 and all(x.order == pytest.approx(2.0, rel=TOL) for x in res)
