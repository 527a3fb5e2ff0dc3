"""Labelled arrays on disk: ``.npz`` of named arrays + a JSON sidecar of metadata; the one JSON
writer of the package (`to_jsonable`, `dumps`, `write_json`: strict RFC 8259, non-finite
numbers as null); output-folder checks."""

from __future__ import annotations

import dataclasses
import importlib.metadata
import json
import math
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from hphjax import __version__
from hphjax.vehicle.errors import ConfigError

CLAIM_TIMEOUT_S = 3600.0
"""s: a sweep chunk's claim file (`hphjax.sweep.store`) whose owner cannot be checked from
here (a process on another host name, e.g. a container since restarted) is taken over once
this old (its ``time``; the file's mtime where that is missing)."""


def git_revision() -> str | None:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=Path(__file__).parent, timeout=5)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def versions() -> dict[str, str]:
    """Versions of hphjax, JAX, MuJoCo and numpy (JAX and MuJoCo read from their installed
    distributions, without importing them)."""
    return {"hphjax": __version__, "jax": importlib.metadata.version("jax"),
            "mujoco": importlib.metadata.version("mujoco"), "numpy": np.__version__}


def save(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> Path:
    """Write ``path.npz`` (arrays) and ``path.json`` (meta + array shapes + versions)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # numpy's hint types **kwds and allow_pickle apart; mypy cannot tell the keys from it
    np.savez(path.with_suffix(".npz"), **arrays)  # type: ignore[arg-type]
    info = {**meta, "arrays": {k: list(np.shape(v)) for k, v in arrays.items()},
            "versions": versions(), "git_revision": git_revision()}
    write_json(path.with_suffix(".json"), info, indent=2)
    return path.with_suffix(".npz")


def load(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    path = Path(path)
    with np.load(path.with_suffix(".npz")) as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads(path.with_suffix(".json").read_text())
    return arrays, meta


def to_jsonable(x: Any, *, allow_nan: bool = False) -> Any:
    """``x`` as plain JSON values (dict, list, str, int, float, bool, None).

    numpy arrays and jax arrays -> (nested) lists, numpy scalars -> Python scalars, complex ->
    ``{"re": ..., "im": ...}``, dataclasses -> dicts, tuples -> lists, dict keys that JSON
    cannot hold -> ``str``, anything else -> ``str(x)``. Non-finite floats (NaN, +-inf) become
    None (JSON null, RFC 8259) unless ``allow_nan``, which keeps them as floats.
    """
    if isinstance(x, bool) or x is None or isinstance(x, str | int):
        return x
    if isinstance(x, float):
        return x if allow_nan or math.isfinite(x) else None
    if isinstance(x, dict):
        return {str(k) if not isinstance(k, str | int | float | bool) or k is None else k:
                to_jsonable(v, allow_nan=allow_nan) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [to_jsonable(v, allow_nan=allow_nan) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist(), allow_nan=allow_nan)
    if isinstance(x, np.generic):
        return to_jsonable(x.item(), allow_nan=allow_nan)
    if isinstance(x, complex):
        return {"re": to_jsonable(x.real, allow_nan=allow_nan),
                "im": to_jsonable(x.imag, allow_nan=allow_nan)}
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return to_jsonable(dataclasses.asdict(x), allow_nan=allow_nan)
    if hasattr(x, "__array__"):  # jax arrays
        return to_jsonable(np.asarray(x).tolist(), allow_nan=allow_nan)
    return str(x)


def dumps(obj: Any, **kw: Any) -> str:
    """Strict JSON text (RFC 8259) of `to_jsonable` (obj): no bare NaN / Infinity tokens;
    non-finite numbers -> null. ``kw`` go to `json.dumps` (``indent``, ``sort_keys``)."""
    return json.dumps(to_jsonable(obj), allow_nan=False, **kw)


def write_json(path: str | Path, obj: Any, *, indent: int | None = 1) -> Path:
    """Write ``obj`` as strict JSON (`dumps`) and a final newline to ``path`` (parent folders
    created); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(dumps(obj, indent=indent) + "\n")
    return path


def check_out_dir(path: str | Path, flag: str = "--out") -> Path:
    """Create output folder ``path`` (and parents) and prove it writable, before any compute.

    Raises `ConfigError` (one line, naming ``flag``) for a path that is a file, sits under a
    file, or cannot be created or written (read-only folder or file system).
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise ConfigError(f"{flag}={str(p)!r} is invalid: allowed a folder (this is a file)")
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".hphjax-write-test-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        why = err.strerror or type(err).__name__
        raise ConfigError(f"{flag}={str(p)!r} is invalid: allowed a writable folder "
                          f"({why})") from None
    return p
