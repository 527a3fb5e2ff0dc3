"""Convenience entry points of the public API: a simulator from a preset or file, and a
compiled rollout per simulator (the CLI's ``simulate`` in one call)."""

from __future__ import annotations

import logging
import os
import weakref
from collections.abc import Callable, Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from hphjax.model.design import Design
from hphjax.model.rollout import Simulator, Trajectory, make_simulator
from hphjax.vehicle import config

log = logging.getLogger(__name__)


def split_host_devices(n: int | None) -> None:
    """Split the CPU into ``n`` XLA devices (None: one per core; <= 1: leave it), before the
    backend starts; once it has started, a one-line warning (`logging`, this module's
    logger) and nothing else."""
    if n is None:
        n = os.cpu_count() or 1
    if n <= 1:
        return
    try:
        jax.config.update("jax_num_cpu_devices", int(n))
    except RuntimeError as err:  # the backend already started
        log.warning("--host-devices %d ignored (%s)", n, err)


def shard_batch(f: Callable, devices: Sequence, always: bool = False
                ) -> tuple[Callable, Callable]:
    """``f`` over a 1-D mesh ``("batch",)`` of ``devices`` (`jax.shard_map`, the leading axis
    split across them) and a function putting an input there: ``(g, put)``. With one device
    and not ``always``, ``g`` is ``f`` itself on that device; ``always`` keeps the shard_map
    even then, so that the per-device program is the same whatever the device count (the
    sweep's bit-identical cells)."""
    devices = list(devices)
    if len(devices) <= 1 and not always:
        return f, (lambda x: jax.device_put(x, devices[0]))
    mesh = Mesh(np.asarray(devices), ("batch",))
    g = jax.shard_map(f, mesh=mesh, in_specs=P("batch"), out_specs=P("batch"), check_vma=False)
    return g, (lambda x: jax.device_put(x, NamedSharding(mesh, P("batch"))))


def configure(float64: bool = True, cache_dir: str | None = None,
              host_devices: int | None = 1) -> None:
    """JAX settings of the CLI for scripts: precision (float64 unless ``float64`` is False;
    ``import hphjax`` changes no JAX setting), the persistent compilation cache
    (``cache_dir``, default ``$HPHJAX_JAX_CACHE`` or ``~/.cache/hphjax/jax``) and the CPU's
    split into ``host_devices`` XLA devices (`split_host_devices`; default 1: unchanged)."""
    split_host_devices(host_devices)
    jax.config.update("jax_enable_x64", bool(float64))
    cache = cache_dir or os.environ.get(
        "HPHJAX_JAX_CACHE", os.path.join(os.path.expanduser("~"), ".cache", "hphjax", "jax"))
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def simulator(preset: str | None = None, *, config_file: str | None = None,
              set: Sequence[str] = ()) -> Simulator:  # noqa: A002 - the CLI's --set
    """`Simulator` of a shipped preset (default ``gamera``) or a vehicle TOML, with
    ``--set``-style overrides (``["ground.enabled=false", "rotors.0.mass_scale=1.1"]``)."""
    if preset is None and config_file is None:
        preset = "gamera"
    return make_simulator(config.load_vehicle(preset=preset, path=config_file, overrides=list(set)))


# compiled rollouts per simulator, dropped with it
_COMPILED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def simulate(sim: Simulator, design: Design | None = None, *, n_steps: int | None = None,
             sample_every: int | None = None) -> Trajectory:
    """Time response of one design (default the vehicle's own), jit-compiled once per
    simulator and shape; ``jax.vmap`` `Simulator.rollout` for batches."""
    design = sim.default_design() if design is None else design
    per_sim = _COMPILED.setdefault(sim, {})
    key = (n_steps, sample_every)
    if key not in per_sim:
        per_sim[key] = jax.jit(lambda d: sim.rollout(d, n_steps=n_steps,
                                                     sample_every=sample_every))
    return per_sim[key](design)
