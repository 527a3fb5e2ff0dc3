"""The command line's shared options and checks (argparse only; no JAX, no MuJoCo).

The exit codes and `Outcome`; the vehicle and designed-excitation flags every command
shares; the checks that run before a command computes anything: the environment variables
(`check_environment`), the path arguments (`check_path`) and the flags that would have no
effect (`check_flags_act`, `FlagRule`); `progress`, the ``[hphjax]`` lines, and
`check_interrupt`. The command parsers (`hphjax.cli.parsers`) and the commands import them
from here; `hphjax.cli` re-exports them.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from hphjax.cli.interrupt import EXIT_INTERRUPTED as _EXIT_INTERRUPTED
from hphjax.vehicle import config
from hphjax.vehicle.assignments import split_assignment
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import Vehicle

if TYPE_CHECKING:
    from collections.abc import Sequence

log = logging.getLogger("hphjax.cli")
"""The CLI's messages (`hphjax.cli.log`): progress (INFO, ``[hphjax] ...``), errors (ERROR,
``hphjax: error: ...``); `hphjax.cli.main` writes them to stderr, one line each."""


EXIT_OK = 0
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_NO_TRIM = 4
EXIT_NOT_IDENTIFIED = 5
EXIT_INTERRUPTED = _EXIT_INTERRUPTED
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

    def __init__(self, code: int, message: str, result: dict) -> None:
        super().__init__(message)
        self.code, self.result = code, result


def progress(msg: str) -> None:
    """A ``[hphjax]`` line on stderr; a Ctrl-C that a callback swallowed stops the run here."""
    check_interrupt()
    log.info("%s", msg)


interrupted = threading.Event()  # set by `hphjax.cli`'s SIGINT handler, even where its
# exception was lost


def check_interrupt() -> None:
    """Raise `KeyboardInterrupt` if a Ctrl-C came whose exception was swallowed."""
    if interrupted.is_set():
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


EXCITATION_DESTS = ("exc_amplitude", "exc_periods", "exc_records", "exc_unpaired",
                    "exc_samples_per_period", "exc_hold", "exc_start", "xid_max_order",
                    "xid_lifted")
"""Destinations of the designed-excitation flags (`add_excitation_args`)."""


EXCITATION_FLAGS = {"excitation.amplitude": "--exc-amplitude",
                    "excitation.periods": "--exc-periods", "excitation.records": "--exc-records",
                    "excitation.paired": "--exc-unpaired",
                    "excitation.samples_per_period": "--exc-samples-per-period",
                    "excitation.hold": "--exc-hold", "excitation.start": "--exc-start",
                    "identify.max_order": "--xid-max-order", "identify.lifted": "--xid-lifted"}
"""Flag of each `hphjax.sweep.Analysis` option path that the designed-excitation flags set."""


def flag_error(err: ConfigError, flags: dict[str, str]) -> ConfigError:
    """``err`` of an `Analysis` option (its message starts ``path=value``), the flag named in
    front."""
    text = str(err)
    try:
        path, _ = split_assignment(text, "", "")
    except ConfigError:
        return err
    return ConfigError(f"{flags[path]}: {text}") if path in flags else err


def excitation_fields(args: argparse.Namespace) -> dict:
    """`hphjax.sweep.Analysis.with_values` paths and values of the excitation flags (none
    without ``--excite``)."""
    if not args.excite:
        return {}
    return {"excitation": "true", "excitation.amplitude": args.exc_amplitude,
            "excitation.periods": args.exc_periods, "excitation.records": args.exc_records,
            "excitation.paired": not args.exc_unpaired,
            "excitation.samples_per_period": args.exc_samples_per_period,
            "excitation.hold": args.exc_hold, "excitation.start": args.exc_start,
            "identify.max_order": args.xid_max_order, "identify.lifted": bool(args.xid_lifted)}


def free_folder(base: Path) -> Path:
    """``base`` if it holds no run yet, else the first free ``base_2``, ``base_3``, ..."""
    if not base.exists() or not any(base.iterdir()):
        return base
    k = 2
    while (base.parent / f"{base.name}_{k}").exists():
        k += 1
    return base.parent / f"{base.name}_{k}"


def load_vehicle(args: argparse.Namespace) -> Vehicle:
    """The vehicle of ``--preset`` / ``--config`` (default preset ``gamera``) and ``--set``."""
    if not args.preset and not args.config:
        args.preset = "gamera"
    return config.load_vehicle(preset=args.preset, path=args.config, overrides=args.set)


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


def check_flags_act(args: argparse.Namespace, sub: argparse.ArgumentParser,
                    rules: Sequence[FlagRule]) -> None:
    """One-line `ConfigError` for a flag given where it has no effect (`FlagRule`)."""
    flag_of = {a.dest: a.option_strings[-1] for a in sub._actions if a.option_strings}
    for dests, acts, allowed in rules:
        for dest in dests:
            value = getattr(args, dest, None)
            if value != sub.get_default(dest) and not acts(args):
                shown = "" if isinstance(value, bool) else f"={value}"
                raise ConfigError(f"{flag_of.get(dest, dest)}{shown} has no effect here: "
                                  f"allowed {allowed}")
