"""What every suite times with: the devices' description, the compile and run timers
(``compile_s``: ``jit(...).lower(...).compile()``; ``run_s``: the best of ``repeat`` calls
after a warm-up call, each ended by ``jax.block_until_ready``), and the batch of designs
the rollouts run (`batch_designs`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp

from hphjax.model.design import Design

if TYPE_CHECKING:
    from hphjax.model.rollout import Simulator


def device_info(devices: Sequence[jax.Device] | None = None) -> dict:
    """Platform, ``device_kind`` and count of the devices a benchmark runs on."""
    devs = list(jax.local_devices() if devices is None else devices)
    d = devs[0]
    return {"platform": d.platform, "device_kind": getattr(d, "device_kind", "") or "",
            "device_count": len(devs), "device": f"{d.platform}:{d.device_kind}".rstrip(":"),
            "jax": jax.__version__, "x64": bool(jax.config.jax_enable_x64)}


def best_of(c: Callable, *args: Any, repeat: int = 2) -> tuple[float, object]:
    """(best wall s, output) of ``repeat`` calls of a compiled ``c(*args)``, each to
    ``block_until_ready`` (no warm-up: the caller's)."""
    best, out = math.inf, None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = jax.block_until_ready(c(*args))
        best = min(best, time.perf_counter() - t0)
    return best, out


def timed(fn: Callable, *args: Any, repeat: int = 2) -> tuple[float, float, object]:
    """(compile_s, best run_s, output) of ``jit(fn)(*args)``; one warm-up call."""
    t0 = time.perf_counter()
    c = jax.jit(fn).lower(*args).compile()
    t1 = time.perf_counter()
    jax.block_until_ready(c(*args))
    best, out = best_of(c, *args, repeat=repeat)
    return t1 - t0, best, out


def batch_designs(sim: Simulator, batch: int, spread_rad: float = 0.05) -> Design:
    """A `Design` batch (B on every leaf): the vehicle's design with initial roll spread
    over +-``spread_rad`` (every lane its own trajectory; the cost does not depend on it)."""
    base = sim.default_design()
    rolls = jnp.linspace(-spread_rad, spread_rad, batch).astype(base.height.dtype)
    return jax.vmap(lambda a: base.replace(attitude=base.attitude.at[0].set(a)))(rolls)


def round_steps(sim: Simulator, steps: int) -> int:
    """``steps`` rounded down to a whole number of samples (at least one sample)."""
    every = sim.sample_every
    return max(every, steps // every * every)
