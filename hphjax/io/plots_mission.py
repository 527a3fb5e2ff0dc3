"""Mission figure: height, excursion and power against time with the prize limits drawn.

Numpy input only (the arrays of `hphjax.model.rollout.Trajectory.to_numpy` plus the cockpit point).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib
import matplotlib.pyplot as plt
import numpy as np

from hphjax.io.plots import save


def mission_figure(time: np.ndarray, point: np.ndarray, power: dict[str, np.ndarray],
                   path: str | Path, title: str = "", height: float = 3.0,
                   duration: float = 60.0, box: float = 10.0,
                   liftoff: float | None = None) -> Path:
    """Write a 2 x 2 figure and return its path.

    Args:
      time: (S,) s. point: (S, 3) m, the point under the cockpit (`hphjax.analysis.mission`, M1).
      power: label -> (S,) W curves (e.g. rider power, command, envelope, shaft power).
      height, duration, box: the prize limits (m, s, m side of the square centred at the
        start). liftoff: s, when the flight began (draws liftoff + duration), None: 0.
    """
    matplotlib.use("Agg")
    t = np.asarray(time)
    p = np.asarray(point)
    rel = p[:, :2] - p[0, :2]
    half = box / 2
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    a = ax[0, 0]
    a.plot(t, p[:, 2], "k", lw=1.2, label="point under the cockpit")
    a.axhline(height, color="tab:red", ls="--", lw=1, label=f"{height:g} m")
    t0 = 0.0 if liftoff is None else liftoff
    a.axvline(t0 + duration, color="tab:blue", ls=":", lw=1,
              label=f"liftoff + {duration:g} s")
    a.set(xlabel="time (s)", ylabel="height (m)", title="height")
    a.legend(fontsize=8, loc="best")
    a = ax[0, 1]
    a.plot(t, rel[:, 0], label="x - x0")
    a.plot(t, rel[:, 1], label="y - y0")
    a.plot(t, np.max(np.abs(rel), axis=1), "k", lw=0.8, label="max(|dx|, |dy|)")
    for s in (half, -half):
        a.axhline(s, color="tab:red", ls="--", lw=1)
    a.set(xlabel="time (s)", ylabel="excursion (m)",
          title=f"excursion ({box:g} m x {box:g} m box: +-{half:g} m)")
    a.legend(fontsize=8, loc="best")
    a = ax[1, 0]
    for k, v in power.items():
        a.plot(t, np.asarray(v), lw=1, label=k)
    a.set(xlabel="time (s)", ylabel="power (W)", title="power")
    a.legend(fontsize=8, loc="best")
    a = ax[1, 1]
    a.plot(rel[:, 0], rel[:, 1], "k", lw=1)
    a.plot([0], [0], "go", ms=5, label="start")
    a.plot(rel[-1:, 0], rel[-1:, 1], "rs", ms=5, label="end")
    a.add_patch(plt.Rectangle((-half, -half), box, box, fill=False, ec="tab:red", ls="--"))
    lim = max(half * 1.2, float(np.max(np.abs(rel))) * 1.05)
    a.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal", xlabel="x - x0 (m)",
          ylabel="y - y0 (m)", title="track of the point under the cockpit")
    a.legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    return save(fig, path)


def boundary_figure(p60: np.ndarray, values: np.ndarray, margin: np.ndarray,
                    passed: np.ndarray, path: str | Path, xlabel: str, title: str = "",
                    required: np.ndarray | None = None) -> Path:
    """Pass/fail map over (design value, rider 60 s power).

    Args: p60 (P,) W; values (V,) the design parameter; margin (V, P) the smooth margin;
      passed (V, P) bool; required (V,) W the bisected required power (drawn), or None.
    """
    matplotlib.use("Agg")
    fig, a = plt.subplots(figsize=(7, 5))
    vv, pp = np.meshgrid(np.asarray(values), np.asarray(p60), indexing="ij")
    m = np.asarray(margin, float)
    lim = np.nanmax(np.abs(m[np.isfinite(m)])) if np.any(np.isfinite(m)) else 1.0
    pc = a.pcolormesh(vv, pp, m, cmap="RdYlGn", vmin=-lim, vmax=lim, shading="nearest")
    fig.colorbar(pc, ax=a, label="smooth mission margin")
    ok = np.asarray(passed, bool)
    a.scatter(vv[ok], pp[ok], marker="o", facecolors="none", edgecolors="k", s=30,
              label="passes")
    a.scatter(vv[~ok], pp[~ok], marker="x", c="k", s=20, label="fails")
    if required is not None:
        a.plot(values, required, "b-", lw=1.5, label="required P60 (bisection)")
    a.set(xlabel=xlabel, ylabel="rider 60 s power (W)", title=title)
    a.legend(fontsize=8, loc="best")
    return save(fig, path)
