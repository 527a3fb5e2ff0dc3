"""How much real airfoil polars move the Gamera rotor's CT-CP and hover power.

The thesis's airfoil (Table 4.1: Cl_alpha 6.45 /rad through alpha = 0, Cd = 0.01216 + 0.013
Cl^2; eq. 2.41, 2.44) against NeuralFoil tables of Eppler 387 (the FSTR's Gamera blade, Table
3.2), NACA 0012 and the DAE-11/21/31 sections of the Daedalus HPA (`hphjax.vehicle.polars`). One
Gamera rotor (R 6.5 m, c 1 m, 2 blades, no twist, 20 RPM) on the ``test_stand`` preset:

- CT-CP curves over the collective at z/R = 2 and at Gamera's hover height z/R = 0.1;
- hover power of the whole Gamera (preset ``gamera``: four rotors, its total mass) at
  z/R = 0.1 and out of ground effect (kG = 1): the collective at which each rotor carries a
  quarter of the weight at 20 RPM, and the power there; and the thrust and power at the
  thesis's 5 deg collective.

Each polar is run three ways: hphjax with the thesis's inflow (eq. 2.50, which takes the
table's fitted lift slope and zero-lift angle, at theta - alpha0: `hphjax.vehicle.polars`),
hphjax with the uniform inflow (eq. 2.49, iterated on the rotor's own thrust: consistent with
any table), and the independent numpy BEMT of experiments/validation.py (annulus momentum with
the table).

    python experiments/polar_study.py --out experiments/results/polars [--smoke]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

POLARS = ("e387", "naca0012", "dae11", "dae21", "dae31")
HEIGHTS = {"z/R=2": 2.0, "z/R=0.1": 0.1}
HOVER_HEIGHTS = {"IGE z/R=0.1": 0.1, "OGE": None}  # None: ground effect off (kG = 1)
RPM = 20.0
THESIS_PITCH = 5.0


def _validation_module():
    """experiments/validation.py (its numpy BEMT and the hphjax sweep helper)."""
    path = Path(__file__).resolve().parent / "validation.py"
    spec = importlib.util.spec_from_file_location("validation", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _vehicle(polar: str | None, inflow: str, oge: bool, reynolds: float):
    from hphjax.vehicle import config

    sets = [f'aero.inflow="{inflow}"', f"powerplant.rpm={RPM}"]
    if oge:
        sets.append('aero.ground_effect="none"')
    if polar is None:
        return config.load_vehicle(preset="test_stand", overrides=sets)
    return config.load_with_polar(preset="test_stand", polar=polar, overrides=tuple(sets),
                                  reynolds=reynolds)


def _hover_point(pitch: np.ndarray, thrust: np.ndarray, power: np.ndarray,
                 target: float) -> dict:
    """Collective, power at thrust = target on the rising part of a fine pitch sweep."""
    k = int(np.argmax(thrust)) + 1
    t, p, th = thrust[:k], power[:k], pitch[:k]
    if not (t.min() <= target <= t.max()):
        return {"pitch_deg": None, "power_W": None, "max_thrust_N": float(thrust.max())}
    return {"pitch_deg": float(np.interp(target, t, th)),
            "power_W": float(np.interp(target, t, p)), "max_thrust_N": float(thrust.max())}


def run(args) -> dict:
    from hphjax.model import model
    from hphjax.vehicle import config, polars
    from hphjax.vehicle.units import rpm_to_rad_s

    V = _validation_module()
    stand = config.load_vehicle(preset="test_stand")
    r = stand.rotors[0]
    af = r.airfoil
    omega = rpm_to_rad_s(RPM)
    vt = omega * r.radius
    rho = stand.env.rho
    area = math.pi * r.radius**2
    sigma = r.n_blades * r.chord / (math.pi * r.radius)
    tip_re = vt * r.chord / V.NU
    re_fit = 0.75 * tip_re
    g = config.load_vehicle(preset="gamera")
    mass = float(model.build(g).mj_model.body_mass.sum())
    weight = mass * g.env.g
    target = weight / g.n_rotors
    pitches = np.arange(args.pitch_min, args.pitch_max + 1e-9, args.pitch_step)
    fine = np.arange(args.pitch_min, args.pitch_max + 1e-9, args.fine_step)
    out = {"rotor": {"radius_m": r.radius, "chord_m": r.chord, "n_blades": r.n_blades,
                     "rpm": RPM, "solidity": sigma, "tip_reynolds": tip_re},
           "gamera": {"mass_kg": mass, "weight_N": weight, "rotors": g.n_rotors,
                      "thrust_per_rotor_N": target},
           "pitch_deg": pitches.tolist(), "fits": {}, "curves": {}, "hover": {},
           "thesis_pitch": {}}
    names = [None, *args.polars]
    for pol in names:
        key = "thesis_linear" if pol is None else pol
        t = None if pol is None else polars.load(pol)
        if t is not None:
            out["fits"][key] = polars.linear_fit(t, re_fit)
        npol = (V.LinearPolar(af.cl_alpha, af.cd0, af.k, af.cl_max, af.cd90) if t is None
                else V.TablePolar(t, af.cd0, af.cd90))
        out["curves"][key] = {}
        for hname, zr in HEIGHTS.items():
            cur = {}
            for inflow in ("local", "uniform"):
                cur[f"hphjax_{inflow}"] = V.hphjax_sweep(_vehicle(pol, inflow, False, re_fit),
                                                         pitches, RPM, zr)
            rows = [V.bemt_numpy(math.radians(p), sigma, npol, vt, r.chord, zr, args.annuli)
                    for p in pitches]
            cur["numpy_bemt"] = {"CT": [x["CT"] for x in rows], "CP": [x["CP"] for x in rows]}
            out["curves"][key][hname] = cur
        hov = {}
        thp = {}
        for hname, zr in HOVER_HEIGHTS.items():
            oge = zr is None
            z = 2.0 if oge else zr  # with the ground effect off the height does not matter
            for inflow in ("local", "uniform"):
                h = V.hphjax_sweep(_vehicle(pol, inflow, oge, re_fit), fine, RPM, z)
                T = np.asarray(h["CT"]) * rho * area * vt**2
                P = np.asarray(h["CP"]) * rho * area * vt**3
                pt = _hover_point(fine, T, P, target)
                if pt["power_W"] is not None:
                    pt["gamera_power_W"] = pt["power_W"] * g.n_rotors
                hov[f"{hname}|hphjax_{inflow}"] = pt
                i = int(np.argmin(np.abs(fine - THESIS_PITCH)))
                thp[f"{hname}|hphjax_{inflow}"] = {"thrust_N": float(T[i]),
                                                   "power_W": float(P[i])}
            zr_np = 1e6 if oge else zr  # kG(1e6) = 1 - 6e-14
            hov[f"{hname}|numpy_bemt"] = _numpy_hover(V, npol, sigma, vt, r.chord, zr_np,
                                                      rho, area, target, args)
            if hov[f"{hname}|numpy_bemt"]["power_W"] is not None:
                hov[f"{hname}|numpy_bemt"]["gamera_power_W"] = \
                    hov[f"{hname}|numpy_bemt"]["power_W"] * g.n_rotors
            x = V.bemt_numpy(math.radians(THESIS_PITCH), sigma, npol, vt, r.chord, zr_np,
                             args.annuli)
            thp[f"{hname}|numpy_bemt"] = {"thrust_N": x["CT"] * rho * area * vt**2,
                                          "power_W": x["CP"] * rho * area * vt**3}
        out["hover"][key] = hov
        out["thesis_pitch"][key] = thp
        print(f"[polar_study] {key}: " + ", ".join(
            f"{k} {v['gamera_power_W']:.1f} W" for k, v in hov.items()
            if v.get("gamera_power_W") is not None), file=sys.stderr)
    return out


def _numpy_hover(V, npol, sigma, vt, chord, zr, rho, area, target, args) -> dict:
    """Collective for thrust = target by bisection on the numpy BEMT (rising branch)."""
    def thrust(p):
        x = V.bemt_numpy(math.radians(p), sigma, npol, vt, chord, zr, args.annuli)
        return x["CT"] * rho * area * vt**2, x["CP"] * rho * area * vt**3

    scan = np.arange(args.pitch_min, args.pitch_max + 1e-9, 1.0)  # bracket below any stall
    above = [p for p in scan if thrust(p)[0] >= target]
    if not above or above[0] == scan[0]:
        return {"pitch_deg": None, "power_W": None}
    hi = float(above[0])
    lo = hi - 1.0
    for _ in range(args.bisect):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if thrust(mid)[0] < target else (lo, mid)
    p = 0.5 * (lo + hi)
    return {"pitch_deg": p, "power_W": thrust(p)[1]}


def figure(res: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hphjax.io.plots import save as _save

    V = _validation_module()
    fig, axes = plt.subplots(1, len(HEIGHTS), figsize=(6.5 * len(HEIGHTS), 4.8), squeeze=False)
    for ax, hname in zip(axes[0], HEIGHTS):
        for i, (key, cur) in enumerate(res["curves"].items()):
            c = cur[hname]
            col = "k" if key == "thesis_linear" else f"C{i}"
            ax.plot(*V.rising(c["hphjax_local"]["CT"], c["hphjax_local"]["CP"]), "-", color=col,
                    lw=1.4,
                    label=f"{key}: hphjax eq. 2.50")
            ax.plot(*V.rising(c["hphjax_uniform"]["CT"], c["hphjax_uniform"]["CP"]), "--",
                    color=col,
                    lw=0.9, label=f"{key}: hphjax uniform")
            ax.plot(*V.rising(c["numpy_bemt"]["CT"], c["numpy_bemt"]["CP"]), ":", color=col,
                    lw=1.4,
                    label=f"{key}: numpy BEMT")
        ax.set_title(f"Gamera rotor, {res['rotor']['rpm']:g} RPM, {hname}")
        ax.set_xlabel("CT")
        ax.set_ylabel("CP")
        ax.set_xlim(left=0)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=5.5, ncol=2)
    fig.suptitle("Thesis polar (linear lift, parabolic drag) vs NeuralFoil tables (each curve "
                 "to its largest CT)")
    return _save(fig, path)


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/results/polars", help="output folder")
    p.add_argument("--polars", nargs="+", default=list(POLARS), choices=list(POLARS))
    p.add_argument("--pitch-min", type=float, default=-6.0,
                   help="smallest collective, deg (cambered sections lift at 0 deg)")
    p.add_argument("--pitch-max", type=float, default=14.0, help="largest collective, deg")
    p.add_argument("--pitch-step", type=float, default=1.0, help="CT-CP collective step, deg")
    p.add_argument("--fine-step", type=float, default=0.05,
                   help="collective step of the hover-power search, deg")
    p.add_argument("--annuli", type=int, default=200, help="annuli of the numpy BEMT")
    p.add_argument("--bisect", type=int, default=30, help="numpy hover-collective halvings")
    p.add_argument("--replot", action="store_true",
                   help="redraw the figure from --out/polar_study.json only")
    p.add_argument("--smoke", action="store_true", help="one polar, coarse (seconds)")
    a = p.parse_args(argv)
    if a.smoke:
        a.polars, a.pitch_step, a.fine_step, a.annuli, a.bisect = ["e387"], 4.0, 1.0, 40, 8
    return a


def main(argv=None) -> int:
    args = parse(argv)
    if args.replot:
        d = json.loads((Path(args.out) / "polar_study.json").read_text())
        print(f"wrote {figure(d, Path(args.out) / d['figure'])}")
        return 0
    from hphjax.model.api import configure
    from hphjax.vehicle import polars

    configure(True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    res = run(args)
    res["wall_s"] = time.perf_counter() - t0
    fig = figure(res, out / "polar_ct_cp.png")
    res.update({"experiment": "polar_study", "smoke": args.smoke, "figure": fig.name,
                "command": "python experiments/polar_study.py" + (" --smoke" if args.smoke
                                                                   else ""),
                "provenance": {n: polars.load(n)["provenance"] for n in args.polars}})
    path = out / "polar_study.json"
    from hphjax.io.results import write_json

    write_json(path, res)
    print(f"wrote {path} and {fig}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
