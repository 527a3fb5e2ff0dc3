"""``hphjax sweep`` (stability maps), ``hphjax plot DIR`` and ``hphjax bench``.

    hphjax sweep --preset gamera --grid dihedral_deg=-5:5:11 --set initial.roll_deg=5 \\
        --set ground.enabled=false --out runs/dihedral [--floquet] [--resume] [--json]
    hphjax plot runs/dihedral
    hphjax bench --preset gamera --batch 1 64 256 [--sharded]

On CPU the sweep and the benchmark split the host into ``--host-devices`` XLA devices
(default: one per core) and shard the batch over them: XLA runs one vmapped computation
mostly on one core, so this is how both cores of a laptop get used.
"""

from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import jax
import numpy as np

from hphjax import sweep
from hphjax.analysis.verdicts import DIVERGED, STATUS
from hphjax.cli.compute import setup_jax
from hphjax.cli.options import (
    EXCITATION_FLAGS,
    EXIT_DIVERGED,
    Outcome,
    check_interrupt,
    excitation_fields,
    flag_error,
    load_vehicle,
    progress,
)
from hphjax.io import plots_sweep
from hphjax.io.progress import ProgressBar
from hphjax.io.results import check_out_dir
from hphjax.model.api import split_host_devices
from hphjax.sweep import MIN_BATCH, store
from hphjax.vehicle.assignments import split_assignment
from hphjax.vehicle.checks import ensure as need
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import argparse
    from typing import Any


def _distributed(args: argparse.Namespace) -> None:
    if getattr(args, "coordinator", None):
        jax.distributed.initialize(coordinator_address=args.coordinator,
                                   num_processes=args.num_processes, process_id=args.process_id)


def analysis_from_args(args: argparse.Namespace) -> sweep.Analysis:
    """The `hphjax.sweep.Analysis` of the sweep command's flags (`_FLAGS`: option path ->
    flag)."""
    values = {"order": args.order, "t_start": args.t_start, "t_stop": args.t_stop,
              "thumb_samples": args.thumbs, "id_repeats": args.id_repeats,
              **excitation_fields(args)}
    if args.floquet:
        values.update({"floquet": "true", "floquet.settle": args.floquet_settle,
                       "floquet.steps": args.floquet_steps,
                       "floquet.newton": args.floquet_newton,
                       "floquet.start_height": args.floquet_start_height})
    an = sweep.Analysis().with_values(values)
    try:
        return an.with_values(getattr(args, "analysis", []))
    except ConfigError as err:
        raise ConfigError(f"--analysis: {err}") from None


def _flags(args: argparse.Namespace) -> dict[str, str]:
    """The flag that set each option path (`_FLAGS`; ``--analysis`` for its paths)."""
    given = {split_assignment(s, "--analysis", "PATH=VALUE")[0]
             for s in getattr(args, "analysis", [])}
    return {**_FLAGS, **dict.fromkeys(given, "--analysis")}


_FLAGS = {"order": "--order", "t_start": "--t-start", "t_stop": "--t-stop",
          "thumb_samples": "--thumbs", "floquet.settle": "--floquet-settle",
          "floquet.steps": "--floquet-steps", "floquet.newton": "--floquet-newton",
          "floquet.start_height": "--floquet-start-height", "id_repeats": "--id-repeats",
          **EXCITATION_FLAGS}
"""CLI flag of each Analysis option path, for the one-line errors."""
MAX_HOST_DEVICES = 1024


def check_sweep_args(args: argparse.Namespace) -> None:
    """One-line `ConfigError` for a layout / device / process flag out of range (nothing
    computed)."""
    if args.batch is not None:
        need(args.batch >= MIN_BATCH, "--batch", args.batch, f">= {MIN_BATCH} cells per device")
    if args.chunk is not None:
        need(args.chunk >= 1, "--chunk", args.chunk, ">= 1 cells (a multiple of --batch)")
        if args.batch is not None:
            need(args.chunk % args.batch == 0, "--chunk", args.chunk,
                 f"a multiple of --batch={args.batch}")
    if args.host_devices is not None:
        need(1 <= args.host_devices <= MAX_HOST_DEVICES, "--host-devices", args.host_devices,
             f"1..{MAX_HOST_DEVICES}")
    if args.samples is not None:
        need(args.samples >= 1, "--samples", args.samples, ">= 1")
    if args.coordinator is not None:
        host, _, port = args.coordinator.rpartition(":")
        need(bool(host.strip("[]").strip()) and port.isdigit() and 1 <= int(port) <= 65535,
             "--coordinator", args.coordinator, "HOST:PORT with a port 1..65535")
        n = args.num_processes
        need(n is not None and n >= 1, "--num-processes", n, ">= 1 with --coordinator")
        i = args.process_id
        need(i is not None and 0 <= i < n, "--process-id", i, f"0..{n - 1}")


