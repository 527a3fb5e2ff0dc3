"""The sweep's store: a zarr (v3) group written chunk by chunk: manifest, arrays, done chunks.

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
  checksum) is recomputed, and a line is logged that says so. Markers and arrays found without
  a manifest are never reused.
- The manifest (the group's ``zarr.json``) and the claims are published with ``os.link``
  from a fresh, exclusively created temporary, which fails when the name exists.
- Two runs on one ``OUT`` share the work: a run computes a chunk only after creating its
  claim file exclusively; claims of dead processes (pid not running on this host) are
  taken over, and so are claims of processes on another host (which cannot be checked)
  once `CLAIM_TIMEOUT_S` old, or at once with `claim_policy` ``force``.

The parts of the store live in their own modules, their names importable from here too:
`hphjax.sweep.files` (exclusive temporaries, atomic publishing, the chunk file names),
`hphjax.sweep.claims` (claims and the processes that hold them), `hphjax.sweep.capacity`
(the ``--out`` folder, memory and disk checks) and `hphjax.sweep.report` (the loaded
results, their summary and per-cell table). `load` and `summary` read a finished sweep
without compiling anything.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from zarr.codecs import Crc32cCodec, ZstdCodec

from hphjax.io.results import CLAIM_TIMEOUT_S, dumps  # noqa: F401 - CLAIM_TIMEOUT_S: re-exported

# the store's parts (`hphjax.sweep.files`, `claims`, `capacity`, `report`): their public
# names are importable from here as well
from hphjax.sweep.capacity import (  # noqa: F401
    available_memory,
    cell_store_bytes,
    check_capacity,
    check_out,
)
from hphjax.sweep.claims import (  # noqa: F401
    Claim,
    claim_policy,
    release,
    remove_leftovers,
    remove_stale_claims,
    try_claim,
)
from hphjax.sweep.files import (  # noqa: F401
    atomic_write_text,
    chunk_name,
    chunk_path,
    claim_path,
    create_exclusive,
)
from hphjax.sweep.grid import Grid
from hphjax.sweep.labels import DESCRIPTIONS, UNITS, coord_attrs, field_dims, to_toml
from hphjax.sweep.report import CELL_TABLE_MAX, SweepResult, cell_table, summary  # noqa: F401
from hphjax.vehicle.errors import ConfigError

log = logging.getLogger(__name__)

FORMAT = "hphjax-sweep/2"
STORE_HASH = "store_hash"  # the group attribute (and every done marker's content)
MANIFEST = "zarr.json"  # the group's metadata: the manifest is one of its attributes


def describe_error(err: BaseException) -> str:
    """An exception as one short line for messages: ``Type: text`` (the text's whitespace
    collapsed, at most 160 characters)."""
    text = " ".join(str(err).split())
    return f"{type(err).__name__}: {text[:160]}" if text else type(err).__name__


def manifest_key(m: dict) -> dict:
    """The entries that define the results, as stored (strict JSON: non-finite -> null)."""
    keys = ("format", "grid", "vehicle", "analysis", "batch", "chunk_size", "n_cells", "dtype")
    return json.loads(dumps({k: m.get(k) for k in keys}))


def store_hash(manifest: dict) -> str:
    """SHA-256 of the manifest's key (grid, vehicle, analysis, layout, dtype, format)."""
    text = json.dumps(manifest_key(manifest), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def read_manifest(path: Path) -> dict:
    """The manifest in the group metadata at ``path`` (``OUT/zarr.json``); a one-line
    `ConfigError` when it cannot be read."""
    try:
        g = json.loads(Path(path).read_text())
        m = json.loads(g["attributes"]["manifest"])
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as err:
        raise ConfigError(f"{path} is unreadable ({describe_error(err)}): remove the folder "
                          "or choose another --out") from None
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


def fill_value(dtype: str) -> float | bool | int:
    """The value of a cell not computed (yet) in an array of ``dtype``: NaN (float,
    complex), False (bool), -1 (integers)."""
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
            field_dims(name, trailing, dims), _field_attrs(name, len(trailing), manifest))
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


def _open_or_create(store: zarr.storage.LocalStore, name: str, shape: tuple[int, ...],
                    chunks: tuple[int, ...], dtype: str, dims: Sequence[str], attrs: dict
                    ) -> zarr.Array:
    with zarr.config.set({"array.write_empty_chunks": True}):  # every chunk a file
        return _open_or_create_array(store, name, shape, chunks, dtype, dims, attrs)


def _open_or_create_array(store: zarr.storage.LocalStore, name: str, shape: tuple[int, ...],
                          chunks: tuple[int, ...], dtype: str, dims: Sequence[str],
                          attrs: dict) -> zarr.Array:
    try:
        a = zarr.open_array(store, path=name, mode="r+")
        if a.shape == tuple(shape) and str(a.dtype) == dtype and \
                tuple(getattr(a.metadata, "dimension_names", None) or ()) == tuple(dims) and \
                a.chunks == tuple(chunks):
            return a
        raise ConfigError(f"{Path(str(store.root)) / name} is an array of another layout "
                          f"({a.dtype}{list(a.shape)}): remove the folder or choose another "
                          "--out")
    except (FileNotFoundError, zarr.errors.NodeTypeValidationError):
        pass
    try:
        return zarr.create_array(store, name=name, shape=shape, chunks=chunks, dtype=dtype,
                                 fill_value=fill_value(dtype), dimension_names=dims,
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
    atomic_write_text(chunk_path(out, k), digest)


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
        return f"is unreadable ({describe_error(err)})"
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
                return f"is unreadable ({name}: {describe_error(err)})"
    return None


def usable_chunk(out: Path, k: int, manifest: dict, digest: str | None = None,
                 arrays: dict[str, zarr.Array] | None = None) -> bool:
    """True when chunk ``k`` is done; an unusable one loses its marker (to be recomputed)
    with a logged line saying why."""
    why = check_chunk(out, k, manifest, digest, arrays)
    if why is None:
        return True
    if why != "missing":
        log.info("%s %s: recomputing it", chunk_name(k), why)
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

