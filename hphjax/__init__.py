"""hphjax: differentiable, batched stability analysis of human-powered helicopters.

The public API (the layers behind it are listed in docs/concepts.md, "Model and assumptions")::

    import jax, hphjax

    hphjax.configure()                               # float64 (and the compilation cache)
    sim = hphjax.simulator("gamera", set=["ground.enabled=false"])
    design = sim.default_design()                    # hphjax.Design: the traced values
    tr = hphjax.trim(sim, design)                    # hover equilibrium (free height)
    traj = hphjax.simulate(sim, hphjax.trimmed_design(sim, design, tr))
    fl = hphjax.floquet(sim, design)                 # orbit from trim, multipliers
    g = jax.grad(lambda d: hphjax.floquet(sim, d).radius)(design)

Vehicle: `load_vehicle`, `presets`, `simulator`, `Vehicle`, `Simulator`, `Design`.
Time response: `simulate`, `Trajectory`. Hover: `trim`, `trimmed_design`, `TrimResult`.
Exact stability: `floquet`, `FloquetResult`, `period_steps`, `VERDICTS`. Identified
stability: `identify`, `spectral_radius`; from a designed excitation: `Excitation`,
`excite` (the experiment), `IdentifyOptions`, `identify_excited`, `match_exponents`.
Parameters: `PARAMETERS`, `parse_params`,
`set_values`, `get_values`. Maps: `make_grid`, `Analysis` (with `FloquetOptions`), `run_sweep`,
`load_sweep`.
Design: `sensitivity`, `tune`, `Constraints`. Errors: `ConfigError`. Scripts: `configure`
(precision and the persistent compilation cache, as the CLI), `ProgressBar` (sweep progress).

Messages: the library's warnings (a base file's rotors replaced, overlapping discs, an
ignored device split) go to `logging`, on loggers under ``hphjax`` (one per module); Python
shows warnings on stderr unless the program configures logging itself, and the CLI prints
them there with its ``hphjax: warning:`` prefix.

Precision: ``import hphjax`` changes no JAX setting. `configure` turns on float64
(``jax_enable_x64``), as the CLI does, so that Python and CLI give the same numbers; call it
(or ``jax.config.update("jax_enable_x64", True)``) before building a simulator. The rollout
and the trim also run in float32; what needs float64 (`floquet`: orbit residuals of 1e-12;
`identify`, `identify_excited`, `run_sweep`: N4SID; `sensitivity`, `tune`: eigenvalue
derivatives) refuses float32 with a one-line `ConfigError` saying so
(`hphjax.model.precision.require_float64`). Attributes are imported lazily, so ``import
hphjax`` (and the CLI's start-up) stays cheap; ``hphjax/__init__.pyi`` lists them, with their
homes, for type checkers.
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_API = {
    "ConfigError": ("hphjax.vehicle.errors", "ConfigError"),
    "Vehicle": ("hphjax.vehicle.schema", "Vehicle"),
    "load_vehicle": ("hphjax.vehicle.config", "load_vehicle"),
    "presets": ("hphjax.vehicle.config", "presets"),
    "Design": ("hphjax.model.design", "Design"),
    "Simulator": ("hphjax.model.rollout", "Simulator"),
    "Trajectory": ("hphjax.model.rollout", "Trajectory"),
    "make_simulator": ("hphjax.model.rollout", "make_simulator"),
    "simulator": ("hphjax.model.api", "simulator"),
    "simulate": ("hphjax.model.api", "simulate"),
    "configure": ("hphjax.model.api", "configure"),
    "ProgressBar": ("hphjax.io.progress", "ProgressBar"),
    "trim": ("hphjax.model.hover", "trim"),
    "trimmed_design": ("hphjax.model.hover", "trimmed_design"),
    "TrimResult": ("hphjax.model.hover", "TrimResult"),
    "floquet": ("hphjax.analysis.orbit", "floquet"),
    "FloquetResult": ("hphjax.analysis.orbit", "FloquetResult"),
    "period_steps": ("hphjax.analysis.orbit", "period_steps"),
    "VERDICTS": ("hphjax.analysis.verdicts", "VERDICTS"),
    "identify": ("hphjax.analysis.identification", "identify"),
    "Excitation": ("hphjax.analysis.excitation", "Excitation"),
    "excite": ("hphjax.analysis.excitation", "excite"),
    "IdentifyOptions": ("hphjax.analysis.identification", "IdentifyOptions"),
    "identify_excited": ("hphjax.analysis.identification", "identify_excited"),
    "match_exponents": ("hphjax.analysis.stability", "match_exponents"),
    "spectral_radius": ("hphjax.analysis.stability", "spectral_radius"),
    "PARAMETERS": ("hphjax.vehicle.params", "PARAMETERS"),
    "parse_params": ("hphjax.vehicle.params", "parse_params"),
    "set_values": ("hphjax.vehicle.params", "set_values"),
    "get_values": ("hphjax.vehicle.params", "get_values"),
    "make_grid": ("hphjax.sweep", "make_grid"),
    "Analysis": ("hphjax.sweep", "Analysis"),
    "FloquetOptions": ("hphjax.sweep", "FloquetOptions"),
    "run_sweep": ("hphjax.sweep", "run_sweep"),
    "load_sweep": ("hphjax.sweep", "load_sweep"),
    "sensitivity": ("hphjax.optimize.gradients", "sensitivity"),
    "tune": ("hphjax.optimize.tuning", "tune"),
    "Constraints": ("hphjax.optimize.tuning", "Constraints"),
}

__all__ = sorted(_API)


def __getattr__(name: str) -> Any:
    if name not in _API:
        raise AttributeError(f"module 'hphjax' has no attribute {name!r}")
    mod, attr = _API[name]
    value = getattr(importlib.import_module(mod), attr)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_API))