def make_grid(specs: list[str], **kw: Any) -> sweep.Grid:
    """`hphjax.sweep.make_grid` with numpy's warnings about the text's numbers (inf, nan)
    silenced: its one-line `ConfigError` says what is wrong."""
    with warnings.catch_warnings(), np_errstate():
        warnings.simplefilter("ignore", RuntimeWarning)
        return sweep.make_grid(specs, **kw)


def np_errstate() -> np.errstate:
    return np.errstate(all="ignore")


def cmd_sweep(args: argparse.Namespace) -> dict:
    check_sweep_args(args)
    sweep.check_out(args.out)
    v = load_vehicle(args)
    grid = make_grid(args.grid or [], sampling=args.sampling, n_samples=args.samples,
                     seed=0 if args.seed is None else args.seed)
    store.claim_policy(force=args.force_claims)
    analysis = analysis_from_args(args)
    try:  # the grid and the options (check_analysis): one-line error before JAX starts
        sweep.validate(grid, v, analysis)
    except ConfigError as err:  # an option's error names its flag too
        raise flag_error(err, _flags(args)) from None
    split_host_devices(args.host_devices)
    # a multi-process sweep starts the backend in jax.distributed.initialize
    setup_jax(not args.float32, start_backend=not getattr(args, "coordinator", None))
    _distributed(args)
    t0 = time.perf_counter()
    progress(f"{v.name}: {grid.n_cells} cells {dict(zip(grid.dims, grid.shape))}, "
             f"{v.n_steps} steps each; {jax.local_device_count()} local "
             f"{jax.devices()[0].platform} device(s), building ...")
    res = sweep.run_sweep(v, grid, args.out, analysis, batch=args.batch, chunk_size=args.chunk,
                          resume=args.resume, progress=ProgressBar(check=check_interrupt),
                          run_meta={"argv": sys.argv[1:], "preset": args.preset,
                                    "config": args.config, "overrides": list(args.set)})
    if jax.process_index() != 0:
        return {"process": jax.process_index(), "done": True}
    out = sweep.summary(res)
    out["total_s"] = time.perf_counter() - t0
    if not args.no_plot:
        out["figures"] = [str(p) for p in plots_sweep.plot_sweep(args.out, res.arrays,
                                                                 res.meta)]
    check_all_diverged(out)
    return out


def check_all_diverged(out: dict) -> None:
    """`Outcome` (exit `EXIT_DIVERGED`, the summary printed as a success's) when every cell of
    the sweep diverged: nothing in the store to read a verdict from."""
    n = int(out.get("n_cells") or 0)
    if n and (out.get("status") or {}).get(STATUS[DIVERGED], 0) == n:
        raise Outcome(EXIT_DIVERGED, f"every cell of the sweep diverged ({n} of {n}: "
                                     "non-finite or runaway state); the store is written", out)


def cmd_plot(args: argparse.Namespace) -> dict:
    if not Path(args.dir).is_dir():
        raise ConfigError(f"DIR={args.dir!r} is invalid: allowed a sweep's --out folder")
    res = sweep.load(args.dir)
    cells = None
    if args.cells:
        try:
            cells = [int(c) for c in args.cells.split(",")]
        except ValueError:
            raise ConfigError(f"--cells={args.cells!r} is invalid: allowed comma-separated "
                              "flat cell indices") from None
        bad = [c for c in cells if not 0 <= c < res.meta["n_cells"]]
        if bad:
            raise ConfigError(f"--cells {bad[0]} is invalid: allowed 0..{res.meta['n_cells'] - 1}")
    out = check_out_dir(args.out or args.dir)  # a file, a read-only place: one line
    files = plots_sweep.plot_sweep(out, res.arrays, res.meta, cells=cells)
    return {"figures": [str(f) for f in files], **sweep.summary(res)}
