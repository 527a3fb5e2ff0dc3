"""Ctrl-C (SIGINT) in an ``hphjax`` process: one line on stderr and exit status 130, whenever
it comes (nothing here acts where `hphjax.cli.main` is called from other Python code: there
SIGINT is a `KeyboardInterrupt` that `main` answers).

From the import of `hphjax.cli` to the process's end, SIGINT ends the process at once
(``os._exit``), without a `KeyboardInterrupt` and without the interpreter's teardown:

- a `KeyboardInterrupt` raised inside a C++ extension (jaxlib's modules while they load, an
  XLA callback) aborts the process (``std::terminate``), and JAX's gc callbacks swallow it;
- with a compile still running in XLA's threads, tearing JAX down crashes (a segmentation
  fault);
- a SIGINT after Python has put back the default handlers, in the second or so that JAX's
  teardown takes, kills the process (status -2): once the last exit handler has run, the
  process ends with `main`'s status (`_end_after_exit_handlers`).

A sweep's store is written so that a kill at any point leaves it resumable (``hphjax sweep
--resume``: the temporary files and chunk claims of a process that is gone are taken over).

A Python signal handler runs only between bytecodes of the main thread, not while that thread
is inside one long C call (loading a large shared library, an XLA compile): a watchdog thread
sees each SIGINT as it arrives (``signal.set_wakeup_fd``) and ends the process itself.
"""

from __future__ import annotations

import atexit
import os
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

if TYPE_CHECKING:
    from types import FrameType

EXIT_INTERRUPTED = 130
LINE = "hphjax: interrupted"

LAUNCHED = bool(sys.argv) and Path(sys.argv[0]).name in ("hphjax", "-m") and \
    threading.current_thread() is threading.main_thread()
"""This process was started as the CLI: the console script, or ``python -m hphjax.cli``
(``sys.argv[0]`` is ``-m`` while runpy imports the package)."""

_status: int | None = None  # `main`'s exit status, once it returned
_ending = threading.Lock()  # held by the thread that ends the process


def quit_now() -> NoReturn:
    """`LINE` on stderr, exit status 130, at once (any thread; the first caller wins)."""
    while True:
        try:
            _quit()
        except KeyboardInterrupt:  # a second Ctrl-C before SIGINT was ignored
            continue


def _quit() -> NoReturn:
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    with _ending:  # another thread already ending the process: wait for it
        os.write(2, (LINE + "\n").encode())
        os._exit(EXIT_INTERRUPTED)


def _on_sigint_now(signum: int, frame: FrameType | None) -> None:
    quit_now()


def _watch(fd: int) -> None:
    """The watchdog: wakes on each signal byte (`signal.set_wakeup_fd`)."""
    while True:
        try:
            data = os.read(fd, 64)
        except OSError:
            return
        if not data:
            return
        if signal.SIGINT in data:
            quit_now()


def _end_after_exit_handlers() -> None:
    """Registered first, so run last of the exit handlers: end with `main`'s status, skipping
    the C-level teardown (where a SIGINT would kill the process with status -2)."""
    if _status is None:
        return  # `main` never returned: leave the exit to Python
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe or stream
            pass
    os._exit(_status)


_wakeup: tuple[int, int] | None = None  # the pipe's ends, kept open for the process


def install() -> None:
    """In a `LAUNCHED` process: the handler (also where the process started with SIGINT
    ignored, as a shell's background job does), the watchdog, the exit hook."""
    global _wakeup
    if not LAUNCHED or _wakeup is not None:
        return
    signal.signal(signal.SIGINT, _on_sigint_now)
    rfd, wfd = os.pipe()  # not inherited by child processes (PEP 446)
    os.set_blocking(wfd, False)
    try:
        signal.set_wakeup_fd(wfd, warn_on_full_buffer=False)
    except (ValueError, OSError):  # not possible here: the handler alone answers
        os.close(rfd)
        os.close(wfd)
    else:
        _wakeup = (rfd, wfd)
        threading.Thread(target=_watch, args=(rfd,), name="hphjax-sigint",
                         daemon=True).start()
    atexit.register(_end_after_exit_handlers)


def ending(status: int | None) -> None:
    """`main` returned ``status`` (None: it raised an unexpected exception, which Python
    reports); the result printed is flushed (a SIGINT from here on still ends the process
    at once)."""
    global _status
    if not LAUNCHED:
        return
    _status = status
    try:
        sys.stdout.flush()
    except (OSError, ValueError):
        pass
