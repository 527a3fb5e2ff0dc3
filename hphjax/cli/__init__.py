"""Command line: hphjax simulate | performance | export-mjcf | stability | ... .

Every command checks all of its flags, the vehicle's fields and the environment variables
it reads (``JAX_PLATFORMS``, ``MUJOCO_GL``, ``HPHJAX_JAX_CACHE``, ``HPHJAX_SWEEP_THROTTLE_S``)
before it computes anything or creates its ``--out`` folder. Errors in the user's input
print one line naming the field and exit with code 2.

Exit codes:
  0    ok
  2    bad input (one line on stderr naming the flag, field or variable); nothing computed
  3    computed, but the simulation diverged (non-finite state); ``sweep``: every cell
       diverged; ``tune``: the start design has no converged orbit (Floquet path) or no
       finite identified model
  4    computed, but there is no hover trim (``tune``: at the start design)
  5    computed, but the identification found no model
  130  interrupted (Ctrl-C / SIGINT, at any moment: `hphjax.cli.interrupt`): one line;
       a sweep's store is left resumable (``--resume``)

With 3, 4 and 5 the result so far is still printed (``--json``: on stdout); a sweep's store
and a tuning run's files are written.
"""

# ruff: noqa: E402 - the SIGINT handler comes before the imports (`interrupt`)
from __future__ import annotations

# first: in a process started as the CLI, Ctrl-C from here on is one line and exit 130
from hphjax.cli import interrupt

interrupt.install()

import argparse
import contextlib
import importlib
import importlib.util
import json
import logging
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import INFLOW_MODELS

log = logging.getLogger(__name__)
"""The CLI's messages: progress (INFO, ``[hphjax] ...``), errors (ERROR, ``hphjax: error:
...``). `main` writes them to stderr, one line each (`StderrHandler`)."""


EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_NO_TRIM = 4
EXIT_NOT_IDENTIFIED = 5
EXIT_INTERRUPTED = interrupt.EXIT_INTERRUPTED
EXIT_CODES = {EXIT_OK: "ok", EXIT_BAD_INPUT: "bad input (nothing computed)",
              EXIT_DIVERGED: "computed: the simulation diverged (sweep: every cell; tune: "
                             "no converged orbit at the start)",
              EXIT_NO_TRIM: "computed: no hover trim (tune: at the start)",
              EXIT_NOT_IDENTIFIED: "computed: not identified",
              EXIT_INTERRUPTED: "interrupted (a sweep stays resumable)"}
"""Meaning of each exit status of `main`."""


class Outcome(Exception):
    """A run that computed but did not succeed (diverged, no trim, not identified): `main`
    prints ``result`` as it prints a success, then ``message`` on one line, and exits
    with ``code``."""

    def __init__(self, code: int, message: str, result: dict):
        super().__init__(message)
        self.code, self.result = code, result


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit code 2
        log.error("%s", message)
        raise SystemExit(2)


PREFIXES = {logging.INFO: "[hphjax] ", logging.WARNING: "hphjax: warning: ",
            logging.ERROR: "hphjax: error: "}
"""The line prefix of each level (`StderrHandler`); a record's ``prefix`` overrides it."""


