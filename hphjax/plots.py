"""Figures (matplotlib on numpy arrays only; never imports jax)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def time_response(tr: dict, path: Path, title: str = "") -> Path:
    """Carrier XYZ, UVW, roll/pitch/yaw and PQR versus time (thesis fig. 4.6 layout)."""
    t = tr["time"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    panels = [
        (ax[0, 0], tr["pos"], ("x", "y", "z"), "position (m)"),
        (ax[0, 1], tr["vel"], ("u (x)", "v (y)", "w (z)"), "velocity, world (m/s)"),
        (ax[1, 0], np.degrees(tr["euler"]), ("roll", "pitch", "yaw"), "attitude (deg)"),
        (ax[1, 1], tr["rates"], ("p", "q", "r"), "body rates (rad/s)"),
    ]
    for a, y, labels, ylabel in panels:
        for j, lab in enumerate(labels):
            a.plot(t, y[:, j], label=lab)
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
        a.legend(loc="best", fontsize=8)
    for a in ax[1]:
        a.set_xlabel("time (s)")
    fig.suptitle(title or "time response")
    return _save(fig, path)


def rotor_response(tr: dict, path: Path, names=None, title: str = "") -> Path:
    """Per-rotor drive torque, speed, thrust and shaft power versus time (thesis fig. 4.7)."""
    t = tr["time"]
    nr = tr["torque"].shape[1]
    names = names or [f"rotor {i}" for i in range(nr)]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7), sharex=True)
    series = [(ax[0, 0], tr["torque"], "drive torque (N m)"),
              (ax[0, 1], tr["omega"] * 60 / (2 * np.pi), "rotor speed (RPM)"),
              (ax[1, 0], tr["thrust"], "thrust (N)"), (ax[1, 1], tr["power"], "shaft power (W)")]
    for a, y, ylabel in series:
        for i in range(nr):
            a.plot(t, y[:, i], label=names[i], lw=1)
        a.set_ylabel(ylabel)
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8)
    for a in ax[1]:
        a.set_xlabel("time (s)")
    fig.suptitle(title or "rotors")
    return _save(fig, path)


def zplane(eigs: dict[str, np.ndarray], path: Path, title: str = "") -> Path:
    """Eigenvalues in the z-plane with the unit circle, and a zoom on z = 1 (slow modes).

    ``eigs`` maps a label to complex z (all at the same sample time).
    """
    fig, axes = plt.subplots(1, 2, figsize=(12, 6))
    th = np.linspace(0, 2 * np.pi, 2000)
    markers = ["x", "o", "+", "s", "^"]
    allz = np.concatenate([np.asarray(z).ravel() for z in eigs.values()] or [np.ones(1)])
    near = allz[np.abs(allz - 1) < 0.3]
    half = max(0.02, 1.3 * np.max(np.abs(near - 1))) if near.size else 0.1
    for k, ax in enumerate(axes):
        ax.plot(np.cos(th), np.sin(th), "k-", lw=1, label="|z| = 1")
        for i, (lab, z) in enumerate(eigs.items()):
            z = np.asarray(z)
            mk = markers[i % len(markers)]
            if mk in "os^":
                ax.scatter(z.real, z.imag, marker=mk, s=60, label=lab, facecolors="none",
                           edgecolors=f"C{i}")
            else:
                ax.scatter(z.real, z.imag, marker=mk, s=60, label=lab, color=f"C{i}")
        ax.set_aspect("equal")
        ax.axhline(0, color="0.7", lw=0.5)
        ax.axvline(0, color="0.7", lw=0.5)
        ax.set_xlabel("Re z")
        ax.set_ylabel("Im z")
        ax.grid(alpha=0.3)
        if k == 1:
            ax.set_xlim(1 - half, 1 + half)
            ax.set_ylim(-half, half)
            ax.set_title("zoom on z = 1")
    axes[0].legend(fontsize=8, loc="lower left")
    axes[0].set_title(title or "eigenvalues (z-plane)")
    return _save(fig, path)


def tornado(param_names, output_names, E, path: Path, title: str = "",
            ref_labels=None, max_panels: int = 6) -> Path:
    """Tornado plot of elasticities: one panel per output, one bar per parameter.

    ``E`` (n_outputs, n_params): normalised sensitivities (d ln y / d ln p, or the relative
    change per reference step for parameters at 0; ``ref_labels`` names that step). The
    bars of each panel are sorted by magnitude, largest on top; red decreases the output.
    """
    E = np.asarray(E, dtype=float)
    k = min(len(output_names), max_panels)
    cols = min(k, 3)
    rows = int(np.ceil(k / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.6 * cols, 0.45 * len(param_names) * rows
                                                  + 1.6 * rows), squeeze=False)
    labels = [f"{n} ({r})" if r else n for n, r in
              zip(param_names, ref_labels or [""] * len(param_names))]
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
    fig.suptitle(title or "sensitivity (elasticities)")
    return _save(fig, path)


def tuning_convergence(history: list[dict], param_names, path: Path, title: str = "",
                       grid=None) -> Path:
    """Design tuning: objective and spectral radius, constraints, parameters per iteration.

    ``history``: rows of `hphjax.tune.TuneResult.history`. ``grid`` (optional): dict with
    ``x`` (grid values of the first parameter), ``y`` (objective) and ``best`` (index) to
    draw the sweep's curve beside the tuning path.
    """
    it = np.array([h["iter"] for h in history])
    n = 4 if grid is not None else 3
    fig, ax = plt.subplots(1, n, figsize=(4.4 * n, 3.8))
    ax[0].plot(it, [h["radius"] for h in history], "o-", label="max |mu|")
    ax[0].plot(it, [h["objective"] for h in history], "s--", ms=3, label="objective")
    ax[0].axhline(1.0, color="k", lw=0.8, ls=":")
    ax[0].set_xlabel("gradient evaluation")
    ax[0].set_ylabel("spectral radius")
    ax[0].legend(fontsize=8)
    ax[0].grid(alpha=0.3)
    names = sorted({k for h in history for k in h["constraints"]})
    for nm in names:
        ax[1].plot(it, [h["constraints"].get(nm, np.nan) for h in history], "o-", ms=3,
                   label=nm)
    ax[1].axhline(0.0, color="k", lw=0.8)
    ax[1].set_xlabel("gradient evaluation")
    ax[1].set_ylabel("normalised constraint g (feasible <= 0)")
    ax[1].legend(fontsize=8)
    ax[1].grid(alpha=0.3)
    th = np.array([h["theta"] for h in history])
    for j, nm in enumerate(param_names):
        ax[2].plot(it, th[:, j], "o-", ms=3, label=nm)
    ax[2].set_xlabel("gradient evaluation")
    ax[2].set_ylabel("design value (user units)")
    ax[2].legend(fontsize=8)
    ax[2].grid(alpha=0.3)
    if grid is not None:
        ax[3].plot(grid["x"], grid["y"], ".-", color="0.5", label="grid sweep")
        if grid.get("best", -1) >= 0:
            b = grid["best"]
            ax[3].plot(grid["x"][b], grid["y"][b], "k*", ms=12, label="grid optimum")
        ax[3].plot(th[:, 0], [h["objective"] for h in history], "o-", color="C1", ms=4,
                   label="tuning path")
        ax[3].axhline(1.0, color="k", lw=0.8, ls=":")
        ax[3].set_xlabel(param_names[0])
        ax[3].set_ylabel("objective")
        ax[3].legend(fontsize=8)
        ax[3].grid(alpha=0.3)
    fig.suptitle(title or "design tuning")
    return _save(fig, path)
