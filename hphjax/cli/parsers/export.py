"""Parser of ``hphjax export`` (run by `hphjax.cli.export`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import argparse

IMPL = "hphjax.cli.export"  # the module that runs the commands (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("export", help="a sweep's store as one netCDF file")
    s.add_argument("dir", metavar="OUT", help="a sweep's --out folder")
    s.add_argument("--netcdf", required=True, metavar="FILE", help="the netCDF file to write")
    s.add_argument("--json", action="store_true")
    s.set_defaults(run=f"{IMPL}:cmd_export")
