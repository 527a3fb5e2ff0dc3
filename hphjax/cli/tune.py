"""CLI: ``hphjax tune`` (gradient-based design tuning) and ``hphjax sensitivity``.

    hphjax tune --preset gamera --set ground.enabled=false --set rotors.all.dihedral_deg=-5 \\
        --vary dihedral_deg,carrier_z_m --objective smooth_radius --out runs/tune
    hphjax sensitivity --preset gamera --set ground.enabled=false --out runs/sensitivity

Parsers: `hphjax.cli.parsers.tune`.
"""

from __future__ import annotations

import csv
import math
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hphjax.cli.compute import check_initial_trim, require_hover_trim, setup_jax
from hphjax.cli.options import EXIT_DIVERGED, Outcome, load_vehicle, progress
from hphjax.io import plots, results
from hphjax.model import rollout
from hphjax.optimize import gradients as G
from hphjax.optimize import tuning as tune
from hphjax.vehicle import config
from hphjax.vehicle import params as params_lib
from hphjax.vehicle.assignments import parse_range
from hphjax.vehicle.checks import ensure
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse

    from hphjax.model.design import Design
    from hphjax.vehicle.schema import Vehicle

DEFAULT_SENSITIVITY_PARAMS = {
    "floquet": "dihedral_deg,carrier_z_m,pitch_scale,mass_scale,inertia_scale",
    "sysid": "dihedral_deg,carrier_z_m,pitch_scale,mass_scale,inertia_scale,roll_deg,"
             "height_m,rpm",
}


def _parse_bounds(items: list[str]) -> dict[str, tuple[float, float]]:
    out = {}
    for it in items:
        name, bounds = parse_range(it, "--bounds", "dihedral_deg=-10:10")
        if name in out:
            raise ConfigError(f"--bounds {it!r} is invalid: allowed one --bounds per "
                              f"parameter ({name} is given twice)")
        out[name] = bounds
    return out


def _check_flags(args: argparse.Namespace) -> None:
    """Every numeric flag in its range (one-line `ConfigError`), before any compute."""
    def need(name: str, ok: bool, allowed: str) -> None:
        ensure(ok, "--" + name.replace("_", "-"), getattr(args, name), allowed)

    def fin(x: object) -> bool:
        return isinstance(x, int | float) and math.isfinite(x)

    need("settle_periods", 0 <= args.settle_periods <= 10_000, "0..10000")
    need("newton_iters", 0 <= args.newton_iters <= 50, "0..50")
    need("spinup", fin(args.spinup) and 0 <= args.spinup <= 3600, "0..3600 s")
    need("order", 1 <= args.order <= 20, "1..20")
    if hasattr(args, "modes"):
        need("modes", 1 <= args.modes <= 100, "1..100")
    if hasattr(args, "iters"):
        need("iters", 1 <= args.iters <= 10_000, "1..10000")
        need("lr", fin(args.lr) and 0 < args.lr <= 100, "0 < lr <= 100")
        need("lr_decay", fin(args.lr_decay) and 0 < args.lr_decay <= 1, "0 < x <= 1")
        need("penalty", fin(args.penalty) and 0 <= args.penalty <= 1e9, "0..1e9")
        need("temperature", fin(args.temperature) and 0 < args.temperature <= 10,
             "0 < x <= 10")
        for name, allowed in (("target_radius", "0 < x <= 10 or none"),
                              ("min_height", "0..100 m or none"),
                              ("power_budget", "0 < P <= 1e5 W or none")):
            x = getattr(args, name)
            ok = x is None or (fin(x) and {"target_radius": 0 < x <= 10,
                                           "min_height": 0 <= x <= 100,
                                           "power_budget": 0 < x <= 1e5}[name])
            need(name, ok, allowed)


def _vary(args: argparse.Namespace, v: Vehicle
          ) -> tuple[tuple[params_lib.Param, ...], np.ndarray | None]:
    """The ``--vary`` parameters of vehicle ``v`` (names, rotor indices, repeats, the
    Floquet path's fixed period) and, for ``tune``, the ``--bounds`` resolved against them:
    one-line `ConfigError` s, before any model is built."""
    try:
        params = params_lib.parse_params(args.vary, v)
        if args.path == "floquet":
            G.check_floquet_params(params)
    except ValueError as err:
        raise ConfigError(f"--vary: {err}") from None
    if not hasattr(args, "bounds"):
        return params, None
    user_bounds = _parse_bounds(args.bounds)
    unknown = set(user_bounds) - {p.name for p in params}
    if unknown:
        raise ConfigError(f"--bounds names {', '.join(sorted(unknown))}, not in --vary")
    try:
        return params, tune.resolve_bounds(params, user_bounds)
    except ValueError as err:
        raise ConfigError(f"--bounds: {err}") from None