class StderrHandler(logging.Handler):
    """Each record as one line, its level's prefix in front, on the current ``sys.stderr``
    (looked up at each record: a caller may have replaced it), flushed."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            prefix = getattr(record, "prefix", PREFIXES.get(record.levelno, "hphjax: "))
            sys.stderr.write(f"{prefix}{self.format(record)}\n")
            sys.stderr.flush()
        except Exception:  # noqa: BLE001 - logging's own convention
            self.handleError(record)


def setup_jax(float64: bool = True, start_backend: bool = True) -> None:
    """Persistent compilation cache and precision for CLI runs (`hphjax.model.api.configure`);
    a ``JAX_PLATFORMS`` this machine lacks is a one-line `ConfigError` (before ``--out``
    is created: call this first). ``start_backend=False`` leaves the backend unstarted
    (``jax.distributed.initialize`` must come before it)."""
    from hphjax.model.api import configure

    configure(float64)
    if not start_backend:
        return
    import jax

    try:
        jax.devices()
    except Exception as err:  # noqa: BLE001 - JAX's backend set-up raises several kinds
        plat = os.environ.get("JAX_PLATFORMS", "")
        why = str(err).strip().splitlines()[0] if str(err).strip() else \
            "JAX could not start its backend"
        raise ConfigError(f"JAX_PLATFORMS={plat!r} is invalid: allowed a platform this "
                          f"machine has, e.g. cpu, or unset ({why[:160]})") from None


def progress(msg: str) -> None:
    """A ``[hphjax]`` line on stderr; a Ctrl-C that a callback swallowed stops the run here."""
    check_interrupt()
    log.info("%s", msg)


_interrupted = threading.Event()  # set by `_on_sigint`, even where its exception was lost


def check_interrupt() -> None:
    """Raise `KeyboardInterrupt` if a Ctrl-C came whose exception was swallowed."""
    if _interrupted.is_set():
        raise KeyboardInterrupt


def _on_sigint(signum, frame) -> None:
    # JAX's gc callbacks and C callbacks print and drop a KeyboardInterrupt raised inside
    # them: the event keeps it, and `main` answers 130 at the latest when the command ends
    _interrupted.set()
    raise KeyboardInterrupt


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
                        "hphjax.analysis.excitation): order by held-out error, a band, a three-way "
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
"""Flag of each `hphjax.sweep.Analysis` / `hphjax.analysis.excitation.Excitation` field."""


def flag_error(err: ConfigError, flags: dict[str, str]) -> ConfigError:
    """``err`` of an `Analysis` / `Excitation` field, the flag named in front."""
    from hphjax.vehicle.assignments import split_assignment

    text = str(err).removeprefix("excitation ")
    try:
        field, _ = split_assignment(text, "", "")  # the message starts with field=value
    except ConfigError:
        return err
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
    from hphjax.vehicle import config

    if not args.preset and not args.config:
        args.preset = "gamera"
    return config.load(preset=args.preset, path=args.config, overrides=args.set)


# --------------------------------------------------------------------------- simulate


def require_hover_trim(sim, design, label: str, key: str, result: dict, doing: str) -> None:
    """Trim ``design`` (free height where the carrier is free); `Outcome` (exit
    `EXIT_NO_TRIM`, one line ``label: why``, ``result`` with the trim's own under ``key``)
    when it has no hover trim. ``doing``: the progress line while it trims."""
    import jax

    from hphjax.model import hover

    free = "height" if sim.index.carrier_free else "none"
    progress(doing)
    res = jax.device_get(jax.jit(lambda d: hover.trim(sim, d, free))(design)).to_dict()
    if not res["ok"]:
        raise Outcome(EXIT_NO_TRIM, f"{label}: {res['message']}", {**result, key: res})


def check_initial_trim(sim, design, result: dict | None = None) -> None:
    """With ``initial.trim = true``: `Outcome` (exit `EXIT_NO_TRIM`, the trim's result in
    ``result["initial_trim"]``) when the vehicle has no hover trim to start from, instead
    of simulating from the trim solver's bracket end."""
    if not sim.vehicle.initial.trim:
        return
    require_hover_trim(sim, design, "initial.trim=true", "initial_trim",
                       {**(result or {}), "vehicle": sim.vehicle.name},
                       "initial.trim = true: trimming first ...")


def cmd_simulate(args) -> dict:
    from hphjax.analysis import summary
    from hphjax.io import plots, results
    from hphjax.model import rollout
    from hphjax.vehicle import config as config_lib

    if args.duration is not None:
        args.set = [*args.set, f"sim.duration={args.duration}"]
    v = load_vehicle(args)
    setup_jax(not args.float32)
    if args.out is None:  # the default folder: never overwrite an earlier run silently
        args.out = str(free_folder(Path("runs") / "simulate"))
        progress(f"writing to {args.out} (pass --out DIR to choose)")
    results.check_out_dir(args.out)  # a file or a read-only folder: refused before simulating
    import jax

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


def cmd_performance(args) -> dict:
    from hphjax.analysis import performance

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
        from hphjax.io.results import check_out_dir

        check_out_dir(args.out)  # before any compute
    res = performance.hover_performance(v, rotor=args.rotor, rpm=args.rpm,
                                        height_ratio=args.height_ratio, climb=args.climb)
    if args.out:
        from hphjax.io import plots
        from hphjax.io.results import write_json  # strict JSON: non-finite numbers -> null
        from hphjax.vehicle.config import to_dict

        out = Path(args.out)
        write_json(out / "performance.json",
                   {"result": res, "vehicle": to_dict(v), "argv": sys.argv[1:]})
        where = "OGE" if res["kG_hub"] == 1.0 else f"IGE, kG = {res['kG_hub']:.3g}"
        fig = plots.performance_bar(res, out / "performance.png", (
            f"{v.name}: rotor {res['rotor']} in hover, {res['rpm']:g} RPM, pitch "
            f"{res['pitch_deg']:.3g} deg, z/R = {res['height_ratio']:g} ({where})"))
        res["files"] = [str(out / "performance.json"), str(fig)]
    return res


# --------------------------------------------------------------------------- export


def cmd_export_mjcf(args) -> dict:
    from hphjax.model import model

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
    from hphjax.io import report_text
    from hphjax.vehicle import config

    names = config.presets()
    return {"presets": names,
            "descriptions": {n: report_text.preset_description(n) for n in names}}


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hphjax", description=__doc__.splitlines()[0],
                epilog="exit codes: " + "; ".join(f"{c} {m}" for c, m in EXIT_CODES.items()))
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
                   help="output folder: performance.json and performance.png")
    s.add_argument("--no-out", action="store_true", help="write no files (print only)")
    s.set_defaults(func=cmd_performance, flag_rules=(
        (("out",), lambda a: not a.no_out, "without --no-out"),))

    s = sub.add_parser("export-mjcf", help="MJCF for MuJoCo's own viewer")
    add_vehicle_args(s)
    s.add_argument("--out", default=None,
                   help="file (default runs/mjcf/NAME.xml; '-': stdout)")
    s.set_defaults(func=cmd_export_mjcf, flag_rules=(
        (("float32",), lambda a: False, "for commands that compute (the MJCF has no "
                                        "precision)"),))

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
                 "hphjax.cli.render", "hphjax.cli.mission", "hphjax.cli.trim", "hphjax.cli.bench",
                 "hphjax.cli.export")
