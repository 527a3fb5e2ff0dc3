"""Tune an unstable Gamera variant into a stable one, and find the same optimum by a grid.

Start: the Gamera baseline (thesis Table 4.1, no ground) with all four rotors at dihedral
-5 deg: the roll/pitch divergence, max |mu| = 1.32 (exact Floquet multipliers; the sweep
marks negative dihedral unstable). Tuned: dihedral_deg in [-6, 6] deg (a structural range
like the thesis's -5..5 sweep) and the collective pitch_scale in [0.9, 1.1], objective the
smooth spectral radius, subject to
  - thrust >= weight at the required hover height (free hover height z* >= --min-height),
  - total shaft power <= --power-budget (700 W: the Atlas pilot's sustained power).
Steps:
  1. ``hphjax tune`` (the CLI: path.json, design.toml, convergence.png), Adam step 1.5
     normalised units (1.5 deg, 0.03 pitch scale) decaying by 0.9 per iteration,
  2. a 2-D grid sweep (dihedral x pitch_scale, exact Floquet per cell, warm-start
     continuation along a snake) and its best feasible cell,
  3. checks of the tuned TOML: `hphjax.analysis.linearize.floquet` from another start (a 60 s
     settle from rest at 2 m instead of the trim) and a 50 s time response of the start
     and tuned designs from rest with 1 deg initial roll.
Writes summary.json, summary.md, grid.npz, grid.png and the tune/ folder into --out.

    python experiments/tune_demo.py --out runs/tune_demo [--smoke]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

VARY = "dihedral_deg,pitch_scale"
START = ["ground.enabled=false", "rotors.all.dihedral_deg=-5"]


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/tune_demo")
    p.add_argument("--min-height", type=float, default=3.5,
                   help="required hover height, m (the 3 m prize height + 0.5 m margin)")
    p.add_argument("--power-budget", type=float, default=700.0)
    p.add_argument("--iters", type=int, default=25)
    p.add_argument("--lr", type=float, default=1.5, help="Adam step, normalised units")
    p.add_argument("--grid-dihedral", type=float, nargs=3, default=[-6.0, 6.0, 1.0],
                   metavar=("LO", "HI", "STEP"))
    p.add_argument("--grid-pitch", type=float, nargs=3, default=[0.96, 1.04, 0.01],
                   metavar=("LO", "HI", "STEP"))
    p.add_argument("--skip-grid", action="store_true")
    p.add_argument("--smoke", action="store_true", help="dt 10 ms, 3 iterations, 3x3 grid")
    a = p.parse_args(argv)
    a.sets = list(START)
    a.settle = 0  # the orbits from the hover trim
    if a.smoke:
        a.sets.append("sim.dt=0.01")
        a.iters = 3
        a.grid_dihedral, a.grid_pitch = [-5.0, 5.0, 5.0], [0.98, 1.02, 0.02]
    return a


def _log(msg):
    sys.stderr.write(f"[tune_demo] {msg}\n")
    sys.stderr.flush()


def _axis(lo, hi, step):
    return np.round(np.arange(lo, hi + 0.5 * step, step), 10)


def main(argv=None) -> int:
    args = parse(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from hphjax import cli

    cli.setup_jax(True)
    import jax

    from hphjax.analysis import linearize
    from hphjax.io import plots
    from hphjax.model import rollout
    from hphjax.optimize import gradients as G
    from hphjax.optimize import tuning as tune
    from hphjax.vehicle import config

    # ---------------------------------------------------------------- 1. tune (the CLI)
    t0 = time.perf_counter()
    argv_tune = ["tune", "--preset", "gamera", *sum((["--set", s] for s in args.sets), []),
                 "--vary", VARY, "--bounds", "dihedral_deg=-6:6",
                 "--bounds", "pitch_scale=0.9:1.1", "--min-height", str(args.min_height),
                 "--power-budget", str(args.power_budget), "--iters", str(args.iters),
                 "--lr", str(args.lr),
                 "--settle-periods", str(args.settle), "--out", str(out / "tune"), "--json"]
    _log("hphjax " + " ".join(argv_tune))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = cli.main(argv_tune)
    if rc:
        return rc
    tuned = json.loads(buf.getvalue())
    t_tune = time.perf_counter() - t0
    _log(f"tuned in {t_tune:.0f} s: max|mu| {tuned['start_radius']:.4f} -> "
         f"{tuned['final_radius']:.4f} with {tuned['gradient_evaluations']} gradients")
    hist = json.loads((out / "tune" / "path.json").read_text())["history"]
    t_grad = float(np.median([h["seconds"] for h in hist[1:]])) if len(hist) > 1 else 0.0

    v = config.load_vehicle("gamera", overrides=args.sets)
    sim = rollout.make_simulator(v)
    base = sim.default_design()
    params = G.parse_params(VARY, v)
    cons = tune.Constraints(min_hover_height=args.min_height, max_power=args.power_budget)

    # ---------------------------------------------------------------- 2. grid sweep
    grid_res = None
    if not args.skip_grid:
        dih = _axis(*args.grid_dihedral)
        pit = _axis(*args.grid_pitch)
        cells = []
        for i, d in enumerate(dih):  # snake: neighbours are close for continuation
            ps = pit if i % 2 == 0 else pit[::-1]
            cells += [(d, p) for p in ps]
        thetas = np.array(cells)
        t0 = time.perf_counter()
        times = []

        def cb(i, o):
            times.append(time.perf_counter())
            if i % 10 == 0 or i == len(thetas) - 1:
                _log(f"grid {i + 1}/{len(thetas)}: {thetas[i]} max|mu| {o['radius']:.4f} "
                     f"z* {o['hover_z']:.3f} res {o['residual']:.1e}")

        g = tune.grid_floquet(sim, base, params, thetas, settle_periods=args.settle,
                              callback=cb)
        t_grid = time.perf_counter() - t0
        per_cell = float(np.median(np.diff(times))) if len(times) > 2 else t_grid
        best = tune.grid_optimum(thetas, g, "smooth_radius", cons)
        np.savez(out / "grid.npz", thetas=thetas,
                 **{k: v for k, v in g.items() if k != "monodromy"})
        grid_res = {"cells": int(len(thetas)), "dihedral_axis": dih.tolist(),
                    "pitch_axis": pit.tolist(), "seconds": t_grid,
                    "seconds_per_cell": per_cell,
                    "cold_start_failures": int(np.sum(~g["cold_ok"])),
                    "unconverged": int(np.sum(g["residual"] >= 1e-7)),
                    "best_index": best,
                    "best_theta": thetas[best].tolist() if best >= 0 else None,
                    "best_radius": float(g["radius"][best]) if best >= 0 else None,
                    "best_smooth_radius": float(g["smooth_radius"][best]) if best >= 0
                    else None,
                    "best_hover_z": float(g["hover_z"][best]) if best >= 0 else None,
                    "best_power": float(g["power"][best]) if best >= 0 else None,
                    "stable_feasible_cells": int(np.sum(
                        (g["radius"] < 1) & (g["residual"] < 1e-7)
                        & (g["hover_z"] >= args.min_height)
                        & (g["power"] <= args.power_budget)))}
        _log(f"grid: {grid_res}")
        # map of the grid
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt

            R = np.full((len(dih), len(pit)), np.nan)
            Z = np.full_like(R, np.nan)
            for k, (d, p) in enumerate(thetas):
                i, j = int(np.argmin(abs(dih - d))), int(np.argmin(abs(pit - p)))
                ok = g["residual"][k] < 1e-7
                R[i, j] = g["radius"][k] if ok else np.nan
                Z[i, j] = g["hover_z"][k] if ok else np.nan
            fig, ax = plt.subplots(figsize=(7, 5))
            cs = ax.contourf(pit, dih, R, levels=20, cmap="viridis")
            fig.colorbar(cs, label="max |mu|")
            ax.contour(pit, dih, R, levels=[1.0], colors="w", linewidths=2)
            c2 = ax.contour(pit, dih, Z, levels=[args.min_height], colors="r")
            ax.clabel(c2, fmt=f"z* = {args.min_height} m")
            th = np.array([h["theta"] for h in hist])
            ax.plot(th[:, 1], th[:, 0], "o-", color="C1", ms=4, label="tuning path")
            if best >= 0:
                ax.plot(thetas[best, 1], thetas[best, 0], "k*", ms=14,
                        label="grid optimum")
            ax.set_xlabel("pitch_scale")
            ax.set_ylabel("dihedral (deg)")
            ax.legend(fontsize=8, loc="lower right")
            ax.set_title("Gamera: exact max |mu| (white: |mu| = 1)")
            fig.tight_layout()
            fig.savefig(out / "grid.png", dpi=110)
            plt.close(fig)
        except Exception as err:
            _log(f"grid plot failed: {err}")

    # ---------------------------------------------------------------- 3. checks
    v_t = config.load_vehicle(path=out / "tune" / "design.toml")
    sim_t = rollout.make_simulator(v_t)
    t0 = time.perf_counter()
    # an independent start: settle from rest at 2 m (not the trim the tuner started from)
    d_t = sim_t.default_design()
    fl = linearize.floquet(sim_t, d_t.replace(height=d_t.height * 0 + 2.0), start="initial",
                           settle_time=60.0)
    t_floq = time.perf_counter() - t0
    fl0 = linearize.floquet(sim, base.replace(height=base.height * 0 + 2.0), start="initial",
                            settle_time=60.0)
    checks = {"tuned_floquet_radius": float(np.max(np.abs(fl.multipliers))),
              "tuned_verdict": fl.verdict, "tuned_residual": fl.residual,
              "start_floquet_radius": float(np.max(np.abs(fl0.multipliers))),
              "start_verdict": fl0.verdict, "floquet_eager_s": t_floq}
    responses = {}
    # the symmetric spin-up never excites the roll/pitch modes: start both designs with
    # 1 deg of roll (the thesis's dihedral sweep used a 5 deg initial attitude)
    for label, s in (("start", sim), ("tuned", sim_t)):
        d0 = s.default_design()
        d0 = d0.replace(attitude=d0.attitude.at[0].set(np.radians(1.0)))
        tr = jax.jit(s.rollout)(d0).to_numpy()
        from hphjax.analysis import summary

        sm = summary.summarize(tr)
        responses[label] = {k: sm[k] for k in ("steady_height_m", "max_roll_deg",
                                               "max_pitch_deg", "max_drift_m",
                                               "steady_power_W", "finite")}
        plots.time_response(tr, out / f"time_response_{label}.png",
                            f"gamera, {label} design, initial roll 1 deg")
    checks["time_response"] = responses
    _log(f"checks: {checks}")

    # ---------------------------------------------------------------- summary
    summ = {"start_sets": args.sets, "vary": VARY.split(","),
            "constraints": {"min_hover_height_m": args.min_height,
                            "max_power_W": args.power_budget},
            "tune": tuned, "tune_seconds": t_tune, "seconds_per_gradient": t_grad,
            "grid": grid_res, "checks": checks, "smoke": args.smoke,
            "machine": f"{os.cpu_count()} CPU cores"}
    if grid_res:
        summ["comparison"] = {
            "gradient_evaluations": tuned["gradient_evaluations"],
            "grid_cells": grid_res["cells"],
            "cost_ratio_wall": (t_tune / grid_res["seconds"]) if grid_res["seconds"] else None,
            "cell_equivalents_per_gradient": t_grad / grid_res["seconds_per_cell"],
            "theta_tuned": tuned["final_theta"], "theta_grid": grid_res["best_theta"],
            "smooth_radius_tuned": tuned["final_objective"],
            "smooth_radius_grid": grid_res["best_smooth_radius"]}
    from hphjax.io.results import write_json

    write_json(out / "summary.json", summ)
    md = [f"# Tuning an unstable Gamera variant ({' '.join(args.sets)})\n",
          f"- start: max |mu| = {tuned['start_radius']:.4f} (eager floquet: "
          f"{checks['start_floquet_radius']:.4f}, {checks['start_verdict']})",
          f"- tuned: {dict(zip(summ['vary'], np.round(tuned['final_theta'], 4).tolist()))}"
          f", max |mu| = {tuned['final_radius']:.4f} (eager floquet: "
          f"{checks['tuned_floquet_radius']:.4f}, {checks['tuned_verdict']}), power "
          f"{tuned['final_power_W']:.1f} W <= {args.power_budget} W, hover height "
          f"{tuned['final_hover_z_m']:.3f} m >= {args.min_height} m",
          f"- {tuned['gradient_evaluations']} gradient evaluations, {t_tune:.0f} s "
          f"(median {t_grad:.1f} s per gradient, compile included in the total)"]
    if grid_res:
        c = summ["comparison"]
        md += [f"- grid: {grid_res['cells']} cells in {grid_res['seconds']:.0f} s "
               f"({grid_res['seconds_per_cell']:.1f} s per cell; "
               f"{grid_res['cold_start_failures']} cold-start failures recovered by "
               f"continuation, {grid_res['unconverged']} unconverged); best feasible cell "
               f"{grid_res['best_theta']} with max |mu| {grid_res['best_radius']:.4f}",
               f"- one gradient = {c['cell_equivalents_per_gradient']:.1f} grid cells of "
               "wall time"]
    md.append("- time response (50 s from rest, initial roll 1 deg): "
              + json.dumps(responses))
    (out / "summary.md").write_text("\n".join(md) + "\n")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