def _setup(args: argparse.Namespace) -> tuple[Vehicle, rollout.Simulator,
                                              tuple[params_lib.Param, ...], np.ndarray | None]:
    """Vehicle, flags, ``--vary`` / ``--bounds``, the JAX set-up, ``--out``, then the
    simulator: (vehicle, simulator, parameters, bounds or None)."""
    v = load_vehicle(args)
    _check_flags(args)
    if args.path == "floquet":
        config.check_floquet(v)
    params, bounds = _vary(args, v)
    setup_jax(not args.float32)
    results.check_out_dir(args.out)
    return v, rollout.make_simulator(v), params, bounds


def _sysid_kw(args: argparse.Namespace) -> dict:
    return {"spinup_s": args.spinup, "order": args.order}


def check_start_trim(sim: rollout.Simulator, design: Design, path: str, result: dict) -> None:
    """`Outcome` (exit `EXIT_NO_TRIM`, ``result`` with the trim's own in ``start_trim``) when
    the start design has no hover trim to start from: the Floquet path's orbit starts from
    it; the identification path needs it only with ``initial.trim = true``."""
    if path != "floquet":
        check_initial_trim(sim, design, result)
        return
    require_hover_trim(sim, design, "start design", "start_trim", result,
                       "the start design's hover trim (the orbit starts from it) ...")


def check_start_orbit(summary: dict, start: dict, path: str) -> None:
    """`Outcome` (exit `EXIT_DIVERGED`, ``summary`` printed as a success's) when the start
    design has no converged orbit (Floquet path) or no finite identified model (identification
    path): nothing was tuned from it."""
    if start["orbit_ok"]:
        return
    what = (f"no converged periodic orbit at the start design (residual {start['residual']:.3g})"
            if path == "floquet" else
            "the start design's identified model is not finite (the simulation diverged)")
    raise Outcome(EXIT_DIVERGED, f"{what}; the tuning path is written", summary)


# --------------------------------------------------------------------------- tune


def cmd_tune(args: argparse.Namespace) -> dict:
    v, sim, params, bounds = _setup(args)
    assert bounds is not None  # (the tune command has --bounds: `_vary` resolves them)
    cons = tune.Constraints(min_hover_height=args.min_height, max_power=args.power_budget)
    base = sim.default_design()
    names = [p.name for p in params]
    theta0 = np.clip(np.asarray(params_lib.get_values(base, params), float), bounds[:, 0],
                     bounds[:, 1])
    check_start_trim(sim, params_lib.set_values(base, params, theta0), args.path,
                     {"vehicle": v.name, "path": args.path, "objective": args.objective,
                      "vary": names, "units": [p.unit for p in params],
                      "start_theta": theta0.tolist()})
    progress(f"{v.name}: tuning {', '.join(names)} on the {args.path} path "
             f"(objective {args.objective}; compiling the gradient takes a minute or two)")

    def report(row: dict) -> None:
        th = ", ".join(f"{n}={x:.4g}" for n, x in zip(names, row["theta"]))
        progress(f"iter {row['iter']:3d}: {th}  max|mu|={row['radius']:.5f} "
                 f"P={row['power_W']:.1f} W z*={row['hover_z_m']:.3f} m "
                 f"{'feasible' if row['feasible'] else 'infeasible'} ({row['seconds']:.1f} s)")

    t0 = time.perf_counter()
    res = tune.tune(sim, base, params, objective=args.objective, path=args.path,
                    constraints=cons, bounds=bounds, iters=args.iters, lr=args.lr,
                    lr_decay=args.lr_decay, penalty=args.penalty, temperature=args.temperature,
                    settle_periods=args.settle_periods, newton_iters=args.newton_iters,
                    target_radius=args.target_radius, sysid_kw=_sysid_kw(args),
                    callback=report)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    start, final = res.history[0], res.history[res.best_iter]
    summary = {
        "vehicle": v.name, "path": args.path, "objective": args.objective, "vary": names,
        "units": [p.unit for p in params],
        "start_theta": start["theta"], "final_theta": res.theta.tolist(),
        "start_radius": start["radius"], "final_radius": float(res.outputs["radius"]),
        "start_objective": start["objective"],
        "final_objective": float(res.outputs[args.objective]),
        "final_power_W": float(res.outputs["power"]),
        "final_hover_z_m": float(res.outputs["hover_z"]),
        "constraints": {"min_hover_height_m": cons.min_hover_height,
                        "max_power_W": cons.max_power},
        "final_constraints": final["constraints"],
        "feasible": res.feasible, "stable": res.stable,
        "gradient_evaluations": res.n_gradient_evals,
        "function_evaluations": res.n_function_evals,
        "best_iter": res.best_iter, "seconds": time.perf_counter() - t0,
    }
    results.write_json(out / "path.json", {"summary": summary, "history": res.history})
    with open(out / "path.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["iter", *names, "objective", "radius", "power_W", "hover_z_m",
                    "residual", "feasible"])
        for h in res.history:
            w.writerow([h["iter"], *h["theta"], h["objective"], h["radius"], h["power_W"],
                        h["hover_z_m"], h["residual"], h["feasible"]])
    base_ref = args.config and os.path.abspath(args.config) or (args.preset or "gamera")
    comment = (f"written by hphjax tune ({args.path} path, objective {args.objective}): "
               f"max |mu| {start['radius']:.4f} -> {summary['final_radius']:.4f}\n"
               f"power {summary['final_power_W']:.1f} W, hover height "
               f"{summary['final_hover_z_m']:.3f} m; "
               f"run: hphjax simulate --config {out / 'design.toml'}")
    toml = tune.design_toml(res, base_ref, f"{v.name}_tuned", args.set, comment)
    (out / "design.toml").write_text(toml)
    plots.tuning_convergence(res.history, names, out / "convergence.png",
                             f"{v.name}: tuning ({args.path}, {args.objective})",
                             units=[p.unit for p in params])
    summary["files"] = [str(out / f) for f in ("path.json", "path.csv", "design.toml",
                                               "convergence.png")]
    check_start_orbit(summary, start, args.path)
    return summary