EXTRA_MODULES = tuple(m for m in EXTRA_MODULES
                      if importlib.util.find_spec(m) is not None)


def _print(result: dict, as_json: bool, command: str | None = None) -> None:
    if as_json:
        from hphjax.io.results import dumps  # strict JSON: non-finite numbers -> null

        sys.stdout.write(dumps(result, indent=2) + "\n")
        return
    from hphjax.io import report_text
    from hphjax.io.results import to_jsonable

    # the text renderers read the JSON form (complex -> {"re", "im"}, numpy -> lists, keys ->
    # strings), NaN kept
    plain = json.loads(json.dumps(to_jsonable(result, allow_nan=True)))
    sys.stdout.write(report_text.render(command, plain))


# MUJOCO_GL values that `import mujoco` accepts on Linux (anything else raises at import)
MUJOCO_GL_VALUES = ("", "egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1",
                    "disable", "disabled", "off", "false", "0")
PATH_FLAGS = {"out": "--out", "dir": "DIR", "config": "--config", "results": "--results"}
"""Path arguments of the commands (destination -> the flag named in errors)."""


def check_environment() -> None:
    """One-line `ConfigError` for an environment variable the program cannot use (no
    import of JAX or MuJoCo; an unavailable ``JAX_PLATFORMS`` is caught by `setup_jax`)."""
    gl = os.environ.get("MUJOCO_GL", "")
    if sys.platform.startswith("linux") and gl.lower().strip() not in MUJOCO_GL_VALUES:
        raise ConfigError(f"MUJOCO_GL={gl!r} is invalid: allowed egl | osmesa | glfw "
                          "(offscreen rendering backends), or unset")
    plat = os.environ.get("JAX_PLATFORMS")
    if plat is not None and plat.strip() and not all(
            x.strip().isidentifier() for x in plat.split(",")):
        raise ConfigError(f"JAX_PLATFORMS={plat!r} is invalid: allowed comma-separated "
                          "platform names, e.g. cpu, cuda or tpu, or unset")
    cache = os.environ.get("HPHJAX_JAX_CACHE")
    if cache:
        check_path(cache, "HPHJAX_JAX_CACHE")
    throttle = os.environ.get("HPHJAX_SWEEP_THROTTLE_S", "").strip()
    if throttle:
        try:
            ok = 0 <= float(throttle) <= 3600
        except ValueError:
            ok = False
        if not ok:
            raise ConfigError(f"HPHJAX_SWEEP_THROTTLE_S={throttle!r} is invalid: allowed "
                              "0..3600 s (a pause after each sweep chunk), or unset")


