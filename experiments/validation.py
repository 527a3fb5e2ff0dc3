"""Validation of the rotor model (thesis sec. 3.4.2, Table 3.2): CT-CP of the UMD test rotors.

The two UMD rigs of Table 3.2, at the thesis's speeds and heights (presets
``test_stand_getr`` and ``test_stand_fstr``):

- GETR: R 1.37 m, c 0.27 m, NACA 0012, no twist or taper, 54 / 66 / 78 / 82 RPM, z/R = 2
  (figs. 3.6-3.9);
- FSTR: R 6.5 m, c 1 m, Eppler 387, no twist or taper, 18 RPM, z/R = 0.1 and 0.2
  (figs. 3.10-3.11).

Per case a collective sweep gives CT-CP curves from:

1. ``hphjax``: `hphjax.model.aero.hover_loads` with the preset's linear lift and parabolic drag
   (eq. 2.41, 2.44) and the thesis's inflow (eq. 2.50), 10 elements per blade, kG on the
   inflow (eq. 2.55);
2. ``hphjax_neuralfoil``: the same with the stored NeuralFoil table of the rig's airfoil
   (`hphjax.vehicle.polars`; naca0012, e387); eq. 2.50 takes the inflow from the table's fitted
   lift slope and zero-lift angle (evaluated at theta - alpha0, `hphjax.model.aero.bemt`), so also
   ``hphjax_neuralfoil_uniform``: the table with the uniform inflow (eq. 2.49, iterated on the
   rotor's own thrust, consistent with any polar);
3. ``numpy_bemt``: an independent blade-element momentum theory written here in numpy (not
   hphjax's code): per annulus the exact-angle balance 4 lambda^2 r = (sigma/2)(r^2 +
   lambda^2)(Cl cos phi - Cd sin phi) (Leishman, Principles of Helicopter Aerodynamics, 2nd
   ed., eq. 3.48-3.56 without the small-angle approximations) solved by bisection on 200
   annuli, the same kG scaling of the solved inflow, Cl/Cd from the linear polar or from the
   NeuralFoil table through scipy's RegularGridInterpolator;
4. ``momentum``: CP = kG kappa CT^1.5 / sqrt(2) + sigma Cd0 / 8 (Leishman eq. 3.60 with the
   thesis's kG = P_IGE / P_OGE, eq. 2.54), kappa = 1.15, at the numpy BEMT's CT.

Published data: the thesis plots UMD measurements (its refs. [17], Gilad's UMD thesis, and
[49]) but tabulates none, and the text we have keeps only the figure axes. The searches run for
this experiment (listed in the JSON under ``published_data``) found no tabulated GETR or FSTR
thrust/power point; the only published numbers checked are the tip Reynolds numbers the
thesis states (2.08e5 at 82 RPM, 8.04e5 for the FSTR).

    python experiments/validation.py --out experiments/results/validation [--smoke]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

KAPPA = 1.15  # induced power factor of momentum theory (Leishman ch. 3, typical hover value)
NU = 1.5236e-5  # m^2/s, the thesis's kinematic viscosity (sec. 3.4.2)
CASES = {
    "getr_54": dict(preset="test_stand_getr", rpm=54.0, z_over_r=2.0, polar="naca0012",
                    figure="3.6"),
    "getr_66": dict(preset="test_stand_getr", rpm=66.0, z_over_r=2.0, polar="naca0012",
                    figure="3.7"),
    "getr_78": dict(preset="test_stand_getr", rpm=78.0, z_over_r=2.0, polar="naca0012",
                    figure="3.8"),
    "getr_82": dict(preset="test_stand_getr", rpm=82.0, z_over_r=2.0, polar="naca0012",
                    figure="3.9", thesis_tip_re=2.08e5),
    "fstr_z01": dict(preset="test_stand_fstr", rpm=18.0, z_over_r=0.1, polar="e387",
                     figure="3.10", thesis_tip_re=8.04e5),
    "fstr_z02": dict(preset="test_stand_fstr", rpm=18.0, z_over_r=0.2, polar="e387",
                     figure="3.11", thesis_tip_re=8.04e5),
}
# the literature searches behind "no published data point found" (tool: the session's search
# over stored public pages, docs, issues and code; run 2026-12-17)
SEARCHES = [
    ("pages", "Gamera human powered helicopter rotor test stand thrust power measurements"),
    ("pages", "Gilad flexible rotor extreme ground effect University of Maryland thesis"),
    ("pages", "Schmaus Berry Chopra human powered helicopter rotor AHS paper ground effect"),
    ("docs", "Maryland human powered helicopter rotor test CT CP low Reynolds number"),
    ("pages", "Design Optimization of Gamera II human powered helicopter blade test thrust "
              "power ground effect figure of merit"),
    ("issues", "sub-scale rotor ground effect test rig z/R 0.1 thrust power human powered "
               "helicopter Maryland"),
    ("code", "human powered helicopter rotor ground effect experimental data power thrust"),
]
CT_PROBES = (0.004, 0.006, 0.008, 0.010)  # CT at which the curves are compared


# ----------------------------------------------------------------- independent numpy BEMT


def kg_atlas_np(z_over_r: float) -> float:
    """kG = 1 / (1 + (R / 4z)^2), the Atlas curve (numpy; as the preset's ground effect)."""
    return 1.0 / (1.0 + (0.25 / z_over_r) ** 2)


class LinearPolar:
    """Cl = a alpha (2.41), Cd = Cd0 + K Cl^2 (2.44); stalled past cl_max / a: Cl = 0 and
    Cd = Cd0 + cd90 sin^2 alpha (as the thesis's reversed-flow rule)."""

    def __init__(self, cl_alpha: float, cd0: float, k: float, cl_max: float,
                 cd90: float = 1.98):
        self.a, self.cd0, self.k, self.cl_max, self.cd90 = cl_alpha, cd0, k, cl_max, cd90

    def attached(self, alpha: np.ndarray, re: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The attached-flow branch (no stall cut): what the inflow is solved with."""
        cl = self.a * alpha
        return cl, self.cd0 + self.k * cl**2

    def __call__(self, alpha: np.ndarray, re: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        att = np.abs(alpha) <= self.cl_max / self.a
        cl = np.where(att, self.a * alpha, 0.0)
        cd = np.where(att, self.cd0 + self.k * cl**2, self.cd0 + self.cd90 * np.sin(alpha)**2)
        return cl, cd


class TablePolar:
    """Cl, Cd from an (alpha, Re) table by scipy's linear RegularGridInterpolator, Re clamped
    to the table; outside the table's angles stalled as `LinearPolar`."""

    def __init__(self, table: dict, cd0: float, cd90: float = 1.98):
        from scipy.interpolate import RegularGridInterpolator

        self.re = np.asarray(table["reynolds"], float)
        self.al = np.radians(np.asarray(table["alpha_deg"], float))
        self.cl = RegularGridInterpolator((self.re, self.al), np.asarray(table["cl"], float))
        self.cd = RegularGridInterpolator((self.re, self.al), np.asarray(table["cd"], float))
        self.cd0, self.cd90 = cd0, cd90

    def attached(self, alpha: np.ndarray, re: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The table with alpha and Re clamped to its edges (no stall cut)."""
        alpha, re = np.broadcast_arrays(np.asarray(alpha, float), np.asarray(re, float))
        pts = np.stack([np.clip(re, self.re[0], self.re[-1]),
                        np.clip(alpha, self.al[0], self.al[-1])], -1)
        return self.cl(pts), self.cd(pts)

    def __call__(self, alpha: np.ndarray, re: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        alpha = np.asarray(alpha, float)
        att = (alpha >= self.al[0]) & (alpha <= self.al[-1])
        cl, cd = self.attached(alpha, re)
        return (np.where(att, cl, 0.0),
                np.where(att, cd, self.cd0 + self.cd90 * np.sin(alpha)**2))


def bemt_numpy(theta, sigma: float, polar, omega_r: float, chord: float,
               z_over_r: float, n_annuli: int = 200, nu: float = NU) -> dict:
    """Hover CT, CP of a rectangular, untwisted rotor by annulus momentum (numpy only).

    Per annulus r (midpoints of ``n_annuli`` equal annuli on 0..1) the OGE inflow lambda
    solves 4 lambda^2 r = (sigma/2)(r^2 + lambda^2)(Cl cos phi - Cd sin phi), phi =
    atan(lambda/r), alpha = theta - phi (bisection, 80 halvings) with the polar's attached
    branch (``polar.attached``: a stalled annulus keeps the inflow its attached lift would
    induce, as the thesis's closed-form inflow does); the loads use kG lambda (eq. 2.55) and
    the full polar (stall included).
    Args: theta collective, rad (a float, or a function of r: a twisted blade); sigma
      solidity; omega_r tip speed, m/s.
    Returns: dict CT, CP, stalled annuli, lambda (n_annuli,).
    """
    r = (np.arange(n_annuli) + 0.5) / n_annuli
    dr = 1.0 / n_annuli
    theta = theta(r) if callable(theta) else np.full_like(r, theta)

    def residual(lam):
        phi = np.arctan2(lam, r)
        u2 = r**2 + lam**2
        cl, cd = polar.attached(theta - phi, np.sqrt(u2) * omega_r * chord / nu)
        return 4.0 * lam**2 * r - 0.5 * sigma * u2 * (cl * np.cos(phi) - cd * np.sin(phi))

    lo, hi = np.zeros_like(r), np.full_like(r, 0.6)
    g0 = residual(lo)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        neg = residual(mid) < 0.0
        lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
    lam = np.where(g0 >= 0.0, 0.0, 0.5 * (lo + hi)) * kg_atlas_np(z_over_r)
    phi = np.arctan2(lam, r)
    u2 = r**2 + lam**2
    alpha = theta - phi
    cl, cd = polar(alpha, np.sqrt(u2) * omega_r * chord / nu)
    ct = float(np.sum(0.5 * sigma * u2 * (cl * np.cos(phi) - cd * np.sin(phi)) * dr))
    cp = float(np.sum(0.5 * sigma * u2 * (cl * np.sin(phi) + cd * np.cos(phi)) * r * dr))
    stalled = int(np.sum(cl != polar.attached(alpha, np.sqrt(u2) * omega_r * chord / nu)[0]))
    return {"CT": ct, "CP": cp, "stalled": stalled, "lambda": lam}


def momentum_cp(ct: np.ndarray, sigma: float, cd0: float, kg: float,
                kappa: float = KAPPA) -> np.ndarray:
    """CP = kG kappa CT^1.5 / sqrt(2) + sigma Cd0 / 8 (Leishman eq. 3.60; kG of eq. 2.54)."""
    ct = np.maximum(np.asarray(ct, float), 0.0)
    return kg * kappa * ct**1.5 / math.sqrt(2.0) + sigma * cd0 / 8.0


# ------------------------------------------------------------------------------ hphjax side


def hphjax_sweep(v, pitches_deg: np.ndarray, rpm: float, z_over_r: float) -> dict:
    """CT, CP (npitch,) of rotor 0 of ``v`` from `hphjax.model.aero.hover_loads`, one jit + vmap."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from hphjax.model import aero, model
    from hphjax.vehicle.units import rpm_to_rad_s

    b = model.build(v)
    props = aero.element_props(v, b.index)
    opts = aero.options(v)
    omega = rpm_to_rad_s(rpm)
    ne = int(np.asarray(props.r).shape[0])

    @jax.jit
    @jax.vmap
    def loads(pitch):
        p = dataclasses.replace(props, pitch=jnp.full((ne,), pitch))
        T, _, P, diag = aero.hover_loads(p, opts, b.index, jnp.full(v.n_rotors, omega),
                                         z_over_r)
        return T[0], P[0], jnp.sum(diag["stalled"])

    T, P, st = (np.asarray(x) for x in loads(jnp.radians(jnp.asarray(pitches_deg, float))))
    r = v.rotors[0]
    area = math.pi * r.radius**2
    vt = omega * r.radius
    rho = v.env.rho
    return {"CT": (T / (rho * area * vt**2)).tolist(), "CP": (P / (rho * area * vt**3)).tolist(),
            "stalled_elements": st.astype(int).tolist()}


def rising(ct: list, cp: list) -> tuple[np.ndarray, np.ndarray]:
    """A curve up to its largest CT (past it the rotor stalls: drawn as one point less)."""
    k = int(np.argmax(np.asarray(ct, float))) + 1
    return np.asarray(ct, float)[:k], np.asarray(cp, float)[:k]


def _at_ct(ct: list, cp: list, probe: float) -> float | None:
    """CP interpolated at CT = probe on the rising part of a curve (None: out of range)."""
    ct, cp = np.asarray(ct, float), np.asarray(cp, float)
    k = int(np.argmax(ct)) + 1
    c, p = ct[:k], cp[:k]
    order = np.argsort(c)
    c, p = c[order], p[order]
    if not (c[0] <= probe <= c[-1]):
        return None
    return float(np.interp(probe, c, p))


def run_case(name: str, spec: dict, pitches: np.ndarray, n_annuli: int) -> dict:
    from hphjax.vehicle import config, polars
    from hphjax.vehicle.units import rpm_to_rad_s

    v = config.load_vehicle(preset=spec["preset"])
    r = v.rotors[0]
    af = r.airfoil
    omega = rpm_to_rad_s(spec["rpm"])
    vt = omega * r.radius
    chord = float(np.mean(np.atleast_1d(r.chord)))
    sigma = r.n_blades * chord / (math.pi * r.radius)
    tip_re = vt * chord / NU
    kg = kg_atlas_np(spec["z_over_r"])
    cd0 = float(np.mean(np.atleast_1d(af.cd0)))
    table = polars.load(spec["polar"])
    v_nf = config.load_with_polar(preset=spec["preset"], polar=spec["polar"],
                                  reynolds=0.75 * tip_re)
    v_nf_u = config.load_with_polar(preset=spec["preset"], polar=spec["polar"],
                                    reynolds=0.75 * tip_re, overrides=("aero.inflow=uniform",))
    t0 = time.perf_counter()
    curves = {
        "hphjax": hphjax_sweep(v, pitches, spec["rpm"], spec["z_over_r"]),
        "hphjax_neuralfoil": hphjax_sweep(v_nf, pitches, spec["rpm"], spec["z_over_r"]),
        "hphjax_neuralfoil_uniform": hphjax_sweep(v_nf_u, pitches, spec["rpm"],
                                                  spec["z_over_r"]),
    }
    t_hph = time.perf_counter() - t0
    lin = LinearPolar(float(np.mean(np.atleast_1d(af.cl_alpha))), cd0,
                      float(np.mean(np.atleast_1d(af.k))), af.cl_max, af.cd90)
    tab = TablePolar(table, cd0, af.cd90)
    t0 = time.perf_counter()
    for key, pol in (("numpy_bemt", lin), ("numpy_bemt_neuralfoil", tab)):
        rows = [bemt_numpy(math.radians(p), sigma, pol, vt, chord, spec["z_over_r"], n_annuli)
                for p in pitches]
        curves[key] = {"CT": [x["CT"] for x in rows], "CP": [x["CP"] for x in rows],
                       "stalled_annuli": [x["stalled"] for x in rows]}
    t_np = time.perf_counter() - t0
    ct_mt = np.asarray(curves["numpy_bemt"]["CT"])
    curves["momentum"] = {"CT": ct_mt.tolist(),
                          "CP": momentum_cp(ct_mt, sigma, cd0, kg).tolist()}
    probes = {}
    for c in CT_PROBES:
        probes[f"{c:g}"] = {k: _at_ct(cv["CT"], cv["CP"], c) for k, cv in curves.items()}
    fit = polars.linear_fit(table, 0.75 * tip_re)
    return {
        "thesis_figure": spec["figure"], "preset": spec["preset"], "rpm": spec["rpm"],
        "z_over_r": spec["z_over_r"], "kG": kg, "radius_m": r.radius, "chord_m": chord,
        "n_blades": r.n_blades, "solidity": sigma, "tip_reynolds": tip_re,
        "thesis_tip_reynolds": spec.get("thesis_tip_re"),
        "airfoil_linear": {"cl_alpha": lin.a, "cd0": cd0, "k": lin.k, "cl_max": lin.cl_max},
        "polar": spec["polar"], "polar_fit_at_0.75_tip_re": fit,
        "pitch_deg": pitches.tolist(), "elements_per_blade": r.n_elements,
        "numpy_annuli": n_annuli, "curves": curves, "cp_at_ct": probes,
        "wall_s": {"hphjax": t_hph, "numpy": t_np},
    }


def figure(results: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hphjax.io.plots import save as _save

    names = list(results)
    ncol = 3
    nrow = math.ceil(len(names) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(5 * ncol, 4 * nrow), squeeze=False)
    style = {"hphjax": ("C0", "o-"), "hphjax_neuralfoil": ("C1", "s-"),
             "hphjax_neuralfoil_uniform": ("C4", "^-"),
             "numpy_bemt": ("C2", "--"), "numpy_bemt_neuralfoil": ("C3", ":"),
             "momentum": ("k", "-.")}
    for ax, name in zip(axes.ravel(), names):
        res = results[name]
        for key, cv in res["curves"].items():
            col, ls = style[key]
            ct, cp = rising(cv["CT"], cv["CP"])
            ax.plot(ct, cp, ls, color=col, ms=3, lw=1, label=key)
        ax.set_title(f"{name}: {res['rpm']:g} RPM, z/R = {res['z_over_r']:g} "
                     f"(thesis fig. {res['thesis_figure']})", fontsize=9)
        ax.set_xlabel("CT")
        ax.set_ylabel("CP")
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    for ax in axes.ravel()[len(names):]:
        ax.axis("off")
    fig.suptitle("Validation (thesis sec. 3.4.2): UMD GETR and FSTR rotors, CT-CP "
                 "(each curve to its largest CT)")
    return _save(fig, path)


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/results/validation", help="output folder")
    p.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    p.add_argument("--pitch-max", type=float, default=14.0, help="largest collective, deg")
    p.add_argument("--pitch-step", type=float, default=1.0, help="collective step, deg")
    p.add_argument("--annuli", type=int, default=200, help="annuli of the numpy BEMT")
    p.add_argument("--replot", action="store_true",
                   help="redraw the figure from --out/validation.json only")
    p.add_argument("--smoke", action="store_true", help="two cases, 4 pitches (seconds)")
    a = p.parse_args(argv)
    if a.smoke:
        a.cases, a.pitch_step, a.pitch_max, a.annuli = ["getr_82", "fstr_z01"], 4.0, 12.0, 40
    return a


def main(argv=None) -> int:
    args = parse(argv)
    if args.replot:
        d = json.loads((Path(args.out) / "validation.json").read_text())
        print(f"wrote {figure(d['cases'], Path(args.out) / d['figure'])}")
        return 0
    from hphjax.model.api import configure

    configure(True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    pitches = np.arange(0.0, args.pitch_max + 1e-9, args.pitch_step)
    results = {}
    for name in args.cases:
        print(f"[validation] {name}", file=sys.stderr)
        results[name] = run_case(name, CASES[name], pitches, args.annuli)
    fig = figure(results, out / "validation_ct_cp.png")
    from hphjax.vehicle import polars

    report = {
        "experiment": "validation", "smoke": args.smoke,
        "command": "python experiments/validation.py" + (" --smoke" if args.smoke else ""),
        "kappa": KAPPA, "nu": NU, "figure": fig.name,
        "published_data": {
            "found": [],
            "statement": ("No tabulated GETR or FSTR thrust/power measurement was found: the "
                          "thesis plots UMD data (its refs. [17] Gilad, [49]) without a table, "
                          "and the searches below returned no data. Only the thesis's stated "
                          "tip Reynolds numbers are compared."),
            "searches": [{"corpus": c, "query": q} for c, q in SEARCHES],
        },
        "polar_provenance": {n: polars.load(n)["provenance"] for n in {"naca0012", "e387"}},
        "cases": results,
    }
    path = out / "validation.json"
    from hphjax.io.results import write_json

    write_json(path, report)
    for name, r in results.items():
        row = r["cp_at_ct"]["0.008"]
        print(f"{name}: tip Re {r['tip_reynolds']:.3g} (thesis {r['thesis_tip_reynolds']}); "
              "CP at CT=0.008: " + ", ".join(f"{k} {v:.3e}" if v is not None else f"{k} -"
                                             for k, v in row.items()))
    print(f"wrote {path} and {fig}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
