"""CLI: ``hphjax mission`` -- can a rider fly the vehicle through the Sikorsky prize?

    hphjax mission --preset gamera_ii --json --out runs/mission       # its record pilot aboard
    hphjax mission --preset gamera --pilot-mass 61 --out runs/mission  # the thesis's carrier
    hphjax mission --preset atlas --rider rider.toml --find-power --out runs/mission
    hphjax mission --preset gamera_ii --drive pid --out runs/mission_pid  # thesis drive

The pilot is on board (`hphjax.model.rider.on_board`): ``rider.mass`` (or ``--pilot-mass``) must be
stated; a preset without one (the thesis's carriers) is refused with one line. The flight
drifts from the pilot's centre-of-gravity offset ``rider.cg_offset``; the drift (the greatest
distance of the measured point from the start) is reported beside the ``[record]`` of the
preset, where it has one.

``--rider FILE`` is a TOML file with ``[rider]`` and/or ``[pilot]`` tables (the vehicle
schema's sections; e.g. ``[rider] power_60s = 700`` and ``[pilot] law = "profile"``).
Writes ``trajectory.npz/.json`` (arrays + mission verdict), ``mission.png`` and, in rider
mode, the energy budget of the flight. Parser: `hphjax.cli.parsers.mission`.
"""

from __future__ import annotations

import math
import time
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from hphjax.analysis import mission
from hphjax.cli.compute import setup_jax
from hphjax.cli.options import load_vehicle, progress
from hphjax.io import plots_mission, results
from hphjax.model import rider as rider_lib
from hphjax.model import rollout
from hphjax.vehicle import config as config_lib
from hphjax.vehicle.checks import ensure
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse

    from hphjax.vehicle.schema import Record, Vehicle


def _rider_overrides(path: str) -> list[str]:
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"--rider={path!r} is invalid: allowed an existing TOML file")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"--rider={path!r}: TOML syntax error: {err}") from None
    out = []
    for sec, table in data.items():
        if sec not in ("rider", "pilot") or not isinstance(table, dict):
            raise ConfigError(f"--rider {path}: {sec}: unknown table (allowed: rider, pilot)")
        for k, val in table.items():
            out.append(f"{sec}.{k}={_toml_value(val)}")
    return out


def _toml_value(val: object) -> str:
    if isinstance(val, bool):
        return "true" if val else "false"
    if isinstance(val, str):
        return f'"{val}"'
    return repr(val)


POWER_RANGE_W = (200.0, 2000.0)  # --find-power: the default bisection bracket
TOL_W = 2.0  # --find-power: the default bisection tolerance
MIN_TOL_W = 1e-3  # --find-power: the finest bisection tolerance (about 21 bisections)


def _check_args(args: argparse.Namespace) -> None:
    """Every mission flag checked before any file is written or anything is compiled."""
    for name in ("cockpit_below_hub", "prize_height", "prize_duration", "box"):
        val = getattr(args, name)
        if val is not None:
            ensure(math.isfinite(val) and val >= 0, f"--{name.replace('_', '-')}", val, ">= 0")
    if args.pilot_mass is not None:
        ensure(math.isfinite(args.pilot_mass) and 0 <= args.pilot_mass <= 200, "--pilot-mass",
               args.pilot_mass, "0..200 kg")
    for flag, val in (("--power-range", args.power_range), ("--tol", args.tol)):
        if val is not None and not args.find_power:
            shown = " ".join(f"{x:g}" for x in val) if isinstance(val, list | tuple) else f"{val:g}"
            raise ConfigError(f"{flag}={shown} has no effect here: allowed with --find-power")
    if args.power_range is None:
        args.power_range = POWER_RANGE_W
    if args.tol is None:
        args.tol = TOL_W
    lo, hi = args.power_range
    if not (math.isfinite(lo) and math.isfinite(hi) and 50 <= lo < hi <= 3000):
        raise ConfigError(f"--power-range={lo:g} {hi:g} is invalid: allowed LO < HI, both "
                          "50..3000 W (the rider's 60 s power)")
    tol = args.tol
    if not (math.isfinite(tol) and MIN_TOL_W <= tol <= hi - lo):
        raise ConfigError(f"--tol={tol:g} is invalid: allowed {MIN_TOL_W:g}..{hi - lo:g} W "
                          "(at most the --power-range width)")


def _versus_record(v: Vehicle, res: dict) -> dict | None:
    """The prediction beside the preset's ``[record]``: {name: {record, predicted, ratio}}."""
    rec = v.record
    pairs = {"flight_time_s": (rec.flight_time, res["flight_time"]),
             "max_height_m": (rec.max_height, res["max_height"]),
             "drift_m": (rec.drift, res["max_excursion"])}
    out = {k: {"record": a, "predicted": b,
               "ratio": (b / a if a and b is not None else None)}
           for k, (a, b) in pairs.items() if a is not None}
    return out or None


def _versus_line(rec: Record, cmp: dict) -> str:
    def fmt(k: str, d: dict) -> str:
        ratio = "" if d["ratio"] is None else f" (x{d['ratio']:.2f})"
        return f"{k} {d['predicted']:.3g} vs {d['record']:.3g}{ratio}"
    who = ", ".join(x for x in (rec.date, rec.pilot) if x)
    return (f"predicted vs record ({who}): " + "; ".join(fmt(k, d) for k, d in cmp.items())
            + (f" [{rec.source}]" if rec.source else ""))