def check_path(text: str, flag: str, allow_dash: bool = False) -> None:
    """One-line `ConfigError` for a path argument that cannot name a file: empty or blank
    (an unset shell variable), a NUL byte, a name or a path beyond the operating system's
    limits."""
    if allow_dash and text == "-":
        return
    shown = text if len(text) <= 60 else text[:56] + " ..."
    if not text.strip():
        raise ConfigError(f"{flag}={text!r} is invalid: allowed a non-empty path (an empty "
                          "value is never taken as the current folder)")
    if "\0" in text:
        raise ConfigError(f"{flag}={shown!r} is invalid: allowed a path without NUL bytes")
    raw = os.fsencode(text)
    anc = Path(text).absolute()  # the limits of the file system it would be on
    while anc != anc.parent:
        try:
            if anc.exists():
                break
        except OSError:  # a name too long for `stat` itself
            pass
        anc = anc.parent

    def limit(name: str, default: int) -> int:
        try:
            return int(os.pathconf(anc, name))
        except (OSError, ValueError):
            return default
    name_max, path_max = limit("PC_NAME_MAX", 255), limit("PC_PATH_MAX", 4096)
    if len(raw) >= path_max:
        raise ConfigError(f"{flag}={shown!r} is invalid: allowed a path shorter than "
                          f"{path_max} bytes (this is {len(raw)})")
    longest = max(len(c) for c in raw.split(b"/"))
    if longest > name_max:
        raise ConfigError(f"{flag}={shown!r} is invalid: allowed file names of at most "
                          f"{name_max} bytes (one is {longest})")


FlagRule = tuple[tuple[str, ...], Callable[[argparse.Namespace], bool], str]
"""``(destinations, acts(args) -> bool, "allowed ...")``: those flags act only where
``acts`` holds; given otherwise, they are refused (nothing is silently ignored)."""


def check_flags_act(args, sub: argparse.ArgumentParser, rules) -> None:
    """One-line `ConfigError` for a flag given where it has no effect (`FlagRule`)."""
    flag_of = {a.dest: a.option_strings[-1] for a in sub._actions if a.option_strings}
    for dests, acts, allowed in rules:
        for dest in dests:
            value = getattr(args, dest, None)
            if value != sub.get_default(dest) and not acts(args):
                shown = "" if isinstance(value, bool) else f"={value}"
                raise ConfigError(f"{flag_of.get(dest, dest)}{shown} has no effect here: "
                                  f"allowed {allowed}")


