"""``hphjax bench``: the benchmark suite (`hphjax_bench`), JSON + figures, device named.

    hphjax bench --preset gamera --float32 --batch 1024 8192            # rollout steps/s
    hphjax bench --suite rollout,peers,map,grad,scaling --batch 1 64 256 --steps 2000 \\
        --sharded --json --out runs/bench                                # bench.json + PNGs

Suites: ``rollout`` (throughput vs batch), ``peers`` (MJX vs MuJoCo C + numpy BEMT at
``--peer-batch``), ``map`` (a stability map, time by stage), ``grad`` (spectral-radius
gradient vs forward), ``scaling`` (cost vs batch, elements per blade, simulated time,
devices), ``profile`` (the step's time op by op, with the functions each op comes from).
On CPU ``--sharded`` splits the host into ``--host-devices`` XLA devices (default one per
core) and shards the batch over them.
"""

from __future__ import annotations

import sys

from hphjax.cli import add_vehicle_args, load_vehicle, progress, setup_jax
from hphjax.cli.sweep import _host_devices  # one home: the sweep's --host-devices
from hphjax.vehicle.errors import ConfigError

MAX_HOST_DEVICES = 1024


def vehicle_bytes(v, steps: int) -> int:
    """A lower bound of one vehicle's memory in a batched rollout of ``steps`` steps, B:
    its sampled trajectory and the per-element working arrays of one step."""
    elements = sum(r.n_blades * r.n_elements for r in v.rotors)
    samples = steps // v.sample_every + 1
    return 8 * (samples * (20 + 10 * v.n_rotors) + 64 * elements)


def check_batch_memory(args, v, devices) -> None:
    """One-line `ConfigError` for a batch flag whose rollout cannot fit in the memory of
    ``devices`` (host memory on CPU, the devices' own on GPU), before anything is built."""
    from hphjax.sweep.store import _gib, available_memory

    if devices[0].platform == "cpu":
        mem = available_memory()
    else:
        mem = sum((d.memory_stats() or {}).get("bytes_limit", 16 * 2**30) for d in devices)
    per = vehicle_bytes(v, args.steps)
    for flag, sizes in (("--batch", args.batch), ("--peer-batch", [args.peer_batch]),
                        ("--scale-batch", [args.scale_batch]),
                        ("--profile-batch", [args.profile_batch])):
        b = max(sizes)
        if b * per > mem:
            raise ConfigError(f"{flag}={b} is invalid: {b:,} vehicles of {args.steps} steps "
                              f"need at least {_gib(b * per)} ({per:,} B each), more than "
                              f"the {_gib(mem)} available: allowed at most "
                              f"{max(1, mem // per):,} here")


def _ints(text: str, flag: str) -> list[int]:
    try:
        out = [int(x) for x in str(text).split(",") if x.strip()]
    except ValueError:
        raise ConfigError(f"{flag}={text!r} is invalid: allowed comma-separated integers") \
            from None
    if any(x < 1 for x in out):
        raise ConfigError(f"{flag}={text!r} is invalid: allowed integers >= 1")
    return out


def check_bench_args(args) -> list[str]:
    """One-line `ConfigError` for a flag out of range (no JAX); returns the suites."""
    if args.host_devices is not None and not 1 <= args.host_devices <= MAX_HOST_DEVICES:
        raise ConfigError(f"--host-devices={args.host_devices} is invalid: allowed "
                          f"1..{MAX_HOST_DEVICES}")
    from hphjax_bench import SUITES

    suites = [s.strip() for s in args.suite.split(",") if s.strip()]
    bad = [s for s in suites if s not in SUITES]
    if bad or not suites:
        raise ConfigError(f"--suite={args.suite!r} is invalid: allowed a comma-separated "
                          f"subset of {','.join(SUITES)}")
    for flag, x, lo in (("--steps", args.steps, 1), ("--repeat", args.repeat, 1),
                        ("--peer-batch", args.peer_batch, 1),
                        ("--check-steps", args.check_steps, 0),
                        ("--grad-cells", args.grad_cells, 1),
                        ("--floquet-newton", args.floquet_newton, 0),
                        ("--scale-batch", args.scale_batch, 1),
                        ("--profile-batch", args.profile_batch, 1)):
        if x < lo:
            raise ConfigError(f"{flag}={x} is invalid: allowed >= {lo}")
    if any(b < 1 for b in args.batch):
        raise ConfigError(f"--batch={min(args.batch)} is invalid: allowed >= 1")
    return suites