# --------------------------------------------------------------------------- sensitivity


def cmd_sensitivity(args: argparse.Namespace) -> dict:
    if args.vary is None:
        args.vary = DEFAULT_SENSITIVITY_PARAMS[args.path]
    v, sim, params, _ = _setup(args)
    progress(f"{v.name}: sensitivities of {len(params)} parameters on the {args.path} path "
             "(compiling ...)")
    t0 = time.perf_counter()
    rep = G.sensitivity(sim, sim.default_design(), params, path=args.path,
                        n_modes=args.modes, newton_iters=args.newton_iters,
                        sysid_kw=_sysid_kw(args))
    rep["seconds"] = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results.write_json(out / "sensitivity.json", rep)  # strict JSON: non-finite -> null
    md = G.sensitivity_markdown(rep)
    (out / "sensitivity.md").write_text(
        f"# {v.name}: elasticities ({args.path} path)\n\n"
        "E = (dy/dp) p_ref / y; p_ref = |p| (log: d ln y / d ln p) or, for a parameter at 0, "
        "the step named in the header.\n\n" + md)
    with open(out / "sensitivity.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["output", "value", *[f"d/d {p}" for p in rep["params"]],
                    *[f"E {p}" for p in rep["params"]]])
        for n, val, j, e in zip(rep["outputs"], rep["values"], rep["jacobian"], rep["E"]):
            w.writerow([n, val, *j, *e])
    names = rep["outputs"]
    modes = [i for i, n in enumerate(names) if n.startswith("|z|")][:3]
    keep = [names.index("spectral radius"), *modes, names.index("shaft power (W)"),
            names.index("hover height (m)")]
    if args.path == "floquet":  # Floquet multipliers per period, not per-sample |z|
        per = f"per period T = {rep['period_steps'] * sim.dt:.4g} s"
        what = f"Floquet multipliers |mu| {per}"
        labels = [names[i].replace("|z|", "|mu|", 1) + (f" {per}" if names[i].startswith(
            "|z|") or names[i] == "spectral radius" else "") for i in keep]
    else:
        per = f"per sample dt = {v.sim.sample_dt:g} s"
        what = f"identified eigenvalues |z| {per}"
        labels = [names[i] + (f" {per}" if names[i].startswith("|z|") else "") for i in keep]
    plots.tornado(rep["params"], [f"{lab} = {rep['values'][i]:.4g}"
                                  for lab, i in zip(labels, keep)],
                  [rep["E"][i] for i in keep], out / "tornado.png",
                  f"{v.name}: elasticities ({args.path} path; {what})",
                  [("d ln" if r == "log" else r) for r in rep["ref_labels"]])
    res = {"vehicle": v.name, "path": args.path, "params": rep["params"],
           "spectral_radius": rep["values"][rep["outputs"].index("spectral radius")],
           "seconds": rep["seconds"]}
    if args.json:
        res["rows"] = [{"output": n, "value": val,
                        "elasticity": {p: x if math.isfinite(x) else None
                                       for p, x in zip(rep["params"], e)},
                        "gradient": dict(zip(rep["params"], j))}
                       for n, val, e, j in zip(rep["outputs"], rep["values"], rep["E"],
                                               rep["jacobian"])]
    res["files"] = [str(out / f) for f in ("sensitivity.json", "sensitivity.md",
                                           "sensitivity.csv", "tornado.png")]
    if not args.json:
        progress("elasticities:\n" + md)
    return res
