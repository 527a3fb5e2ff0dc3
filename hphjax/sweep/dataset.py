"""A sweep's store read back: as an `xarray.Dataset` (`load_sweep`), as numpy arrays
and metadata (`load`, read through the Dataset), and as netCDF (`to_netcdf`).

The store is plain zarr (v3), so ``xarray.open_zarr(OUT)`` opens it without hphjax:
dims named after the grid parameters (``cell`` for sampled grids, the parameters then its
coordinates), coordinates in their units, every field a variable with ``units`` and
``description`` attributes, modes and records along named trailing dims, the provenance
(vehicle TOML, grid, analysis, versions, device, dtype, git revision) in ``ds.attrs``.
`load_sweep` is that, loaded into memory, with the cells of unfinished chunks masked.
"""

from __future__ import annotations

import importlib.util
import json
import warnings
from pathlib import Path

import numpy as np
import xarray as xr
import zarr

from hphjax.io.results import dumps
from hphjax.sweep import store
from hphjax.sweep.grid import Grid
from hphjax.sweep.labels import field_dims
from hphjax.sweep.store import SweepResult
from hphjax.vehicle.errors import ConfigError

AGAIN = "run the sweep again with --resume to recompute it"

COMPLEX_DIM = "complex"
"""netCDF has no complex numbers: `to_netcdf` stores real and imaginary parts along it."""


