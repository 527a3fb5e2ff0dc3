"""The sweep's store: a zarr (v3) group written chunk by chunk, claims, capacity, loading.

Layout of a sweep's ``OUT`` folder (plain zarr: ``xarray.open_zarr(OUT)`` reads it)::

    zarr.json                  the group; its attributes hold the provenance and the
                               sweep's manifest; published once, exclusively
    <field>/                   one array per result field: dims = the grid's (``cell`` for
                               sampled grids) + the field's trailing dims, crc32c-checked
    <parameter>/, thumb_time/  the coordinates (values in the parameter's units)
    chunks/zarr.json           a group of no arrays, holding the bookkeeping below
    chunks/chunk_NNNNN.done    the store hash, written after every array's data of sweep
                               chunk NNNNN: the chunk is done (readers mask the others)
    chunks/chunk_NNNNN.claim   while a process computes chunk NNNNN (pid, host, token)

Every array is chunked so that sweep chunk k (flat cells ``k*chunk_size`` onwards, C order)
is a whole number of zarr chunks; zarr writes each zarr chunk atomically (a temporary,
then a rename) and checks its crc32c on read.

Safety rules (tests/test_store.py):

- A done chunk is bound to its manifest by the store hash in its marker (a hash of the
  manifest's grid, vehicle, analysis and layout); a chunk whose marker holds another hash,
  whose data files are missing, or whose data fail to decode (empty, truncated, bad
  checksum) is recomputed, and a line on stderr says so. Markers and arrays found without
  a manifest are never reused.
- The manifest (the group's ``zarr.json``) and the claims are published with ``os.link``
  from a fresh, exclusively created temporary, which fails when the name exists.
- Two runs on one ``OUT`` share the work: a run computes a chunk only after creating its
  claim file exclusively; claims of dead processes (pid not running on this host) are
  taken over, and so are claims of processes on another host (which cannot be checked)
  once `CLAIM_TIMEOUT_S` old, or at once with `claim_policy` ``force``.

`load` and `summary` read a finished sweep without compiling anything.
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
import zarr
from zarr.codecs import Crc32cCodec, ZstdCodec

from hphjax.analysis.verdicts import STATUS, VERDICTS_ID, thesis_verdict
from hphjax.io.results import CLAIM_TIMEOUT_S, dumps
from hphjax.sweep.grid import Grid
from hphjax.sweep.labels import DESCRIPTIONS, UNITS, _dims_of, coord_attrs, to_toml
from hphjax.vehicle.errors import ConfigError

FORMAT = "hphjax-sweep/2"
STORE_HASH = "store_hash"  # the group attribute (and every done marker's content)
MANIFEST = "zarr.json"  # the group's metadata: the manifest is one of its attributes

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
    """The manifest in the group metadata at ``path`` (``OUT/zarr.json``); a one-line
    `ConfigError` when it cannot be read."""
    try:
        g = json.loads(Path(path).read_text())
        m = json.loads(g["attributes"]["manifest"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{path} is unreadable ({_why(err)}): remove the folder or choose "
                          "another --out") from None
    if not isinstance(m, dict) or m.get("format") != FORMAT or \
            not all(k in m for k in ("grid", "n_cells", "chunk_size", "n_chunks", "fields")):
        raise ConfigError(f"{path} is not a {FORMAT} store: remove the folder or choose "
                          "another --out")
    return m


def group_attrs(manifest: dict) -> dict[str, Any]:
    """The group's attributes (``ds.attrs``): the manifest (JSON) and its provenance as
    strings and numbers (netCDF-safe)."""
    m = manifest
    attrs = {
        "title": f"hphjax stability map of {m['vehicle'].get('name', 'a vehicle')}",
        "format": FORMAT, STORE_HASH: store_hash(m), "sampling": m["grid"]["sampling"],
        "vehicle_toml": to_toml(m["vehicle"]), "grid": dumps(m["grid"]),
        "analysis": dumps(m["analysis"]), "versions": dumps(m["versions"]),
        "dtype": m["dtype"], "git_revision": m.get("git_revision") or "",
        "batch": m["batch"], "chunk_size": m["chunk_size"], "n_cells": m["n_cells"],
        "dt_sample": m["dt_sample"], "floquet_steps": m["floquet_steps"],
        "identification": dumps(m["identification"]),
        "status_codes": dumps(m["status_codes"]),
        "floquet_verdict_codes": dumps(m["floquet_verdict_codes"]),
        "run": dumps(m.get("run", {})), "manifest": dumps(m),
    }
    return {k: v for k, v in attrs.items() if v is not None}  # (floquet_steps without Floquet)


# ---- files: exclusive temporaries, exclusive publish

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
    """``np.savez`` to a temporary, renamed into place (`hphjax.bench`'s store stage)."""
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
    """Delete temporary files of dead processes of this host (killed mid-write), and
    zarr's temporary metadata files (``*.partial``) older than a minute (a write takes
    milliseconds; those of chunk data go when the chunk is written again)."""
    for folder in (Path(out), Path(out) / "chunks"):
        for t in folder.glob("*.tmp"):
            who = _pid_of_tmp(t.name)
            if who is not None and who[0] == _HOST_TAG and not _alive(who[1], None):
                try:
                    t.unlink()
                except OSError:
                    pass
    for t in [*Path(out).glob("*.partial"), *Path(out).glob("*/*.partial")]:
        try:
            if time.time() - t.lstat().st_mtime > 60.0:
                t.unlink()
        except OSError:
            pass


def chunk_path(out: Path, k: int) -> Path:
    """Sweep chunk ``k``'s done marker (its presence: the chunk's data are complete)."""
    return Path(out) / "chunks" / f"chunk_{k:05d}.done"


def claim_path(out: Path, k: int) -> Path:
    return Path(out) / "chunks" / f"chunk_{k:05d}.claim"


def _name(k: int) -> str:
    return f"chunk_{k:05d}"


# ---- the arrays


def store_dims(manifest: dict) -> list[str]:
    """The stored arrays' grid dims: the parameters (factorial) or ``cell`` (sampled)."""
    g = manifest["grid"]
    return list(g["dims"]) if g["sampling"] == "factorial" else ["cell"]


def grid_chunks(shape: tuple[int, ...], chunk_size: int) -> tuple[int, ...]:
    """The zarr chunk shape over the grid dims: the largest C-order block (whole trailing
    axes, then a divisor of the next) whose cell count divides ``chunk_size``, so that
    every sweep chunk is a whole number of zarr chunks."""
    c = [1] * len(shape)
    size = 1
    for i in range(len(shape) - 1, -1, -1):
        if chunk_size % (size * shape[i]) == 0:
            c[i] = shape[i]
            size *= shape[i]
            continue
        c[i] = max(b for b in range(1, shape[i] + 1)
                   if shape[i] % b == 0 and chunk_size % (size * b) == 0)
        break
    return tuple(c)


def _blocks(manifest: dict, k: int) -> list[tuple[tuple[int, ...], int]]:
    """(zarr block index over the grid dims, first flat cell) of sweep chunk ``k``."""
    shape = tuple(manifest["grid"]["shape"])
    gc = grid_chunks(shape, int(manifest["chunk_size"]))
    per = math.prod(gc)
    cs, n = int(manifest["chunk_size"]), int(manifest["n_cells"])
    out = []
    for lo in range(k * cs, min(n, (k + 1) * cs), per):
        idx = np.unravel_index(lo, shape)
        out.append((tuple(int(i) // c for i, c in zip(idx, gc)), lo))
    return out


def _fill(dtype: str):
    kind = np.dtype(dtype).kind
    return np.nan if kind in "fc" else False if kind == "b" else -1


def _field_attrs(name: str, n_trailing: int, manifest: dict) -> dict:
    return {"units": UNITS.get(name, "1"), "description": DESCRIPTIONS.get(name, name),
            **({"coordinates": " ".join(ax["name"] for ax in manifest["grid"]["axes"])}
               if manifest["grid"]["sampling"] != "factorial" else {})}


def ensure_arrays(out: Path, manifest: dict) -> dict[str, zarr.Array]:
    """Open every field's array of the store (creating those not yet there, and the
    coordinates): idempotent, so runs sharing ``out`` may call it at once."""
    store = zarr.storage.LocalStore(out)
    chunks_group = Path(out) / "chunks" / MANIFEST
    if not chunks_group.exists():
        create_exclusive(chunks_group, json.dumps(
            {"zarr_format": 3, "node_type": "group", "attributes": {
                "description": "done markers and claims of the sweep's chunks"}}).encode())
    shape = tuple(manifest["grid"]["shape"])
    dims = store_dims(manifest)
    gc = grid_chunks(shape, int(manifest["chunk_size"]))
    arrays = {}
    for name, spec in manifest["fields"].items():
        trailing = tuple(spec["shape"])
        arrays[name] = _open_or_create(
            store, name, shape + trailing, gc + trailing, spec["dtype"],
            _dims_of(name, trailing, dims), _field_attrs(name, len(trailing), manifest))
    grid = Grid.from_dict(manifest["grid"])
    coords = {n: (np.asarray(c, np.float64), [n] if grid.sampling == "factorial" else ["cell"])
              for n, c in grid.coords().items()}
    if manifest.get("thumb_time"):
        coords["thumb_time"] = (np.asarray(manifest["thumb_time"], np.float64), ["thumb_time"])
    for n, (values, cdims) in coords.items():
        a = _open_or_create(store, n, values.shape, values.shape, "float64", cdims,
                            coord_attrs(n, manifest["grid"]))
        if not np.array_equal(a[...], values):
            a[...] = values
    return arrays


def _open_or_create(store, name, shape, chunks, dtype, dims, attrs) -> zarr.Array:
    with zarr.config.set({"array.write_empty_chunks": True}):  # every chunk a file
        return _open_or_create_array(store, name, shape, chunks, dtype, dims, attrs)


def _open_or_create_array(store, name, shape, chunks, dtype, dims, attrs) -> zarr.Array:
    try:
        a = zarr.open_array(store, path=name, mode="r+")
        if a.shape == tuple(shape) and str(a.dtype) == dtype and \
                tuple(a.metadata.dimension_names or ()) == tuple(dims) and \
                a.chunks == tuple(chunks):
            return a
        raise ConfigError(f"{Path(str(store.root)) / name} is an array of another layout "
                          f"({a.dtype}{list(a.shape)}): remove the folder or choose another "
                          "--out")
    except (FileNotFoundError, zarr.errors.NodeTypeValidationError):
        pass
    try:
        return zarr.create_array(store, name=name, shape=shape, chunks=chunks, dtype=dtype,
                                 fill_value=_fill(dtype), dimension_names=dims,
                                 attributes=attrs,
                                 compressors=[ZstdCodec(level=1), Crc32cCodec()])
    except zarr.errors.ContainsArrayError:  # another run created it just now
        return zarr.open_array(store, path=name, mode="r+")


def _block_key(name: str, block: tuple[int, ...], n_trailing: int) -> str:
    return "/".join([name, "c", *map(str, block), *("0" * n_trailing)])


def chunk_files(out: Path, k: int, manifest: dict) -> list[Path]:
    """The data files of sweep chunk ``k`` (every field's zarr chunks)."""
    return [Path(out) / _block_key(name, b, len(spec["shape"]))
            for name, spec in manifest["fields"].items() for b, _ in _blocks(manifest, k)]


def write_chunk(out: Path, k: int, manifest: dict, arrays: dict[str, zarr.Array],
                res: dict[str, np.ndarray], digest: str) -> None:
    """Write sweep chunk ``k``'s cells (``res``: (cells, ...) per field) into their zarr
    chunks, then its done marker (the store hash)."""
    gc = grid_chunks(tuple(manifest["grid"]["shape"]), int(manifest["chunk_size"]))
    per = math.prod(gc)
    lo0 = k * int(manifest["chunk_size"])
    for f in chunk_files(out, k, manifest):  # zarr's temporaries of a killed writer
        for t in f.parent.glob(f"{f.name}.*.partial"):
            t.unlink(missing_ok=True)
    for name, a in arrays.items():
        v = np.asarray(res[name])
        for b, lo in _blocks(manifest, k):
            part = v[lo - lo0:lo - lo0 + per]
            a.blocks[b] = part.reshape(gc + part.shape[1:])
    _atomic_write_text(chunk_path(out, k), digest)


def check_chunk(out: Path, k: int, manifest: dict, digest: str | None = None,
                arrays: dict[str, zarr.Array] | None = None) -> str | None:
    """Why sweep chunk ``k`` cannot be used by the sweep of ``manifest`` (None: it can).

    Its marker must hold this manifest's store hash, every field's data files must be
    there and decode (each zarr chunk's crc32c checked).
    """
    p = chunk_path(out, k)
    if not p.is_file():
        return "missing"
    try:
        held = p.read_text()
    except (OSError, UnicodeDecodeError) as err:
        return f"is unreadable ({_why(err)})"
    if held != (digest or store_hash(manifest)):
        return "belongs to another sweep (its store hash differs from the manifest's)"
    missing = sorted({f.parts[len(Path(out).parts)] for f in chunk_files(out, k, manifest)
                      if not f.is_file()})
    if missing:
        return f"is missing arrays ({', '.join(missing)})"
    if arrays is None:
        arrays = ensure_arrays(out, manifest)
    for name, a in arrays.items():
        for b, _ in _blocks(manifest, k):
            try:
                a.blocks[b]
            except Exception as err:  # empty, truncated, bad checksum, ...
                return f"is unreadable ({name}: {_why(err)})"
    return None


def usable_chunk(out: Path, k: int, manifest: dict, digest: str | None = None,
                 arrays: dict[str, zarr.Array] | None = None) -> bool:
    """True when chunk ``k`` is done; an unusable one loses its marker (to be recomputed)
    with a line on stderr saying why."""
    why = check_chunk(out, k, manifest, digest, arrays)
    if why is None:
        return True
    if why != "missing":
        _note(f"{_name(k)} {why}: recomputing it")
        try:
            chunk_path(out, k).unlink()
        except OSError:
            pass
    return False


def remove_orphans(out: Path) -> int:
    """Before a manifest is published: remove done markers and arrays left in ``out``
    without one (never reused); returns how many markers there were."""
    out = Path(out)
    markers = sorted((out / "chunks").glob("chunk_*.done")) if (out / "chunks").is_dir() else []
    for f in markers:
        f.unlink(missing_ok=True)
    for meta in out.glob(f"*/{MANIFEST}"):
        try:
            node = json.loads(meta.read_text()).get("node_type")
        except (OSError, ValueError, AttributeError):
            continue
        if node == "array":
            shutil.rmtree(meta.parent, ignore_errors=True)
    return len(markers)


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
    have = _stored_bytes(out, fields) if Path(out).is_dir() else 0
    disk = max(0, n_cells * per - have)
    anc = _existing_ancestor(Path(out))
    free = shutil.disk_usage(anc).free
    if disk > free:
        raise ConfigError(
            f"grid of {n_cells:,} cells is too large: its store needs {_gib(disk)} on disk "
            f"({n_cells:,} x {per:,} B, uncompressed), more than the {_gib(free)} free in "
            f"{anc}: allowed at most {(free + have) // per:,} cells here (a smaller grid or "
            "another --out)")
    asm = n_cells * (per + 8 * n_params) + cc * per
    if asm > mem:
        raise ConfigError(
            f"grid of {n_cells:,} cells is too large: loading its results needs "
            f"{_gib(asm)} of memory ({n_cells:,} x ({per:,} B + {8 * n_params} B of "
            f"parameters)), more than the {_gib(mem)} available: allowed at most "
            f"{mem // (per + 8 * n_params):,} cells here")


@dataclasses.dataclass
class SweepResult:
    """Loaded results: ``arrays`` shaped by the grid dims (+ trailing dims), ``meta``, the
    store's ``path`` (`hphjax.sweep.load_dataset` reads it as an `xarray.Dataset`)."""

    arrays: dict[str, np.ndarray]
    meta: dict
    path: Path | None = None

    @property
    def dims(self) -> list[str]:
        return self.meta["grid"]["dims"]

    def status_counts(self) -> dict[str, int]:
        st = self.arrays["status"]
        return {name: int(np.sum(st == c)) for c, name in STATUS.items()}


def done_mask(out: Path, manifest: dict) -> np.ndarray:
    """Grid-shaped: whether each cell's chunk is done (its marker holds the store hash)."""
    digest = store_hash(manifest)
    done = np.zeros(int(manifest["n_cells"]), bool)
    cs = int(manifest["chunk_size"])
    for k in range(int(manifest["n_chunks"])):
        try:
            done[k * cs:(k + 1) * cs] = chunk_path(out, k).read_text() == digest
        except (OSError, UnicodeDecodeError):
            pass
    return done.reshape(tuple(manifest["grid"]["shape"]))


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
        row["identified"] = thesis_verdict(rid)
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
