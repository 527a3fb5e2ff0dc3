"""Verification (thesis sec. 3.4.1, Table 3.1): discretisation error of elements, time step
and Floquet multipliers by Richardson extrapolation and the GCI (`hphjax.analysis.verification`).

Three studies, each a ladder of solutions and `richardson` on its triples (Roache 1998;
Celik et al. 2008: apparent order p, extrapolated value, GCI_fine = 1.25 e_a / (r^p - 1)):

1. elements per blade: CP and CT of one rotor in hover from the force function
   (`hphjax.model.aero.hover_loads`; thesis local inflow, eq. 2.50) for the thesis's N = 10, 30, 45
   (ratios 3, 1.5) and a constant-ratio ladder N = 10, 20, 40, 80, 160 (h = 1/N, r = 2);
   for the test-stand rotor (Gamera blade, Table 4.1: untapered, untwisted, no cut-out, hub at
   z/R = 2) and for a tapered, twisted blade given by laws (`[rotors.geometry]`: cut-out 0.1,
   root chord 1.2 m, taper 0.5, 6 deg at 0.75 R, -8 deg/R twist). All rotors of a study sit
   in one vehicle, so one ``hover_loads`` call (one compile) gives every N.
2. time step ``sim.dt`` (explicit Euler, expected order 1): the thesis baseline (Gamera,
   no ground, spin-up from rest at 0.65 m) at dt = 10, 5, 2.5, 1.25, 0.625 ms; quantities at
   t = --horizon s: hub-plane height, vertical velocity, rotor speed.
3. Floquet multipliers (`hphjax.floquet`, Gamera without ground, hover orbit from trim) at
   dt = 10, 5, 2.5 ms: spectral radius per period, growth rate ln|mu|_max / T (1/s), and the
   orbit's mean height.

Writes verification.json (keys ``elements``, ``time_step``, ``floquet``; each ladder with
its values and every triple's Richardson result) and elements.png, time_step.png, floquet.png
to --out.

    python experiments/verification.py --out experiments/results/verification [--smoke]
    (or in two runs: --parts elements time_step, then --parts floquet --merge)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

THESIS_N = (10, 30, 45)
LADDER_N = (10, 20, 40, 80, 160)
DT_LADDER = (0.01, 0.005, 0.0025, 0.00125, 0.000625)
FLOQUET_DT = (0.01, 0.005, 0.0025)
TAPERED = {"root_chord": 1.2, "taper_ratio": 0.5, "pitch_75_deg": 6.0, "twist_deg": -8.0}
# thesis Table 3.1 as printed (its rotor and operating point are not given)
THESIS_TABLE_3_1 = {"N": [45, 30, 10], "r21": 1.5, "r32": 3.0, "CP1": 0.11641e-3,
                    "CP2": 0.11638e-3, "CP3": 0.11586e-3, "order": 2.0001,
                    "CP21_ext": 0.4659e-4, "e21_a_percent": 0.31134e-2,
                    "e21_ext_percent": 149.8, "GCI21_fine_percent": 3.1132e-2}


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/results/verification", help="output folder")
    p.add_argument("--parts", nargs="+", default=["elements", "time_step", "floquet"],
                   choices=["elements", "time_step", "floquet"])
    p.add_argument("--horizon", type=float, default=2.0, help="s of the time-step response")
    p.add_argument("--height-ratio", type=float, default=2.0, help="z/R of the element study")
    p.add_argument("--merge", action="store_true",
                   help="keep the other parts of an existing --out/verification.json (run the "
                        "parts separately: --parts elements time_step, then --parts floquet "
                        "--merge)")
    p.add_argument("--smoke", action="store_true", help="tiny ladders for CI (seconds)")
    a = p.parse_args(argv)
    a.thesis_n, a.ladder_n, a.dt, a.floquet_dt = THESIS_N, LADDER_N, DT_LADDER, FLOQUET_DT
    if a.smoke:
        a.thesis_n, a.ladder_n = (2, 6, 9), (2, 4, 8)
        a.dt, a.horizon, a.parts = (0.01, 0.005, 0.0025), 0.05, [
            x for x in a.parts if x != "floquet"]
    return a


def _rich(values, ratio) -> dict:
    from hphjax.analysis.verification import richardson

    return richardson(values, ratio)._asdict()


def _ladder(values, ratio) -> list[dict]:
    from hphjax.analysis.verification import ladder

    return [r._asdict() for r in ladder(values, ratio)]


def element_study(a) -> dict:
    """CP, CT against N for the test-stand rotor and a tapered, twisted blade (one vehicle)."""
    import jax.numpy as jnp
    import numpy as np

    from hphjax.model import aero, model
    from hphjax.vehicle import config
    from hphjax.vehicle.units import rpm_to_rad_s

    base = config.load_dict("test_stand")
    proto = dict(base["rotors"][0])
    ns = sorted(set(a.thesis_n) | set(a.ladder_n))
    rotors, keys = [], []
    for kind in ("uniform", "tapered"):
        for n in ns:
            k = len(rotors)
            r = {**proto, "name": f"{kind}_{n}", "n_elements": n,
                 "position": [15.0 * (k % 6), 15.0 * (k // 6), 0.0]}
            if kind == "tapered":
                r.update(root_cutout=0.1, geometry=TAPERED)
            rotors.append(r)
            keys.append((kind, n))
    v = config.vehicle_from_dict({**base, "rotors": rotors})
    idx = model.build(v).index
    rpm = v.powerplant.rpm
    om = rpm_to_rad_s(rpm)
    t0 = time.perf_counter()
    T, _, P, diag = aero.hover_loads(aero.element_props(v, idx), aero.options(v), idx,
                                     jnp.full(v.n_rotors, om), a.height_ratio)
    seconds = time.perf_counter() - t0
    R = v.rotors[0].radius
    A, vt = math.pi * R**2, om * R
    rho = v.env.rho
    ct = np.asarray(T) / (rho * A * vt**2)
    cp = np.asarray(P) / (rho * A * vt**3)
    out: dict = {"vehicle": "test_stand", "rpm": rpm, "height_ratio": a.height_ratio,
                 "inflow": v.aero.inflow, "ground_effect": v.aero.ground_effect,
                 "hover_loads_s": seconds, "tapered_geometry": {"root_cutout": 0.1, **TAPERED},
                 "stalled_elements": int(np.asarray(diag["stalled"]).sum())}
    for kind in ("uniform", "tapered"):
        val = {q: {n: float(arr[keys.index((kind, n))]) for n in ns}
               for q, arr in (("CP", cp), ("CT", ct))}
        th, ld = list(a.thesis_n), list(a.ladder_n)
        out[kind] = {
            "N": ns, "CP": [val["CP"][n] for n in ns], "CT": [val["CT"][n] for n in ns],
            "thesis_ladder": {"N": th, **{
                f"richardson_{q}": _rich([val[q][n] for n in th], (th[1] / th[0],
                                                                    th[2] / th[1]))
                for q in ("CP", "CT")}},
            "ladder": {"N": ld, "ratio": 2.0, **{
                f"richardson_{q}": _ladder([val[q][n] for n in ld], 2.0) for q in ("CP", "CT")}},
        }
    out["thesis_table_3_1"] = THESIS_TABLE_3_1
    t = THESIS_TABLE_3_1  # its own CP values through the same procedure (coarse to fine)
    out["thesis_table_3_1_recomputed"] = _rich([t["CP3"], t["CP2"], t["CP1"]],
                                               (t["r32"], t["r21"]))
    return out


def time_step_study(a) -> dict:
    """The thesis baseline's response at t = horizon for each dt (one compile per dt)."""
    import numpy as np

    import hphjax

    rows = []
    for dt in a.dt:
        sim = hphjax.simulator("gamera", set=["ground.enabled=false", f"sim.dt={dt}",
                                              f"sim.duration={a.horizon}",
                                              f"sim.sample_dt={a.dt[0]}"])
        t0 = time.perf_counter()
        tr = hphjax.simulate(sim)
        z = np.asarray(tr.pos)[-1, 2]
        rows.append({"dt": dt, "t": float(np.asarray(tr.time)[-1]), "height_m": float(z),
                     "vz_m_s": float(np.asarray(tr.vel)[-1, 2]),
                     "omega0_rad_s": float(np.asarray(tr.omega)[-1, 0]),
                     "seconds": time.perf_counter() - t0})
        print(f"[verification] dt {dt:g}: z {z:.9f} m ({rows[-1]['seconds']:.1f} s)",
              file=sys.stderr)
    out = {"vehicle": "gamera", "set": ["ground.enabled=false"], "horizon_s": a.horizon,
           "integrator": "euler", "ratio": 2.0, "rows": rows}
    for q in ("height_m", "vz_m_s", "omega0_rad_s"):
        out[f"richardson_{q}"] = _ladder([r[q] for r in rows], 2.0)
    return out


