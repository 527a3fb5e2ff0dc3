"""Capacity checks of a sweep before anything is written: the ``--out`` folder, memory, disk.

`check_out` refuses an ``--out`` that is not (and cannot become) a writable folder;
`check_capacity` refuses, with the numbers, a sweep whose chunk, loaded map or store
would not fit the available memory or the free disk.
"""

from __future__ import annotations

import math
import os
import shutil
from pathlib import Path

import numpy as np

from hphjax.vehicle.errors import ConfigError


def format_gib(b: float) -> str:
    """A byte count in GiB for messages, e.g. ``1.50 GiB``."""
    return f"{b / 2**30:,.2f} GiB"


def _existing_ancestor(p: Path) -> Path:
    p = Path(os.path.abspath(p))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_out(out: str | Path) -> None:
    """One-line `ConfigError` unless ``out`` is (or can become) a writable folder."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is not a folder (a file of that name exists): allowed "
                          "a new or existing folder")
    anc = _existing_ancestor(out)
    if not anc.is_dir():
        raise ConfigError(f"--out {out} is invalid: {anc} is a file, not a folder")
    for d in (out, out / "chunks"):
        if d.exists() and (not d.is_dir() or not os.access(d, os.W_OK | os.X_OK)):
            raise ConfigError(f"--out {out} is invalid: {d} is not a writable folder")
    if not out.exists() and not os.access(anc, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out} is invalid: the folder {anc} is not writable")


def available_memory() -> int:
    """Bytes of memory available to a new allocation (MemAvailable; else free pages)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return 4 * 2**30


def cell_store_bytes(fields: dict) -> int:
    """Bytes of one cell's results, uncompressed (its fields and a flat cell index)."""
    return 8 + sum(math.prod(spec["shape"]) * np.dtype(spec["dtype"]).itemsize
                   for spec in fields.values())


def _stored_bytes(out: Path, fields: dict) -> int:
    """Bytes of the arrays' data files already in ``out`` (a resumed sweep's)."""
    have = 0
    for name in fields:
        d = Path(out) / name / "c"
        if d.is_dir():
            for root, _, files in os.walk(d):
                for f in files:
                    try:
                        have += os.lstat(os.path.join(root, f)).st_size
                    except OSError:
                        pass
    return have


def check_capacity(out: Path, n_cells: int, n_params: int, chunk_size: int, fields: dict,
                   step_cells: int, step_bytes: int) -> None:
    """Refuse (one line, with the numbers) a sweep that cannot fit, before anything is
    written: a chunk (its results twice, + one device step of ``step_cells`` cells of
    ``step_bytes`` working memory each) or loading the map (every cell's results and
    parameter values) beyond the available memory, or the store (every cell's results,
    uncompressed) beyond the free disk."""
    per = cell_store_bytes(fields)
    mem = available_memory()
    step = step_cells * step_bytes
    if step > mem:
        raise ConfigError(
            f"batch is too large: a device step of {step_cells:,} cells (batch x devices) "
            f"needs {format_gib(step)} of working memory ({step_bytes:,} B per cell), more "
            f"than the {format_gib(mem)} available: allowed at most {mem // step_bytes:,} "
            "cells per step here (lower --batch)")
    cc = min(chunk_size, n_cells)
    need = 2 * cc * per + step
    if need > mem:
        most = max(0, (mem - step) // (2 * per))
        raise ConfigError(
            f"chunk_size={chunk_size} is invalid: a chunk of {cc:,} cells needs {format_gib(need)} "
            f"of memory ({cc:,} x {per:,} B of results, twice, + a step of {step_cells:,} cells "
            f"x {step_bytes:,} B), more than the {format_gib(mem)} available: allowed at most "
            f"{most:,} cells per chunk here (lower --chunk or --batch)")
    have = _stored_bytes(out, fields) if Path(out).is_dir() else 0
    disk = max(0, n_cells * per - have)
    anc = _existing_ancestor(Path(out))
    free = shutil.disk_usage(anc).free
    if disk > free:
        raise ConfigError(
            f"grid of {n_cells:,} cells is too large: its store needs {format_gib(disk)} on disk "
            f"({n_cells:,} x {per:,} B, uncompressed), more than the {format_gib(free)} free in "
            f"{anc}: allowed at most {(free + have) // per:,} cells here (a smaller grid or "
            "another --out)")
    asm = n_cells * (per + 8 * n_params) + cc * per
    if asm > mem:
        raise ConfigError(
            f"grid of {n_cells:,} cells is too large: loading its results needs "
            f"{format_gib(asm)} of memory ({n_cells:,} x ({per:,} B + {8 * n_params} B of "
            f"parameters)), more than the {format_gib(mem)} available: allowed at most "
            f"{mem // (per + 8 * n_params):,} cells here")

