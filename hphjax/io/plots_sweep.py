"""Figures of parameter sweeps (matplotlib on numpy arrays only; never imports jax).

1-D: eigenvalue magnitudes versus the swept parameter (thesis figs. 4.14, 4.15), identified
and exact side by side. 2-D: stability maps (spectral radius colour centred on 1, the
stable/unstable contour, per-cell status marks). Thumbnails: small time responses of
chosen cells.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import Normalize, TwoSlopeNorm  # noqa: E402

from hphjax.io.plots import MIN_SPAN, MU_FLOOR, PlotPath  # noqa: E402
from hphjax.io.plots import save as _save  # noqa: E402

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.cm import ScalarMappable
    from matplotlib.colorbar import Colorbar
    from matplotlib.figure import Figure

_STATUS_MARK = {1: ("x", "diverged"), 2: (".", "left 10 m box"), 3: ("s", "not identified")}


def colorbar_ticks(vmin: float, vmax: float, center: float = 1.0, per_side: int = 4
                   ) -> tuple[np.ndarray, str]:
    """Ticks covering [vmin, vmax] on both sides of ``center`` (a TwoSlopeNorm bar squeezes
    one side: automatic ticks leave it unlabelled) and a format with enough decimals that
    neighbouring ticks read differently (0.9969, 0.9979, ... 1.0000)."""
    lo = np.linspace(vmin, center, per_side) if vmin < center else np.array([center])
    hi = np.linspace(center, vmax, per_side) if vmax > center else np.array([center])
    ticks = np.unique(np.concatenate([lo, hi]))
    steps = np.diff(ticks)
    step = float(steps.min()) if steps.size else 1.0
    dec = int(min(9, max(1, np.ceil(-np.log10(step)) + 1))) if step > 0 else 3
    return ticks, f"{{x:.{dec}f}}"


def _colorbar(fig: Figure, mappable: ScalarMappable, ax: Axes, label: str) -> Colorbar:
    norm = mappable.norm
    cb = fig.colorbar(mappable, ax=ax, label=label)
    if isinstance(norm, Normalize) and norm.vmin is not None and norm.vmax is not None:
        ticks, fmt = colorbar_ticks(float(norm.vmin), float(norm.vmax),
                                    float(getattr(norm, "vcenter", 1.0)))
        cb.set_ticks(ticks.tolist())
        cb.set_ticklabels([fmt.format(x=t) for t in ticks])
    return cb


def _label(name: str, meta: dict | None = None) -> str:
    unit = ""
    if meta:
        for a in meta["grid"]["axes"]:
            if a["name"] == name and a.get("unit"):
                unit = f" ({a['unit']})"
    return name + unit


def eigen_curves(x: np.ndarray, eig_id: np.ndarray, path: Path, *, xlabel: str = "",
                 status: np.ndarray | None = None, mu_fl: np.ndarray | None = None,
                 dt_sample: float | None = None, period: float | None = None,
                 title: str = "") -> PlotPath:
    """Eigenvalue magnitude versus one parameter.

    Args:
      x: (N,) parameter values.  eig_id: (N, n) identified eigenvalues (complex, per sample).
      status: (N,) status codes (marks for non-ok cells).
      mu_fl: (N, m) Floquet multipliers (per period); shown as the per-sample equivalent
        |mu|^(dt_sample/period), with the growth rates of both in a third panel.
    """
    x = np.asarray(x)
    absz = np.abs(np.asarray(eig_id))
    panels = 1 if mu_fl is None else 3
    fig, axs = plt.subplots(1, panels, figsize=(5.2 * panels, 4.2), squeeze=False)
    ax = axs[0, 0]
    for k in range(absz.shape[1]):
        ax.plot(x, absz[:, k], "o-" if len(x) <= 25 else "-", ms=4, lw=1,
                label=f"mode {k + 1}")
    ax.axhline(1.0, color="k", lw=0.8)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("|z| (identified, per sample)")
    ax.set_title("identified (N4SID)")
    if status is not None:
        st = np.asarray(status)
        for code, (mk, lab) in _STATUS_MARK.items():
            sel = st == code
            if np.any(sel):
                ax.plot(x[sel], np.nanmax(absz, axis=1)[sel], mk, color="r", ms=7, mfc="none",
                        label=lab)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if mu_fl is not None:
        if dt_sample is None or period is None:
            raise ValueError("eigen_curves: mu_fl needs dt_sample and period")
        ratio = dt_sample / period
        absmu = np.abs(np.asarray(mu_fl))
        ax = axs[0, 1]
        top = min(absmu.shape[1], 6)
        order = np.argsort(-absmu, axis=1)[:, :top]
        srt = np.take_along_axis(absmu, order, axis=1)
        with np.errstate(invalid="ignore"):
            n_zero = int(np.max(np.sum(absmu < MU_FLOOR, axis=1), initial=0))
            srt = np.where(srt < MU_FLOOR, np.nan, srt)  # numerically zero: no fake poles
        for k in range(top):
            if np.isfinite(srt[:, k]).any():
                ax.plot(x, srt[:, k] ** ratio, "-", lw=1, label=f"|mu| #{k + 1}")
        if n_zero:
            ax.plot([], [], " ", label=f"{n_zero} with |mu| < {MU_FLOOR:g} per cell "
                                       "(numerically zero) not drawn")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"|mu|^(dt/T), dt={dt_sample:g} s, T={period:.3g} s")
        ax.set_title("exact (Floquet), per-sample equivalent")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        ax = axs[0, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_id = np.log(np.nanmax(absz, axis=1)) / dt_sample
            s_fl = np.log(absmu.max(axis=1)) / period
        ax.plot(x, s_id, "o-" if len(x) <= 25 else "-", ms=3, lw=1, label="identified")
        ax.plot(x, s_fl, "-", lw=2, label="exact (Floquet)")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel(xlabel)
        ax.set_ylabel("growth rate of the least stable mode (1/s)")
        ax.set_title("ln(spectral radius) / sample time")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(title or "eigenvalue magnitude")
    with np.errstate(invalid="ignore"):
        plotted: dict[str, Any] = {
            "rho_id_range": [float(np.nanmin(absz)), float(np.nanmax(absz))]
            if np.isfinite(absz).any() else None}
        if mu_fl is not None:
            plotted["rho_fl_range"] = ([float(np.nanmin(np.nanmax(absmu, axis=1))),
                                        float(np.nanmax(absmu))]
                                       if np.isfinite(absmu).any() else None)
            plotted["mu_below_floor_per_cell"] = n_zero
    return _save(fig, path, plotted)


def stability_map(x: np.ndarray, y: np.ndarray, rho: np.ndarray, path: Path, *,
                  xlabel: str = "", ylabel: str = "", status: np.ndarray | None = None,
                  title: str = "", cbar_label: str = "spectral radius") -> PlotPath:
    """2-D map: spectral radius ``rho`` (len(x), len(y)) as colour centred on 1, the
    rho = 1 contour, and marks for cells whose status is not ok. The colour bar is labelled
    over its whole range on both sides of 1 (`colorbar_ticks`). ``plotted``: ``rho_range``
    of the drawn cells and the colour bar's tick values."""
    x, y, rho = np.asarray(x), np.asarray(y), np.asarray(rho, float)
    fig, ax = plt.subplots(figsize=(6.4, 5.2))
    finite = rho[np.isfinite(rho)]
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        span = max(abs(1 - lo), abs(hi - 1), 1e-9)
        norm = TwoSlopeNorm(vcenter=1.0, vmin=min(lo, 1 - 1e-3 * span) if lo < 1 else 1 - span,
                            vmax=max(hi, 1 + 1e-3 * span) if hi > 1 else 1 + span)
    else:
        norm = None
    m = ax.pcolormesh(x, y, rho.T, cmap="RdBu_r", norm=norm, shading="nearest")
    cb = _colorbar(fig, m, ax, cbar_label)
    if finite.size and finite.min() < 1 < finite.max() and len(x) > 1 and len(y) > 1:
        cs = ax.contour(x, y, np.nan_to_num(rho, nan=np.nanmax(rho)).T, levels=[1.0],
                        colors="k", linewidths=1.2)
        ax.clabel(cs, fmt={1.0: "|z| = 1"}, fontsize=7)
    if status is not None:
        st = np.asarray(status)
        X, Y = np.meshgrid(x, y, indexing="ij")
        for code, (mk, lab) in _STATUS_MARK.items():
            sel = st == code
            if np.any(sel):
                ax.plot(X[sel], Y[sel], mk, color="k", ms=4, mfc="none", label=lab, alpha=0.6)
        if np.any(st != 0):
            ax.legend(fontsize=7, loc="upper right")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title or "stability map")
    drawn = np.asarray(m.get_array(), float)
    drawn = drawn[np.isfinite(drawn)]
    return _save(fig, path, {
        "rho_range": [float(drawn.min()), float(drawn.max())] if drawn.size else None,
        "colorbar_ticks": [float(t) for t in cb.get_ticks()]})