def floquet_study(a) -> dict:
    import numpy as np

    import hphjax

    rows = []
    for dt in a.floquet_dt:
        sim = hphjax.simulator("gamera", set=["ground.enabled=false", f"sim.dt={dt}"])
        t0 = time.perf_counter()
        fl = hphjax.floquet(sim)
        rows.append({"dt": dt, "steps": int(fl.steps), "period_s": float(fl.steps * dt),
                     "radius": float(fl.radius), "growth_rate_1_s": float(fl.growth_rate),
                     "hover_z_m": float(fl.hover_z), "residual": float(fl.residual),
                     "abs_mu": [float(x) for x in np.asarray(fl.abs_mu)[:6]],
                     "seconds": time.perf_counter() - t0})
        print(f"[verification] floquet dt {dt:g}: radius {rows[-1]['radius']:.9f} "
              f"({rows[-1]['seconds']:.1f} s)", file=sys.stderr)
    out = {"vehicle": "gamera", "set": ["ground.enabled=false"], "ratio": 2.0, "rows": rows}
    for q in ("radius", "growth_rate_1_s", "hover_z_m"):
        out[f"richardson_{q}"] = _ladder([r[q] for r in rows], 2.0)
    return out


def figures(res: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from hphjax.io.plots import save

    files = []
    if "elements" in res:
        e = res["elements"]
        fig, ax = plt.subplots(1, 2, figsize=(9.5, 3.8))
        for kind, c in (("uniform", "C0"), ("tapered", "C1")):
            n = np.asarray(e[kind]["N"], float)
            for j, q in enumerate(("CP", "CT")):
                f = np.asarray(e[kind][q])
                ext = e[kind]["ladder"][f"richardson_{q}"][-1]["extrapolated"]
                ax[j].loglog(n, np.abs(f - ext), "o-", color=c, label=f"{kind} blade")
        for j, q in enumerate(("CP", "CT")):
            n = np.asarray(e["uniform"]["N"], float)
            ref = np.abs(np.asarray(e["uniform"][q])[0] - e["uniform"]["ladder"][
                f"richardson_{q}"][-1]["extrapolated"]) * (n[0] / n) ** 2
            ax[j].loglog(n, ref, "k:", label="slope -2")
            ax[j].set_xlabel("elements per blade N")
            ax[j].set_ylabel(f"|{q}(N) - {q} extrapolated|")
            ax[j].grid(True, which="both", alpha=0.3)
            ax[j].legend(fontsize=8)
        fig.suptitle(f"element refinement, z/R = {e['height_ratio']:g}, {e['rpm']:g} RPM")
        files.append(str(save(fig, out / "elements.png")))
    for key, qs, xlabel in (("time_step", ("height_m", "omega0_rad_s"), "sim.dt (s)"),
                            ("floquet", ("radius", "growth_rate_1_s"), "sim.dt (s)")):
        if key not in res:
            continue
        rows = res[key]["rows"]
        dt = np.asarray([r["dt"] for r in rows])
        fig, ax = plt.subplots(1, len(qs), figsize=(9.5, 3.8))
        for j, q in enumerate(qs):
            # successive differences |f(dt) - f(dt/2)|: no extrapolated value needed (a
            # non-monotone ladder has none worth plotting); slope 1 for explicit Euler
            f = np.asarray([r[q] for r in rows])
            d = np.abs(np.diff(f))
            ax[j].loglog(dt[:-1], d, "o-", label=q)
            ax[j].loglog(dt[:-1], d[0] * dt[:-1] / dt[0], "k:", label="slope 1")
            ax[j].set_xlabel(xlabel)
            ax[j].set_ylabel(f"|{q}(dt) - {q}(dt/2)|")
            ax[j].grid(True, which="both", alpha=0.3)
            ax[j].legend(fontsize=8)
        fig.suptitle(f"{key.replace('_', ' ')} refinement (Gamera, no ground)")
        files.append(str(save(fig, out / f"{key}.png")))
    return files


def main(argv=None) -> int:
    a = parse(argv)
    import hphjax

    hphjax.configure()  # float64 and the compilation cache, as the CLI
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    argv_now = sys.argv[1:] if argv is None else list(argv)
    old = out / "verification.json"
    res: dict = json.loads(old.read_text()) if a.merge and old.is_file() else {}
    res.update(smoke=a.smoke)
    res.setdefault("runs", []).append({"argv": argv_now, "parts": list(a.parts)})
    res.setdefault("seconds", {})
    for part, fn in (("elements", element_study), ("time_step", time_step_study),
                     ("floquet", floquet_study)):
        if part in a.parts:
            t0 = time.perf_counter()
            res[part] = fn(a)
            res["seconds"][part] = time.perf_counter() - t0
    res["files"] = figures(res, out)
    from hphjax.io.results import write_json

    write_json(out / "verification.json", res)
    print(json.dumps({k: v for k, v in res.items() if k in ("seconds", "files")}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
