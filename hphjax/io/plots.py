"""Figures (matplotlib on numpy arrays only; never imports jax).

Every function returns a `PlotPath`: the written file's path whose ``.plotted`` dict holds
the numbers the figure shows (extrema read back from the drawn artists: peak torque,
spectral radius, ...); the same dict is stored in the PNG as the text chunk
``hphjax:plotted`` (`read_plotted`), so tests and users can check a figure against the
summary it illustrates.

Axes of time responses never autoscale round-off into apparent motion: each quantity has a
minimum axis span (`MIN_SPAN`); a panel whose data vary less says "motion below ...".
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from PIL import Image, PngImagePlugin  # noqa: E402

from hphjax.io.report_text import MU_FLOOR  # noqa: E402,F401  (|mu| not drawn)
from hphjax.io.results import to_jsonable  # noqa: E402
from hphjax.vehicle.units import rad_s_to_rpm  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from numpy.typing import ArrayLike

#: smallest y-axis span per unit: data varying less are drawn flat with a "motion below" note
MIN_SPAN = {"m": 1e-3, "m/s": 1e-3, "deg": 1e-3, "rad/s": 1e-4, "RPM": 1e-2, "N m": 1e-2,
            "N": 1e-2, "W": 1e-2}
PLOTTED_KEY = "hphjax:plotted"


if TYPE_CHECKING:
    _ConcretePath = Path
else:
    _ConcretePath = type(Path())  # PosixPath or WindowsPath: Path itself is not subclassed


class PlotPath(_ConcretePath):
    """Path of a written figure; ``plotted``: the numbers it shows (JSON-able dict)."""

    plotted: dict


def read_plotted(path: Path | str) -> dict:
    """The ``plotted`` dict stored in a PNG written by this module."""
    with Image.open(path) as im:
        if not isinstance(im, PngImagePlugin.PngImageFile):
            raise ValueError(f"{path}: not a PNG (plotted numbers are stored in PNG text)")
        return json.loads(im.text.get(PLOTTED_KEY, "{}"))


def save(fig: Figure, path: Path | str, plotted: dict | None = None) -> PlotPath:
    path = PlotPath(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.plotted = dict(plotted or {})
    fig.tight_layout()
    fig.savefig(path, dpi=110, metadata={
        PLOTTED_KEY: json.dumps(to_jsonable(path.plotted, allow_nan=True))})
    plt.close(fig)
    return path


def _ydata(ax: Axes) -> np.ndarray:
    """All finite y values of the lines drawn on ``ax``."""
    ys = [np.asarray(ln.get_ydata(), float).ravel() for ln in ax.get_lines()
          if not str(ln.get_label()).startswith("_")]
    y = np.concatenate(ys) if ys else np.zeros(0)
    return y[np.isfinite(y)]


def floor_span(ax: Axes, unit: str, min_span: float | None = None, axis: str = "y",
               note_pos: tuple[float, float] = (0.02, 0.03)) -> bool:
    """Give ``ax`` at least ``min_span`` (default `MIN_SPAN`[unit]) of y range.

    Lines whose own range is below it get " (flat < span unit)" in their label. Returns
    True (and writes "motion below ... " on the panel) when every line is below it.
    """
    span = MIN_SPAN.get(unit, 0.0) if min_span is None else min_span
    lines = [ln for ln in ax.get_lines() if not str(ln.get_label()).startswith("_")]
    for ln in lines:
        y = np.asarray(ln.get_ydata(), float)
        y = y[np.isfinite(y)]
        if y.size and np.ptp(y) < span:
            ln.set_label(f"{ln.get_label()} (flat, < {span:g} {unit})")
    y = _ydata(ax)
    if not y.size or np.ptp(y) >= span:
        return False
    c = 0.5 * (y.min() + y.max())
    ax.set_ylim(c - 0.5 * span, c + 0.5 * span)
    ax.ticklabel_format(axis="y", useOffset=False, style="plain")
    ax.text(*note_pos, f"motion below {span:g} {unit} (axis span floored)",
            transform=ax.transAxes, fontsize=7, color="0.35")
    return True


def time_response(tr: dict, path: Path, title: str = "") -> PlotPath:
    """Carrier XYZ, UVW, roll/pitch/yaw and PQR versus time (thesis fig. 4.6 layout).

    ``plotted``: min/max of z (m), max |roll|, |pitch| (deg), max |rate| (rad/s), as drawn.
    """
    t = tr["time"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    panels = [
        (ax[0, 0], tr["pos"], ("x", "y", "z"), "position (m)", "m"),
        (ax[0, 1], tr["vel"], ("u (x)", "v (y)", "w (z)"), "velocity, world (m/s)", "m/s"),
        (ax[1, 0], np.degrees(tr["euler"]), ("roll", "pitch", "yaw"), "attitude (deg)", "deg"),
        (ax[1, 1], tr["rates"], ("p", "q", "r"), "body rates (rad/s)", "rad/s"),
    ]
    drawn = {}
    for a, y, labels, ylabel, unit in panels:
        for j, lab in enumerate(labels):
            drawn[lab] = a.plot(t, y[:, j], label=lab)[0]
        floor_span(a, unit)
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    for a in ax[1]:
        a.set_xlabel("time (s)")
    fig.suptitle(title or "time response")

    def yd(lab: str) -> np.ndarray:
        return np.asarray(drawn[lab].get_ydata(), float)

    plotted = {"min_height_m": float(np.min(yd("z"))), "max_height_m": float(np.max(yd("z"))),
               "max_roll_deg": float(np.max(np.abs(yd("roll")))),
               "max_pitch_deg": float(np.max(np.abs(yd("pitch")))),
               "max_rate_rad_s": float(max(np.max(np.abs(yd(k))) for k in "pqr"))}
    return save(fig, path, plotted)


def rotor_response(tr: dict, path: Path, names: Sequence[str] | None = None, title: str = ""
                   ) -> PlotPath:
    """Per-rotor drive torque, speed, thrust and shaft power versus time (thesis fig. 4.7).

    The torque panel draws the sampled torque and, where ``tr`` has ``torque_peak``, the
    largest |drive torque| of the steps within each sample interval (dashed, as steps), and
    marks the overall peak: the number `hphjax.analysis.summary.summarize` reports as
    ``peak_torque_Nm``. ``plotted``: ``peak_torque_Nm`` and its time, read from the lines.
    """
    t = tr["time"]
    nr = tr["torque"].shape[1]
    names = names or [f"rotor {i}" for i in range(nr)]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    series = [(ax[0, 0], tr["torque"], "drive torque (N m)", "N m"),
              (ax[0, 1], rad_s_to_rpm(tr["omega"]), "rotor speed (RPM)", "RPM"),
              (ax[1, 0], tr["thrust"], "thrust (N)", "N"),
              (ax[1, 1], tr["power"], "shaft power (W)", "W")]
    for a, y, ylabel, unit in series:
        for i in range(nr):
            a.plot(t, y[:, i], label=names[i], lw=1)
        if a is not ax[0, 0]:
            floor_span(a, unit)
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
    a = ax[0, 0]
    if "torque_peak" in tr:
        tp = np.asarray(tr["torque_peak"], float)
        for i in range(nr):
            a.plot(t, tp[:, i], ls="--", lw=0.8, color=f"C{i}", drawstyle="steps-pre",
                   label="|torque| peak within each sample" if i == 0 else "_env")
    env = [ln for ln in a.get_lines()]
    peaks = [(float(np.nanmax(np.abs(ln.get_ydata()))), ln) for ln in env]
    peak, ln = max(peaks, key=lambda p: p[0])
    k = int(np.nanargmax(np.abs(ln.get_ydata())))
    t_peak = float(np.asarray(ln.get_xdata())[k])
    a.plot([t_peak], [np.asarray(ln.get_ydata())[k]], "k*", ms=10, label="_peak")
    a.annotate(f"peak {peak:.0f} N m (t = {t_peak:.2f} s)", (t_peak, ln.get_ydata()[k]),
               xytext=(12, -4), textcoords="offset points", fontsize=8)
    floor_span(a, "N m")
    a.legend(fontsize=8)
    for a in ax[1]:
        a.set_xlabel("time (s)")
    fig.suptitle(title or "rotors")
    return save(fig, path, {"peak_torque_Nm": peak, "peak_torque_time_s": t_peak})


def _per_sample(mu: np.ndarray, period: float, dt_sample: float) -> np.ndarray:
    """Floquet multipliers per period -> per-sample equivalents mu^(dt/T) (principal log)."""
    return np.exp(np.log(np.asarray(mu, complex)) * (dt_sample / period))


def zplane(eigs: dict[str, np.ndarray], path: Path, title: str = "", *,
           floquet: tuple[np.ndarray, float] | None = None, dt_sample: float | None = None,
           floquet_label: str = "exact (Floquet)", mu_floor: float = MU_FLOOR) -> PlotPath:
    """Eigenvalues in the z-plane with the unit circle, and a zoom on z = 1 (slow modes).

    ``eigs`` maps a label to complex z per sample (all at the same sample time
    ``dt_sample``). ``floquet``: (multipliers per period, period T in s), drawn as their
    per-sample equivalents mu^(dt/T). Values with |z| (or |mu|) below ``mu_floor`` are
    numerically zero (the neutral and PID directions give |mu| ~ 1e-17): they are not drawn,
    and the legend says how many were left out (mapped per sample they would look like
    poles at |z| ~ 0.3). The zoom is sized from the data: it holds the largest |z| of every
    set with at least 4 times its distance from the unit circle around it.

    ``plotted``: ``spectral_radius`` per label (max |z| drawn; for the Floquet set max |mu|
    per period, from the drawn points) and ``dropped`` (count below the floor) per label.
    """
    # (label, z drawn per sample, n dropped, radius as claimed)
    sets: list[tuple[str, np.ndarray, int, float | None]] = []
    for lab, z in eigs.items():
        z = np.asarray(z, complex).ravel()
        keep = np.abs(z) >= mu_floor
        sets.append((lab, z[keep], int(np.sum(~keep)), None))
    period: float | None  # the Floquet period; per set below (None: eigenvalues per sample)
    if floquet is not None:
        mu, period = np.asarray(floquet[0], complex).ravel(), float(floquet[1])
        if dt_sample is None:
            raise ValueError("zplane: floquet needs dt_sample")
        keep = np.abs(mu) >= mu_floor
        sets.append((floquet_label, _per_sample(mu[keep], period, dt_sample),
                     int(np.sum(~keep)), period))
    fig, axes = plt.subplots(1, 2, figsize=(13, 6.2))
    th = np.linspace(0, 2 * np.pi, 20001)
    markers = ["x", "o", "+", "s", "^"]
    plotted: dict = {"spectral_radius": {}, "dropped": {}, "mu_floor": mu_floor}
    unit = f"per {dt_sample:g} s" if dt_sample else "per sample"
    handles = []
    for k, ax in enumerate(axes):
        ax.plot(np.cos(th), np.sin(th), "k-", lw=1, label="|z| = 1")
        for i, (lab, z, ndrop, period) in enumerate(sets):
            mk = markers[i % len(markers)]
            if z.size:
                r = float(np.max(np.abs(z)))
                if period is None:
                    claim = f"max |z| = {r:.5f} {unit}"
                else:
                    assert dt_sample is not None  # checked with floquet above
                    r = r ** (period / dt_sample)
                    claim = (f"max |mu| = {r:.5f} per period T = {period:.3g} s, "
                             f"drawn as |mu|^(dt/T)")
            else:
                r, claim = float("nan"), "none drawn"
            text = f"{lab}: {claim}"
            if ndrop:
                text += (f"; {ndrop} with |{'z' if period is None else 'mu'}| < {mu_floor:g}"
                         " (numerically zero) not drawn")
            kw = dict(marker=mk, s=60, label=text)
            if mk in "os^":
                kw.update(facecolors="none", edgecolors=f"C{i}")
            else:
                kw.update(color=f"C{i}")
            h = ax.scatter(z.real, z.imag, **kw)
            if k == 0:
                handles.append(h)
                plotted["spectral_radius"][lab] = r
                plotted["dropped"][lab] = ndrop
            elif z.size:
                j = int(np.argmax(np.abs(z)))
                note = (f"|z| = {abs(z[j]):.5f}" if period is None else
                        f"|mu|^(dt/T) = {abs(z[j]):.5f} (|mu| = {r:.5f})")
                ax.annotate(note, (z[j].real, z[j].imag), fontsize=8,
                            xytext=(6, 6 + 12 * i), textcoords="offset points", color=f"C{i}")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0 if k == 0 else 1, color="0.7", lw=0.5)
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        ax.grid(alpha=0.3)
    axes[0].set_aspect("equal")
    allz = np.concatenate([z for _, z, _, _ in sets if z.size] or [np.ones(1, complex)])
    tops = [z[np.argmax(np.abs(z))] for _, z, _, _ in sets if z.size] or [1 + 0j]
    half = max(1e-3, *(4 * abs(abs(z) - 1) for z in tops), *(1.15 * abs(z - 1) for z in tops))
    ax = axes[1]
    ax.set_xlim(1 - half, 1 + half)
    ax.set_ylim(-half, half)
    ax.set_aspect("equal")
    ax.ticklabel_format(useOffset=False)
    n_out = int(np.sum((np.abs(allz.real - 1) > half) | (np.abs(allz.imag) > half)))
    ax.set_title(f"zoom on z = 1 (half-width {half:.3g}; {n_out} points outside)")
    plotted["zoom_half_width"] = half
    axes[0].legend(handles=[axes[0].get_lines()[0], *handles], fontsize=7, loc="upper left",
                   bbox_to_anchor=(0.0, -0.12))
    axes[0].set_title(title or "eigenvalues (z-plane)")
    return save(fig, path, plotted)


def tornado(param_names: Sequence[str], output_names: Sequence[str], E: ArrayLike, path: Path,
            title: str = "", ref_labels: Sequence[str] | None = None, max_panels: int = 6
            ) -> PlotPath:
    """Tornado plot of elasticities: one panel per output, one bar per parameter.

    ``E`` (n_outputs, n_params): normalised sensitivities (d ln y / d ln p, or the relative
    change per reference step for parameters at 0; ``ref_labels`` names that step). The
    bars of each panel are sorted by magnitude, largest on top; red decreases the output.
    Name the outputs with what they are (e.g. "|mu| roll per period T = 1.5 s" for Floquet
    multipliers, "|z| ... per sample" for identified eigenvalues). ``plotted``: the largest
    |elasticity| per panel title.
    """
    E = np.asarray(E, dtype=float)
    k = min(len(output_names), max_panels)
    cols = min(k, 3)
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 0.45 * len(param_names) * rows
                                                  + 1.6 * rows), squeeze=False)
    labels = [f"{n} ({r})" if r else n for n, r in
              zip(param_names, ref_labels or [""] * len(param_names))]
    plotted = {}
    for i in range(rows * cols):
        ax = axes[i // cols][i % cols]
        if i >= k:
            ax.axis("off")
            continue
        e = np.nan_to_num(E[i])
        order = np.argsort(np.abs(e))
        colors = ["C3" if v < 0 else "C0" for v in e[order]]
        ax.barh(np.arange(len(e)), e[order], color=colors)
        ax.set_yticks(np.arange(len(e)))
        ax.set_yticklabels([labels[j] for j in order], fontsize=8)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_title(output_names[i], fontsize=9)
        ax.grid(axis="x", alpha=0.3)
        ax.set_xlabel("elasticity", fontsize=8)
        plotted[output_names[i]] = float(np.max(np.abs(e))) if e.size else 0.0
    fig.suptitle(title or "sensitivity (elasticities)")
    return save(fig, path, {"max_abs_elasticity": plotted})


def tuning_convergence(history: list[dict], param_names: Sequence[str], path: Path,
                       title: str = "", grid: dict[str, Any] | None = None,
                       units: Sequence[str] | None = None) -> PlotPath:
    """Design tuning: objective and spectral radius, constraints, and one panel per parameter.

    ``history``: rows of `hphjax.optimize.tuning.TuneResult.history`; ``units``: one unit string per
    parameter (for the axis labels: every parameter has its own axis, in its own unit).
    ``grid`` (optional): dict with ``x`` (grid values of the first parameter), ``y``
    (objective) and ``best`` (index) to draw the sweep's curve beside the tuning path.
    ``plotted``: first and last radius and objective, and the parameters' last values.
    """
    it = np.array([h["iter"] for h in history])
    units = list(units) if units is not None else [""] * len(param_names)
    top = 3 if grid is not None else 2
    npar = len(param_names)
    cols = max(top, npar)
    fig = plt.figure(figsize=(4.4 * cols, 7.2))
    gs = fig.add_gridspec(2, cols)
    ax0 = fig.add_subplot(gs[0, 0])
    ax0.plot(it, [h["radius"] for h in history], "o-", label="max |mu|")
    ax0.plot(it, [h["objective"] for h in history], "s--", ms=3, label="objective")
    ax0.axhline(1.0, color="k", lw=0.8, ls=":")
    ax0.set_xlabel("gradient evaluation")
    ax0.set_ylabel("spectral radius / objective")
    ax0.legend(fontsize=8)
    ax0.grid(alpha=0.3)
    ax1 = fig.add_subplot(gs[0, 1])
    names = sorted({k for h in history for k in h["constraints"]})
    for nm in names:
        ax1.plot(it, [h["constraints"].get(nm, np.nan) for h in history], "o-", ms=3,
                 label=nm)
    ax1.axhline(0.0, color="k", lw=0.8)
    ax1.set_xlabel("gradient evaluation")
    ax1.set_ylabel("normalised constraint g (feasible <= 0)")
    if names:
        ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    th = np.array([h["theta"] for h in history], float).reshape(len(history), npar)
    for j, nm in enumerate(param_names):
        a = fig.add_subplot(gs[1, j])
        a.plot(it, th[:, j], "o-", ms=3, color=f"C{j}")
        u = units[j] if j < len(units) else ""
        a.set_ylabel(f"{nm} ({u})" if u not in ("", "-") else f"{nm} (dimensionless)")
        a.set_xlabel("gradient evaluation")
        a.grid(alpha=0.3)
    if grid is not None:
        a = fig.add_subplot(gs[0, 2])
        a.plot(grid["x"], grid["y"], ".-", color="0.5", label="grid sweep")
        if grid.get("best", -1) >= 0:
            b = grid["best"]
            a.plot(grid["x"][b], grid["y"][b], "k*", ms=12, label="grid optimum")
        a.plot(th[:, 0], [h["objective"] for h in history], "o-", color="C1", ms=4,
               label="tuning path")
        a.axhline(1.0, color="k", lw=0.8, ls=":")
        u0 = units[0] if units else ""
        a.set_xlabel(f"{param_names[0]} ({u0})" if u0 not in ("", "-") else param_names[0])
        a.set_ylabel("objective")
        a.legend(fontsize=8)
        a.grid(alpha=0.3)
    fig.suptitle(title or "design tuning")
    return save(fig, path, {
        "start_radius": float(history[0]["radius"]), "last_radius": float(history[-1]["radius"]),
        "start_objective": float(history[0]["objective"]),
        "last_objective": float(history[-1]["objective"]),
        "last_theta": th[-1].tolist() if len(th) else []})


def performance_bar(res: dict, path: Path, title: str = "") -> PlotPath:
    """Hover performance of one rotor (``hphjax performance``): thrust, and shaft power beside
    the ideal (momentum) power, with CT, CP, figure of merit and kG in the panel titles.
    ``plotted``: thrust_N, power_W, ideal_power_W as drawn."""
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.8))
    b0 = ax[0].bar(["thrust"], [res["thrust_N"]], color="C0")
    ax[0].set_ylabel("thrust (N)")
    ax[0].set_title(f"CT = {res['CT']:.4g}, kG(hub) = {res['kG_hub']:.4g}", fontsize=9)
    b1 = ax[1].bar(["shaft", "ideal (momentum)"], [res["power_W"], res["ideal_power_W"]],
                   color=["C1", "0.6"])
    ax[1].set_ylabel("power (W)")
    ax[1].set_title(f"CP = {res['CP']:.4g}, figure of merit = {res['figure_of_merit']:.3f}",
                    fontsize=9)
    for a, bars in ((ax[0], b0), (ax[1], b1)):
        a.bar_label(bars, fmt="%.4g", fontsize=8)
        a.grid(axis="y", alpha=0.3)
    fig.suptitle(title or (f"hover performance: {res['rpm']:g} RPM, pitch "
                           f"{res['pitch_deg']:.3g} deg, z/R = {res['height_ratio']:g}"))
    heights = [float(r.get_height()) for r in (*b0, *b1)]
    return save(fig, path, {"thrust_N": heights[0], "power_W": heights[1],
                             "ideal_power_W": heights[2]})


def trim_curve(res: dict, path: Path, title: str = "") -> PlotPath:
    """Vertical lift / weight over the trim's free variable, with the trim marked (the
    ``hphjax trim`` JSON as input)."""
    scan = res.get("scan", {})
    x = np.asarray(scan.get("values", []), float)
    tw = np.asarray(scan.get("thrust_to_weight", []), float)
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    plotted: dict = {"trim_value": res["value"], "ok": res["ok"]}
    if x.size:
        ax.plot(x, tw, "o-", ms=3, label="lift / weight (hover state, rotors at speed)")
        ax.axhline(1.0, color="k", lw=0.8, ls="--", label="weight")
        if res["ok"]:
            ax.plot([res["value"]], [1.0], "r*", ms=12,
                    label=f"trim: {res['free']} = {res['value']:.4g}")
        unit = {"height": "hub height above ground (m)", "collective": "factor on the pitch "
                "scales", "rpm": "factor on the driven rotors' speed"}[res["free"]]
        ax.set_xlabel(unit)
        if res["free"] == "height":
            ax.set_xscale("log")
        ax.set_ylabel("lift / weight")
        ax.legend(fontsize=8)
        plotted.update(scan_min=float(np.min(tw)), scan_max=float(np.max(tw)))
    else:
        ax.text(0.5, 0.5, res["message"], ha="center", va="center", wrap=True,
                transform=ax.transAxes)
        ax.set_axis_off()
    ax.set_title(title or res["message"], fontsize=9)
    ax.grid(alpha=0.3)
    return save(fig, Path(path), plotted)