def cmd_mission(args: argparse.Namespace) -> dict:
    _check_args(args)
    sets = []
    if args.pilot_mass is not None:
        sets.append(f"rider.mass={args.pilot_mass}")
    if args.rider:
        sets += _rider_overrides(args.rider)
    if args.drive != "config":
        sets.append(f'powerplant.mode="{args.drive}"')
    if args.duration is not None:
        sets.append(f"sim.duration={args.duration}")
    elif not any(s.strip().startswith("sim.duration") for s in args.set):
        sets.append("sim.duration=70.0")
    args.set = [*sets, *args.set]
    v_in = load_vehicle(args)
    if args.find_power and v_in.powerplant.mode != "rider":
        raise ConfigError("--find-power needs the rider drive (--drive rider)")
    v, board = rider_lib.on_board(v_in)  # the pilot on board, or one line and exit 2
    out = results.check_out_dir(args.out)  # a file or a read-only folder: refused now
    setup_jax(not args.float32)
    rules = mission.PrizeRules(
        height=args.prize_height if args.prize_height is not None else 3.0,
        duration=args.prize_duration if args.prize_duration is not None else 60.0,
        box=args.box if args.box is not None else 10.0,
        cockpit_below_hub=args.cockpit_below_hub)
    sim = rollout.make_simulator(v)
    design = sim.default_design()
    progress(f"{v.name}: {v.powerplant.mode} drive, pilot {board['pilot_mass_kg']:g} kg on "
             f"board (gross {board['gross_mass_kg']:.1f} kg), {sim.n_steps} steps of {sim.dt} s, "
             "compiling ...")
    t0 = time.perf_counter()
    run = jax.jit(sim.rollout).lower(design).compile()
    progress(f"compiled in {time.perf_counter() - t0:.1f} s, simulating ...")
    tr = run(design)
    below = float(mission.default_below_hub(design))
    m = mission.evaluate(tr, rules, design.rider, below)
    res = mission.to_python(m)
    res["drive"] = v.powerplant.mode
    res["pilot_mass_kg"] = board["pilot_mass_kg"]
    res["gross_mass_kg"] = board["gross_mass_kg"]
    res["pilot_on_board"] = board
    res["drift_m"] = res["max_excursion"]
    if design.rider is not None:
        r = design.rider
        res["rider"] = {"power_60s_W": float(r.power_60s), "cp_W": float(r.cp),
                        "wprime_J": float(r.wprime), "peak_power_W": float(r.peak_power),
                        "gear": [float(x) for x in np.asarray(r.gear)],
                        "efficiency": float(r.efficiency), "pilot": v.pilot.law}
        eb = mission.energy_balance(sim, design, tr)
        res["energy_balance_J"] = {k: float(a[-1]) for k, a in eb.items() if k != "time"}
        res["energy_balance_J"]["max_abs_residual"] = float(np.max(np.abs(eb["residual"])))
    if args.find_power:
        progress("bisection over the rider's 60 s power ...")
        p, hist = mission.required_power(run, design, rules, lo=args.power_range[0],
                                         hi=args.power_range[1], tol=args.tol)
        res["required_power_60s_W"] = p
        res["bisection"] = [{"p60_W": a, "passed": b, "smooth_margin": c} for a, b, c in hist]
    arr = tr.to_numpy()
    c = rules.cockpit_below_hub if rules.cockpit_below_hub is not None else below
    point = np.asarray(mission.cockpit_point(tr.pos, tr.euler, c))
    arr["cockpit_point"] = point
    cmp = _versus_record(v, res)
    if cmp is not None:
        res["versus_record"] = _versus_line(v.record, cmp)
        res["record_comparison"] = cmp
    files = [str(results.save(out / "trajectory", arr, {
        "vehicle": config_lib.to_dict(v_in), "vehicle_on_board": config_lib.to_dict(v),
        "mission": res,
        "rules": {"height_m": rules.height, "duration_s": rules.duration, "box_m": rules.box,
                  "cockpit_below_hub_m": c, "aloft_height_m": rules.aloft_height},
        "units": {"time": "s", "pos": "m", "omega": "rad/s", "power": "W", "torque": "N m",
                  "cockpit_point": "m", "rider_power": "W", "rider_e_rider": "J"}}))]
    power = {"shaft power (sum)": arr["power"].sum(axis=1)}
    if "rider_power" in arr:
        power = {"rider power": arr["rider_power"], "pilot command": arr["rider_power_cmd"],
                 "envelope (R4)": arr["rider_power_env"], **power}
    liftoff = mission.flight_start(arr["time"], point[:, 2], rules.aloft_height)
    verdict = "PASS" if res["passed"] else "FAIL"
    files.append(str(plots_mission.mission_figure(
        arr["time"], point, power, out / "mission.png",
        f"{v.name}, {v.powerplant.mode} drive, pilot {board['pilot_mass_kg']:g} kg: {verdict} "
        f"(max {res['max_height']:.2f} m, flight {res['flight_time']:.1f} s, drift "
        f"{res['drift_m']:.2f} m)",
        rules.height, rules.duration, rules.box, liftoff)))
    res["cockpit_below_hub_m"] = c
    res["files"] = files
    return res