def check_common(args, sub: argparse.ArgumentParser) -> None:
    """The checks every command shares: environment, path arguments, the command's own
    range checks (``set_defaults(flag_check=...)``: a value out of range is named as such
    first), then flags that would have no effect (``flag_rules``)."""
    check_environment()
    for dest, flag in PATH_FLAGS.items():
        text = getattr(args, dest, None)
        if isinstance(text, str):
            check_path(text, flag, allow_dash=args.command == "export-mjcf")
    if getattr(args, "flag_check", None) is not None:
        args.flag_check(args)
    check_flags_act(args, sub, getattr(args, "flag_rules", ()))


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


@contextlib.contextmanager
def _stderr_logging():
    """The package's logger ``hphjax`` (the CLI's `log` and each library module's
    ``logging.getLogger(__name__)``: the warnings of loading and validation, ...) to stderr
    (`StderrHandler`), INFO and up, not passed on to the root logger's handlers (a program
    that calls `main` and logs itself sees each line once); restored afterwards."""
    package = logging.getLogger("hphjax")
    handler = StderrHandler()
    level, propagate = package.level, package.propagate
    package.addHandler(handler)
    package.setLevel(logging.INFO)
    package.propagate = False
    try:
        yield
    finally:
        package.removeHandler(handler)
        package.setLevel(level)
        package.propagate = propagate


def main(argv: list[str] | None = None) -> int:
    """Run one command; returns the exit status (the table in this module's docstring)."""
    _interrupted.clear()
    # called from Python code: SIGINT is a KeyboardInterrupt (also where the process started
    # with SIGINT ignored, a background job); as the CLI process, see `interrupt`
    own_handler = not interrupt.LAUNCHED and \
        threading.current_thread() is threading.main_thread()
    if own_handler:
        signal.signal(signal.SIGINT, _on_sigint)
    prev_hook = sys.unraisablehook

    def quiet_interrupt(u) -> None:  # the dropped KeyboardInterrupt: no "Exception ignored"
        if not isinstance(u.exc_value, KeyboardInterrupt):
            prev_hook(u)

    sys.unraisablehook = quiet_interrupt
    status = None  # an unexpected exception: Python's traceback and exit status
    try:
        with _stderr_logging():
            try:
                status = _run(argv)
            except KeyboardInterrupt:
                if interrupt.LAUNCHED:  # raised by the code itself: end now, no teardown
                    interrupt.quit_now()
                log.error("interrupted", extra={"prefix": "hphjax: "})
                status = EXIT_INTERRUPTED
        return status
    except KeyboardInterrupt:  # between the command's end and the return
        if interrupt.LAUNCHED:
            interrupt.quit_now()
        raise
    except SystemExit as e:  # argparse: --help, or a bad flag (one line, exit code 2)
        status = e.code if isinstance(e.code, int) else int(e.code is not None)
        raise
    finally:
        interrupt.ending(status)
        if own_handler:
            signal.signal(signal.SIGINT, signal.default_int_handler)
        sys.unraisablehook = prev_hook


def _run(argv: list[str] | None) -> int:
    """`main`'s command: parse, check, run, print; `KeyboardInterrupt` passes through."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    as_json = getattr(args, "json", False)
    try:
        check_common(args, _subparser(parser, args.command))
        result = args.func(args)
    except ConfigError as err:
        log.error("%s", err)
        return EXIT_BAD_INPUT
    except Outcome as o:
        if _interrupted.is_set():
            raise KeyboardInterrupt from None
        _print(o.result, as_json, args.command)
        log.error("%s", o)
        return o.code
    if _interrupted.is_set():
        raise KeyboardInterrupt
    _print(result, as_json, args.command)
    return EXIT_OK
