"""A sweep's store as an `xarray.Dataset`, and its netCDF export.

The store is plain zarr (v3), so ``xarray.open_zarr(OUT)`` opens it without hphjax:
dims named after the grid parameters (``cell`` for sampled grids, the parameters then its
coordinates), coordinates in their units, every field a variable with ``units`` and
``description`` attributes, modes and records along named trailing dims, the provenance
(vehicle TOML, grid, analysis, versions, device, dtype, git revision) in ``ds.attrs``.
`load_dataset` is that, loaded into memory, with the cells of unfinished chunks masked.
"""

from __future__ import annotations

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import xarray as xr

from hphjax.sweep import store
from hphjax.vehicle.errors import ConfigError

COMPLEX_DIM = "complex"
"""netCDF has no complex numbers: `to_netcdf` stores real and imaginary parts along it."""


def load_dataset(out: str | Path) -> xr.Dataset:
    """The sweep in ``out`` as an in-memory `xarray.Dataset` (`hphjax.load_sweep`).

    Cells of chunks not yet done are masked (NaN; False for flags; -1 for codes) and
    ``ds.attrs["cells_done"]`` counts the others. A one-line `ConfigError` when ``out``
    holds no sweep store or its data do not decode.
    """
    out = Path(out)
    mpath = out / store.MANIFEST
    if not mpath.is_file():
        raise ConfigError(f"{out}: no sweep store ({store.MANIFEST}) in this folder")
    m = store.read_manifest(mpath)
    done = store.done_mask(out, m)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # no consolidated metadata before the sweep ends
            ds = xr.open_zarr(out, chunks=None).load()
    except Exception as err:  # a bad checksum, a truncated chunk, ...
        raise ConfigError(f"{out} is unreadable ({store._why(err)}): run the sweep again "
                          "with --resume to recompute it") from None
    ds.attrs["cells_done"] = int(done.sum())
    if not done.all():
        dims = store.store_dims(m)
        mask = xr.DataArray(done, dims=dims)
        for name, spec in m["fields"].items():
            ds[name] = ds[name].where(mask, np.asarray(store._fill(spec["dtype"]),
                                                       ds[name].dtype))
    return ds


def netcdf_ready(ds: xr.Dataset) -> xr.Dataset:
    """``ds`` as netCDF-3 can hold it: complex variables as real and imaginary parts along
    `COMPLEX_DIM`, 64-bit integers as 32-bit (their values fit: codes and orders)."""
    out = ds.copy()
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
    """Write ``ds`` (`load_dataset`) to a netCDF file (scipy's netCDF-3 writer); a
    one-line `ConfigError` when scipy is not installed."""
    if importlib.util.find_spec("scipy") is None:
        raise ConfigError("netCDF export needs the scipy package: pip install 'hphjax[netcdf]'")
    path = Path(path)
    netcdf_ready(ds).to_netcdf(path, engine="scipy")
    return path
