"""Parser of ``hphjax bench`` (run by `hphjax.cli.bench`)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from hphjax.cli.options import add_vehicle_args

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable

IMPL = "hphjax.cli.bench"  # the module that runs the command (`hphjax.cli.main`)


def register(sub: argparse._SubParsersAction) -> None:
    s = sub.add_parser("bench", help="benchmark suite: rollout throughput, C peers, map "
                                     "stages, gradient cost, scaling (JSON + figures)")
    add_vehicle_args(s)
    s.add_argument("--suite", default="rollout",
                   help="comma-separated: rollout,peers,map,grad,scaling,profile (default "
                        "rollout)")
    s.add_argument("--batch", type=int, nargs="+", default=[1, 64, 256],
                   help="rollout batch sizes (vehicles), e.g. 1 64 256 ... 65536")
    s.add_argument("--steps", type=int, default=2000, help="steps per rollout")
    s.add_argument("--repeat", type=int, default=2, help="timed calls (best of)")
    s.add_argument("--sharded", action="store_true", help="shard the batch over all devices")
    s.add_argument("--host-devices", type=int, default=None,
                   help="CPU with --sharded: XLA host devices (default: one per core)")
    s.add_argument("--out", default=None, help="folder for bench.json and the figures")
    g = s.add_argument_group("peers")
    g.add_argument("--peer-batch", type=int, default=64,
                   help="vehicles of the MJX and lockstep-C runs (default 64)")
    g.add_argument("--naive-steps", type=int, default=None,
                   help="steps of the naive C loop (default --steps)")
    g.add_argument("--check-steps", type=int, default=200,
                   help="steps of the C-vs-MJX trajectory check (0: none)")
    g = s.add_argument_group("map and gradient")
    g.add_argument("--map-grid", action="append", metavar="NAME=LO:HI:N",
                   help="map axes as hphjax sweep --grid (default dihedral_deg=-5:5:4)")
    g.add_argument("--map-set", action="append", default=[], metavar="PATH=VALUE",
                   help="overrides for the map/grad vehicle only, e.g. ground.enabled=false")
    g.add_argument("--map-batch", type=int, default=None, help="map cells per device step")
    g.add_argument("--map-floquet", action="store_true",
                   help="the map with the exact multipliers (orbit + monodromy stages)")
    g.add_argument("--id-forms", default=None,
                   help="identification batching: map (lax.map), vmap or map,vmap "
                        "(default: the sweep's, map on CPU, vmap on GPU)")
    g.add_argument("--no-end-to-end", action="store_true",
                   help="map: skip the sweep's own evaluate of the same cells (the stage "
                        "split only)")
    g.add_argument("--floquet-newton", type=int, default=8, help="Newton iterations")
    g.add_argument("--floquet-steps", type=int, default=None,
                   help="steps per period (default: the rotor period)")
    g.add_argument("--grad-cells", type=int, default=2, help="cells of the gradient suite")
    g.add_argument("--grad-params", default="dihedral_deg",
                   help="design parameters of the gradient (hphjax.vehicle.params names)")
    g = s.add_argument_group("scaling")
    g.add_argument("--elements", default="", help="elements per blade, e.g. 5,10,20")
    g.add_argument("--scale-steps", default="", help="steps, e.g. 500,1000,2000")
    g.add_argument("--scale-devices", default="", help="device counts, e.g. 1,2")
    g.add_argument("--scale-batch", type=int, default=64,
                   help="batch of the elements / steps / devices curves")
    g = s.add_argument_group("profile")
    g.add_argument("--profile-batch", type=int, default=32,
                   help="vehicles of the op profile of the step (one device, --steps up to "
                        "400)")
    s.set_defaults(run=f"{IMPL}:cmd_bench", flag_check=f"{IMPL}:check_bench_args",
                   flag_rules=BENCH_RULES)


def _suite(*names: str) -> Callable[[argparse.Namespace], bool]:
    return lambda a: any(n in [x.strip() for x in str(a.suite).split(",")] for n in names)


BENCH_RULES = (
    (("host_devices",), lambda a: a.sharded, "with --sharded"),
    (("peer_batch", "naive_steps", "check_steps"), _suite("peers"), "with --suite peers"),
    (("map_grid", "map_batch", "map_floquet", "id_forms", "no_end_to_end"), _suite("map"),
     "with --suite map"),
    (("map_set",), _suite("map", "grad"), "with --suite map or grad"),
    (("floquet_newton", "floquet_steps"),
     lambda a: _suite("grad")(a) or (_suite("map")(a) and a.map_floquet),
     "with --suite grad, or map with --map-floquet"),
    (("grad_cells", "grad_params"), _suite("grad"), "with --suite grad"),
    (("elements", "scale_steps", "scale_devices", "scale_batch"), _suite("scaling"),
     "with --suite scaling"),
    (("profile_batch",), _suite("profile"), "with --suite profile"),
)
"""Each suite's own flags (`hphjax.cli.check_flags_act`)."""
