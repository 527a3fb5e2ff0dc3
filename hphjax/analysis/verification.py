"""Discretisation error estimates: Richardson extrapolation and the grid convergence index.

One small, pure numpy function for every convergence study of the project (elements per
blade, the rollout time step, the Floquet multipliers; thesis sec. 3.4.1, Table 3.1).

Method (Roache, Verification and Validation in Computational Science and Engineering,
Hermosa 1998, ch. 5; the procedure of Celik et al., "Procedure for estimation and reporting
of uncertainty due to discretization in CFD applications", ASME J. Fluids Eng. 130(7) 078001,
2008). Three solutions f3 (coarse), f2 (medium), f1 (fine) on grids of spacing h3 > h2 > h1,
refinement ratios r32 = h3/h2, r21 = h2/h1, differences e32 = f3 - f2, e21 = f2 - f1:

  (R1) apparent order   p = |ln|e32/e21| + q(p)| / ln r21 (solved for p by bisection),
                        q(p) = ln((r21^p - s) / (r32^p - s)),  s = sign(e32/e21)
                        (q = 0 for a constant ratio r21 = r32 = r: p = ln|e32/e21| / ln r);
  (R2) extrapolated     f_ext = (r21^p f1 - f2) / (r21^p - 1);
  (R3) relative error   e_a = |(f1 - f2) / f1|;
  (R4) fine-grid GCI    GCI_fine = Fs e_a / (r21^p - 1),  Fs = 1.25 (three grids);
  (R5) asymptotic range GCI_coarse / (r21^p GCI_fine) ~ 1, GCI_coarse = Fs |(f2 - f3)/f2| /
                        (r32^p - 1).

s < 0 is oscillatory convergence (the order is then only indicative); e21 = 0 or e32 = 0
leaves p undefined (already converged to round-off, or not converging): reported as NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

FS = 1.25  # safety factor of the GCI for three-grid studies (Roache 1998)


class Richardson(NamedTuple):
    """Result of `richardson` (floats; relative errors as fractions, not percent)."""

    order: float  # p, apparent order of convergence (R1)
    extrapolated: float  # f_ext (R2)
    rel_error: float  # e_a = |(f1 - f2) / f1| (R3)
    gci_fine: float  # GCI_fine (R4), relative
    gci_coarse: float  # GCI of the medium-coarse pair, relative
    asymptotic: float  # GCI_coarse / (r21^p GCI_fine) (R5): ~1 in the asymptotic range
    oscillatory: bool  # e32 / e21 < 0


def richardson(values: Sequence[float], ratio: float | Sequence[float]) -> Richardson:
    """Apparent order, extrapolated value and GCI from three solutions (R1-R5).

    Args:
      values: (3,) the quantity on the coarse, medium and fine grid, in that order (a
        longer sequence: its last three).
      ratio: the refinement ratio h_coarse/h_medium = h_medium/h_fine > 1, or the pair
        (r32, r21) = (h3/h2, h2/h1) for a ladder whose ratio is not constant (e.g. the
        thesis's N = 10, 30, 45 elements: (3, 1.5)).
    Returns:
      `Richardson`.
    """
    if len(values) < 3:
        raise ValueError(f"values={list(values)!r}: allowed at least three solutions")
    f3, f2, f1 = (float(x) for x in values[-3:])
    r32, r21 = (float(ratio), float(ratio)) if isinstance(ratio, int | float) else (
        float(ratio[0]), float(ratio[1]))
    if not (r32 > 1 and r21 > 1):
        raise ValueError(f"ratio={ratio!r}: allowed refinement ratios > 1")
    e32, e21 = f3 - f2, f2 - f1
    nan = float("nan")
    if e21 == 0.0 or e32 == 0.0 or not all(map(math.isfinite, (f1, f2, f3))):
        return Richardson(nan, f1, abs(e21 / f1) if f1 else nan, nan, nan, nan, False)
    s = math.copysign(1.0, e32 / e21)
    p = _order(abs(e32 / e21), r32, r21, s)
    if not p > 0.0:
        return Richardson(0.0, nan, abs(e21 / f1) if f1 else nan, nan, nan, nan, s < 0)
    f_ext = (r21**p * f1 - f2) / (r21**p - 1.0)
    e_a = abs(e21 / f1) if f1 else nan
    gci_f = FS * e_a / (r21**p - 1.0)
    gci_c = FS * abs(e32 / f2) / (r32**p - 1.0) if f2 else nan
    return Richardson(p, f_ext, e_a, gci_f, gci_c, gci_c / (r21**p * gci_f) if gci_f else nan,
                      s < 0)


def _order(ratio: float, r32: float, r21: float, s: float) -> float:
    """p of (R1): closed form for r32 = r21, else the smallest root p in (0, 50] of
    F(p) = ln|e32/e21| + q(p) - p ln r21 (scan for a sign change, then bisection; Celik's
    fixed-point iteration of (R1) can cycle for ratios far from 1, e.g. (3, 1.5)). NaN: none."""
    if r32 == r21:
        return abs(math.log(ratio)) / math.log(r21)

    def F(p: float) -> float:
        return math.log(ratio) + math.log((r21**p - s) / (r32**p - s)) - p * math.log(r21)

    grid = [1e-6 + 0.05 * k for k in range(1001)]
    vals = [F(p) for p in grid]
    for a, b, fa, fb in zip(grid, grid[1:], vals, vals[1:]):
        if fa == 0.0:
            return a
        if fa * fb < 0.0:
            for _ in range(200):
                m = 0.5 * (a + b)
                fm = F(m)
                if fa * fm <= 0.0:
                    b = m
                else:
                    a, fa = m, fm
            return 0.5 * (a + b)
    return float("nan")


def ladder(values: Sequence[float], ratio: float) -> list[Richardson]:
    """`richardson` for every consecutive triple of a ladder with a constant ratio.

    values: (m,) coarse to fine, m >= 3. Returns m - 2 results, the last the finest triple.
    """
    return [richardson(values[k:k + 3], ratio) for k in range(len(values) - 2)]
