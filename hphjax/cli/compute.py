"""What the computing commands share: the JAX set-up and the hover-trim checks (imports JAX).

Loaded with the first command that computes, never by the parsers: `setup_jax` (precision,
the persistent compilation cache, the backend checked), `require_hover_trim` and
`check_initial_trim` (an `Outcome` with exit `EXIT_NO_TRIM` where there is no trim).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import jax

from hphjax.cli.options import EXIT_NO_TRIM, Outcome, progress
from hphjax.model import hover
from hphjax.model.api import configure
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    from hphjax.model.design import Design
    from hphjax.model.rollout import Simulator


def setup_jax(float64: bool = True, start_backend: bool = True) -> None:
    """Persistent compilation cache and precision for CLI runs (`hphjax.model.api.configure`);
    a ``JAX_PLATFORMS`` this machine lacks is a one-line `ConfigError` (before ``--out``
    is created: call this first). ``start_backend=False`` leaves the backend unstarted
    (``jax.distributed.initialize`` must come before it)."""
    configure(float64)
    if not start_backend:
        return
    try:
        jax.devices()
    except Exception as err:  # noqa: BLE001 - JAX's backend set-up raises several kinds
        plat = os.environ.get("JAX_PLATFORMS", "")
        why = str(err).strip().splitlines()[0] if str(err).strip() else \
            "JAX could not start its backend"
        raise ConfigError(f"JAX_PLATFORMS={plat!r} is invalid: allowed a platform this "
                          f"machine has, e.g. cpu, or unset ({why[:160]})") from None


def require_hover_trim(sim: Simulator, design: Design, label: str, key: str, result: dict,
                       doing: str) -> None:
    """Trim ``design`` (free height where the carrier is free); `Outcome` (exit
    `EXIT_NO_TRIM`, one line ``label: why``, ``result`` with the trim's own under ``key``)
    when it has no hover trim. ``doing``: the progress line while it trims."""
    free = "height" if sim.index.carrier_free else "none"
    progress(doing)
    res = jax.device_get(jax.jit(lambda d: hover.trim(sim, d, free))(design)).to_dict()
    if not res["ok"]:
        raise Outcome(EXIT_NO_TRIM, f"{label}: {res['message']}", {**result, key: res})


def check_initial_trim(sim: Simulator, design: Design, result: dict | None = None) -> None:
    """With ``initial.trim = true``: `Outcome` (exit `EXIT_NO_TRIM`, the trim's result in
    ``result["initial_trim"]``) when the vehicle has no hover trim to start from, instead
    of simulating from the trim solver's bracket end."""
    if not sim.vehicle.initial.trim:
        return
    require_hover_trim(sim, design, "initial.trim=true", "initial_trim",
                       {**(result or {}), "vehicle": sim.vehicle.name},
                       "initial.trim = true: trimming first ...")
