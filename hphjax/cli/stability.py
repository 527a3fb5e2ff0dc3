"""``hphjax stability``: simulate -> identify (N4SID) -> eigenvalues, beside the exact Floquet
multipliers of the hover orbit; verdicts, mode tables and a z-plane plot (parser:
`hphjax.cli.parsers.stability`)."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from hphjax.analysis import excitation, linearize, orbit, stability, summary
from hphjax.analysis import identification as identify
from hphjax.analysis.verdicts import VERDICTS_ID, thesis_verdict
from hphjax.cli.compute import check_initial_trim, setup_jax
from hphjax.cli.options import (
    EXCITATION_FLAGS,
    EXIT_DIVERGED,
    EXIT_NOT_IDENTIFIED,
    Outcome,
    excitation_fields,
    flag_error,
    load_vehicle,
    progress,
)
from hphjax.io import plots, results
from hphjax.model import rollout
from hphjax.sweep import Analysis, check_analysis
from hphjax.vehicle import config
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse

    from hphjax.model.design import Design
    from hphjax.vehicle.schema import Vehicle


def compare_spectra(s_id: np.ndarray, s_exact: np.ndarray) -> list[dict]:
    """Nearest exact exponent to each identified one (1/s), with the distance."""
    rows = []
    for s in s_id:
        j = int(np.argmin(np.abs(s_exact - s)))
        rows.append({"identified_s": complex(s), "nearest_exact_s": complex(s_exact[j]),
                     "distance_per_s": float(abs(s_exact[j] - s))})
    return rows


def cmd_stability(args: argparse.Namespace) -> dict:
    if args.order is not None and not 1 <= args.order <= 20:
        raise ConfigError(f"--order={args.order} is invalid: allowed 1..20")
    v = load_vehicle(args)
    # every flag checked before any compute
    if not (math.isfinite(args.t_start) and 0 <= args.t_start < v.sim.duration):
        raise ConfigError(f"--t-start={args.t_start} is invalid: allowed 0 <= t < "
                          f"sim.duration={v.sim.duration} s")
    if not (math.isfinite(args.settle) and 0 <= args.settle <= 3600):
        raise ConfigError(f"--settle={args.settle} is invalid: allowed 0..3600 s")
    if not args.no_floquet:
        config.check_floquet(v)
    if args.excite:
        _check_excitation(args, v)
    setup_jax(True)  # identification and eigenvalues in float64
    results.check_out_dir(args.out)
    sim = rollout.make_simulator(v)
    design = sim.default_design()
    check_initial_trim(sim, design)
    progress(f"{v.name}: simulating {v.sim.duration} s ({sim.n_steps} steps) ...")
    t0 = time.perf_counter()
    tr = jax.block_until_ready(jax.jit(sim.rollout)(design)).to_numpy()
    progress(f"simulated in {time.perf_counter() - t0:.1f} s (compile included)")
    if not tr["finite"].all():
        raise Outcome(EXIT_DIVERGED, "simulation diverged (non-finite state): nothing to "
                                     "identify", {"vehicle": v.name,
                                                  "summary": summary.summarize(tr)})
    dts = v.sim.sample_dt
    try:
        driven = sim.index.driven
        inputs = None if driven is None else np.nonzero(np.asarray(driven))[0]
        ss = identify.identify(tr, dts, order=args.order, t_start=args.t_start, inputs=inputs)
    except ValueError as err:
        raise Outcome(EXIT_NOT_IDENTIFIED, f"identification failed: {err}",
                      {"vehicle": v.name, "summary": summary.summarize(tr)}) from None
    if not np.all(np.isfinite(np.asarray(ss.A))):
        raise Outcome(EXIT_NOT_IDENTIFIED, f"identification failed: the order-{ss.order} "
                      f"model is degenerate (no finite fit of the {args.t_start}.."
                      f"{v.sim.duration} s window)",
                      {"vehicle": v.name, "summary": summary.summarize(tr)})
    z = np.asarray(stability.eigenvalues(ss.A))
    s_id = np.log(z.astype(complex)) / dts
    radius = float(np.max(np.abs(z)))
    out = {
        "vehicle": v.name, "order": int(ss.order), "sample_dt_s": dts,
        "window_s": [args.t_start, v.sim.duration],
        "identified": {
            "eigenvalues": [complex(x) for x in z], "spectral_radius": radius,
            "verdict": thesis_verdict(radius),
            "modes": stability.mode_table(ss, dts, identify.OUTPUT_NAMES),
        },
        "summary": summary.summarize(tr),
    }
    eigs = {f"identified (order {ss.order})": z}
    floquet_mu = None
    if not args.no_floquet:
        progress("exact linearisation: settling, Newton shooting for the periodic orbit ...")
        t1 = time.perf_counter()
        try:
            fl = linearize.floquet(sim, design, settle_time=args.settle,
                                   start="initial" if args.settle > 0 else "trim")
        except (ValueError, NotImplementedError, IndexError) as err:
            out["floquet"] = {"available": False, "reason": str(err)}
        else:
            progress(f"Floquet multipliers in {time.perf_counter() - t1:.1f} s ({fl.verdict})")
            out["floquet"] = {
                "available": True, "period_s": fl.period, "steps_per_period": fl.steps,
                "orbit_residual": fl.residual, "verdict": fl.verdict,
                "spectral_radius": float(np.max(np.abs(fl.multipliers))),
                "neutral_directions_removed": fl.neutral_names,
                "multipliers": fl.table(),
                "agreement": compare_spectra(s_id, fl.exponents),
            }
            floquet_mu = (fl.multipliers, fl.period)
    if args.excite:
        out["identified_excited"] = excited(sim, design, args, floquet_mu)
    outdir = Path(args.out)
    files = [str(plots.zplane(eigs, outdir / "zplane.png", f"{v.name}: eigenvalues",
                              floquet=floquet_mu, dt_sample=dts)),
             str(plots.time_response(tr, outdir / "time_response.png", f"{v.name}"))]
    files.append(str(results.save(outdir / "stability", {
        "A": np.asarray(ss.A), "B": np.asarray(ss.B), "C": np.asarray(ss.C),
        "D": np.asarray(ss.D), "eigenvalues": z,
        "singular_values": np.asarray(ss.singular_values)}, {"result": out})))
    out["files"] = files
    return out


def _analysis(args: argparse.Namespace) -> Analysis:
    """The `hphjax.sweep.Analysis` that the excitation flags describe (its `excitation`
    and `identify_options` are the experiment and the identification)."""
    return Analysis().with_values(excitation_fields(args))


def _check_excitation(args: argparse.Namespace, v: Vehicle) -> None:
    """One-line error naming the flag for an excitation flag out of range (no compute)."""
    try:
        check_analysis(_analysis(args), v)
    except ConfigError as err:
        raise flag_error(err, EXCITATION_FLAGS) from None


def excited(sim: rollout.Simulator, design: Design, args: argparse.Namespace,
            floquet_mu: tuple[np.ndarray, float] | None) -> dict:
    """Designed-excitation identification of the design, modes beside the exact exponents."""
    an = _analysis(args)
    exc, opts = an.excitation, an.identify_options()
    if exc is None:
        raise ValueError("excited: the arguments ask for no designed excitation (--excite)")
    steps = orbit.period_steps(sim, design)
    T = steps * sim.dt
    progress(f"designed excitation: {exc.n_rollouts} rollouts of {exc.periods} periods "
             f"({T:.3g} s each){' from the periodic orbit' if exc.start == 'orbit' else ''}"
             " ...")
    t0 = time.perf_counter()
    u, y = jax.jit(lambda d: excitation.excite(sim, d, exc, steps))(design)
    r = {k: np.asarray(x) for k, x in identify.identify_excited(
        u, y, steps // exc.samples_per_period * sim.dt, opts).items()}
    progress(f"identified in {time.perf_counter() - t0:.1f} s (compile included)")
    s_fl = None
    if floquet_mu is not None:
        mu, period = floquet_mu
        s_fl = np.log(np.asarray(mu).astype(complex)) / period
    return {
        "excitation": exc.to_dict(), "sample_dt_s": float(r["dt_id"]),
        "sampling": ("lifted: each period's samples are one output vector, A is the "
                     "monodromy" if opts.lifted else
                     "once per rotor period (stroboscopic): A is the sampled monodromy"
                     if opts.stroboscopic or exc.samples_per_period == 1 else
                     f"every sample (dt = T / {exc.samples_per_period}), fitted as LTI"),
        "order": int(r["order_id"]), "order_singular_value_gap": int(r["order_gap"]),
        "heldout_error_per_order": r["cv_error"].tolist(),
        "least_stable_growth_per_s": float(r["sigma_id"]),
        "band_per_s": [float(r["sigma_lo"]), float(r["sigma_hi"])],
        "verdict": VERDICTS_ID[int(r["verdict_id"])],
        "spectral_radius_per_period": float(r["rho_id"]),
        "modes": stability.modes_matched(r["s_id"], s_fl, r["dominant_id"],
                                         exc.output_names(sim)),
    }
