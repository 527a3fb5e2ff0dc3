"""Parser of ``hphjax trim`` (run by `hphjax.cli.trim`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hphjax.cli.options import add_vehicle_args

if TYPE_CHECKING:
    import argparse

IMPL = "hphjax.cli.trim"  # the module that runs the commands (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("trim", help="hover equilibrium: free height, collective or rpm")
    add_vehicle_args(s)
    s.add_argument("--free", default=None, choices=("height", "collective", "rpm", "none"),
                   help="the unknown (default: height; none for a fixed carrier): "
                        "collective and rpm keep the design's height (--height)")
    s.add_argument("--height", type=float, default=None,
                   help="m, hub-plane height above the ground for --free collective | rpm "
                        "(default: the vehicle's initial.height)")
    s.add_argument("--out", default="runs/trim", help="output folder")
    s.set_defaults(run=f"{IMPL}:cmd_trim")
