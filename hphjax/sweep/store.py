"""The sweep's chunk store: manifest, chunk files, claims, assembly and loading.

Layout of a sweep's ``OUT`` folder::

    manifest.json             grid, vehicle, analysis, layout; created once, exclusively
    chunks/chunk_NNNNN.npz    per-cell results of chunk NNNNN + its cell_index + store_hash
    chunks/chunk_NNNNN.claim  while a process computes chunk NNNNN (pid, host, token)
    results.npz, results.json the assembled arrays and their metadata

Safety rules (tests/test_store.py):

- A chunk is bound to its manifest by ``store_hash`` (a hash of the manifest's grid,
  vehicle, analysis and layout) stored inside the chunk file; a chunk whose hash differs,
  whose arrays do not match the manifest's fields, or that fails to load (empty, truncated,
  bad CRC) is recomputed, and a line on stderr says so. Chunk files found without a
  manifest are never reused.
- Every file is written to a fresh temporary name created exclusively (``tempfile``: O_EXCL,
  never through a link planted at a predictable name) in the destination folder, then moved
  into place with ``os.replace``; the manifest and the claims are published with
  ``os.link``, which fails when the name exists (exclusive creation of a complete file).
- Two runs on one ``OUT`` share the work: a run computes a chunk only after creating its
  claim file exclusively; claims of dead processes (pid not running on this host) are
  taken over, and so are claims of processes on another host (which cannot be checked)
  once `CLAIM_TIMEOUT_S` old, or at once with `claim_policy` ``force``.

Numpy only: `load` and `summary` read a finished sweep without compiling anything.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import secrets
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hphjax.analysis.verdicts import STATUS, VERDICTS_ID
from hphjax.io.results import CLAIM_TIMEOUT_S, dumps
from hphjax.sweep.grid import Grid
from hphjax.vehicle.errors import ConfigError

FORMAT = "hphjax-sweep/1"
STORE_HASH = "store_hash"  # the array in every chunk file that binds it to its manifest

# --------------------------------------------------------------------------- the store


def _note(msg: str) -> None:
    sys.stderr.write(f"[hphjax] {msg}\n")
    sys.stderr.flush()


def _why(err: BaseException) -> str:
    """An exception as one short line."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text[:160]}" if text else type(err).__name__


def _manifest_key(m: dict) -> dict:
    """The entries that define the results, as stored (strict JSON: non-finite -> null)."""
    keys = ("format", "grid", "vehicle", "analysis", "batch", "chunk_size", "n_cells", "dtype")
    return json.loads(dumps({k: m.get(k) for k in keys}))


