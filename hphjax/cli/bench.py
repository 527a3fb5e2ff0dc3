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
from pathlib import Path
from typing import TYPE_CHECKING

import jax

from hphjax import sweep
from hphjax.cli.compute import setup_jax
from hphjax.cli.options import load_vehicle, progress
from hphjax.cli.sweep import make_grid  # the sweep's --grid
from hphjax.io.results import check_out_dir, dumps
from hphjax.model.api import split_host_devices
from hphjax.sweep.capacity import format_gib
from hphjax.sweep.store import available_memory
from hphjax.vehicle import config
from hphjax.vehicle.errors import ConfigError
from hphjax_bench import SUITES, plots, suite

if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence

    from hphjax.vehicle.schema import Vehicle

MAX_HOST_DEVICES = 1024


def vehicle_bytes(v: Vehicle, steps: int) -> int:
    """A lower bound of one vehicle's memory in a batched rollout of ``steps`` steps, B:
    its sampled trajectory and the per-element working arrays of one step."""
    elements = sum(r.n_blades * r.n_elements for r in v.rotors)
    samples = steps // v.sample_every + 1
    return 8 * (samples * (20 + 10 * v.n_rotors) + 64 * elements)


def check_batch_memory(args: argparse.Namespace, v: Vehicle, devices: Sequence[jax.Device]
                       ) -> None:
    """One-line `ConfigError` for a batch flag whose rollout cannot fit in the memory of
    ``devices`` (host memory on CPU, the devices' own on GPU), before anything is built."""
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
                              f"need at least {format_gib(b * per)} ({per:,} B each), more than "
                              f"the {format_gib(mem)} available: allowed at most "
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


def check_bench_args(args: argparse.Namespace) -> list[str]:
    """One-line `ConfigError` for a flag out of range (no JAX); returns the suites."""
    if args.host_devices is not None and not 1 <= args.host_devices <= MAX_HOST_DEVICES:
        raise ConfigError(f"--host-devices={args.host_devices} is invalid: allowed "
                          f"1..{MAX_HOST_DEVICES}")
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


def cmd_bench(args: argparse.Namespace) -> dict:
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
        make_grid(args.map_grid)  # the text, one line
    mv = None
    if args.map_set:
        mv = config.vehicle_from_dict(config.apply_overrides(config.to_dict(v), args.map_set))
    split_host_devices(args.host_devices if args.sharded else 1)
    setup_jax(not args.float32)
    devs = jax.local_devices() if args.sharded else jax.local_devices()[:1]
    check_batch_memory(args, v, devs)
    if args.out:
        check_out_dir(args.out)  # before any compute, after the checks
    floquet = sweep.FloquetOptions(newton=args.floquet_newton, steps=args.floquet_steps) \
        if args.map_floquet else None
    analysis = sweep.Analysis(thumb_samples=0, floquet=floquet)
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
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        files = [str(p) for p in plots.plot_suite({**res, "device": info}, out)]
        res["files"] = [str(out / "bench.json"), *files]
        (out / "bench.json").write_text(dumps(res, indent=1))
    return res
