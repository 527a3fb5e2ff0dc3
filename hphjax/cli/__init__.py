"""Command line: hphjax simulate | performance | export-mjcf | stability | ... .

Errors in the user's input print one line naming the field and exit with code 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import json
import os
import sys
import time
from pathlib import Path

from hphjax.config import INFLOW_MODELS, ConfigError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        sys.stderr.write(f"hphjax: error: {message}\n")
        raise SystemExit(2)


def setup_jax(float64: bool = True) -> None:
    """Persistent compilation cache and precision for CLI runs (`hphjax.api.configure`)."""
    from hphjax.api import configure

    configure(float64)


def progress(msg: str) -> None:
    sys.stderr.write(f"[hphjax] {msg}\n")
    sys.stderr.flush()


def add_vehicle_args(p: argparse.ArgumentParser) -> None:
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", help="a shipped vehicle (list: hphjax presets)")
    g.add_argument("--config", help="a vehicle TOML file")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="override a field, e.g. rotors.0.mass_scale=1.1, sim.duration=20")
    p.add_argument("--json", action="store_true", help="print machine-readable JSON on stdout")
    p.add_argument("--float32", action="store_true", help="single precision (default float64)")


def add_excitation_args(p: argparse.ArgumentParser) -> None:
    """The designed-excitation flags (``stability`` and ``sweep``; `excitation_fields`)."""
    p.add_argument("--excite", action="store_true",
                   help="also identify from a designed excitation (PRBS carrier force and "
                        "moments from the hover trim, sampled once per rotor period; "
                        "hphjax.excitation): order by held-out error, a band, a three-way "
                        "verdict, each mode beside the nearest exact Floquet exponent")
    p.add_argument("--exc-amplitude", type=float, default=1e-8,
                   help="excitation amplitude, a fraction of the weight (forces) / weight x "
                        "arm (moments)")
    p.add_argument("--exc-periods", type=int, default=30, help="rotor periods per record")
    p.add_argument("--exc-records", type=int, default=4, help="excited records (>= 2)")
    p.add_argument("--exc-unpaired", action="store_true",
                   help="one unexcited reference record subtracted instead of +u / -u pairs "
                        "(cheaper: R + 1 rollouts instead of 2 R; keeps the O(amplitude^2) "
                        "part of the response, which grows at twice an unstable rate)")
    p.add_argument("--exc-samples-per-period", type=int, default=1,
                   help="output samples per rotor period (q)")
    p.add_argument("--exc-hold", type=int, default=None,
                   help="samples an input value is held (default q: one per period)")
    p.add_argument("--exc-start", choices=["trim", "orbit"], default="trim",
                   help="records start at the hover trim or on the periodic orbit (Newton "
                        "shooting; for strongly unstable designs)")
    p.add_argument("--xid-max-order", type=int, default=12,
                   help="largest identified order tried (orders 1..N, held-out selection)")
    p.add_argument("--xid-lifted", action="store_true",
                   help="identify the lifted period-to-period system (every sample; for "
                        "short records of a strongly periodic vehicle: needs >= 3 periods "
                        "and records >= (q / hold) x channels + 1)")


EXCITATION_FLAGS = {"exc_amplitude": "--exc-amplitude", "exc_periods": "--exc-periods",
                    "exc_records": "--exc-records", "exc_samples_per_period":
                    "--exc-samples-per-period", "exc_hold": "--exc-hold",
                    "exc_start": "--exc-start", "xid_max_order": "--xid-max-order",
                    "amplitude": "--exc-amplitude",
                    "periods": "--exc-periods", "records": "--exc-records",
                    "samples_per_period": "--exc-samples-per-period", "hold": "--exc-hold"}
"""Flag of each `hphjax.sweep.Analysis` / `hphjax.excitation.Excitation` field."""


def flag_error(err: ConfigError, flags: dict[str, str]) -> ConfigError:
    """``err`` of an `Analysis` / `Excitation` field, the flag named in front."""
    text = str(err).removeprefix("excitation ")
    field = text.split("=", 1)[0]
    return ConfigError(f"{flags[field]}: {text}") if field in flags else err


def excitation_fields(args) -> dict:
    """`hphjax.sweep.Analysis` keyword arguments of the excitation flags."""
    return dict(excite=bool(args.excite), exc_amplitude=args.exc_amplitude,
                exc_periods=args.exc_periods, exc_records=args.exc_records,
                exc_paired=not args.exc_unpaired,
                exc_samples_per_period=args.exc_samples_per_period, exc_hold=args.exc_hold,
                exc_start=args.exc_start, xid_max_order=args.xid_max_order,
                xid_lifted=bool(args.xid_lifted))


def free_folder(base: Path) -> Path:
    """``base`` if it holds no run yet, else the first free ``base_2``, ``base_3``, ..."""
    if not base.exists() or not any(base.iterdir()):
        return base
    k = 2
    while (base.parent / f"{base.name}_{k}").exists():
        k += 1
    return base.parent / f"{base.name}_{k}"


def load_vehicle(args):
    from hphjax import config

    if not args.preset and not args.config:
        args.preset = "gamera"
    return config.load(preset=args.preset, path=args.config, overrides=args.set)


# --------------------------------------------------------------------------- simulate


def cmd_simulate(args) -> dict:
    from hphjax import config as config_lib
    from hphjax import plots, results, rollout, summary

    if args.duration is not None:
        args.set = [*args.set, f"sim.duration={args.duration}"]
    v = load_vehicle(args)
    if args.out is None:  # the default folder: never overwrite an earlier run silently
        args.out = str(free_folder(Path("runs") / "simulate"))
        progress(f"writing to {args.out} (pass --out DIR to choose)")
    results.check_out_dir(args.out)  # a file or a read-only folder: refused before simulating
    setup_jax(not args.float32)
    import jax

    sim = rollout.make_simulator(v)
    design = sim.default_design()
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
    return s


# --------------------------------------------------------------------------- performance


def cmd_performance(args) -> dict:
    setup_jax(not args.float32)
    from hphjax import performance

    sets = list(args.set)
    if args.elements is not None:
        sets.append(f"rotors.all.n_elements={args.elements}")
    if args.inflow is not None:
        sets.append(f"aero.inflow=\"{args.inflow}\"")
    if args.pitch_deg is not None:
        sets.append(f"rotors.all.pitch_deg={args.pitch_deg}")
    args.set = sets
    v = load_vehicle(args)
    if args.out:
        from hphjax.results import check_out_dir

        check_out_dir(args.out)  # before any compute
    res = performance.hover_performance(v, rotor=args.rotor, rpm=args.rpm,
                                        height_ratio=args.height_ratio, climb=args.climb)
    if args.out:
        from hphjax import plots
        from hphjax.config import to_dict

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        from hphjax.results import dumps  # strict JSON: non-finite numbers -> null

        (out / "performance.json").write_text(dumps(
            {"result": res, "vehicle": to_dict(v), "argv": sys.argv[1:]}, indent=1))
        where = "OGE" if res["kG_hub"] == 1.0 else f"IGE, kG = {res['kG_hub']:.3g}"
        fig = plots.performance_bar(res, out / "performance.png", (
            f"{v.name}: rotor {res['rotor']} in hover, {res['rpm']:g} RPM, pitch "
            f"{res['pitch_deg']:.3g} deg, z/R = {res['height_ratio']:g} ({where})"))
        res["files"] = [str(out / "performance.json"), str(fig)]
    return res


# --------------------------------------------------------------------------- export


def cmd_export_mjcf(args) -> dict:
    from hphjax import model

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


def cmd_presets(args) -> dict:
    from hphjax import config, report_text

    names = config.presets()
    return {"presets": names,
            "descriptions": {n: report_text.preset_description(n) for n in names}}


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hphjax", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    s = sub.add_parser("simulate", help="time response of a vehicle")
    add_vehicle_args(s)
    s.add_argument("--duration", type=float, help="seconds (sim.duration)")
    s.add_argument("--out", default=None,
                   help="output folder (default runs/simulate, or runs/simulate_N if that "
                        "holds a run)")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("performance", help="hover performance of one rotor (force function)")
    add_vehicle_args(s)
    s.add_argument("--rotor", type=int, default=0)
    s.add_argument("--rpm", type=float, default=None)
    s.add_argument("--pitch-deg", type=float, default=None)
    s.add_argument("--height-ratio", type=float, default=2.0,
                   help="hub height / R (default 2: still in ground effect, kG = 0.984 on the "
                        "Atlas curve; the result gives the out-of-ground-effect values, kG = 1, "
                        "beside it as *_oge)")
    s.add_argument("--climb", type=float, default=0.0, help="axial climb velocity, m/s")
    s.add_argument("--elements", type=int, default=None, help="elements per blade")
    s.add_argument("--inflow", choices=list(INFLOW_MODELS), default=None)
    s.add_argument("--out", default="runs/performance",
                   help="output folder: performance.json and performance.png ('' : none)")
    s.set_defaults(func=cmd_performance)

    s = sub.add_parser("export-mjcf", help="MJCF for MuJoCo's own viewer")
    add_vehicle_args(s)
    s.add_argument("--out", default=None,
                   help="file (default runs/mjcf/NAME.xml; '-': stdout)")
    s.set_defaults(func=cmd_export_mjcf)

    s = sub.add_parser("presets", help="list the shipped vehicles")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_presets)

    for mod in EXTRA_MODULES:
        importlib.import_module(mod).register(sub)
    return p


# Commands defined in their own modules: each has ``register(subparsers)`` adding a parser
# with ``add_vehicle_args`` and ``set_defaults(func=...)``; ``func(args) -> dict`` is printed
# (``--json``) by `main`, and raising `ConfigError` gives the one-line error and exit code 2.
EXTRA_MODULES = ("hphjax.cli.stability", "hphjax.cli.sweep", "hphjax.cli.tune",
                 "hphjax.cli.render", "hphjax.cli.mission", "hphjax.cli.trim", "hphjax.cli.bench")
EXTRA_MODULES = tuple(m for m in EXTRA_MODULES
                      if importlib.util.find_spec(m) is not None)


def _print(result: dict, as_json: bool, command: str | None = None) -> None:
    if as_json:
        from hphjax.results import dumps  # strict JSON: non-finite numbers -> null

        sys.stdout.write(dumps(result, indent=2) + "\n")
        return
    from hphjax import report_text

    # the text renderers read the JSON form (complex -> {"re", "im"}, numpy -> lists)
    plain = json.loads(json.dumps(result, default=_json_default))
    sys.stdout.write(report_text.render(command, plain))


def _json_default(x):
    from hphjax.results import jsonable

    return jsonable(x)


# MUJOCO_GL values that `import mujoco` accepts on Linux (anything else raises at import)
MUJOCO_GL_VALUES = ("", "egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1",
                    "disable", "disabled", "off", "false", "0")


def main(argv: list[str] | None = None) -> int:
    gl = os.environ.get("MUJOCO_GL", "")
    if sys.platform.startswith("linux") and gl.lower().strip() not in MUJOCO_GL_VALUES:
        sys.stderr.write(f"hphjax: error: MUJOCO_GL={gl!r} is invalid: allowed egl | osmesa | "
                         "glfw (offscreen rendering backends), or unset\n")
        return 2
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        result = args.func(args)
    except ConfigError as err:
        sys.stderr.write(f"hphjax: error: {err}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("hphjax: interrupted\n")
        return 130
    _print(result, getattr(args, "json", False), args.command)
    return 0
