"""Parsers of ``hphjax sweep`` and ``hphjax plot`` (run by `hphjax.cli.sweep`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hphjax.cli.options import EXCITATION_DESTS, add_excitation_args, add_vehicle_args
from hphjax.io.results import CLAIM_TIMEOUT_S
from hphjax.vehicle.param_table import PARAMETERS

if TYPE_CHECKING:
    import argparse

IMPL = "hphjax.cli.sweep"  # the module that runs the commands (`hphjax.cli.main`)

CLAIM_TIMEOUT_TEXT = f"{CLAIM_TIMEOUT_S / 3600:g} h"


def params_names() -> str:
    """The parameter names of the one table, NAME[.N] for per-rotor ones, with units and
    ranges (for --help)."""
    return "; ".join(f"{p.name}{'[.N]' if p.per_rotor else ''} "
                     f"{p.bounds[0]:g}..{p.bounds[1]:g}{(' ' + p.unit) if p.unit else ''}"
                     for p in PARAMETERS.values())


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("sweep", help="stability map over a grid of design parameters")
    add_vehicle_args(s)
    s.add_argument("--grid", action="append", metavar="NAME=LO:HI:N",
                   help="a swept parameter: NAME=LO:HI:N (N points), NAME=V1,V2,... or NAME=V "
                        "(repeat for more dimensions); names (hphjax.vehicle.params): "
                        + params_names())
    s.add_argument("--sampling", choices=["factorial", "random", "lhs"], default="factorial",
                   help="full factorial grid (default) or N random / Latin-hypercube samples "
                        "in the box of the axes' values")
    s.add_argument("--samples", type=int, default=None, help="N for --sampling random|lhs")
    s.add_argument("--seed", type=int, default=None,
                   help="random seed of --sampling random|lhs (default 0)")
    s.add_argument("--out", required=True, help="output folder (the sweep's zarr store)")
    s.add_argument("--resume", action="store_true",
                   help="continue the sweep in --out (same arguments): finished chunks are kept")
    s.add_argument("--force-claims", action="store_true",
                   help="with --resume: take over at once the chunk claims of runs that cannot "
                        "be checked (another host, a restarted container); without it they "
                        f"are taken over once {CLAIM_TIMEOUT_TEXT} old")
    s.add_argument("--batch", type=int, default=None,
                   help="cells per device per step (default: sized to memory)")
    s.add_argument("--chunk", type=int, default=None,
                   help="cells per chunk (the unit of resume), a multiple of --batch (default: "
                        "batch x devices)")
    s.add_argument("--order", type=int, default=3, help="N4SID order (thesis: 3)")
    s.add_argument("--t-start", type=float, default=5.0, help="identification window start, s")
    s.add_argument("--t-stop", type=float, default=None, help="identification window end, s")
    s.add_argument("--thumbs", type=int, default=100,
                   help="samples of the stored thumbnail responses (0: none)")
    s.add_argument("--floquet", action="store_true",
                   help="also the exact Floquet multipliers of the hover orbit per cell")
    s.add_argument("--floquet-settle", type=float, default=0.0,
                   help="s simulated from rest before Newton (0: Newton from the hover trim)")
    s.add_argument("--floquet-steps", type=int, default=None,
                   help="steps per period (default: the longest rotor period)")
    s.add_argument("--floquet-newton", type=int, default=8, help="most Newton iterations")
    s.add_argument("--floquet-start-height", type=float, default=2.0,
                   help="m, carrier height the Floquet settle starts from (the orbit does "
                        "not depend on it; from 0.65 m the spin-up drop can pass through the "
                        "ground plane when ground contact is off)")
    add_excitation_args(s)
    s.add_argument("--analysis", action="append", default=[], metavar="PATH=VALUE",
                   help="set any option of the per-cell analysis (hphjax.sweep.Analysis) by "
                        "its path, after the flags above, e.g. floquet.residual_tol=1e-8, "
                        "excitation.channels=mx,my or identify.cv_tol=0.01 (setting an option "
                        "of floquet / excitation turns that analysis on)")
    s.add_argument("--id-repeats", type=int, default=0,
                   help="re-identify each cell R times with 1e-12 relative data noise "
                        "(rho_id_spread: how much of the identified radius is round-off)")
    s.add_argument("--host-devices", type=int, default=None,
                   help="CPU: XLA host devices to shard over (default: one per core)")
    s.add_argument("--no-plot", action="store_true", help="skip the figures")
    s.add_argument("--coordinator", default=None,
                   help="multi-host: coordinator HOST:PORT for jax.distributed.initialize")
    s.add_argument("--num-processes", type=int, default=None)
    s.add_argument("--process-id", type=int, default=None)
    s.set_defaults(run=f"{IMPL}:cmd_sweep", flag_check=f"{IMPL}:check_sweep_args",
                   flag_rules=(
        (("samples", "seed"), lambda a: a.sampling in ("random", "lhs"),
         "with --sampling random | lhs"),
        (("floquet_settle", "floquet_steps", "floquet_newton", "floquet_start_height"),
         lambda a: a.floquet, "with --floquet"),
        (EXCITATION_DESTS, lambda a: a.excite, "with --excite"),
        (("num_processes", "process_id"), lambda a: a.coordinator is not None,
         "with --coordinator"),
        (("force_claims",), lambda a: a.resume, "with --resume"),
        (("float32",), lambda a: False, "without --float32 (the identification of every cell "
                                        "runs in float64)"),
    ))

    s = sub.add_parser("plot", help="figures of a finished sweep folder")
    s.add_argument("dir", help="a sweep's --out folder")
    s.add_argument("--cells", default=None,
                   help="flat cell indices for the thumbnails, e.g. 0,5,10 (default: spread)")
    s.add_argument("--out", default=None, help="figure folder (default: DIR)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(run=f"{IMPL}:cmd_plot")
