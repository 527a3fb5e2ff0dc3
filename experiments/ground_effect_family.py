"""Ground-effect family: Gamera and Da Vinci III hover height and power under each kG curve.

The hover height of a human-powered helicopter is set by the ground-effect curve kG(z/R)
(thesis eq. 2.54-2.55): its rotors cannot lift the vehicle out of ground effect. For each
``aero.ground_effect`` of `hphjax.model.aero.ground` (atlas, the default; cheeseman_bennett with
its floor ``aero.ge_cb_floor``; hayden; none) this trims each vehicle in hover with the height
free (`hphjax.trim`, ground contact off as in the thesis; collective and rpm as the preset)
and tabulates the hub height, z/R, kG at the hub, the total shaft power and the thrust/weight
found. "none" has no trim where the rotors cannot lift the weight out of ground effect (then
the largest thrust/weight over the scanned heights is given). With pitch and speed fixed the
trim's kG at the hub is the one value that lifts the weight, so every curve gives the same
power and only the height moves; the second table (``free = "rpm"``) therefore holds the
height at the preset's ``initial.height`` (Gamera 0.65 m, z/R = 0.1) and trims the rotor
speed (driven rotors' commands; Da Vinci III: its tip propellers, the main rotor's speed
follows): there the power depends on the curve. The figure draws the kG(z/R) curves with each
vehicle's trimmed heights marked.

Writes ground_effect_family.json (``rows``: one per vehicle and model; ``curves``: kG on a
z/R grid) and ground_effect_family.png to --out.

    python experiments/ground_effect_family.py --out experiments/results/ground_effect [--smoke]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

MODELS = ("atlas", "cheeseman_bennett", "hayden", "none")
VEHICLES = ("gamera", "da_vinci_iii")


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/results/ground_effect", help="output folder")
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    p.add_argument("--vehicles", nargs="+", default=list(VEHICLES), choices=VEHICLES)
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="extra vehicle overrides (every vehicle)")
    p.add_argument("--free", nargs="+", default=["height", "rpm"], choices=["height", "rpm"],
                   help="trim's free variable: height (pitch, rpm fixed) and/or rpm (height "
                        "fixed at initial.height)")
    p.add_argument("--n-grid", type=int, default=48, help="trim: values scanned")
    p.add_argument("--smoke", action="store_true", help="tiny run for CI (seconds)")
    a = p.parse_args(argv)
    if a.smoke:
        a.vehicles, a.models, a.n_grid, a.free = ["gamera"], ["atlas", "hayden"], 8, ["height"]
        a.set = [*a.set, "rotors.all.n_elements=2"]
    return a


def trim_row(vehicle: str, model: str, a, free: str = "height") -> dict:
    import numpy as np

    import hphjax
    from hphjax.vehicle.units import rad_s_to_rpm

    sim = hphjax.simulator(vehicle, set=["ground.enabled=false",
                                         f'aero.ground_effect="{model}"', *a.set])
    v = sim.vehicle
    t0 = time.perf_counter()
    tr = hphjax.trim(sim, sim.default_design(), free, n_grid=a.n_grid)
    R = [r.radius for r in v.rotors]
    main = int(np.argmax(R))  # the lifting rotor (Da Vinci III: the main rotor)
    ok = bool(tr.ok)
    h = float(tr.height)
    om = np.asarray(tr.omega)
    row = {"vehicle": vehicle, "ground_effect": model, "free": free, "ok": ok,
           "rpm_factor": float(tr.value) if free == "rpm" and ok else None,
           "main_rotor_rpm": rad_s_to_rpm(float(om[main])) if ok else None,
           "hub_height_m": h if ok else None,
           "z_over_R": h / R[main] if ok else None,
           "kG_hub": float(np.asarray(tr.kg)[main]) if ok else None,
           "power_W": float(np.sum(np.asarray(tr.power))) if ok else None,
           "weight_N": float(tr.weight), "thrust_to_weight": float(tr.thrust_to_weight),
           "best_thrust_to_weight": float(tr.best_thrust_to_weight),
           "best_height_m": float(tr.best_value), "scan_m": [float(tr.lo), float(tr.hi)],
           "explain": tr.explain(), "radius_m": R[main],
           "ge_cb_floor": v.aero.ge_cb_floor if model == "cheeseman_bennett" else None,
           "seconds": time.perf_counter() - t0}
    print(f"[ground_effect] {vehicle} {model} free {free}: {row['explain']} "
          f"({row['seconds']:.1f} s)",
          file=sys.stderr)
    return row


def curves() -> dict:
    import numpy as np

    from hphjax.model.aero.ground import ground_factor

    z = np.linspace(0.05, 3.0, 296)
    return {"z_over_R": z.tolist(),
            **{m: np.asarray(ground_factor(z, m)).tolist() for m in MODELS}}


def figure(res: dict, out: Path) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hphjax.io.plots import save

    c = res["curves"]
    fig, ax = plt.subplots(figsize=(7.2, 4.4))
    colors = {m: f"C{i}" for i, m in enumerate(MODELS)}
    for m in MODELS:
        ax.plot(c["z_over_R"], c[m], color=colors[m], label=m)
    marks = {"gamera": "o", "da_vinci_iii": "s"}
    plotted = {}
    for row in res["rows"]:
        if row["ok"] and row["free"] == "height":
            ax.plot(row["z_over_R"], row["kG_hub"], marks[row["vehicle"]],
                    color=colors[row["ground_effect"]], ms=7, mec="k")
            plotted[f"{row['vehicle']}_{row['ground_effect']}"] = [row["z_over_R"],
                                                                  row["kG_hub"]]
    fixed = {r["vehicle"]: r["z_over_R"] for r in res["rows"] if r["ok"] and r["free"] == "rpm"}
    for veh, mk in marks.items():
        ax.plot([], [], mk, color="0.5", mec="k", label=f"{veh} hover (trim, free height)")
        if veh in fixed:  # the preset's own hub height, where the free-rpm table sits
            ax.axvline(fixed[veh], color="0.3", ls="--" if veh == "gamera" else "-.", lw=0.8,
                       label=f"{veh} initial.height (free-rpm table), z/R = {fixed[veh]:.3g}")
            plotted[f"{veh}_fixed_z_over_R"] = fixed[veh]
    ax.axvline(0.25, color="0.7", ls=":", lw=1)
    ax.text(0.26, 0.03, "CB = 0 at z/R = 0.25", fontsize=7, color="0.4")
    ax.set_xlabel("hub height z / R")
    ax.set_ylabel("kG = v_IGE / v_OGE (thesis eq. 2.54-2.55)")
    ax.set_ylim(0, 1.05)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    ax.set_title("ground-effect curves and the trimmed HPH hover heights", fontsize=10)
    return str(save(fig, out / "ground_effect_family.png", plotted))


def main(argv=None) -> int:
    a = parse(argv)
    import hphjax

    hphjax.configure()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = [trim_row(veh, m, a, free) for free in a.free for veh in a.vehicles
            for m in a.models]
    res = {"smoke": a.smoke, "argv": sys.argv[1:] if argv is None else list(argv),
           "set": ["ground.enabled=false", *a.set], "rows": rows, "curves": curves(),
           "total_s": time.perf_counter() - t0}
    res["figure"] = figure(res, out)
    from hphjax.io.results import write_json

    write_json(out / "ground_effect_family.json", res)
    for r in rows:
        h = "-" if r["hub_height_m"] is None else f"{r['hub_height_m']:.3f} m"
        p = "-" if r["power_W"] is None else f"{r['power_W']:.1f} W"
        n = "-" if r["main_rotor_rpm"] is None else f"{r['main_rotor_rpm']:.3f} RPM"
        print(f"free {r['free']:<7} {r['vehicle']:<14} {r['ground_effect']:<18} height "
              f"{h:<10} main rotor {n:<12} power {p}")
    print(json.dumps({"figure": res["figure"], "total_s": res["total_s"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
