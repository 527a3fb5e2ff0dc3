"""Interpolation of a blade geometry's radial stations onto the element radii: linear,
monotone piecewise-cubic Hermite (pchip) or natural cubic spline, in numpy."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from hphjax.vehicle.schema import GEOMETRY_INTERPOLATION

MAX_STATIONS = 1000  # radial stations of a blade geometry


def pchip_interpolate(xs: npt.ArrayLike, ys: npt.ArrayLike, x: npt.ArrayLike
                      ) -> np.ndarray:
    """Monotone piecewise-cubic Hermite interpolant (Fritsch & Carlson 1980) at ``x``.

    Slopes: weighted harmonic mean of the neighbouring secant slopes where they have the same
    sign, else 0 (interior); the shape-preserving three-point formula at the ends (Moler,
    Numerical Computing with MATLAB, 2004, sec. 3.4; the rule of SciPy's PchipInterpolator).
    xs: (m,) increasing; ys: (m,); x: (n,) inside [xs[0], xs[-1]]. Returns (n,).
    """
    xs, ys, x = (np.asarray(a, dtype=float) for a in (xs, ys, x))
    h = np.diff(xs)
    delta = np.diff(ys) / h
    m = len(xs)
    d = np.zeros(m)
    if m == 2:
        d[:] = delta[0]
    else:
        w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
        same = delta[:-1] * delta[1:] > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            hm = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
        d[1:-1] = np.where(same, hm, 0.0)
        for end, (h0, h1, d0, d1) in ((0, (h[0], h[1], delta[0], delta[1])),
                                      (-1, (h[-1], h[-2], delta[-1], delta[-2]))):
            e = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
            if np.sign(e) != np.sign(d0):
                e = 0.0
            elif np.sign(d0) != np.sign(d1) and abs(e) > abs(3 * d0):
                e = 3 * d0
            d[end] = e
    k = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, m - 2)
    t = (x - xs[k]) / h[k]
    h00, h10 = (1 + 2 * t) * (1 - t) ** 2, t * (1 - t) ** 2
    h01, h11 = t**2 * (3 - 2 * t), t**2 * (t - 1)
    return h00 * ys[k] + h10 * h[k] * d[k] + h01 * ys[k + 1] + h11 * h[k] * d[k + 1]


def natural_spline_interpolate(xs: npt.ArrayLike, ys: npt.ArrayLike, x: npt.ArrayLike
                               ) -> np.ndarray:
    """Natural cubic spline (second derivative 0 at both end stations) at ``x``.

    Second derivatives M from h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} =
    6 (delta_i - delta_{i-1}) (de Boor, A Practical Guide to Splines, 1978, ch. IV).
    xs: (m,) increasing; ys: (m,); x: (n,). Returns (n,).
    """
    xs, ys, x = (np.asarray(a, dtype=float) for a in (xs, ys, x))
    h = np.diff(xs)
    delta = np.diff(ys) / h
    m = len(xs)
    M = np.zeros(m)
    if m > 2:
        A = (np.diag(2 * (h[:-1] + h[1:])) + np.diag(h[1:-1], 1) + np.diag(h[1:-1], -1))
        M[1:-1] = np.linalg.solve(A, 6 * np.diff(delta))
    k = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, m - 2)
    a, b, hk = xs[k + 1] - x, x - xs[k], h[k]
    return (M[k] * a**3 / (6 * hk) + M[k + 1] * b**3 / (6 * hk)
            + (ys[k] / hk - M[k] * hk / 6) * a + (ys[k + 1] / hk - M[k + 1] * hk / 6) * b)


def interpolate_stations(method: str, xs: npt.ArrayLike, ys: npt.ArrayLike,
                         x: npt.ArrayLike) -> tuple[float, ...]:
    """Station values ``ys`` at r/R ``xs`` (m,) interpolated at ``x`` (n,) by ``method``
    (linear | pchip | spline, see `Geometry`). Returns n floats."""
    if method == "linear":
        out = np.interp(np.asarray(x, float), np.asarray(xs, float), np.asarray(ys, float))
    elif method == "pchip":
        out = pchip_interpolate(xs, ys, x)
    elif method == "spline":
        out = natural_spline_interpolate(xs, ys, x)
    else:
        raise ValueError(f"interpolation={method!r}: allowed "
                         + " | ".join(GEOMETRY_INTERPOLATION))
    return tuple(float(y) for y in out)
