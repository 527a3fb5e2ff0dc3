"""Figures of parameter sweeps (matplotlib on numpy arrays only; never imports jax).

1-D: eigenvalue magnitudes versus the swept parameter (thesis figs. 4.14, 4.15), identified
and exact side by side. 2-D: stability maps (spectral radius colour centred on 1, the
stable/unstable contour, per-cell status marks). Thumbnails: small time responses of
chosen cells.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import TwoSlopeNorm  # noqa: E402

from hphjax.plots import _save  # noqa: E402

_STATUS_MARK = {1: ("x", "diverged"), 2: (".", "left 10 m box"), 3: ("s", "not identified")}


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
                 title: str = "") -> Path:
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
        ratio = dt_sample / period
        absmu = np.abs(np.asarray(mu_fl))
        ax = axs[0, 1]
        top = min(absmu.shape[1], 6)
        order = np.argsort(-absmu, axis=1)[:, :top]
        srt = np.take_along_axis(absmu, order, axis=1)
        for k in range(top):
            ax.plot(x, srt[:, k] ** ratio, "-", lw=1, label=f"|mu| #{k + 1}")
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
    return _save(fig, path)


def stability_map(x: np.ndarray, y: np.ndarray, rho: np.ndarray, path: Path, *,
                  xlabel: str = "", ylabel: str = "", status: np.ndarray | None = None,
                  title: str = "", cbar_label: str = "spectral radius") -> Path:
    """2-D map: spectral radius ``rho`` (len(x), len(y)) as colour centred on 1, the
    rho = 1 contour, and marks for cells whose status is not ok."""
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
    fig.colorbar(m, ax=ax, label=cbar_label)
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
    return _save(fig, path)


def thumbnails(time: np.ndarray, pos: np.ndarray, euler: np.ndarray, labels: list[str],
               path: Path, title: str = "") -> Path:
    """Small time responses of chosen cells: height z, lateral drift and roll/pitch.

    time (T,); pos, euler (k, T, 3); labels: k strings.
    """
    k = len(labels)
    cols = int(np.ceil(np.sqrt(k)))
    rows = int(np.ceil(k / cols))
    fig, axs = plt.subplots(rows, cols, figsize=(2.6 * cols, 2.0 * rows), squeeze=False,
                            sharex=True)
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
        ax2.tick_params(labelsize=6, colors="r")
        ax.tick_params(labelsize=6)
        ax.set_title(labels[i], fontsize=7)
        if i == 0:
            h1, l1 = ax.get_legend_handles_labels()
            h2, l2 = ax2.get_legend_handles_labels()
            ax.legend(h1 + h2, l1 + l2, fontsize=5, loc="upper left")
    fig.suptitle(title or "time responses", fontsize=9)
    return _save(fig, path)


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
            sc = ax.scatter(x[finite], y[finite], c=rho[finite], cmap="RdBu_r",
                            norm=TwoSlopeNorm(1.0) if finite.any() and rho[finite].min() < 1 <
                            rho[finite].max() else None, s=18)
            ax.scatter(x[~finite], y[~finite], marker="x", c="k", s=14, label="no radius")
            fig.colorbar(sc, ax=ax, label="identified spectral radius")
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
        cells = cells if cells is not None else _spread_cells(shape)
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
                                f"{name}: time responses of chosen cells"))
    return files
