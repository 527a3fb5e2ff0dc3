"""Identification you can trust: designed excitation vs the thesis's free response vs Floquet.

Per cell of each study, one sweep (`hphjax.sweep`, ``Analysis(excitation=..., floquet=...)``)
gives side by side
- the thesis method: N4SID order 3 of the free response after the start perturbation
  (drive torques -> velocity, displacement, rates, from 5 s; ``rho_id``, ``sigma_id``);
- the designed excitation (`hphjax.analysis.excitation`: PRBS on the carrier force/moments from the
  level hover trim, each record flown with +u and -u and the odd part of the response
  kept, sampled once per rotor period) identified by
  `hphjax.analysis.identification.identify_excited` (order by held-out error, leave-one-record-out
  band, verdict stable / unstable / uncertain; ``*_xid``);
- the exact Floquet exponents of the hover orbit (`hphjax.analysis.orbit`; ``sigma_fl``).

Studies: ``gamera_dihedral`` (thesis fig. 4.14: Gamera, rotor dihedral -5..5 deg) and
``map2d`` (Gamera dihedral x carrier_z_m, n x n), both with 8 records of 30 periods (with
the Analysis default of 4 the 1 % sensor-noise result fell to 94-95 % agreement: the slow
modes, time constants 25-200 s, against 45 s records; 8 records measured 98 %), and
``da_vinci_carrier_z`` (fig. 4.15: Da Vinci III carrier height -1..1 m; its 5 s period holds
a growth of 12-65x, so the records start on the periodic orbit and the lifted
period-to-period system is identified from 24 records of 3 periods, the input held over
quarter periods, every one of 20 samples per period kept; README "Identification from a
designed experiment"). From the stored records each study is also re-identified
with 1 % sensor noise, in other batch sizes (reproducibility) and, for Gamera, at other
sampling phases (aliasing). ``--checks`` adds the amplitude-scaling (linearity) check and
the gradient of the identified radius vs central differences.

Writes ``identification.json`` and ``<study>.png`` to --out (one sweep store per study,
resumable).

    python experiments/identification_study.py --out experiments/results/identification \\
        --studies gamera_dihedral da_vinci_carrier_z --n 101 --checks
    python experiments/identification_study.py --studies map2d --n-map 32     # GPU
    python experiments/identification_study.py --smoke --out /tmp/idstudy
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

BOUNDARY = 0.005  # 1/s: cells with |exact growth| below it may be "uncertain"

# the Gamera studies' experiment: 8 records (module docstring); the rest the Analysis defaults
GAMERA_EXC = {"excitation.records": 8}
STUDIES = {
    "gamera_dihedral": dict(preset="gamera", sets=["ground.enabled=false", "initial.roll_deg=5"],
                            axes=[("dihedral_deg", -5.0, 5.0)], figure="4.14", exc=GAMERA_EXC),
    "da_vinci_carrier_z": dict(preset="da_vinci_iii", sets=["ground.enabled=false"],
                               axes=[("carrier_z_m", -1.0, 1.0)], figure="4.15",
                               exc={"excitation.periods": 3,
                                    "excitation.samples_per_period": 20, "excitation.hold": 5,
                                    "excitation.records": 24, "excitation.start": "orbit",
                                    "identify.lifted": True, "excitation.amplitude": 1e-10}),
    "map2d": dict(preset="gamera", sets=["ground.enabled=false", "initial.roll_deg=5"],
                  axes=[("dihedral_deg", -5.0, 5.0), ("carrier_z_m", -1.0, 1.0)],
                  figure="map", exc=GAMERA_EXC),
}


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/results/identification")
    p.add_argument("--studies", nargs="*", default=["gamera_dihedral", "da_vinci_carrier_z"],
                   choices=list(STUDIES))
    p.add_argument("--n", type=int, default=101, help="points of the 1-D studies")
    p.add_argument("--n-map", type=int, default=32, help="points per axis of map2d")
    p.add_argument("--noise", type=float, default=0.01, help="sensor noise re-identification")
    p.add_argument("--noise-seeds", type=int, default=1, metavar="K",
                   help="re-identify with the noise of seeds 1..K (each one realization shared "
                        "by every cell) and store each seed's metrics and their range")
    p.add_argument("--exact", default=None, metavar="JSON",
                   help="take the exact growth rates from an earlier run of the same grid "
                        "instead of computing the Floquet multipliers here (they dominate the "
                        "CPU time): a thesis_studies JSON (1-D studies, its fine grid), an "
                        "identification.json (any study, e.g. map2d) or a sweep store folder "
                        "of the study's axes (hphjax sweep --floquet --out FOLDER)")
    p.add_argument("--direct", action="store_true",
                   help="without the sweep: the designed experiment vmapped over the grid and "
                        "identified, the exact AND the thesis method's values taken from "
                        "--exact (no thesis rollouts: the CPU-friendly path)")
    p.add_argument("--every", type=int, default=1,
                   help="--direct: every k-th point along each axis of the --exact grid "
                        "(CPU time)")
    p.add_argument("--records", default=None, metavar="NPZ",
                   help="--direct: identify these saved records (u, y, x) instead of running "
                        "the experiment")
    p.add_argument("--checks", action="store_true",
                   help="also the linearity (half/double amplitude) and gradient checks")
    p.add_argument("--batch", type=int, default=None, help="cells per device")
    p.add_argument("--host-devices", type=int, default=None, help="CPU devices (default: cores)")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE")
    p.add_argument("--exc", action="append", default=[], metavar="PATH=VALUE",
                   help="override an option of the studies' designed experiment or its "
                        "identification (an hphjax.Analysis option path under excitation. "
                        "or identify.), e.g. excitation.records=8")
    p.add_argument("--smoke", action="store_true", help="tiny run for CI")
    a = p.parse_args(argv)
    if a.smoke:
        a.n, a.n_map, a.studies = 2, 2, ["gamera_dihedral"]
    return a


def exc_overrides(items: list[str]) -> dict:
    """``PATH=VALUE`` strings -> {Analysis option path: value text} for the experiment's
    options (``excitation.*``, ``identify.*``; read as their fields' types by
    `hphjax.sweep.Analysis.with_values`)."""
    from hphjax.vehicle.assignments import split_assignment
    from hphjax.vehicle.errors import ConfigError

    allowed = "excitation.FIELD=VALUE or identify.FIELD=VALUE, e.g. excitation.records=8"
    out = {}
    for item in items:
        key, val = split_assignment(item, "--exc", allowed)
        if not key.startswith(("excitation.", "identify.")):
            raise ConfigError(f"--exc {item!r} is invalid: allowed {allowed}")
        out[key] = val
    return out


def setup(args) -> None:
    from hphjax.model.api import configure

    configure(True, host_devices=args.host_devices or None)  # None: one device per core


def analysis(spec: dict, smoke: bool, floquet: bool = True):
    from hphjax import sweep

    an = sweep.Analysis(thumb_samples=0).with_values({"excitation": "true", **spec["exc"]})
    if floquet and not smoke:
        an = an.with_values({"floquet": "true"})
    if smoke:
        an = an.with_values({"excitation.periods": 20, "excitation.records": 5,
                             "excitation.channels": ("mx", "my"), "identify.max_order": 4})
    return an


def metrics(a: dict, thesis_verdict: np.ndarray | None = None) -> dict:
    """Verdict agreement with the exact one on cells |sigma_fl| >= BOUNDARY, uncertain cells
    counted separately, least-stable exponent error, correlation."""
    sfl = np.asarray(a["sigma_fl"], float).ravel()
    sx = np.asarray(a["sigma_xid"], float).ravel()
    vx = np.asarray(a["verdict_xid"]).ravel()
    ok = np.isfinite(sfl) & (np.asarray(a["floquet_verdict"]).ravel() != 3)
    far = ok & (np.abs(sfl) >= BOUNDARY)
    ex = np.where(sfl > 0, 2, 0)
    out = {"cells": int(sfl.size), "cells_with_exact": int(ok.sum()),
           "cells_far_from_boundary": int(far.sum())}
    decided = far & (vx != 1) & (vx != 3)
    out["excited"] = {
        "agree_fraction": float(np.mean((vx == ex)[far])) if far.any() else None,
        "uncertain_cells": int(np.sum(far & (vx == 1))),
        "not_identified_cells": int(np.sum(far & (vx == 3))),
        "wrong_cells": int(np.sum(decided & (vx != ex))),
        "uncertain_near_boundary": int(np.sum(ok & ~far & (vx == 1))),
        "exponent_within_10pct_or_0.005": float(np.mean(
            (np.abs(sx - sfl) <= np.maximum(0.1 * np.abs(sfl), BOUNDARY))[ok])),
        "max_abs_exponent_error_per_s": float(np.nanmax(np.abs(sx - sfl)[ok]))
        if ok.any() else None,
        "median_rel_exponent_error": float(np.nanmedian((np.abs(sx - sfl) /
                                                         np.abs(sfl))[far])) if far.any()
        else None,
        "correlation": float(np.corrcoef(sx[ok], sfl[ok])[0, 1]) if ok.sum() > 2 else None,
    }
    st = np.asarray(a["sigma_id"], float).ravel()
    vt = np.where(np.isfinite(st), np.where(st > 0, 2, 0), 3)
    out["thesis"] = {
        "agree_fraction": float(np.mean((vt == ex)[far])) if far.any() else None,
        "exponent_within_10pct_or_0.005": float(np.mean(
            (np.abs(st - sfl) <= np.maximum(0.1 * np.abs(sfl), BOUNDARY))[ok])),
        "correlation": float(np.corrcoef(np.nan_to_num(st[ok]), sfl[ok])[0, 1])
        if ok.sum() > 2 else None,
        "verdict_flips_along_grid": int(np.sum(np.diff(vt) != 0)),
    }
    out["excited"]["verdict_flips_along_grid"] = int(np.sum(np.diff(vx) != 0))
    return out


def reidentify(ev, a: dict, opts, batch: int | None = None) -> dict:
    """`identify_excited` of the stored records again (other options or batch sizes)."""
    from hphjax.analysis import identification

    u = np.asarray(a["exc_u"]).reshape((-1,) + a["exc_u"].shape[-3:])
    y = np.asarray(a["exc_y"]).reshape((-1,) + a["exc_y"].shape[-3:])
    n = u.shape[0]
    b = n if batch is None else batch
    parts = []
    for s in range(0, n, b):
        r = identification.identify_excited(u[s:s + b], y[s:s + b], ev.dt_exc, opts)
        parts.append({k: np.asarray(v) for k, v in r.items()})
    r = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return {"sigma_xid": r["sigma_id"], "verdict_xid": r["verdict_id"], "rho_xid": r["rho_id"]}


def run_study(name: str, args, out: Path) -> dict:
    import dataclasses

    from hphjax import ProgressBar, sweep
    from hphjax.sweep.evaluate import make_evaluator
    from hphjax.vehicle import config

    spec = STUDIES[name]
    sets = [*spec["sets"], *args.set]
    if args.smoke:
        sets += ["sim.duration=15", "sim.dt=0.01"]  # the thesis window 5..15 s: 200 samples
    v = config.load_vehicle(preset=spec["preset"], overrides=sets)
    n = args.n_map if name == "map2d" else args.n
    grid = sweep.make_grid([f"{p}={lo}:{hi}:{n}" for p, lo, hi in spec["axes"]])
    # exact growth rates of the same grid from an earlier run (any grid, `exact_source`)
    ext = exact_source(name, args.exact, 1, spec["axes"]) if args.exact else None
    an = analysis(spec, args.smoke, floquet=ext is None)
    store = out / f"{name}_n{n}"
    t0 = time.perf_counter()
    res = sweep.run_sweep(v, grid, store, an, batch=args.batch, resume=True, progress=ProgressBar(),
                          run_meta={"experiment": "identification_study", "study": name,
                                    "overrides": sets})
    wall = time.perf_counter() - t0
    a = dict(res.arrays)
    if ext is not None:
        for (q, _, _), values in zip(spec["axes"], ext["axes"]):
            if np.shape(values) != np.shape(a[f"coord:{q}"]) or not np.allclose(
                    values, a[f"coord:{q}"]):
                raise SystemExit(f"--exact {args.exact}: its {name} grid differs from this "
                                 f"one (axis {q})")
        a["sigma_fl"] = ext["sigma_fl"]
        a["floquet_verdict"] = ext["floquet_verdict"]
    if "sigma_fl" not in a:  # (--smoke: no exact values)
        a["sigma_fl"] = np.full(np.shape(a["sigma_xid"]), np.nan)
        a["floquet_verdict"] = np.full(np.shape(a["sigma_xid"]), 3)
    ev = make_evaluator(res.sim if hasattr(res, "sim") else _sim(v), grid, an, batch=2)
    row = {"n_cells": grid.n_cells, "store": str(store), "wall_s": wall,
           "exact_from": args.exact if ext is not None else "floquet in this sweep",
           "timing": res.meta["timing"], "analysis": an.to_dict(),
           "dt_identification_s": float(np.nanmean(a["dt_xid"])),
           "metrics": metrics(a)}
    # 1 % sensor noise, from the stored records
    t1 = time.perf_counter()
    opts = an.identify_options()
    noisy = reidentify(ev, a, dataclasses.replace(opts, noise=args.noise))
    m = metrics({**a, **noisy})["excited"]
    row["noise"] = {"fraction": args.noise, "seconds": time.perf_counter() - t1, "metrics": m,
                    **noise_seeds(args, a, opts, lambda o: reidentify(ev, a, o), m)}
    # reproducibility: identification batch 1 / 3 vs all at once
    t1 = time.perf_counter()
    k = min(6, int(np.asarray(a["exc_u"]).reshape((-1,) + a["exc_u"].shape[-3:]).shape[0]))
    sub = {key: np.asarray(a[key]).reshape((-1,) + a[key].shape[len(res.meta["shape"]):])[:k]
           for key in ("exc_u", "exc_y")}
    r1 = reidentify(ev, sub, opts, batch=1)
    r3 = reidentify(ev, sub, opts, batch=3)
    ref = np.asarray(a["rho_xid"]).ravel()[:k]
    row["reproducibility"] = {
        "cells": k, "max_abs_rho_diff_batch1_vs_sweep": float(np.nanmax(np.abs(r1["rho_xid"]
                                                                               - ref))),
        "max_abs_rho_diff_batch3_vs_sweep": float(np.nanmax(np.abs(r3["rho_xid"] - ref))),
        "seconds_per_cell_identify_batch1": (time.perf_counter() - t1) / (2 * k)}
    if "s_xid_match" in a and not args.smoke:
        row["modes_middle_cell"] = phase_check(a, an, res.meta)
    steps_id = an.excitation.periods * ev.steps_exc * an.excitation.n_rollouts
    row["cost"] = {"steps_per_cell_excited": steps_id, "steps_per_cell_thesis": v.n_steps,
                   "step_ratio_excited_over_thesis": steps_id / v.n_steps}
    row["values"] = {f"coord:{p}": np.asarray(a[f"coord:{p}"]).tolist() for p, _, _ in
                     spec["axes"]}
    for key in ("sigma_fl", "sigma_xid", "sigma_lo_xid", "sigma_hi_xid", "verdict_xid",
                "sigma_id", "order_xid", "order_gap_xid"):
        row["values"][key] = np.asarray(a[key], float).tolist()
    row["values"]["sigma_xid_noise"] = np.asarray(noisy["sigma_xid"], float).reshape(
        np.shape(a["sigma_xid"])).tolist()
    row["figure"] = str(figure(name, spec, a, noisy, out / f"{name}.png"))
    return row


def floquet_codes(names) -> np.ndarray:
    """Stored Floquet verdict names -> `hphjax.analysis.orbit.VERDICTS` codes (3: anything else)."""
    from hphjax.analysis.orbit import VERDICTS

    return np.array([VERDICTS.index(c) if c in VERDICTS else 3 for c in names])


def exact_source(name: str, path: str, every: int, axes) -> dict:
    """The exact (and thesis-method) values of a study's grid from an earlier run: a
    thesis_studies JSON (1-D: its ``fine`` grid), an identification_study JSON (any grid:
    the study's stored values, the exact ones from that run's Floquet sweep) or a sweep store
    folder of the same axes (``hphjax sweep --floquet``, read with `hphjax.sweep.load`). Every
    ``every``-th point along each axis. Returns axis values, sigma_fl, sigma_id (grid
    shape), floquet_verdict codes and the earlier run's timing."""
    sl = (slice(None, None, every),) * len(axes)
    if Path(path).is_dir():  # a sweep store (hphjax sweep --floquet) of the study's grid
        from hphjax import sweep

        res = sweep.load(path)
        meta, a = res.meta, res.arrays
        if meta["dims"] != [q for q, _, _ in axes]:
            raise SystemExit(f"--exact {path}: its axes {meta['dims']} are not {name}'s")
        names = {int(k): v for k, v in meta["floquet_verdict_codes"].items()}
        return {"axes": [np.asarray(a[f"coord:{q}"], float)[::every] for q, _, _ in axes],
                "sigma_fl": np.asarray(a["sigma_fl"], float)[sl],
                "sigma_id": np.asarray(a["sigma_id"], float)[sl],
                "floquet_verdict": floquet_codes([names.get(int(c), "") for c in np.ravel(
                    a["floquet_verdict"][sl])]).reshape(a["floquet_verdict"][sl].shape),
                "timing": meta.get("timing")}
    src = json.loads(Path(path).read_text())["studies"].get(name)
    if src is None:
        raise SystemExit(f"--exact {path}: no study {name!r} in it")
    if "grids" in src:  # thesis_studies: {values, sigma_fl, sigma_id, floquet_verdict}
        g = src["grids"]["fine"]
        return {"axes": [np.asarray(g["values"], float)[sl]],
                "sigma_fl": np.asarray(g["sigma_fl"], float)[sl],
                "sigma_id": np.asarray(g["sigma_id"], float)[sl],
                "floquet_verdict": floquet_codes(g["floquet_verdict"])[sl],
                "timing": g.get("timing")}
    val = src["values"]
    sfl = np.asarray(val["sigma_fl"], float)[sl]
    return {"axes": [np.asarray(val[f"coord:{q}"], float)[sl[:1]] for q, _, _ in axes],
            "sigma_fl": sfl, "sigma_id": np.asarray(val["sigma_id"], float)[sl],
            "floquet_verdict": np.where(np.isfinite(sfl), np.where(sfl > 0, 2, 0), 3),
            "timing": src.get("timing")}


