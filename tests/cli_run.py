"""The ``hphjax`` command line in a process of its own, as a user runs it.

The process inherits this one's environment (the tests' XLA flags and compile cache, see
conftest.py, so it loads the programs the tests compiled), runs on the CPU and imports
hphjax from this checkout. ``env`` adds or replaces variables; ``cwd`` defaults to the
checkout's root.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def cli_env(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a CLI process: this one's, on the CPU, the checkout importable,
    then ``env``."""
    return {**os.environ, "JAX_PLATFORMS": "cpu", "PYTHONPATH": str(ROOT), **(env or {})}


def cli_argv(*args: str) -> list[str]:
    """``python -m hphjax.cli ARGS``, with this interpreter."""
    return [sys.executable, "-m", "hphjax.cli", *args]


def run_cli(*args: str, env: Mapping[str, str] | None = None, cwd: Path | str = ROOT,
            timeout: float = 400) -> subprocess.CompletedProcess[str]:
    """Run ``hphjax ARGS`` to its end; its stdout and stderr captured as text."""
    return subprocess.run(cli_argv(*args), capture_output=True, text=True, env=cli_env(env),
                          cwd=cwd, timeout=timeout)


def popen_cli(*args: str, env: Mapping[str, str] | None = None,
              cwd: Path | str = ROOT, text: bool = True) -> subprocess.Popen:
    """Start ``hphjax ARGS`` (stdout and stderr piped) and return at once."""
    return subprocess.Popen(cli_argv(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=text, env=cli_env(env), cwd=cwd)
