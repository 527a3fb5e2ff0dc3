"""Stability maps: vectorised parameter sweeps, chunked, sharded, resumable.

One subpackage, split by concern:

- `hphjax.sweep.grid`: the named parameters (``PARAMETERS``), axes, grids, validation and
  the map from swept values to a `Design`;
- `hphjax.sweep.options`: the per-cell analysis options (`Analysis`, nesting `FloquetOptions`,
  the designed `Excitation` and its `IdentifyOptions`; `check_analysis`);
- `hphjax.sweep.evaluate`: the compiled stages (`Evaluator`, `make_evaluator`, memory
  sizing);
- `hphjax.sweep.store`: the store on disk, a zarr (v3) group (manifest, arrays, chunk
  markers: nothing compiled), with its parts `hphjax.sweep.files` (exclusive temporaries,
  atomic publishing), `hphjax.sweep.claims` (chunk claims), `hphjax.sweep.capacity`
  (``--out``, memory and disk checks) and `hphjax.sweep.report` (`SweepResult`, `summary`);
- `hphjax.sweep.dataset`: the store read back (`load_sweep`: an `xarray.Dataset`; `load`:
  numpy arrays + metadata; `to_netcdf`);
- `hphjax.sweep.run`: `run_sweep` (chunks -> store, resume, multi-process).

The user's names (``__all__``) are re-exported here: ``from hphjax import sweep;
sweep.run_sweep(...)``; the modules' other public helpers are imported from their module.

A sweep evaluates one compiled function over a grid of designs. Each cell is

    simulate (traced design values) -> the thesis's u/y data -> N4SID (static order)
    -> eigenvalues of A -> verdict + figures of merit   [+ exact Floquet multipliers]

Data flow::

    Grid (named axes, user units) --validate--> cell values (n_cells, P)
    --chunk of `chunk_size` cells, padded--> device steps of `batch` cells per device
    --stage 1: shard_map over a 1-D mesh ('batch') of the local devices:
               vmap(rollout) -> window, figures of merit, thumbnails [+ Floquet]
    --stage 2: identification + eigenvalues (one device on CPU; fused into stage 1 on GPU)
    --> the zarr chunks of every field's array in OUT, then OUT/chunks/chunk_NNNNN.done
    --> `load` (numpy arrays + metadata) or `load_sweep` (xarray.Dataset)

Numbers do not depend on the number of devices: the per-device batch (``batch``) is part of
the sweep's arguments and every cell sits in the same vmap lane whatever the device count,
so a sharded run computes bit for bit the trajectories of an unsharded one. The
identification runs as one single-device program for the same reason: its result is
sensitive to round-off at the 1e-3 level (the data are smooth and nearly rank-deficient),
and programs compiled for a multi-device mesh fuse differently. On CPU the stage-2 split also
avoids a jaxlib hang: batched LAPACK calls (``ParallelBatchMap``) inside a program that
runs on several forced host devices at once deadlock the intra-op thread pool, so on CPU
every LAPACK call in a sharded program is unbatched (``lax.map``).

Multi-host: when ``jax.process_count() > 1`` (the user called ``jax.distributed.initialize``),
process p evaluates chunks k with k % P == p on its own devices and writes them into the
shared OUT store; process 0 writes the manifest and, once every chunk is done, the run's
timing into the group's attributes.

Per-cell status (``STATUS``, from `hphjax.analysis.verdicts`): ok, diverged (NaN/inf or runaway
speed/rate), left the 10 m box (the Sikorsky box, centred on the start), not identified
(N4SID returned NaN). A bad cell
stays in its own vmap lane: its NaNs are replaced before identification and never reach
another cell.
"""

from __future__ import annotations

from hphjax.analysis.verdicts import DIVERGED, FLOQUET_VERDICT, LEFT_BOX, NOT_IDENTIFIED, OK, STATUS
from hphjax.sweep.dataset import finish, load, load_sweep, to_netcdf
from hphjax.sweep.evaluate import MIN_BATCH, Evaluator, cell_bytes, default_batch, make_evaluator
from hphjax.sweep.grid import PARAMETERS, Axis, Grid, make_grid, parse_axis, validate
from hphjax.sweep.options import Analysis, FloquetOptions, check_analysis, option_paths
from hphjax.sweep.run import describe_device, run_sweep
from hphjax.sweep.store import (
    FORMAT,
    STORE_HASH,
    UNITS,
    SweepResult,
    check_capacity,
    check_chunk,
    check_out,
    chunk_files,
    chunk_path,
    claim_path,
    read_manifest,
    store_hash,
    summary,
)

__all__ = [
    "PARAMETERS", "Axis", "Grid", "make_grid", "parse_axis", "validate",
    "DIVERGED", "FLOQUET_VERDICT", "LEFT_BOX", "MIN_BATCH", "NOT_IDENTIFIED", "OK", "STATUS",
    "Analysis", "Evaluator", "FloquetOptions", "cell_bytes", "check_analysis", "default_batch",
    "make_evaluator", "option_paths",
    "FORMAT", "STORE_HASH", "UNITS", "SweepResult", "check_capacity", "check_chunk",
    "check_out", "chunk_files", "chunk_path", "claim_path", "finish", "load", "load_sweep",
    "read_manifest", "store_hash", "summary", "to_netcdf",
    "describe_device", "run_sweep",
]