def direct_study(name: str, args, out: Path) -> dict:
    """The designed identification of a study without the sweep machinery (one vmapped
    experiment per batch of cells); the exact and thesis-method values from the --exact
    JSON of the same grid (`exact_source`)."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from hphjax.analysis import excitation, identification, orbit
    from hphjax.sweep.grid import apply_values
    from hphjax.vehicle import config

    spec = STUDIES[name]
    names = tuple(q for q, _, _ in spec["axes"])
    ext = exact_source(name, args.exact, args.every, spec["axes"])
    sets = [*spec["sets"], *args.set]
    v = config.load_vehicle(preset=spec["preset"], overrides=sets)
    sim = _sim(v)
    base = sim.default_design()
    shape = tuple(len(ax) for ax in ext["axes"])
    x = np.stack([m.ravel() for m in np.meshgrid(*ext["axes"], indexing="ij")], axis=1)
    an = analysis(spec, False, floquet=False)
    exc, opts = an.excitation, an.identify_options()
    N = orbit.period_steps(sim, base)
    dt = N // exc.samples_per_period * sim.dt
    from hphjax.model.api import shard_batch

    devs = jax.local_devices()
    b = (args.batch or 8) * len(devs)  # --batch cells per device, the batch over the devices
    f, put = shard_batch(jax.vmap(lambda xi: excitation.excite(
        sim, apply_values(sim, base, names, xi), exc, N)), devs)
    f = jax.jit(f)
    t0 = time.perf_counter()
    us, ys, t_first = [], [], None
    if args.records:
        rec = np.load(args.records)
        if "x" in rec and not (rec["x"].size == x.size
                               and np.allclose(rec["x"].reshape(x.shape), x)):
            raise SystemExit(f"--records {args.records}: its cells differ from the --exact grid "
                             f"of {name}")
        us, ys, t_first = [rec["u"]], [rec["y"]], 0.0
    for s in range(0, len(x) if not args.records else 0, b):
        xs = np.concatenate([x[s:s + b], np.repeat(x[-1:], max(0, s + b - len(x)), axis=0)])
        u, y = (np.asarray(a) for a in f(put(jnp.asarray(xs))))
        n_keep = min(b, len(x) - s)
        us.append(u[:n_keep])
        ys.append(y[:n_keep])
        if t_first is None:
            t_first = time.perf_counter() - t0
        print(f"  {name}: {s + n_keep}/{len(x)} cells", file=sys.stderr)
    t_exp = time.perf_counter() - t0
    u, y = np.concatenate(us), np.concatenate(ys)
    np.savez_compressed(out / f"{name}_records.npz", u=u, y=y, x=x)
    t1 = time.perf_counter()
    r = {k: np.asarray(a) for k, a in identification.identify_excited(u, y, dt, opts).items()}
    t_id_first = time.perf_counter() - t1
    t1 = time.perf_counter()
    r = {k: np.asarray(a) for k, a in identification.identify_excited(u, y, dt, opts).items()}
    t_id = time.perf_counter() - t1
    a = {"sigma_fl": ext["sigma_fl"], "floquet_verdict": ext["floquet_verdict"],
         "sigma_id": ext["sigma_id"],
         **{f"coord:{q}": ax for q, ax in zip(names, ext["axes"])},
         **{key: r[src].reshape(shape) for key, src in (
             ("sigma_xid", "sigma_id"), ("verdict_xid", "verdict_id"),
             ("sigma_lo_xid", "sigma_lo"), ("sigma_hi_xid", "sigma_hi"), ("rho_xid", "rho_id"),
             ("order_xid", "order_id"), ("order_gap_xid", "order_gap"))}}
    t1 = time.perf_counter()
    noisy = reidentify_arrays(u, y, dt, dataclasses.replace(opts, noise=args.noise))
    t_noise = time.perf_counter() - t1
    m_noise = metrics({**a, **noisy})["excited"]
    k = min(6, len(x))
    r1 = reidentify_arrays(u[:k], y[:k], dt, opts, batch=1)
    steps_id = exc.periods * N * exc.n_rollouts
    row = {"n_cells": len(x), "mode": "direct (no sweep)", "exact_and_thesis_from": args.exact,
           "device": f"{jax.devices()[0].platform}", "devices": len(devs),
           "cells_per_call": b, "analysis": an.to_dict(),
           "dt_identification_s": dt, "metrics": metrics(a),
           "timing": {**({"records_from": args.records} if args.records else {
                          "experiment_s_incl_compile": t_exp,
                          "first_batch_s_incl_compile": t_first,
                          "experiment_s_per_cell_after_compile":
                              (t_exp - t_first) / max(1, len(x) - b)}),
                      "identify_s_incl_compile": t_id_first,
                      "identify_s_per_cell_compiled": t_id / len(x),
                      "thesis_sweep_timing_in_exact_json": ext["timing"]},
           "noise": {"fraction": args.noise, "seconds": t_noise, "metrics": m_noise,
                     **noise_seeds(args, a, opts, lambda o: reidentify_arrays(u, y, dt, o),
                                   m_noise)},
           "reproducibility": {
               "cells": k,
               "max_abs_rho_diff_batch1_vs_all": float(np.nanmax(np.abs(r1["rho_xid"]
                                                                        - r["rho_id"][:k])))},
           "cost": {"steps_per_cell_excited": steps_id, "steps_per_cell_thesis": v.n_steps,
                    "step_ratio_excited_over_thesis": steps_id / v.n_steps}}
    row["values"] = {key: np.asarray(val).tolist() for key, val in a.items()
                     if key != "floquet_verdict"}
    row["values"]["sigma_xid_noise"] = np.asarray(noisy["sigma_xid"]).reshape(shape).tolist()
    row["figure"] = str(figure(name, spec, a, noisy, out / f"{name}.png"))
    return row


def noise_seeds(args, a: dict, opts, reid, done: dict) -> dict:
    """Seeds 1..K of the noise (``--noise-seeds K``): each seed's metrics with noise and their
    range (agreement, within-10 % fraction, wrong and uncertain cells). ``done``: the metrics
    already found with ``opts.noise_seed`` (not identified again)."""
    import dataclasses

    if args.noise_seeds <= 1:
        return {}
    rows = [done if k == opts.noise_seed else
            metrics({**a, **reid(dataclasses.replace(opts, noise=args.noise, noise_seed=k))})
            ["excited"] for k in range(1, args.noise_seeds + 1)]
    out = {"seeds": {str(k + 1): r for k, r in enumerate(rows)}}
    for key in ("agree_fraction", "exponent_within_10pct_or_0.005", "wrong_cells",
                "uncertain_cells"):
        vals = [r[key] for r in rows]
        out[f"{key}_range_over_seeds"] = [min(vals), max(vals)]
    return out


def reidentify_arrays(u, y, dt, opts, batch=None) -> dict:
    from hphjax.analysis import identification

    b = len(u) if batch is None else batch
    parts = [{k: np.asarray(v) for k, v in
              identification.identify_excited(u[s:s + b], y[s:s + b], dt, opts).items()}
             for s in range(0, len(u), b)]
    r = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return {"sigma_xid": r["sigma_id"], "verdict_xid": r["verdict_id"], "rho_xid": r["rho_id"]}


def _sim(v):
    from hphjax.model import rollout

    return rollout.make_simulator(v)


def phase_check(a, an, meta) -> dict:
    """Stroboscopic sampling at another phase needs q > 1 records; here: the identified
    exponents of the middle cell against the exact ones (mode matching)."""
    from hphjax.analysis import stability

    s = np.asarray(a["s_xid"]).reshape(-1, a["s_xid"].shape[-1])
    m = np.asarray(a["s_xid_match"]).reshape(s.shape)
    c = s.shape[0] // 2
    rows = stability.modes_matched(s[c], m[c][np.isfinite(m[c])])
    return {"cell": c, "modes": [{k: (str(v) if isinstance(v, complex) else v)
                                  for k, v in r.items()} for r in rows[:6]]}


def figure(name, spec, a, noisy, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    from hphjax.io.plots import save as _save

    p = spec["axes"][0][0]
    if len(spec["axes"]) == 1:
        x = np.asarray(a[f"coord:{p}"])
        fig, ax = plt.subplots(1, 1, figsize=(8, 4.8))
        ax.plot(x, a["sigma_fl"], "k-", lw=2, label="exact (Floquet)")
        ax.plot(x, a["sigma_xid"], "C0.-", ms=4, label="designed excitation")
        ax.fill_between(x, a["sigma_lo_xid"], a["sigma_hi_xid"], color="C0", alpha=0.3,
                        label="leave-one-record-out band")
        ax.plot(x, np.asarray(noisy["sigma_xid"]).reshape(x.shape), "C2x", ms=3,
                label="designed, 1 % sensor noise")
        ax.plot(x, a["sigma_id"], "C3:", lw=0.8, label="thesis method (free response)")
        ax.axhline(0, color="k", lw=0.6)
        ref = np.asarray(a["sigma_fl"], float)  # the exact values set the scale (--smoke:
        ref = ref[np.isfinite(ref)]  # none, then the identified ones)
        if not ref.size:
            ref = np.asarray(a["sigma_xid"], float)[np.isfinite(np.asarray(a["sigma_xid"],
                                                                          float))]
        lo, hi = (ref.min(), ref.max()) if ref.size else (-1.0, 1.0)
        ax.set_ylim(lo - 0.3 * (hi - lo) - 0.01, hi + 0.3 * (hi - lo) + 0.01)
        ax.set_xlabel(p)
        ax.set_ylabel("least-stable growth rate (1/s)")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    else:
        q = spec["axes"][1][0]
        x, y = np.asarray(a[f"coord:{p}"]), np.asarray(a[f"coord:{q}"])
        fig, axs = plt.subplots(1, 3, figsize=(16, 4.6))
        ex = np.where(a["sigma_fl"] > 0, 2, 0)
        st = np.where(a["sigma_id"] > 0, 2, 0)
        for axx, z, title in ((axs[0], a["sigma_fl"], "exact growth rate (1/s)"),
                              (axs[1], a["sigma_xid"], "identified (designed) growth rate")):
            im = axx.pcolormesh(y, x, z, shading="nearest", cmap="coolwarm",
                                vmin=-np.nanmax(np.abs(a["sigma_fl"])),
                                vmax=np.nanmax(np.abs(a["sigma_fl"])))
            axx.contour(y, x, a["sigma_fl"], levels=[0], colors="k")
            fig.colorbar(im, ax=axx)
            axx.set_title(title)
        vx = np.asarray(a["verdict_xid"])
        code = np.where(vx == 3, 3, np.where(vx == 1, 2, np.where(vx == ex, 1, 0)))
        axs[2].pcolormesh(y, x, code, shading="nearest", vmin=-0.5, vmax=3.5,
                          cmap=ListedColormap(["tab:red", "tab:green", "tab:orange", "0.6"]))
        axs[2].contour(y, x, a["sigma_fl"], levels=[0], colors="k")
        n = [int(np.sum(code == c)) for c in range(4)]
        axs[2].set_title(f"designed verdict vs exact: {n[1]} agree (green), {n[0]} wrong "
                         f"(red),\n{n[2]} uncertain (orange), {n[3]} not identified; "
                         f"thesis method: {int(np.sum(st != ex))} wrong", fontsize=9)
        for axx in axs:
            axx.set_xlabel(q)
            axx.set_ylabel(p)
    fig.suptitle(f"{name}: identification with designed excitation vs exact")
    return _save(fig, path)


def checks(args) -> dict:
    """Linearity (half/double amplitude) and the gradient of the identified radius."""
    import jax
    import jax.numpy as jnp

    from hphjax.analysis import excitation, identification, orbit
    from hphjax.model import rollout
    from hphjax.sweep.grid import apply_values
    from hphjax.vehicle import config

    sets = ["ground.enabled=false"] + (["sim.dt=0.01"] if args.smoke else [])
    v = config.load_vehicle(preset="gamera", overrides=sets)
    sim = rollout.make_simulator(v)
    base = sim.default_design()
    an = analysis(STUDIES["gamera_dihedral"], args.smoke)
    exc, opts = an.excitation, an.identify_options()
    N = orbit.period_steps(sim, base)
    T = N * sim.dt
    out = {}
    t0 = time.perf_counter()
    for dih in (-4.5, 2.0):
        d = apply_values(sim, base, ("dihedral_deg",), jnp.array([dih]))
        lin = jax.jit(lambda d: excitation.linearity(sim, d, exc, N))(d)
        out[f"linearity_dihedral_{dih}"] = {k: float(x) for k, x in lin.items()}
    out["linearity_tolerance"] = 1e-2
    if not args.smoke:  # Da Vinci III's experiment (from the orbit, 3 periods, 1e-10)
        dv = config.load_vehicle(preset="da_vinci_iii",
                                 overrides=STUDIES["da_vinci_carrier_z"]["sets"])
        sdv = rollout.make_simulator(dv)
        bdv = sdv.default_design()
        edv = analysis(STUDIES["da_vinci_carrier_z"], False, floquet=False).excitation
        Ndv = orbit.period_steps(sdv, bdv)
        for z in (-1.0, 1.0):
            d = apply_values(sdv, bdv, ("carrier_z_m",), jnp.array([z]))
            lin = jax.jit(lambda d: excitation.linearity(sdv, d, edv, Ndv))(d)
            out[f"linearity_da_vinci_carrier_z_{z}"] = {k: float(x) for k, x in lin.items()}
    out["linearity_s"] = time.perf_counter() - t0

    def radius(x, order, start):
        d = apply_values(sim, base, ("dihedral_deg",), x[None])
        u, y = excitation.excite(sim, d, exc, N, start=start)
        return identification.identified_radius(u, y, T, order, opts)

    x0 = jnp.asarray(-2.0)
    d0 = apply_values(sim, base, ("dihedral_deg",), x0[None])
    start = jax.lax.stop_gradient(excitation.start_design(sim, d0))
    u, y = jax.jit(lambda d: excitation.excite(sim, d, exc, N, start=start))(d0)
    sel = identification.identify_excited(u, y, T, opts)
    order = int(sel["order_id"])
    t0 = time.perf_counter()
    f = jax.jit(lambda x: radius(x, order, start))
    g = jax.jit(jax.jacfwd(lambda x: radius(x, order, start)))(x0)  # forward mode
    h = 1e-3
    fd = (f(x0 + h) - f(x0 - h)) / (2 * h)
    out["gradient"] = {"dihedral_deg": float(x0), "order": order, "ad": float(g),
                       "central_difference_h1e-3": float(fd),
                       "rel_diff": float(abs(g - fd) / max(abs(fd), 1e-300)),
                       "note": "start state (level hover trim) held at the nominal design's",
                       "seconds": time.perf_counter() - t0}
    out["experiment"] = f"the Gamera checks with the studies' {exc.records}-record experiment"
    return out


def main(argv=None) -> int:
    args = parse(argv)
    setup(args)
    import jax

    from hphjax.io.results import write_json
    from hphjax.sweep.options import check_analysis

    try:  # --exc (after setup: hphjax is imported once JAX's devices are configured)
        exc = exc_overrides(args.exc)
        for spec in STUDIES.values():  # every study's experiment (and the checks')
            spec["exc"] = {**spec["exc"], **exc}
        for name in args.studies:
            check_analysis(analysis(STUDIES[name], args.smoke))
    except ValueError as e:  # (ConfigError is one)
        msg = str(e) if str(e).startswith("--exc ") else f"--exc: {e}"
        print(f"identification_study: {msg}", file=sys.stderr)
        return 2

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "identification.json"
    report = json.loads(path.read_text()) if path.exists() and not args.smoke else {}
    report.update({"device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
                   "devices": jax.device_count(), "smoke": args.smoke})
    report.setdefault("studies", {})
    for name in args.studies:
        print(f"[identification_study] {name}", file=sys.stderr)
        direct = args.direct and args.exact
        report["studies"][name] = (direct_study if direct else run_study)(name, args, out)
        write_json(path, report)
    if args.checks:
        # checks run separately (the sharded one: two runs of the study) are kept
        report["checks"] = {**report.get("checks", {}), **checks(args)}
        write_json(path, report)
    for name, st in report["studies"].items():
        print(name, json.dumps(st["metrics"]), "noise:", json.dumps(st["noise"]["metrics"]))
    if "checks" in report:
        print("checks", json.dumps(report["checks"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