def store_hash(manifest: dict) -> str:
    """SHA-256 of the manifest's key (grid, vehicle, analysis, layout, dtype, format)."""
    text = json.dumps(_manifest_key(manifest), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def read_manifest(path: Path) -> dict:
    """The manifest at ``path``; a one-line `ConfigError` when it cannot be read."""
    try:
        m = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ConfigError(f"{path} is unreadable ({_why(err)}): remove the folder or choose "
                          "another --out") from None
    if not isinstance(m, dict) or m.get("format") != FORMAT or \
            not all(k in m for k in ("grid", "n_cells", "chunk_size", "n_chunks", "fields")):
        raise ConfigError(f"{path} is not a {FORMAT} manifest: remove the folder or choose "
                          "another --out")
    return m


# ---- files: exclusive temporaries, atomic replace, exclusive publish

_HOST_TAG = hashlib.sha1(socket.gethostname().encode()).hexdigest()[:8]


def _umask() -> int:
    m = os.umask(0o022)
    os.umask(m)
    return m


def _write_tmp(path: Path, data: bytes | None = None, arrays: dict | None = None) -> Path:
    """A complete new file beside ``path`` under a fresh, exclusively created name
    (``tempfile.mkstemp``: O_CREAT | O_EXCL, so a planted link is never followed)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.{_HOST_TAG}-{os.getpid()}.",
                               suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # as an ordinary file, not mkstemp's 0600
        with os.fdopen(fd, "wb") as f:
            if arrays is not None:
                np.savez(f, **arrays)
            else:
                f.write(data or b"")
            f.flush()
            os.fsync(f.fileno())
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return Path(tmp)


def _atomic_write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    os.replace(_write_tmp(Path(path), arrays=arrays), path)


def _atomic_write_text(path: Path, text: str) -> None:
    os.replace(_write_tmp(Path(path), data=text.encode()), path)


def create_exclusive(path: Path, data: bytes) -> bool:
    """Publish a complete file at ``path`` unless the name exists (then False)."""
    path = Path(path)
    tmp = _write_tmp(path, data=data)
    try:
        os.link(tmp, path)  # atomic; fails when the name exists (a link included)
        return True
    except FileExistsError:
        return False
    except OSError:  # no hard links on this file system: O_EXCL, written in place
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)
        except FileExistsError:
            return False
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        return True
    finally:
        try:
            os.unlink(tmp)
        except OSError:
            pass


def _pid_of_tmp(name: str) -> tuple[str, int] | None:
    """(host tag, pid) of a temporary file named by `_write_tmp`."""
    parts = name.split(".")
    if len(parts) < 4 or parts[-1] != "tmp" or "-" not in parts[-3]:
        return None
    tag, _, pid = parts[-3].rpartition("-")
    return (tag, int(pid)) if pid.isdigit() else None


def remove_leftovers(out: Path) -> None:
    """Delete temporary files of dead processes of this host (killed mid-write)."""
    for folder in (Path(out), Path(out) / "chunks"):
        for t in folder.glob("*.tmp"):
            who = _pid_of_tmp(t.name)
            if who is not None and who[0] == _HOST_TAG and not _alive(who[1], None):
                try:
                    t.unlink()
                except OSError:
                    pass


def chunk_path(out: Path, k: int) -> Path:
    return Path(out) / "chunks" / f"chunk_{k:05d}.npz"


def claim_path(out: Path, k: int) -> Path:
    return Path(out) / "chunks" / f"chunk_{k:05d}.claim"


# ---- chunk files


def check_chunk(out: Path, k: int, manifest: dict, digest: str | None = None) -> str | None:
    """Why chunk ``k``'s file cannot be used by the sweep of ``manifest`` (None: it can).

    It must load completely (every array read, so every CRC checked), carry this
    manifest's ``store_hash``, hold the chunk's cells in order and every field of the
    manifest with its shape and dtype, and nothing else.
    """
    p = chunk_path(out, k)
    if not p.is_file():
        return "missing"
    digest = digest or store_hash(manifest)
    n, cs = int(manifest["n_cells"]), int(manifest["chunk_size"])
    lo = k * cs
    m = min(cs, n - lo)
    fields = manifest["fields"]
    try:
        with np.load(p, allow_pickle=False) as f:
            names = set(f.files)
            want = set(fields) | {"cell_index", STORE_HASH}
            if STORE_HASH not in names:
                return "has no store hash (written by an older version or another program)"
            h = f[STORE_HASH]
            if h.shape != () or str(h) != digest:
                return "belongs to another sweep (its store hash differs from the manifest's)"
            if names != want:
                miss, extra = sorted(want - names), sorted(names - want)
                return (f"holds other arrays (missing {', '.join(miss) or '-'}; "
                        f"unexpected {', '.join(extra) or '-'})")
            idx = f["cell_index"]
            if idx.shape != (m,) or not np.array_equal(idx, np.arange(lo, lo + m)):
                return f"does not hold cells {lo}..{lo + m - 1}"
            for key, spec in fields.items():
                a = f[key]
                want_shape = (m, *spec["shape"])
                if a.shape != want_shape or str(a.dtype) != spec["dtype"]:
                    return (f"array {key} is {a.dtype}{list(a.shape)}, not "
                            f"{spec['dtype']}{list(want_shape)}")
    except Exception as err:  # empty, truncated, bad CRC, not a zip, ...
        return f"is unreadable ({_why(err)})"
    return None


def usable_chunk(out: Path, k: int, manifest: dict, digest: str | None = None) -> bool:
    """True when chunk ``k`` is done; a present but unusable chunk file is removed (to be
    recomputed) with a line on stderr saying why."""
    why = check_chunk(out, k, manifest, digest)
    if why is None:
        return True
    if why != "missing":
        _note(f"{chunk_path(out, k).name} {why}: recomputing it")
        try:
            chunk_path(out, k).unlink()
        except OSError:
            pass
    return False


# ---- claims: one process computes a chunk at a time

_HELD: set[str] = set()  # tokens of the claims this process holds


def _proc_stat(pid: int) -> list[str] | None:
    try:
        with open(f"/proc/{pid}/stat") as f:
            text = f.read()
    except OSError:
        return None
    return text[text.rindex(")") + 2:].split()  # fields from the state on


def _alive(pid: int, start: str | None) -> bool:
    """Whether process ``pid`` of this host still runs (and is the one that started at
    ``start``, when known: pids are reused)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    except OSError:
        return True
    st = _proc_stat(pid)
    if st is not None:
        if st[0] in ("Z", "X"):  # killed, not yet reaped
            return False
        if start is not None and len(st) > 19 and st[19] != start:
            return False
    return True


def _read_claim(path: Path):
    """The claim's content (dict), None when it is unreadable, or "missing"."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW)
    except FileNotFoundError:
        return "missing"
    except OSError:  # a planted link (ELOOP), ...
        return None
    try:
        with os.fdopen(fd, "rb") as f:
            d = json.loads(f.read(4096))
        return d if isinstance(d, dict) else None
    except (OSError, ValueError):
        return None


_FORCE_CLAIMS = False  # `claim_policy`: take such claims over at once


def claim_policy(force: bool = False) -> None:
    """How this process treats claims it cannot check: with ``force`` they are taken over at
    once (``hphjax sweep --resume --force-claims``), else after `CLAIM_TIMEOUT_S`."""
    global _FORCE_CLAIMS
    _FORCE_CLAIMS = bool(force)


def _age_text(s: float) -> str:
    s = max(0, int(s))
    return (f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else
            f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


def _claim_age(held: dict, path: Path) -> float:
    """s since the claim was made: the younger of its own ``time`` and the file's mtime
    (another host's clock may run ahead or behind)."""
    now = time.time()
    ages = []
    t = held.get("time")
    if isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t):
        ages.append(now - t)
    try:
        ages.append(now - os.lstat(path).st_mtime)
    except OSError:
        pass
    return max(0.0, min(ages)) if ages else 0.0


def _claim_stale(held, path: Path) -> tuple[bool, str, str]:
    """(stale, who, why): whether the claim may be taken over, who holds it, and why
    (for the line that says it is taken over)."""
    if path.is_symlink():  # never one of ours: planted
        return True, "a symbolic link", "planted"
    if not isinstance(held, dict):
        try:
            age = time.time() - os.lstat(path).st_mtime
        except OSError:
            return True, "an unreadable claim", "unreadable"
        return age > 30.0, "an unreadable claim", "unreadable"
    pid, host = held.get("pid"), held.get("host")
    who = f"process {pid}" + ("" if host == socket.gethostname() else f" on {host}")
    if not isinstance(pid, int):
        return True, who, "no process id"
    if host != socket.gethostname():  # cannot be checked from here
        age = _claim_age(held, path)
        why = f"claimed {_age_text(age)} ago, cannot be checked from this host"
        if _FORCE_CLAIMS or age > CLAIM_TIMEOUT_S:
            return True, who, why + (", --force-claims" if age <= CLAIM_TIMEOUT_S else "")
        return False, (f"{who}, claimed {_age_text(age)} ago; taken over once "
                       f"{_age_text(CLAIM_TIMEOUT_S)} old, or now with --resume "
                       "--force-claims"), why
    if pid == os.getpid():
        return held.get("token") not in _HELD, who, "no longer running"
    return not _alive(pid, held.get("start")), who, "no longer running"


@dataclasses.dataclass(frozen=True)
class Claim:
    path: Path
    token: str


def try_claim(out: Path, k: int) -> tuple[Claim | None, str]:
    """Claim chunk ``k`` for this process: (the claim, "") or (None, who holds it).

    A claim left by a process that no longer runs is taken over (a line says so).
    """
    path = claim_path(out, k)
    me = _proc_stat(os.getpid())
    for _ in range(4):
        info = {"pid": os.getpid(), "host": socket.gethostname(), "token": secrets.token_hex(8),
                "start": me[19] if me is not None and len(me) > 19 else None,
                "time": time.time()}
        if create_exclusive(path, json.dumps(info).encode()):
            _HELD.add(info["token"])
            return Claim(path, info["token"]), ""
        held = _read_claim(path)
        if held == "missing":
            continue  # released meanwhile
        stale, who, why = _claim_stale(held, path)
        if not stale:
            return None, who
        if _read_claim(path) == held:  # still the stale one: remove it, then claim anew
            try:
                path.unlink()
            except OSError:
                pass
            _note(f"chunk {k}: the claim of {who} ({why}) is taken over")
    return None, "another process"


def release(claim: Claim) -> None:
    """Remove the claim file if it is still this claim."""
    _HELD.discard(claim.token)
    held = _read_claim(claim.path)
    if isinstance(held, dict) and held.get("token") == claim.token:
        try:
            claim.path.unlink()
        except OSError:
            pass


def remove_stale_claims(out: Path) -> None:
    """Delete claim files of processes of this host that no longer run, and of processes
    elsewhere that cannot be checked once `CLAIM_TIMEOUT_S` old (or forced: `claim_policy`),
    a line with the claim's age for those."""
    for c in (Path(out) / "chunks").glob("chunk_*.claim"):
        held = _read_claim(c)
        if held == "missing":
            continue
        stale, who, why = _claim_stale(held, c)
        if stale and _read_claim(c) == held:
            try:
                c.unlink()
            except OSError:
                continue
            if "cannot be checked" in why:
                _note(f"{c.name}: the claim of {who} ({why}) is taken over")


# ---- the output folder and what fits


def _gib(b: float) -> str:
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
    """Bytes of one cell in a chunk file / in results.npz (its fields and cell index)."""
    return 8 + sum(math.prod(spec["shape"]) * np.dtype(spec["dtype"]).itemsize
                   for spec in fields.values())


def check_capacity(out: Path, n_cells: int, n_params: int, chunk_size: int, fields: dict,
                   step_cells: int, step_bytes: int) -> None:
    """Refuse (one line, with the numbers) a sweep that cannot fit, before anything is
    written: a chunk (its results twice, + one device step of ``step_cells`` cells of
    ``step_bytes`` working memory each) or the assembly (every cell's results and
    parameter values) beyond the available memory, or the store (the chunks and
    results.npz) beyond the free disk."""
    per = cell_store_bytes(fields)
    mem = available_memory()
    step = step_cells * step_bytes
    if step > mem:
        raise ConfigError(
            f"batch is too large: a device step of {step_cells:,} cells (batch x devices) "
            f"needs {_gib(step)} of working memory ({step_bytes:,} B per cell), more than the "
            f"{_gib(mem)} available: allowed at most {mem // step_bytes:,} cells per "
            "step here (lower --batch)")
    cc = min(chunk_size, n_cells)
    need = 2 * cc * per + step
    if need > mem:
        most = max(0, (mem - step) // (2 * per))
        raise ConfigError(
            f"chunk_size={chunk_size} is invalid: a chunk of {cc:,} cells needs {_gib(need)} "
            f"of memory ({cc:,} x {per:,} B of results, twice, + a step of {step_cells:,} cells "
            f"x {step_bytes:,} B), more than the {_gib(mem)} available: allowed at most "
            f"{most:,} cells per chunk here (lower --chunk or --batch)")
    chunks = Path(out) / "chunks"
    have = 0
    for f in chunks.glob("chunk_*.npz") if chunks.is_dir() else ():
        try:
            have += f.lstat().st_size
        except OSError:
            pass
    disk = max(0, 2 * n_cells * per - have)
    anc = _existing_ancestor(Path(out))
    free = shutil.disk_usage(anc).free
    if disk > free:
        raise ConfigError(
            f"grid of {n_cells:,} cells is too large: its store needs {_gib(disk)} on disk "
            f"({n_cells:,} x {per:,} B, in chunks and again in results.npz), more than the "
            f"{_gib(free)} free in {anc}: allowed at most {(free + have) // (2 * per):,} cells "
            "here (a smaller grid or another --out)")
    asm = n_cells * (per + 8 * n_params) + cc * per
    if asm > mem:
        raise ConfigError(
            f"grid of {n_cells:,} cells is too large: assembling its results needs "
            f"{_gib(asm)} of memory ({n_cells:,} x ({per:,} B + {8 * n_params} B of "
            f"parameters)), more than the {_gib(mem)} available: allowed at most "
            f"{mem // (per + 8 * n_params):,} cells here")


@dataclasses.dataclass
class SweepResult:
    """Assembled results: ``arrays`` shaped by the grid dims (+ trailing dims), ``meta``."""

    arrays: dict[str, np.ndarray]
    meta: dict
    path: Path | None = None

    @property
    def dims(self) -> list[str]:
        return self.meta["grid"]["dims"]

    def status_counts(self) -> dict[str, int]:
        st = self.arrays["status"]
        return {name: int(np.sum(st == c)) for c, name in STATUS.items()}


def _dims_of(name: str, trailing: tuple[int, ...], grid_dims: list[str]) -> list[str]:
    extra = {"eig_id": ["mode"], "floquet_mu": ["multiplier"], "rho_id_repeats": ["repeat"],
             "z_xid": ["mode_xid"], "s_xid": ["mode_xid"], "dominant_xid": ["mode_xid"],
             "s_xid_match": ["mode_xid"], "cv_error_xid": ["order_candidate"],
             "singular_values_xid": ["singular_value"],
             "exc_u": ["record", "exc_sample", "exc_input"],
             "exc_y": ["record", "exc_sample", "exc_output"],
             "thumb_pos": ["thumb_time", "xyz"], "thumb_euler": ["thumb_time", "rpy"]}
    names = extra.get(name, [f"{name}_dim{j}" for j in range(len(trailing))])
    return grid_dims + names[:len(trailing)]


UNITS = {
    "rho_id": "|z| per sample", "sigma_id": "1/s", "eig_id": "z per sample",
    "rho_id_repeats": "|z| per sample", "rho_id_spread": "|z| per sample",
    "rho_fl": "|mu| per period", "rho_fl_per_sample": "|mu|^(dt_sample/T)", "sigma_fl": "1/s",
    "floquet_mu": "mu per period", "steady_thrust_N": "N", "steady_power_W": "W",
    "steady_height_m": "m", "min_height_m": "m", "max_height_m": "m", "max_drift_m": "m",
    "final_drift_m": "m", "final_speed_m_s": "m/s", "max_attitude_deg": "deg",
    "max_rate_rad_s": "rad/s", "peak_torque_Nm": "N m", "steady_rpm": "rpm",
    "box_exit_time_s": "s", "thumb_pos": "m", "thumb_euler": "rad",
    "z_xid": "z per identification sample (dt_xid)", "s_xid": "1/s", "s_xid_match": "1/s",
    "rho_xid": "|z| per identification sample", "sigma_xid": "1/s", "sigma_lo_xid": "1/s",
    "sigma_hi_xid": "1/s", "dt_xid": "s", "exc_u": "unit input signal",
    "exc_y": "m/s, rad/s (excited minus reference)",
}

def assemble(out: str | Path, timing: dict | None = None) -> SweepResult:
    """Chunk files -> ``results.npz`` (arrays shaped by the grid dims) + ``results.json``.

    Checks that every cell is present exactly once and that every chunk belongs to the
    manifest (its store hash); a chunk that cannot be read is a one-line `ConfigError`
    (resuming the sweep recomputes it).
    """
    out = Path(out)
    m = read_manifest(out / "manifest.json")
    digest = store_hash(m)
    n, cs = m["n_cells"], m["chunk_size"]
    flat: dict[str, np.ndarray] = {}
    seen = np.zeros(n, np.int64)
    for k in range(m["n_chunks"]):
        p = chunk_path(out, k)
        try:
            with np.load(p, allow_pickle=False) as f:
                if STORE_HASH not in f.files or str(f[STORE_HASH]) != digest:
                    raise ConfigError(f"{p} belongs to another sweep (store hash): resume the "
                                      "sweep to recompute it")
                idx = f["cell_index"]
                if idx[0] != k * cs or len(idx) != min(cs, n - k * cs):
                    raise ConfigError(f"{p} holds cells {idx[0]}..{idx[-1]}, not "
                                      f"those of chunk {k}: the store is inconsistent")
                seen[idx] += 1
                for key in f.files:
                    if key in ("cell_index", STORE_HASH):
                        continue
                    a = f[key]
                    if key not in flat:
                        flat[key] = np.empty((n, *a.shape[1:]), a.dtype)
                    flat[key][idx] = a
        except ConfigError:
            raise
        except Exception as err:  # truncated, bad CRC, missing arrays, ...
            raise ConfigError(f"{p} is unreadable ({_why(err)}): resume the sweep to "
                              "recompute it") from None
    if not np.all(seen == 1):
        raise ConfigError(f"{out}: cells missing or duplicated in the chunks")
    shape = tuple(m["grid"]["shape"])
    arrays = {k: a.reshape(shape + a.shape[1:]) for k, a in flat.items()}
    grid = Grid.from_dict(m["grid"])
    for name, c in grid.coords().items():
        arrays[f"coord:{name}"] = np.asarray(c)
    if m.get("thumb_time"):
        arrays["coord:thumb_time"] = np.asarray(m["thumb_time"])
    gd = list(m["grid"]["dims"])
    meta = {
        "format": FORMAT, "dims": gd, "shape": list(shape), "grid": m["grid"],
        "coords": {name: ("sample" if grid.sampling != "factorial" else name)
                   for name in grid.names},
        "fields": {k: {"dims": _dims_of(k, a.shape[len(shape):], gd),
                       "unit": UNITS.get(k, "")}
                   for k, a in arrays.items() if not k.startswith("coord:")},
        "status_codes": m["status_codes"], "floquet_verdict_codes": m["floquet_verdict_codes"],
        "status_counts": {name: int(np.sum(arrays["status"] == int(c)))
                          for c, name in m["status_codes"].items()},
        "vehicle": m["vehicle"], "analysis": m["analysis"], "batch": m["batch"],
        "chunk_size": cs, "n_cells": n, "dt_sample": m["dt_sample"],
        "floquet_steps": m["floquet_steps"], "identification": m["identification"],
        "versions": m["versions"], "git_revision": m["git_revision"], "run": m.get("run", {}),
        "timing": timing or {},
    }
    _atomic_write_npz(out / "results.npz", arrays)
    _atomic_write_text(out / "results.json", dumps(meta, indent=2))  # strict JSON
    return SweepResult(arrays, meta, out / "results.npz")


_META_KEYS = ("dims", "shape", "n_cells", "grid", "status_codes", "floquet_verdict_codes",
              "status_counts", "vehicle", "analysis", "dt_sample")


def load(out: str | Path) -> SweepResult:
    """Read an assembled sweep (``results.npz`` + ``results.json``); numpy only.

    Raises a one-line `ConfigError` when the folder holds no finished sweep or its files
    cannot be read (missing, truncated, not JSON, inconsistent).
    """
    out = Path(out)
    npz, js = out / "results.npz", out / "results.json"
    if not npz.exists() and (out / "manifest.json").exists():
        raise ConfigError(f"{out}: the sweep is not finished (no results.npz); resume it")
    if not npz.exists():
        raise ConfigError(f"{out}: no sweep results (results.npz) in this folder")
    again = "run the sweep again with --resume to assemble it anew"
    try:
        with np.load(npz, allow_pickle=False) as f:
            arrays = {k: f[k] for k in f.files}
    except Exception as err:  # truncated, bad CRC, not a zip, ...
        raise ConfigError(f"{npz} is unreadable ({_why(err)}): {again}") from None
    if not js.exists():
        raise ConfigError(f"{out}: results.json is missing beside results.npz: {again}")
    try:
        meta = json.loads(js.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ConfigError(f"{js} is unreadable ({_why(err)}): {again}") from None
    missing = [k for k in _META_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise ConfigError(f"{js} is not a sweep's results.json (no {', '.join(missing)}): "
                          f"{again}")
    try:
        shape = tuple(int(x) for x in meta["shape"])
    except (TypeError, ValueError):
        shape = None
    st = arrays.get("status")
    if shape is None or st is None or st.shape != shape:
        raise ConfigError(f"{out}: results.npz and results.json disagree (status array "
                          f"{None if st is None else list(st.shape)}, shape "
                          f"{meta['shape']}): {again}")
    return SweepResult(arrays, meta, npz)


def _json(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def summary(res: SweepResult) -> dict:
    """Short JSON-able summary: dims, status counts, spectral radius ranges, timing."""
    a = res.arrays
    s: dict[str, Any] = {"dims": res.meta["dims"], "shape": res.meta["shape"],
                         "n_cells": res.meta["n_cells"], "status": res.meta["status_counts"]}
    for k in ("rho_id", "rho_fl", "rho_fl_per_sample"):
        if k in a and np.any(np.isfinite(a[k])):
            s[f"{k}_range"] = [float(np.nanmin(a[k])), float(np.nanmax(a[k]))]
    if "stable_id" in a:
        s["stable_identified_cells"] = int(np.sum(a["stable_id"]))
    if "verdict_xid" in a:
        s["excited_verdicts"] = {n: int(np.sum(a["verdict_xid"] == c))
                                 for c, n in enumerate(VERDICTS_ID)}
    if "floquet_verdict" in a:
        fv = a["floquet_verdict"]
        s["floquet_verdicts"] = {n: int(np.sum(fv == int(c)))
                                 for c, n in res.meta["floquet_verdict_codes"].items()}
    s["timing"] = res.meta.get("timing", {})
    if res.path is not None:
        s["results"] = str(res.path)
    if res.meta["n_cells"] <= CELL_TABLE_MAX:
        s["cells"] = cell_table(res)
    return s


CELL_TABLE_MAX = 64
"""Sweeps of at most this many cells get a per-cell verdict table in their summary."""


def cell_table(res: SweepResult) -> list[dict]:
    """One row per cell: coordinates, status, identified and exact verdicts with growth
    rates (1/s) and time to double (> 0) or half (< 0), hover height and drift."""
    a, m = res.arrays, res.meta
    codes = {int(k): v for k, v in m["status_codes"].items()}
    fcodes = {int(k): v for k, v in m.get("floquet_verdict_codes", {}).items()}
    n = int(m["n_cells"])
    shape = tuple(m["shape"])
    idx = np.unravel_index(np.arange(n), shape)
    factorial = m["grid"].get("sampling", "factorial") == "factorial"
    names = [ax["name"] for ax in m["grid"]["axes"]]
    rows = []
    for c in range(n):
        pick = tuple(i[c] for i in idx)
        row: dict[str, Any] = {}
        for j, name in enumerate(names):
            vals = np.asarray(a[f"coord:{name}"])
            row[name] = float(vals[pick[j]] if factorial else vals[c])

        def get(k, pick=pick):
            return float(np.asarray(a[k])[pick]) if k in a else float("nan")

        row["status"] = codes.get(int(np.asarray(a["status"])[pick]), "?")
        row["below_ground"] = bool(np.asarray(a["below_ground"])[pick]) \
            if "below_ground" in a else False
        rid, sid = get("rho_id"), get("sigma_id")
        row["identified"] = ("unstable" if rid >= 1 else "stable") if np.isfinite(rid) else "-"
        row.update(rho_id=rid, sigma_id_per_s=sid)
        if "verdict_xid" in a:
            row["identified_excited"] = VERDICTS_ID[int(np.asarray(a["verdict_xid"])[pick])]
            row.update(sigma_xid_per_s=get("sigma_xid"), sigma_xid_band_per_s=[
                get("sigma_lo_xid"), get("sigma_hi_xid")], order_xid=get("order_xid"))
        if "rho_fl" in a:
            row["exact"] = fcodes.get(int(np.asarray(a["floquet_verdict"])[pick]), "?")
            row.update(rho_fl=get("rho_fl"), sigma_fl_per_s=get("sigma_fl"))
        sig = row.get("sigma_fl_per_s", sid)
        row["time_to_double_s"] = float(np.log(2) / sig) if np.isfinite(sig) and sig > 0 \
            else None
        row["time_to_half_s"] = float(np.log(2) / -sig) if np.isfinite(sig) and sig < 0 \
            else None
        row.update(steady_height_m=get("steady_height_m"), max_drift_m=get("max_drift_m"))
        rows.append(row)
    return rows