def cmd_bench(args) -> dict:
    """The suite's numbers as one dict (``table``: the rollout rows, as before)."""
    suites = check_bench_args(args)
    elements = _ints(args.elements, "--elements") if args.elements else []
    step_list = _ints(args.scale_steps, "--scale-steps") if args.scale_steps else []
    dev_counts = _ints(args.scale_devices, "--scale-devices") if args.scale_devices else []
    v = load_vehicle(args)
    if ("map" in suites or "grad" in suites) and args.float32 and \
            (args.map_floquet or "grad" in suites):
        raise ConfigError("--float32 with the Floquet map or the grad suite: the orbit "
                          "solver needs float64 (drop --float32 or those suites)")
    if args.map_grid:
        from hphjax.cli.sweep import make_grid

        make_grid(args.map_grid)  # the text, one line
    mv = None
    if args.map_set:
        from hphjax.vehicle import config

        mv = config.vehicle_from_dict(config.apply_overrides(config.to_dict(v), args.map_set))
    _host_devices(args.host_devices if args.sharded else 1)
    setup_jax(not args.float32)
    import jax

    from hphjax import sweep
    from hphjax_bench import plots, suite
    devs = jax.local_devices() if args.sharded else jax.local_devices()[:1]
    check_batch_memory(args, v, devs)
    if args.out:
        from hphjax.io.results import check_out_dir

        check_out_dir(args.out)  # before any compute, after the checks
    analysis = sweep.Analysis(thumb_samples=0, floquet=args.map_floquet,
                              floquet_newton=args.floquet_newton,
                              floquet_steps=args.floquet_steps)
    res = suite.run_suite(
        v, suites, batches=args.batch, steps=args.steps, repeat=args.repeat, devices=devs,
        peer_batch=args.peer_batch, naive_steps=args.naive_steps,
        check_steps=args.check_steps, map_grid=args.map_grid or ["dihedral_deg=-5:5:4"],
        map_analysis=analysis, map_batch=args.map_batch,
        map_id_forms=args.id_forms.split(",") if args.id_forms else None,
        grad_cells=args.grad_cells, grad_params=args.grad_params,
        grad_newton=args.floquet_newton, grad_steps=args.floquet_steps,
        elements=elements, step_list=step_list, device_counts=dev_counts,
        scale_batch=args.scale_batch, map_vehicle=mv, map_end_to_end=not args.no_end_to_end,
        profile_batch=args.profile_batch, progress=progress)
    res["argv"] = sys.argv[1:]
    # the rollout table at the top level, as `hphjax bench` printed it before the suite
    if "rollout" in res:
        res["table"] = res["rollout"]["table"]
    info = res["device"]
    # "device" a string, as `hphjax bench` printed it before the suite (report_text.bench)
    res = {**res, "device": info["device"], "device_info": info,
           "device_count": info["device_count"]}
    if args.out:
        from pathlib import Path

        from hphjax.io.results import dumps

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        files = [str(p) for p in plots.plot_suite({**res, "device": info}, out)]
        res["files"] = [str(out / "bench.json"), *files]
        (out / "bench.json").write_text(dumps(res, indent=1))
    return res


def register(sub) -> None:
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
    s.set_defaults(func=cmd_bench, flag_check=check_bench_args, flag_rules=BENCH_RULES)


def _suite(*names: str):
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