def _open(out: Path) -> tuple[dict, xr.Dataset, np.ndarray]:
    """(manifest, Dataset in memory with unfinished cells masked, per-cell done mask)."""
    mpath = out / store.MANIFEST
    if not out.is_dir() or not any(out.iterdir()):
        raise ConfigError(f"{out}: no sweep results ({store.MANIFEST}) in this folder")
    if not mpath.is_file() and (out / "results.npz").is_file():
        raise ConfigError(f"{out} holds a sweep in the earlier .npz format (results.npz): "
                          "read it with numpy.load, or run the sweep again into another --out")
    if not mpath.is_file():
        raise ConfigError(f"{out}: {store.MANIFEST} is missing (no sweep store here): {AGAIN}")
    try:
        g = json.loads(mpath.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as err:
        raise ConfigError(f"{mpath} is unreadable ({store.describe_error(err)}): {AGAIN}") from None
    if not isinstance(g, dict) or not isinstance(g.get("attributes"), dict) or \
            "manifest" not in g["attributes"]:
        raise ConfigError(f"{mpath} is not a sweep's {store.MANIFEST} (no manifest): {AGAIN}")
    m = store.read_manifest(mpath)
    done = store.done_mask(out, m)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no consolidated metadata before the sweep ends
            ds = xr.open_zarr(out, chunks=None)
    except Exception as err:  # an array's metadata missing or broken, ...
        raise ConfigError(f"{out} is unreadable ({store.describe_error(err)}): {AGAIN}") from None
    for name in [*ds.coords, *ds.data_vars]:
        try:
            ds[name].load()
        except Exception as err:  # a bad checksum, a truncated or empty chunk, ...
            raise ConfigError(f"{out / name} is unreadable ({store.describe_error(err)}): "
                              f"{AGAIN}") from None
    missing = sorted(set(m["fields"]) - set(ds.data_vars))
    if missing:
        raise ConfigError(f"{out}: arrays missing ({', '.join(missing)}): {AGAIN}")
    ds.attrs["cells_done"] = int(done.sum())
    if not done.all():
        mask = xr.DataArray(done, dims=store.store_dims(m))
        for name, spec in m["fields"].items():
            ds[name] = ds[name].where(mask, np.asarray(store.fill_value(spec["dtype"]),
                                                       ds[name].dtype))
    return m, ds, done


def load_sweep(out: str | Path) -> xr.Dataset:
    """The sweep in ``out`` as an in-memory `xarray.Dataset` (`hphjax.load_sweep`).

    Cells of chunks not yet done are masked (NaN; False for flags; -1 for codes) and
    ``ds.attrs["cells_done"]`` counts the others. A one-line `ConfigError` when ``out``
    holds no sweep store or its data do not decode.
    """
    return _open(Path(out))[1]


def load(out: str | Path) -> SweepResult:
    """A finished sweep's arrays (grid-shaped, ``coord:NAME`` for the coordinates) and
    metadata, read through `load_sweep`; a one-line `ConfigError` when the folder holds
    no finished sweep or its files cannot be read."""
    out = Path(out)
    m, ds, done = _open(out)
    if not done.all():
        raise ConfigError(f"{out}: the sweep is not finished ({int(done.sum())} of "
                          f"{done.size} cells done); resume it")
    arrays = {name: ds[name].values for name in m["fields"]}
    grid = Grid.from_dict(m["grid"])
    for name in grid.names:
        arrays[f"coord:{name}"] = ds[name].values
    if m.get("thumb_time"):
        arrays["coord:thumb_time"] = ds["thumb_time"].values
    shape, gd = tuple(m["grid"]["shape"]), list(m["grid"]["dims"])
    try:
        timing = json.loads(ds.attrs.get("timing", "{}"))
    except ValueError:
        timing = {}
    meta = {
        "format": store.FORMAT, "dims": gd, "shape": list(shape), "grid": m["grid"],
        "coords": {name: ("sample" if grid.sampling != "factorial" else name)
                   for name in grid.names},
        "fields": {k: {"dims": field_dims(k, arrays[k].shape[len(shape):], gd),
                       "unit": store.UNITS.get(k, "")} for k in m["fields"]},
        "status_codes": m["status_codes"], "floquet_verdict_codes": m["floquet_verdict_codes"],
        "status_counts": {name: int(np.sum(arrays["status"] == int(c)))
                          for c, name in m["status_codes"].items()},
        **{k: m[k] for k in ("vehicle", "analysis", "batch", "chunk_size", "n_cells",
                             "dt_sample", "floquet_steps", "identification", "versions",
                             "git_revision")},
        "run": m.get("run", {}), "timing": timing,
    }
    return SweepResult(arrays, meta, out)


def finish(out: str | Path, timing: dict | None = None) -> SweepResult:
    """After the last chunk: the run's timing, device and status counts into the group's
    attributes, consolidated metadata (``xarray.open_zarr(out)`` opens it at once), and
    the loaded result."""
    out = Path(out)
    res = load(out)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # zarr: consolidated metadata is not in the v3 spec
        g = zarr.open_group(zarr.storage.LocalStore(out), mode="r+", use_consolidated=False)
        g.attrs.update({"timing": dumps(timing or {}),
                        "device": (timing or {}).get("device", ""),
                        "status_counts": dumps(res.meta["status_counts"])})
        zarr.consolidate_metadata(zarr.storage.LocalStore(out))
    res.meta["timing"] = timing or {}
    return res


def netcdf_ready(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` as netCDF-3 can hold it: complex variables as real and imaginary parts along
    `COMPLEX_DIM`, 64-bit integers as 32-bit (their values fit: codes and orders)."""
    out = ds.copy()
    out.attrs = {k: v if isinstance(v, str | int | float) else dumps(v)
                 for k, v in ds.attrs.items()}  # netCDF attributes: strings and numbers
    for name, v in ds.data_vars.items():
        if np.iscomplexobj(v):
            parts = xr.concat([v.real, v.imag], dim=COMPLEX_DIM).transpose(..., COMPLEX_DIM)
            out[name] = parts.assign_attrs({**v.attrs, "complex_parts": "real, imaginary"})
        elif v.dtype == np.int64:
            out[name] = v.astype(np.int32).assign_attrs(v.attrs)
    return out


def from_netcdf(path: str | Path) -> xr.Dataset:
    """A file written by `to_netcdf`, its complex variables restored."""
    ds = xr.open_dataset(path, engine="scipy").load()
    for name, v in ds.data_vars.items():
        if v.attrs.get("complex_parts"):
            attrs = {k: a for k, a in v.attrs.items() if k != "complex_parts"}
            ds[name] = (v.isel({COMPLEX_DIM: 0}) + 1j * v.isel({COMPLEX_DIM: 1})) \
                .assign_attrs(attrs)
    return ds


def to_netcdf(ds: xr.Dataset, path: str | Path) -> Path:
    """Write ``ds`` (`load_sweep`) to a netCDF file (scipy's netCDF-3 writer); a
    one-line `ConfigError` when scipy is not installed."""
    if importlib.util.find_spec("scipy") is None:
        raise ConfigError("netCDF export needs the scipy package: pip install 'hphjax[netcdf]'")
    path = Path(path)
    netcdf_ready(ds).to_netcdf(path, engine="scipy")
    return path
