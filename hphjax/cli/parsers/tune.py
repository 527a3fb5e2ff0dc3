"""Parsers of ``hphjax tune`` and ``hphjax sensitivity`` (run by `hphjax.cli.tune`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hphjax.cli.options import add_vehicle_args
from hphjax.cli.parsers.sweep import params_names
from hphjax.optimize.limits import DEFAULT_MIN_HOVER_HEIGHT_M, DEFAULT_POWER_BUDGET_W, OBJECTIVES

if TYPE_CHECKING:
    import argparse

IMPL = "hphjax.cli.tune"  # the module that runs the commands (`hphjax.cli.main`)


def _optional_float(text: str) -> float | None:
    if text.strip().lower() in ("none", "off", ""):
        return None
    return float(text)


PATH_RULES = (
    (("settle_periods", "newton_iters"), lambda a: a.path == "floquet", "with --path floquet"),
    (("spinup", "order"), lambda a: a.path == "sysid", "with --path sysid"),
)
"""The flags of one `--path` only (`hphjax.cli.check_flags_act`)."""

FLOAT64_RULE = (("float32",), lambda a: False,
                "without --float32 (eigenvalue derivatives run in float64)")
"""``--float32`` refused: `hphjax.tune` and `hphjax.sensitivity` need float64."""


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--path", choices=("floquet", "sysid"), default="floquet",
                   help="exact Floquet multipliers (default) or the identified model")
    p.add_argument("--settle-periods", type=int, default=0,
                   help="Floquet: periods simulated from the hover trim before Newton")
    p.add_argument("--newton-iters", type=int, default=8,
                   help="Floquet: most Newton iterations")
    p.add_argument("--spinup", type=float, default=5.0,
                   help="sysid: seconds of spin-up left out of the identification window")
    p.add_argument("--order", type=int, default=3, help="sysid: model order")


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("tune", help="gradient-based design tuning (optax) for stability")
    add_vehicle_args(s)
    s.add_argument("--vary", required=True,
                   help="comma-separated design parameters, e.g. dihedral_deg,carrier_z_m; "
                        "names (hphjax.vehicle.params): " + params_names())
    s.add_argument("--objective", choices=OBJECTIVES, default="smooth_radius")
    s.add_argument("--min-height", type=_optional_float,
                   default=DEFAULT_MIN_HOVER_HEIGHT_M,
                   help="thrust >= weight at this hover height, m ('none': off); "
                        "default 3 m (Sikorsky prize)")
    s.add_argument("--power-budget", type=_optional_float,
                   default=DEFAULT_POWER_BUDGET_W,
                   help="total shaft power limit, W ('none': off); default 700 W (Atlas)")
    s.add_argument("--bounds", action="append", default=[], metavar="NAME=LOW:HIGH",
                   help="narrow a parameter's bounds (user units)")
    s.add_argument("--iters", type=int, default=30, help="maximum gradient evaluations")
    s.add_argument("--lr", type=float, default=1.0,
                   help="Adam step in normalised units (1 deg, 0.25 m, 0.02 pitch scale, ...)")
    s.add_argument("--lr-decay", type=float, default=0.9,
                   help="step multiplier per iteration (floored at 5 %% of --lr)")
    s.add_argument("--penalty", type=float, default=100.0, help="quadratic penalty weight")
    s.add_argument("--temperature", type=float, default=0.01,
                   help="smooth max temperature (units of |mu|)")
    s.add_argument("--target-radius", type=float, default=None,
                   help="stop once a feasible iterate has max |mu| below this")
    _common(s)
    s.add_argument("--out", default="runs/tune", help="output folder")
    s.set_defaults(run=f"{IMPL}:cmd_tune", flag_check=f"{IMPL}:_check_flags",
                   flag_rules=(*PATH_RULES, FLOAT64_RULE))

    s = sub.add_parser("sensitivity",
                       help="gradients and elasticities of |mu|, thrust, power, hover height")
    add_vehicle_args(s)
    s.add_argument("--vary", default=None,
                   help="comma-separated design parameters (default: all the path supports)")
    s.add_argument("--modes", type=int, default=6, help="leading modes in the report")
    _common(s)
    s.add_argument("--out", default="runs/sensitivity", help="output folder")
    s.set_defaults(run=f"{IMPL}:cmd_sensitivity", flag_check=f"{IMPL}:_check_flags",
                   flag_rules=(
        *PATH_RULES, FLOAT64_RULE, (("settle_periods",), lambda a: False,
                                    "with hphjax tune (sensitivity starts Newton from the "
                                    "hover trim)")))