def thumbnails(time: np.ndarray, pos: np.ndarray, euler: np.ndarray, labels: list[str],
               path: Path, title: str = "", note: str = "") -> PlotPath:
    """Small time responses of chosen cells: height z, lateral drift and roll/pitch.

    time (T,) s; pos (k, T, 3) m, euler (k, T, 3) rad; labels: k strings; ``note``: a line
    under the title (e.g. which cells are shown and which are left out). Axes never span
    less than `hphjax.io.plots.MIN_SPAN` (1e-3 m, 1e-3 deg): round-off is drawn flat.
    ``plotted``: per cell the max z (m), max drift (m) and max |roll|, |pitch| (deg).
    """
    k = len(labels)
    cols = int(np.ceil(np.sqrt(k)))
    rows = int(np.ceil(k / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(2.8 * cols, 2.1 * rows + 0.5),
                            squeeze=False, sharex=True)
    cells: list[dict] = []
    for i in range(rows * cols):
        ax = axs[i // cols, i % cols]
        if i >= k:
            ax.axis("off")
            continue
        p, e = pos[i], euler[i]
        drift = np.linalg.norm(p[:, :2] - p[:1, :2], axis=1)
        ax.plot(time, p[:, 2], lw=1, label="z (m)")
        ax.plot(time, drift, lw=1, label="drift (m)")
        ax2 = ax.twinx()
        ax2.plot(time, np.degrees(e[:, 0]), "r", lw=0.8, label="roll (deg)")
        ax2.plot(time, np.degrees(e[:, 1]), "m", lw=0.8, label="pitch (deg)")
        _thumb_floor(ax, "m", (0.97, 0.52))
        _thumb_floor(ax2, "deg", (0.97, 0.42))
        ax2.tick_params(labelsize=6, colors="r")
        ax.tick_params(labelsize=6)
        ax.set_title(labels[i], fontsize=7)
        if i // cols == rows - 1 or i + cols >= k:
            ax.set_xlabel("time (s)", fontsize=6)
            ax.tick_params(labelbottom=True)
        with np.errstate(invalid="ignore"):
            cells.append({"label": labels[i], "max_z_m": float(np.nanmax(p[:, 2])),
                          "max_drift_m": float(np.nanmax(drift)),
                          "max_roll_deg": float(np.nanmax(np.abs(np.degrees(e[:, 0])))),
                          "max_pitch_deg": float(np.nanmax(np.abs(np.degrees(e[:, 1]))))})
        if i == 0:
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, fontsize=5, loc="upper left")
    fig.suptitle((title or "time responses") + (f"\n{note}" if note else ""), fontsize=8)
    return _save(fig, path, {"cells": cells, "note": note})


def _thumb_floor(ax: Axes, unit: str, pos: tuple[float, float]) -> None:
    """`hphjax.io.plots.floor_span` with a short note (thumbnails are small)."""
    span = MIN_SPAN[unit]
    lines = [ln for ln in ax.get_lines() if not str(ln.get_label()).startswith("_")]
    y = (np.concatenate([np.asarray(ln.get_ydata(), float) for ln in lines]) if lines
         else np.zeros(0))
    y = np.asarray(y)[np.isfinite(y)]
    if y.size and np.ptp(y) < span:
        c = 0.5 * (y.min() + y.max())
        ax.set_ylim(c - 0.5 * span, c + 0.5 * span)
        ax.ticklabel_format(axis="y", useOffset=False, style="plain")
        ax.text(*pos, f"{'z, drift' if unit == 'm' else 'angles'}: motion below {span:g} {unit}",
                transform=ax.transAxes, fontsize=5, color="0.35", ha="right")


def _spread_cells(shape: tuple[int, ...], k: int = 9) -> list[int]:
    n = int(np.prod(shape))
    return sorted(set(np.round(np.linspace(0, n - 1, min(k, n))).astype(int).tolist()))


def plot_sweep(out: Path, arrays: dict[str, np.ndarray], meta: dict,
               cells: list[int] | None = None) -> list[Path]:
    """The standard figures of an assembled sweep (see `hphjax.sweep.load`)."""
    out = Path(out)
    dims, shape = meta["dims"], tuple(meta["shape"])
    files: list[Path] = []
    name = meta["vehicle"].get("name", "")
    status = arrays.get("status")
    has_fl = "floquet_mu" in arrays
    period = (meta["floquet_steps"] * meta["vehicle"]["sim"]["dt"]) if has_fl else None
    if has_fl:  # cells whose orbit was not found (verdict "failed") are not drawn
        failed = np.asarray(arrays["floquet_verdict"]) == 3
        arrays = {**arrays, "floquet_mu": np.where(failed[..., None], np.nan,
                                                   arrays["floquet_mu"]),
                  "rho_fl": np.where(failed, np.nan, arrays["rho_fl"])}
    if dims == ["sample"]:
        names = list(meta["coords"])
        if len(names) >= 2:
            x, y = arrays[f"coord:{names[0]}"], arrays[f"coord:{names[1]}"]
            fig, ax = plt.subplots(figsize=(6.4, 5.2))
            rho = arrays["rho_id"]
            finite = np.isfinite(rho)
            lo_hi = (rho[finite].min(), rho[finite].max()) if finite.any() else (1, 1)
            sc = ax.scatter(x[finite], y[finite], c=rho[finite], cmap="RdBu_r",
                            norm=TwoSlopeNorm(1.0, *lo_hi) if lo_hi[0] < 1 < lo_hi[1]
                            else None, s=18)
            ax.scatter(x[~finite], y[~finite], marker="x", c="k", s=14, label="no radius")
            _colorbar(fig, sc, ax, "identified spectral radius")
            ax.set_xlabel(_label(names[0], meta))
            ax.set_ylabel(_label(names[1], meta))
            ax.set_title(f"{name}: sampled stability map")
            files.append(_save(fig, out / "stability_samples.png"))
    elif len(dims) == 1:
        x = arrays[f"coord:{dims[0]}"]
        files.append(eigen_curves(
            x, arrays["eig_id"], out / "eigenvalues.png", xlabel=_label(dims[0], meta),
            status=status, mu_fl=arrays.get("floquet_mu"), dt_sample=meta["dt_sample"],
            period=period, title=f"{name}: eigenvalue magnitude vs {dims[0]}"))
    else:
        x, y = arrays[f"coord:{dims[0]}"], arrays[f"coord:{dims[1]}"]
        sel = (slice(None), slice(None)) + tuple(s // 2 for s in shape[2:])
        extra = "" if len(dims) == 2 else " at " + ", ".join(
            f"{d}={arrays[f'coord:{d}'][s // 2]:g}" for d, s in zip(dims[2:], shape[2:]))
        files.append(stability_map(
            x, y, arrays["rho_id"][sel], out / "stability_map.png",
            xlabel=_label(dims[0], meta), ylabel=_label(dims[1], meta),
            status=None if status is None else status[sel],
            title=f"{name}: identified spectral radius{extra}",
            cbar_label="identified |z| max (per sample)"))
        if has_fl:
            files.append(stability_map(
                x, y, arrays["rho_fl"][sel], out / "stability_map_floquet.png",
                xlabel=_label(dims[0], meta), ylabel=_label(dims[1], meta),
                title=f"{name}: exact spectral radius (Floquet){extra}",
                cbar_label=f"max |mu| per period ({period:.3g} s)"))
    if "thumb_pos" in arrays and "coord:thumb_time" in arrays:
        chosen = cells is not None
        cells = cells if cells is not None else _spread_cells(shape)
        n_all = int(np.prod(shape))
        left = sorted(set(range(n_all)) - set(cells))
        note = (f"cells {', '.join(map(str, cells))} of 0..{n_all - 1} (flat index)"
                + ("" if not left else
                   (f"; left out: {', '.join(map(str, left))}" if len(left) <= 12 else
                    f"; the other {len(left)} are left out")
                   + ("" if chosen else " (evenly spread choice)")
                   + ": hphjax plot DIR --cells i,j,... shows others"))
        flat_pos = arrays["thumb_pos"].reshape((-1,) + arrays["thumb_pos"].shape[len(shape):])
        flat_eul = arrays["thumb_euler"].reshape((-1,) + arrays["thumb_euler"].shape[len(shape):])
        labels = []
        for c in cells:
            ijk = np.unravel_index(c, shape)
            if dims == ["sample"]:
                parts = [f"{n}={arrays[f'coord:{n}'][ijk[0]]:.3g}" for n in meta["coords"]]
            else:
                parts = [f"{d}={arrays[f'coord:{d}'][i]:.3g}" for d, i in zip(dims, ijk)]
            rho = arrays["rho_id"].reshape(-1)[c]
            st = meta["status_codes"][str(int(status.reshape(-1)[c]))] if status is not None \
                else ""
            labels.append(", ".join(parts) + f"\n|z|={rho:.5f} {st}")
        files.append(thumbnails(arrays["coord:thumb_time"], flat_pos[cells], flat_eul[cells],
                                labels, out / "thumbnails.png",
                                f"{name}: time responses of chosen cells", note=note))
    return files
