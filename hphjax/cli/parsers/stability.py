"""Parser of ``hphjax stability`` (run by `hphjax.cli.stability`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hphjax.cli.options import EXCITATION_DESTS, add_excitation_args, add_vehicle_args

if TYPE_CHECKING:
    import argparse

IMPL = "hphjax.cli.stability"  # the module that runs the commands (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("stability", help="identified and exact (Floquet) stability of a vehicle")
    add_vehicle_args(s)
    s.add_argument("--order", type=int, default=None,
                   help="model order (default: chosen from the singular values)")
    s.add_argument("--t-start", type=float, default=5.0,
                   help="identification window start, s (after spin-up)")
    s.add_argument("--no-floquet", action="store_true", help="skip the exact linearisation")
    s.add_argument("--settle", type=float, default=0.0,
                   help="s simulated from rest before the Newton search for the hover orbit "
                        "(0, the default: Newton from the hover trim)")
    add_excitation_args(s)
    s.add_argument("--out", default="runs/stability", help="output folder")
    s.set_defaults(run=f"{IMPL}:cmd_stability", flag_rules=(
        (("float32",), lambda a: False, "without --float32 (identification and eigenvalues "
                                        "run in float64)"),
        (("settle",), lambda a: not a.no_floquet, "without --no-floquet"),
        (EXCITATION_DESTS, lambda a: a.excite, "with --excite"),
    ))
