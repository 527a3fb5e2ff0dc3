"""The vehicle commands: ``hphjax simulate``, ``performance``, ``export-mjcf``, ``presets``.

Their parsers are `hphjax.cli.parsers.core`; `hphjax.cli.main` loads this module when one
of them runs. Each ``cmd_*(args) -> dict`` is the result `main` prints.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import jax

from hphjax.analysis import performance, summary
from hphjax.cli.compute import check_initial_trim, setup_jax
from hphjax.cli.options import EXIT_DIVERGED, Outcome, free_folder, load_vehicle, progress
from hphjax.io import plots, report_text, results
from hphjax.model import model, rollout
from hphjax.vehicle import config as config_lib
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse


def cmd_simulate(args: argparse.Namespace) -> dict:
    if args.duration is not None:
        args.set = [*args.set, f"sim.duration={args.duration}"]
    v = load_vehicle(args)
    setup_jax(not args.float32)
    if args.out is None:  # the default folder: never overwrite an earlier run silently
        args.out = str(free_folder(Path("runs") / "simulate"))
        progress(f"writing to {args.out} (pass --out DIR to choose)")
    results.check_out_dir(args.out)  # a file or a read-only folder: refused before simulating
    sim = rollout.make_simulator(v)
    design = sim.default_design()
    check_initial_trim(sim, design)
    progress(f"{v.name}: {sim.n_steps} steps of {sim.dt} s ({v.sim.duration} s), compiling ...")
    t0 = time.perf_counter()
    f = jax.jit(sim.rollout).lower(design).compile()
    t1 = time.perf_counter()
    progress(f"compiled in {t1 - t0:.1f} s, simulating ...")
    tr = jax.block_until_ready(f(design)).to_numpy()
    t2 = time.perf_counter()
    progress(f"simulated in {t2 - t1:.2f} s ({sim.n_steps / (t2 - t1):.0f} steps/s)")
    out = Path(args.out)
    if (out / "trajectory.npz").exists():
        progress(f"replacing the earlier run in {out}")
    s = summary.summarize(tr)
    names = [r.name for r in v.rotors]
    files = [str(results.save(out / "trajectory", tr, {
        "vehicle": config_lib.to_dict(v), "rotor_names": names,
        "units": {"time": "s", "pos": "m", "vel": "m/s", "euler": "rad", "rates": "rad/s",
                  "omega": "rad/s", "torque": "N m", "thrust": "N", "power": "W"},
        "summary": s}))]
    files.append(str(plots.time_response(tr, out / "time_response.png", f"{v.name}: carrier")))
    files.append(str(plots.rotor_response(tr, out / "rotors.png", names, f"{v.name}: rotors")))
    s.update(files=files, compile_s=t1 - t0, run_s=t2 - t1)
    if not bool(tr["finite"].all()):
        bad = float(tr["time"][int((~tr["finite"]).argmax())])
        raise Outcome(EXIT_DIVERGED, f"simulation diverged (non-finite state from t = "
                                     f"{bad:g} s); the trajectory is written", s)
    return s


# --------------------------------------------------------------------------- performance


def cmd_performance(args: argparse.Namespace) -> dict:
    sets = list(args.set)
    if args.elements is not None:
        sets.append(f"rotors.all.n_elements={args.elements}")
    if args.inflow is not None:
        sets.append(f"aero.inflow=\"{args.inflow}\"")
    if args.pitch_deg is not None:
        sets.append(f"rotors.all.pitch_deg={args.pitch_deg}")
    args.set = sets
    v = load_vehicle(args)
    setup_jax(not args.float32)
    if args.no_out:
        args.out = None
    if args.out:
        results.check_out_dir(args.out)  # before any compute
    res = performance.hover_performance(v, rotor=args.rotor, rpm=args.rpm,
                                        height_ratio=args.height_ratio, climb=args.climb)
    if args.out:
        out = Path(args.out)
        results.write_json(out / "performance.json",  # strict JSON: non-finite -> null
                           {"result": res, "vehicle": config_lib.to_dict(v),
                            "argv": sys.argv[1:]})
        where = "OGE" if res["kG_hub"] == 1.0 else f"IGE, kG = {res['kG_hub']:.3g}"
        fig = plots.performance_bar(res, out / "performance.png", (
            f"{v.name}: rotor {res['rotor']} in hover, {res['rpm']:g} RPM, pitch "
            f"{res['pitch_deg']:.3g} deg, z/R = {res['height_ratio']:g} ({where})"))
        res["files"] = [str(out / "performance.json"), str(fig)]
    return res


# --------------------------------------------------------------------------- export


def cmd_export_mjcf(args: argparse.Namespace) -> dict:
    v = load_vehicle(args)
    xml = model.to_xml(v)
    if args.out is None:
        args.out = str(Path("runs") / "mjcf" / f"{v.name}.xml")
    path = None if args.out == "-" else Path(args.out)
    if path is None:
        if not args.json:
            sys.stdout.write(xml)
        return {"mjcf": xml} if args.json else {}
    try:
        if path.is_dir():
            raise IsADirectoryError(21, "a folder, not a file")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(xml)
    except OSError as err:
        raise ConfigError(f"--out={str(path)!r} is invalid: allowed a writable file path "
                          f"({err.strerror or type(err).__name__})") from None
    return {"file": str(path), "hint": f"python -m mujoco.viewer --mjcf={path}"}


def cmd_presets(args: argparse.Namespace) -> dict:
    names = config_lib.presets()
    return {"presets": names,
            "descriptions": {n: report_text.preset_description(n) for n in names}}
