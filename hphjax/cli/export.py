"""``hphjax export OUT --netcdf FILE``: a sweep's store as one netCDF file.

The file holds the Dataset of `hphjax.load_sweep` (complex fields as real and imaginary
parts along a trailing ``complex`` dim, see `hphjax.sweep.dataset.to_netcdf`). It needs
scipy (``pip install 'hphjax[netcdf]'``); without it the command is one line, exit 2.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import TYPE_CHECKING

from hphjax.sweep import dataset
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse


def cmd_export(args: argparse.Namespace) -> dict:
    if importlib.util.find_spec("scipy") is None:
        raise ConfigError("--netcdf needs the scipy package (missing): pip install "
                          "'hphjax[netcdf]'")
    if not Path(args.dir).is_dir():
        raise ConfigError(f"OUT={args.dir!r} is invalid: allowed a sweep's --out folder")
    target = Path(args.netcdf)
    if target.is_dir():
        raise ConfigError(f"--netcdf {target} is a folder: allowed a file name")
    if not target.parent.is_dir():
        raise ConfigError(f"--netcdf {target} is invalid: the folder {target.parent} does not "
                          "exist")
    ds = dataset.load_sweep(args.dir)
    try:
        path = dataset.to_netcdf(ds, target)
    except OSError as err:
        raise ConfigError(f"--netcdf {target} cannot be written ({err.strerror or err})") \
            from None
    return {"netcdf": str(path), "dims": {k: int(v) for k, v in ds.sizes.items()},
            "variables": sorted(ds.data_vars), "cells_done": int(ds.attrs["cells_done"])}
