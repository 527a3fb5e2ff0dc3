"""Parsers of the vehicle commands: ``simulate``, ``performance``, ``export-mjcf``, ``presets``
(run by `hphjax.cli.core`)."""

from __future__ import annotations

import argparse

from hphjax.cli.options import add_vehicle_args
from hphjax.vehicle.schema import INFLOW_MODELS

IMPL = "hphjax.cli.core"  # the module that runs the commands (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("simulate", help="time response of a vehicle")
    add_vehicle_args(s)
    s.add_argument("--duration", type=float, help="seconds (sim.duration)")
    s.add_argument("--out", default=None,
                   help="output folder (default runs/simulate, or runs/simulate_N if that "
                        "holds a run)")
    s.set_defaults(run=f"{IMPL}:cmd_simulate")

    s = sub.add_parser("performance", help="hover performance of one rotor (force function)")
    add_vehicle_args(s)
    s.add_argument("--rotor", type=int, default=0)
    s.add_argument("--rpm", type=float, default=None)
    s.add_argument("--pitch-deg", type=float, default=None)
    s.add_argument("--height-ratio", type=float, default=2.0,
                   help="hub height / R (default 2: still in ground effect, kG = 0.984 on the "
                        "Atlas curve; the result gives the out-of-ground-effect values, kG = 1, "
                        "beside it as *_oge)")
    s.add_argument("--climb", type=float, default=0.0, help="axial climb velocity, m/s")
    s.add_argument("--elements", type=int, default=None, help="elements per blade")
    s.add_argument("--inflow", choices=list(INFLOW_MODELS), default=None)
    s.add_argument("--out", default="runs/performance",
                   help="output folder: performance.json and performance.png")
    s.add_argument("--no-out", action="store_true", help="write no files (print only)")
    s.set_defaults(run=f"{IMPL}:cmd_performance", flag_rules=(
        (("out",), lambda a: not a.no_out, "without --no-out"),))

    s = sub.add_parser("export-mjcf", help="MJCF for MuJoCo's own viewer")
    add_vehicle_args(s)
    s.add_argument("--out", default=None,
                   help="file (default runs/mjcf/NAME.xml; '-': stdout)")
    s.set_defaults(run=f"{IMPL}:cmd_export_mjcf", flag_rules=(
        (("float32",), lambda a: False, "for commands that compute (the MJCF has no "
                                        "precision)"),))

    s = sub.add_parser("presets", help="list the shipped vehicles")
    s.add_argument("--json", action="store_true")
    s.set_defaults(run=f"{IMPL}:cmd_presets")
