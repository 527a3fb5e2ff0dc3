"""Parser of ``hphjax mission`` (run by `hphjax.cli.mission`)."""

from __future__ import annotations

import argparse

from hphjax.cli.options import add_vehicle_args

IMPL = "hphjax.cli.mission"  # the module that runs the commands (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("mission", help="Sikorsky-prize mission check (rider, pilot, verdict)")
    add_vehicle_args(s)
    s.add_argument("--rider", default=None, help="TOML with [rider] / [pilot] tables")
    s.add_argument("--pilot-mass", type=float, default=None, metavar="KG",
                   help="the pilot's mass on board (rider.mass; required where the preset "
                   "has none; 0: the carrier mass already holds the pilot)")
    s.add_argument("--drive", choices=["rider", "pid", "config"], default="rider",
                   help="powerplant mode (config: the vehicle's powerplant.mode)")
    s.add_argument("--duration", type=float, default=None,
                   help="simulated seconds (default 70 unless --set sim.duration)")
    s.add_argument("--cockpit-below-hub", type=float, default=None,
                   help="m, the measured point below the hub plane (default: the lowest "
                   "ground-contact point, max(0, -carrier_z))")
    s.add_argument("--prize-height", type=float, default=None, help="m (default 3)")
    s.add_argument("--prize-duration", type=float, default=None, help="s (default 60)")
    s.add_argument("--box", type=float, default=None, help="m, side of the square (10)")
    s.add_argument("--find-power", action="store_true",
                   help="bisect the least rider 60 s power that passes")
    s.add_argument("--power-range", type=float, nargs=2, default=None,
                   metavar=("LO", "HI"), help="W, bisection bracket (with --find-power; "
                   "default 200 2000)")
    s.add_argument("--tol", type=float, default=None,
                   help="W, bisection tolerance (with --find-power; default 2)")
    s.add_argument("--out", default="runs/mission", help="output folder")
    s.set_defaults(run=f"{IMPL}:cmd_mission")
