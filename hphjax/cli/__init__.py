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

Layout: each command's parser is in `hphjax.cli.parsers` (argparse only: ``hphjax --help``
imports neither JAX nor MuJoCo), its implementation in a module of its own (``hphjax.cli.core``,
``hphjax.cli.sweep``, ...: imports at the top), named by the parser as ``"module:function"``
(``set_defaults(run=..., flag_check=...)``) and imported by `implementation` when the
command runs. The shared flags and checks are `hphjax.cli.options`.
"""

# ruff: noqa: E402 - the SIGINT handler comes before the imports (`interrupt`)
from __future__ import annotations

# first: in a process started as the CLI, Ctrl-C from here on is one line and exit 130
from hphjax.cli import interrupt

interrupt.install()

import argparse
import contextlib
import importlib
import json
import logging
import signal
import sys
import threading
from collections.abc import Callable
from typing import TYPE_CHECKING

from hphjax.cli import options
from hphjax.cli.options import (  # noqa: F401 - the CLI's shared names, importable from here
    EXCITATION_DESTS,
    EXCITATION_FLAGS,
    EXIT_BAD_INPUT,
    EXIT_CODES,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_NO_TRIM,
    EXIT_NOT_IDENTIFIED,
    EXIT_OK,
    MUJOCO_GL_VALUES,
    PATH_FLAGS,
    FlagRule,
    Outcome,
    add_excitation_args,
    add_vehicle_args,
    check_environment,
    check_flags_act,
    check_interrupt,
    check_path,
    excitation_fields,
    flag_error,
    free_folder,
    load_vehicle,
    log,
    progress,
)
from hphjax.io import report_text, results
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    from collections.abc import Iterator
    from types import FrameType
    from typing import NoReturn

PARSERS = ("hphjax.cli.parsers.core", "hphjax.cli.parsers.stability",
           "hphjax.cli.parsers.sweep", "hphjax.cli.parsers.tune", "hphjax.cli.parsers.render",
           "hphjax.cli.parsers.mission", "hphjax.cli.parsers.trim", "hphjax.cli.parsers.bench",
           "hphjax.cli.parsers.export")
"""The modules of the commands' parsers, in the order of ``hphjax --help``: each has
``register(subparsers)`` adding its parsers (`add_vehicle_args`, ...) with
``set_defaults(run="module:function")``; ``function(args) -> dict`` is printed (``--json``)
by `main`, and raising `ConfigError` gives the one-line error and exit code 2."""


def implementation(ref: str) -> Callable:
    """The function that ``ref`` (``"module:function"``) names, its module imported now.

    The one place where the CLI imports a command's implementation (JAX, MuJoCo, the
    analyses): when the command runs, after its environment is checked. The parsers only
    name it, so that building them and ``--help`` stay light."""
    module, _, name = ref.partition(":")
    return getattr(importlib.import_module(module), name)


def command(args: argparse.Namespace) -> Callable:
    """The function that runs the parsed command (its parser's ``run``)."""
    return implementation(args.run)


def setup_jax(float64: bool = True, start_backend: bool = True) -> None:
    """`hphjax.cli.compute.setup_jax` (JAX's precision, compilation cache and backend), for
    scripts that call it from here."""
    implementation("hphjax.cli.compute:setup_jax")(float64, start_backend)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:  # one line, exit code 2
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


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    # JAX's gc callbacks and C callbacks print and drop a KeyboardInterrupt raised inside
    # them: the event keeps it, and `main` answers 130 at the latest when the command ends
    options.interrupted.set()
    raise KeyboardInterrupt


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="hphjax", description=__doc__.splitlines()[0],
                epilog="exit codes: " + "; ".join(f"{c} {m}" for c, m in EXIT_CODES.items()))
    sub = p.add_subparsers(dest="command", parser_class=_Parser)
    for mod in PARSERS:
        importlib.import_module(mod).register(sub)
    return p


def _print(result: dict, as_json: bool, command: str | None = None) -> None:
    if as_json:
        sys.stdout.write(results.dumps(result, indent=2) + "\n")  # strict JSON: non-finite -> null
        return
    # the text renderers read the JSON form (complex -> {"re", "im"}, numpy -> lists, keys ->
    # strings), NaN kept
    plain = json.loads(json.dumps(results.to_jsonable(result, allow_nan=True)))
    sys.stdout.write(report_text.render(command, plain))


def check_common(args: argparse.Namespace, sub: argparse.ArgumentParser) -> None:
    """The checks every command shares: environment, path arguments, the command's own
    range checks (``set_defaults(flag_check="module:function")``, imported once the
    environment is checked: a value out of range is named as such first), then flags that
    would have no effect (``flag_rules``)."""
    check_environment()
    for dest, flag in PATH_FLAGS.items():
        text = getattr(args, dest, None)
        if isinstance(text, str):
            check_path(text, flag, allow_dash=args.command == "export-mjcf")
    check = getattr(args, "flag_check", None)
    if check is not None:
        (implementation(check) if isinstance(check, str) else check)(args)
    check_flags_act(args, sub, getattr(args, "flag_rules", ()))


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[command]


@contextlib.contextmanager
def _stderr_logging() -> Iterator[None]:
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
    options.interrupted.clear()
    # called from Python code: SIGINT is a KeyboardInterrupt (also where the process started
    # with SIGINT ignored, a background job); as the CLI process, see `interrupt`
    own_handler = not interrupt.LAUNCHED and \
        threading.current_thread() is threading.main_thread()
    if own_handler:
        signal.signal(signal.SIGINT, _on_sigint)
    prev_hook = sys.unraisablehook

    def quiet_interrupt(u: sys.UnraisableHookArgs) -> None:
        # the dropped KeyboardInterrupt: no "Exception ignored"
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
        result = command(args)(args)
    except ConfigError as err:
        log.error("%s", err)
        return EXIT_BAD_INPUT
    except Outcome as o:
        if options.interrupted.is_set():
            raise KeyboardInterrupt from None
        _print(o.result, as_json, args.command)
        log.error("%s", o)
        return o.code
    if options.interrupted.is_set():
        raise KeyboardInterrupt
    _print(result, as_json, args.command)
    return EXIT_OK
