"""Running a sweep: chunks evaluated into the store, resume, multi-process (jax.distributed).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import numpy as np

from hphjax.analysis.verdicts import FLOQUET_VERDICT, STATUS
from hphjax.io import results as results_lib
from hphjax.io.results import dumps
from hphjax.model import design as design_lib
from hphjax.model import rollout
from hphjax.model.precision import require_float64
from hphjax.sweep.dataset import finish
from hphjax.sweep.evaluate import MIN_BATCH, cell_bytes, default_batch, make_evaluator
from hphjax.sweep.grid import Grid, validate
from hphjax.sweep.options import Analysis
from hphjax.sweep.store import (
    FORMAT,
    MANIFEST,
    SweepResult,
    check_capacity,
    check_out,
    chunk_path,
    claim_path,
    create_exclusive,
    ensure_arrays,
    group_attrs,
    manifest_key,
    read_manifest,
    release,
    remove_leftovers,
    remove_orphans,
    remove_stale_claims,
    store_hash,
    try_claim,
    usable_chunk,
    write_chunk,
)
from hphjax.vehicle import config as config_lib
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    from hphjax.sweep.evaluate import Evaluator
    from hphjax.vehicle.schema import Vehicle

log = logging.getLogger(__name__)


def _process_info() -> tuple[int, int]:
    return jax.process_index(), jax.process_count()


def _check_layout(batch: object, chunk_size: object) -> None:
    for name, x, lo in (("batch", batch, MIN_BATCH), ("chunk_size", chunk_size, 1)):
        if x is not None and (not isinstance(x, (int, np.integer)) or isinstance(x, bool)
                              or x < lo):
            raise ConfigError(f"{name}={x!r} is invalid: allowed an integer >= {lo}"
                              + (" (a multiple of batch)" if name == "chunk_size" else ""))


def run_sweep(v: Vehicle, grid: Grid, out: str | Path,
              analysis: Analysis = Analysis(),  # noqa: B008
              *, batch: int | None = None, chunk_size: int | None = None, resume: bool = False,
              sim: rollout.Simulator | None = None,
              progress: Callable[[dict], None] | None = None,
              devices: Sequence[jax.Device] | None = None,
              fused: bool | None = None, run_meta: dict | None = None,
              wait_timeout: float = 24 * 3600.0) -> SweepResult:
    """Run (or resume) a sweep into ``out`` and return the assembled results.

    Args:
      v: the vehicle (`hphjax.vehicle.schema.Vehicle`). Needs float64 (`hphjax.configure`).
      grid: the cells (`make_grid`); validated before anything is built or compiled.
      out: folder of the sweep's zarr store (`hphjax.sweep.store`).
      analysis: the per-cell options (part of the manifest).
      batch: cells per device per step (default `default_batch`; part of the manifest,
        because the vmap width sets the round-off of every cell).
      chunk_size: cells per chunk (the unit of work and of resume), a multiple of ``batch``
        (default: batch x all devices).
      resume: continue a sweep in ``out`` (the manifest must match these arguments).
        Another run of the same sweep on ``out`` (started with ``resume``, or at the same
        time) shares the chunks: each is computed once, by the run that claims it.
      sim: a prebuilt `Simulator` of ``v`` (else built here).
      progress: called after each chunk with a dict (cells done, cells/s, ETA, ...).
      devices: the local devices to shard over (default all local devices).
      run_meta: extra JSON metadata (e.g. the CLI command line).
      wait_timeout: s to wait for chunks claimed by other live processes (and, with
        several processes, for the manifest and their chunks).

    Raises:
      ConfigError: a grid value or option out of range, a store that would not fit the
        disk or memory, an inconsistent store, ... (one line).
    """
    out = Path(out)
    _check_layout(batch, chunk_size)
    validate(grid, v, analysis)  # before any compute or file
    require_float64("run_sweep", "the N4SID identification of every cell")
    check_out(out)
    pid, nproc = _process_info()
    manifest_path = out / MANIFEST
    if (out / "manifest.json").exists():
        raise ConfigError(f"{out} holds a sweep in the earlier .npz format (manifest.json, "
                          "chunks/*.npz): choose another --out")
    if manifest_path.exists() and not resume and pid == 0:
        raise ConfigError(f"{out} already holds a sweep: pass --resume to continue it or "
                          "choose another --out")
    if resume and manifest_path.exists():  # the stored layout unless given explicitly
        old = read_manifest(manifest_path)
        batch = old.get("batch") if batch is None else batch
        chunk_size = old.get("chunk_size") if chunk_size is None else chunk_size
    if nproc > 1:  # keep every array of this process on its own devices
        with jax.default_device(jax.local_devices()[0]):
            return _run(v, grid, out, analysis, batch, chunk_size, resume, sim, progress,
                        devices, fused, run_meta, wait_timeout, manifest_path, pid, nproc)
    return _run(v, grid, out, analysis, batch, chunk_size, resume, sim, progress, devices,
                fused, run_meta, wait_timeout, manifest_path, pid, nproc)


def _layout(sim: rollout.Simulator, grid: Grid, analysis: Analysis, batch: int | None,
            chunk_size: int | None, devices: Sequence[jax.Device] | None, fused: bool | None,
            nproc: int) -> tuple:
    """The evaluator on this process's devices and the chunk size: ``(ev, chunk_size)``."""
    local = tuple(jax.local_devices() if devices is None else devices)
    n_global_dev = jax.device_count() if devices is None else len(local) * nproc
    if batch is None:  # sized to memory, and no more than the grid needs
        batch = max(MIN_BATCH, min(default_batch(sim, analysis, local),
                                   -(-grid.n_cells // n_global_dev)))
    ev = make_evaluator(sim, grid, analysis, batch=batch, devices=local, fused=fused)
    if chunk_size is None:
        chunk_size = ev.batch * n_global_dev
        chunk_size = min(chunk_size, -(-grid.n_cells // ev.batch) * ev.batch)
    if chunk_size % ev.batch:
        raise ConfigError(f"chunk_size={chunk_size} is invalid: allowed a multiple of "
                          f"batch={ev.batch}")
    return ev, chunk_size


def _new_manifest(v: Vehicle, sim: rollout.Simulator, grid: Grid, analysis: Analysis,
                  ev: Evaluator, chunk_size: int, fields: dict[str, dict[str, Any]],
                  run_meta: dict | None) -> dict:
    """The manifest of this sweep's arguments and layout, with its ``store_hash``."""
    n_cells = grid.n_cells
    manifest = {
        "format": FORMAT, "grid": grid.to_dict(), "vehicle": config_lib.to_dict(v),
        "analysis": analysis.to_dict(), "batch": ev.batch, "chunk_size": int(chunk_size),
        "n_cells": n_cells, "n_chunks": -(-n_cells // chunk_size),
        "dtype": str(ev.base.height.dtype),
        "fields": fields,
        "status_codes": {str(k): s for k, s in STATUS.items()},
        "floquet_verdict_codes": {str(k): s for k, s in FLOQUET_VERDICT.items()},
        "floquet_steps": ev.steps_fl, "dt_sample": ev.dt_sample,
        "thumb_time": (ev.thumb_idx * ev.dt_sample).tolist(),
        "identification": {"inputs": [f"torque[{r}] ({sim.vehicle.rotors[r].name})"
                                      for r in ev.input_rotors],
                           "outputs": ["u", "v", "w", "x", "y", "z", "p", "q", "r"],
                           "window_samples": [ev.window.start, ev.window.stop]},
        "versions": results_lib.versions(), "git_revision": results_lib.git_revision(),
        "run": run_meta or {},
    }
    manifest["store_hash"] = store_hash(manifest)
    return manifest


def _arguments(m: dict) -> dict:
    """The manifest's key (`hphjax.sweep.store.manifest_key`), its analysis options in
    today's nested form (a store written before the options nested holds them flat:
    `Analysis.from_dict`)."""
    key = manifest_key(m)
    try:
        key["analysis"] = json.loads(dumps(Analysis.from_dict(key["analysis"]).to_dict()))
    except (TypeError, AttributeError, ConfigError):
        pass  # options of no known form: compared as stored (and then differ)
    return key


def _adopt_manifest(out: Path, old: dict, manifest: dict) -> dict:
    """The stored manifest ``old`` if it has this sweep's arguments; else `ConfigError`."""
    a, b = _arguments(old), _arguments(manifest)
    diff = [k for k in a if a[k] != b[k]]
    if diff:
        raise ConfigError(f"{out} holds a sweep with different arguments "
                          f"({', '.join(diff)} differ): re-run with the same "
                          "arguments or choose another --out")
    if old.get("git_revision") != manifest["git_revision"] or \
            old.get("versions") != manifest["versions"]:
        log.info("note: resuming a sweep started with another code revision or "
                 "package versions")
    return old


def _open_manifest(out: Path, manifest: dict, manifest_path: Path, pid: int,
                   wait_timeout: float) -> tuple[dict, bool]:
    """Create the store's manifest (process 0) or read the one there: ``(manifest,
    resumed)``; the stored one where it has the same arguments."""
    resumed = False
    if pid == 0:
        old = read_manifest(manifest_path) if manifest_path.exists() else None
        if old is None:
            orphans = remove_orphans(out)
            if orphans:  # of an unknown sweep: never reused
                log.info("note: %d chunk file(s) in %s have no manifest: not reused (removed; "
                         "every chunk is computed)", orphans, out / "chunks")
            text = dumps({"zarr_format": 3, "node_type": "group",
                          "attributes": group_attrs(manifest)}, indent=2)  # strict JSON
            if not create_exclusive(manifest_path, text.encode()):
                old = read_manifest(manifest_path)  # another run created it just now
        if old is not None:
            manifest = _adopt_manifest(out, old, manifest)
            resumed = True
        remove_leftovers(out)  # temporary files of killed runs
        remove_stale_claims(out)
    else:
        _wait_for([manifest_path], wait_timeout, "the manifest of process 0")
        old = read_manifest(manifest_path)
        if _arguments(old) != _arguments(manifest):
            raise ConfigError(f"process {pid}: the sweep in {out} has different arguments")
    return manifest, resumed


@dataclasses.dataclass
class _ChunkLoop:
    """This process's chunks of a sweep: computed, or collected from other runs, with the
    counters of its progress reports."""

    ev: Any
    out: Path
    manifest: dict
    digest: str
    arrays: Any
    values: np.ndarray
    chunk_size: int
    n_cells: int
    todo: list[int]
    progress: Callable[[dict], None] | None
    wait_timeout: float
    my_cells: int
    done_cells: int
    t0: float = dataclasses.field(default_factory=time.perf_counter)
    computed: int = 0
    n_done: int = 0
    compile_s: float | None = None

    def size(self, k: int) -> int:
        """The cells of chunk ``k``."""
        return min(self.chunk_size, self.n_cells - k * self.chunk_size)

    def report(self, k: int, by_other: bool) -> None:
        """Count chunk ``k`` done and report it to ``progress``."""
        self.done_cells += self.size(k)
        self.n_done += 1
        el = time.perf_counter() - self.t0
        rate = self.computed / el if el > 0 and self.computed else float("nan")
        if self.progress:
            self.progress({"event": "chunk", "chunk": k, "chunks_done": self.n_done,
                           "chunks_todo": len(self.todo), "cells_done": self.done_cells,
                           "cells_total": self.my_cells, "cells_per_s": rate,
                           "eta_s": ((self.my_cells - self.done_cells) / rate if rate > 0
                                     else float("nan")),
                           "elapsed_s": el, "first_chunk_s": self.compile_s,
                           "by_other": by_other})

    def finished(self, k: int) -> bool:
        """Whether chunk ``k`` is in the store, complete and of this sweep."""
        return chunk_path(self.out, k).exists() and usable_chunk(
            self.out, k, self.manifest, self.digest, self.arrays)

    def compute(self, k: int) -> int:
        """Evaluate chunk ``k`` and write it into the store; returns its cells."""
        lo, hi = k * self.chunk_size, min(self.n_cells, (k + 1) * self.chunk_size)
        tc = time.perf_counter()
        # compile / per-step events go to callbacks that ask for them (the CLI's bar)
        detail = self.progress if getattr(self.progress, "wants_detail", False) else None
        n_todo = len(self.todo)
        res = self.ev.evaluate(self.values[lo:hi], progress=(
            None if detail is None else
            lambda e, k=k, f=detail: f({**e, "chunk": k, "chunks_todo": n_todo})))
        if self.compile_s is None:
            self.compile_s = time.perf_counter() - tc
        write_chunk(self.out, k, self.manifest, self.arrays, res, self.digest)
        return hi - lo

    def claim_pass(self, pending: list[int], throttle: float) -> tuple[bool, dict]:
        """One pass over ``pending``: collect the chunks other runs finished, compute those
        this run claims; returns (any progress, the holders of the others' claims)."""
        progressed = False
        holders = {}
        for k in list(pending):
            if self.finished(k):
                pending.remove(k)  # finished by another run on this --out
                self.report(k, True)
                progressed = True
                continue
            claim, who = try_claim(self.out, k)
            if claim is None:
                holders[k] = who
                continue
            try:
                if self.finished(k):
                    pending.remove(k)  # finished just before this claim
                    self.report(k, True)
                    progressed = True
                    continue
                n = self.compute(k)
            finally:
                release(claim)
            if throttle:  # HPHJAX_SWEEP_THROTTLE_S: slow a sweep down (demos, kill tests)
                time.sleep(throttle)
            self.computed += n
            pending.remove(k)
            self.report(k, False)
            progressed = True
        return progressed, holders

    def wait(self, holders: dict, waiting_since: float | None) -> float:
        """Note a wait for the chunks ``holders`` hold; `ConfigError` past ``wait_timeout``.
        Returns the time the wait began."""
        if waiting_since is None:
            waiting_since = time.monotonic()
            ks = sorted(holders)
            log.info("waiting for %d chunk(s) claimed by other runs on %s (chunk %d: %s)",
                     len(ks), self.out, ks[0], holders[ks[0]])
            if self.progress:
                self.progress({"event": "waiting", "chunks": ks, "holders": dict(holders)})
        elif time.monotonic() - waiting_since > self.wait_timeout:
            ks = sorted(holders)
            raise ConfigError(f"timed out after {self.wait_timeout:.0f} s waiting for "
                              f"{len(ks)} chunk(s) claimed by other runs (chunk {ks[0]}: "
                              f"{holders[ks[0]]}); remove {claim_path(self.out, ks[0])} if "
                              "that run is gone")
        return waiting_since

    def run(self) -> None:
        """Work through ``todo`` until every chunk is in the store."""
        throttle = float(os.environ.get("HPHJAX_SWEEP_THROTTLE_S", "0") or 0)
        pending = list(self.todo)
        waiting_since = None
        while pending:
            progressed, holders = self.claim_pass(pending, throttle)
            if not pending or progressed:
                waiting_since = None
                continue
            waiting_since = self.wait(holders, waiting_since)
            time.sleep(0.2)


def _run(v: Vehicle, grid: Grid, out: Path, analysis: Analysis, batch: int | None,
         chunk_size: int | None, resume: bool, sim: rollout.Simulator | None,
         progress: Callable[[dict], None] | None, devices: Sequence[jax.Device] | None,
         fused: bool | None, run_meta: dict | None, wait_timeout: float, manifest_path: Path,
         pid: int, nproc: int) -> SweepResult:
    """`run` once the arguments are checked (on this process's default device)."""
    if sim is None:
        sim = rollout.make_simulator(v)
    if nproc > 1:
        sim = _localise(sim)
    ev, chunk_size = _layout(sim, grid, analysis, batch, chunk_size, devices, fused, nproc)
    n_cells = grid.n_cells
    n_chunks = -(-n_cells // chunk_size)
    shapes = ev.result_shapes()
    fields = {k: {"shape": list(s), "dtype": t} for k, (s, t) in shapes.items()}
    cpu = ev.devices[0].platform == "cpu"  # (a GPU step lives in device memory)
    check_capacity(out, n_cells, len(grid.names), int(chunk_size), fields,
                   ev.step_cells, cell_bytes(sim, analysis) if cpu else 0)
    manifest = _new_manifest(v, sim, grid, analysis, ev, chunk_size, fields, run_meta)
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    manifest, resumed = _open_manifest(out, manifest, manifest_path, pid, wait_timeout)
    arrays = ensure_arrays(out, manifest)
    digest = store_hash(manifest)

    def size(k: int) -> int:
        return min(chunk_size, n_cells - k * chunk_size)

    mine = [k for k in range(n_chunks) if k % nproc == pid]
    todo = [k for k in mine if not usable_chunk(out, k, manifest, digest, arrays)]
    done_cells = sum(size(k) for k in mine if k not in todo)
    my_cells = sum(size(k) for k in mine)
    values = grid.cell_values()
    loop = _ChunkLoop(ev=ev, out=out, manifest=manifest, digest=digest, arrays=arrays,
                      values=values, chunk_size=chunk_size, n_cells=n_cells, todo=todo,
                      progress=progress, wait_timeout=wait_timeout, my_cells=my_cells,
                      done_cells=done_cells)
    info = {"event": "start", "chunks_total": len(mine), "chunks_todo": len(todo),
            "cells_total": my_cells, "cells_done": done_cells, "process": pid,
            "devices": len(ev.devices), "batch": ev.batch, "chunk_size": chunk_size}
    if progress:
        progress(info)
    loop.run()
    wall = time.perf_counter() - loop.t0
    if pid != 0:
        return SweepResult({}, manifest, None)
    _wait_for([chunk_path(out, k) for k in range(n_chunks)], wait_timeout,
              "the chunks of the other processes")
    timing = {"wall_s": wall, "cells_computed": loop.computed,
              "first_chunk_s_incl_compile": loop.compile_s,
              "cells_per_s": loop.computed / wall if wall > 0 and loop.computed else None,
              "processes": nproc, "local_devices": len(ev.devices),
              "device": describe_device(ev.devices[0]), "resumed": resumed}
    return finish(out, timing=timing)


def _localise(sim: rollout.Simulator) -> rollout.Simulator:
    """The simulator with its mjx.Model on this process's first device (``mjx.put_model``
    picks global device 0, which another process cannot address)."""
    dev = jax.local_devices()[0]
    leaves = [x for x in jax.tree.leaves(sim.built.mjx_model) if isinstance(x, jax.Array)]
    if all(x.is_fully_addressable for x in leaves):
        return sim
    mx = design_lib.put_model(sim.built.mj_model, sim.index, device=dev)
    return dataclasses.replace(sim, built=dataclasses.replace(sim.built, mjx_model=mx))


def _wait_for(paths: list[Path], timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not all(p.exists() for p in paths):
        if time.monotonic() - t0 > timeout:
            missing = [p.name for p in paths if not p.exists()]
            raise ConfigError(f"timed out after {timeout:.0f} s waiting for {what} "
                              f"({len(missing)} missing, e.g. {missing[0]})")
        time.sleep(0.2)


def describe_device(dev: jax.Device) -> str:
    kind = getattr(dev, "device_kind", "") or ""
    return f"{dev.platform}:{kind}".rstrip(":")

