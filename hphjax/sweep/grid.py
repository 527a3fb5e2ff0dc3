"""Sweep grids: the named design parameters, their axes, the grid of cells, validation.

`apply_values` is the one traced piece (numpy everywhere else).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from hphjax.sweep.options import check_analysis
from hphjax.vehicle import params as params_lib
from hphjax.vehicle.assignments import split_assignment
from hphjax.vehicle.derived import rotor_parent
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    import jax

    from hphjax.model.design import Design
    from hphjax.model.rollout import Simulator
    from hphjax.sweep.options import Analysis
    from hphjax.vehicle.schema import Vehicle


# --------------------------------------------------------------------------- parameters


# The named parameters are the one table of `hphjax.vehicle.params` (name -> `Parameter`: unit,
# bounds, help, per-rotor, which rotors, Design leaf).
PARAMETERS = params_lib.PARAMETERS


def split_name(name: str) -> tuple[str, int | None]:
    """A grid parameter's name as (parameter, rotor index or None): ``mass_scale.1`` ->
    ``("mass_scale", 1)``; a one-line `ConfigError` for a malformed or unknown name."""
    m = re.fullmatch(r"([a-z_]+)(?:\.(\d+))?", name)
    if not m:
        raise ConfigError(f"grid parameter {name!r} is invalid: allowed NAME or NAME.ROTOR")
    base, rotor = m.group(1), m.group(2)
    if base not in PARAMETERS:
        raise ConfigError(f"grid parameter {base!r} is unknown: allowed "
                          f"{', '.join(PARAMETERS)}")
    if rotor is not None and not PARAMETERS[base].per_rotor:
        raise ConfigError(f"grid parameter {name!r}: {base} is not per rotor (drop .{rotor})")
    return base, None if rotor is None else int(rotor)


# --------------------------------------------------------------------------- grid


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept parameter: its name (e.g. ``dihedral_deg`` or ``mass_scale.1``) and values."""

    name: str
    values: tuple[float, ...]

    @property
    def unit(self) -> str:
        return PARAMETERS[split_name(self.name)[0]].unit


# Points of one LO:HI:N axis (80 MB of values); larger grids come from several axes, and
# whether their store fits the disk and memory is checked before the sweep writes anything.
MAX_AXIS_POINTS = 10_000_000


def parse_axis(text: str) -> Axis:
    """``NAME=LO:HI:N`` (N points, ends included), ``NAME=V1,V2,...`` or ``NAME=V``."""
    form = "NAME=LO:HI:N, NAME=V1,V2,... or NAME=V"
    allowed = f"allowed {form}"
    name, spec = split_assignment(text, "grid", form)
    spec = spec.strip()
    split_name(name)
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or (n == 1 and lo != hi):
                raise ValueError
            if n > MAX_AXIS_POINTS:  # before allocating them (1e9 points: 7.45 GiB)
                raise ConfigError(f"grid {text!r} is invalid: N={n} points; allowed N in "
                                  f"1..{MAX_AXIS_POINTS} per axis")
            vals = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        else:
            items = spec.split(",")
            if any(s.strip() == "" for s in items):  # '1,,2' is a typo, not [1, 2]
                raise ConfigError(f"grid {text!r} is invalid: an empty value in the list; "
                                  f"{allowed}")
            vals = np.array([float(s) for s in items])
    except ConfigError:  # (a ValueError too) with its own message
        raise
    except ValueError:
        raise ConfigError(f"grid {text!r} is invalid: {allowed}") from None
    if not np.all(np.isfinite(vals)):
        raise ConfigError(f"grid {text!r} is invalid: values must be finite")
    return Axis(name, tuple(float(x) for x in vals))


@dataclasses.dataclass(frozen=True)
class Grid:
    """Named axes, full factorial or sampled (``random`` / ``lhs``: Latin hypercube).

    Factorial: dims are the axis names, shape = the axis lengths (C order: the last axis
    varies fastest). Sampled: one dim ``sample`` of ``n_samples`` points drawn in the box
    [min, max] of each axis's values with ``numpy.random.default_rng(seed)``.
    """

    axes: tuple[Axis, ...]
    sampling: str = "factorial"
    n_samples: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        if not self.axes:
            raise ConfigError("grid is empty: give at least one --grid NAME=...")
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ConfigError(f"grid names a parameter twice: {names}")
        if self.sampling not in ("factorial", "random", "lhs"):
            raise ConfigError(f"sampling={self.sampling!r} is invalid: allowed factorial, "
                              "random, lhs")
        if self.sampling != "factorial" and (self.n_samples is None or self.n_samples < 1):
            raise ConfigError(f"sampling={self.sampling!r} needs --samples N (N >= 1)")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def dims(self) -> tuple[str, ...]:
        return self.names if self.sampling == "factorial" else ("sample",)

    @property
    def shape(self) -> tuple[int, ...]:
        if self.sampling == "factorial":
            return tuple(len(a.values) for a in self.axes)
        return (self._n_samples(),)

    def _n_samples(self) -> int:
        if self.n_samples is None:  # (refused by __post_init__)
            raise ConfigError(f"sampling={self.sampling!r} needs --samples N (N >= 1)")
        return int(self.n_samples)

    @property
    def n_cells(self) -> int:
        return math.prod(self.shape)  # exact (np.prod wraps around at 2**63)

    def cell_values(self) -> np.ndarray:
        """(n_cells, P) parameter values of every cell, user units, in storage order."""
        if self.sampling == "factorial":
            mesh = np.meshgrid(*[np.asarray(a.values) for a in self.axes], indexing="ij")
            return np.stack([m.ravel() for m in mesh], axis=1)
        rng = np.random.default_rng(self.seed)
        n, p = self._n_samples(), len(self.axes)
        if self.sampling == "random":
            q = rng.random((n, p))
        else:  # Latin hypercube: one point per stratum in every dimension
            q = (np.stack([rng.permutation(n) for _ in range(p)], axis=1) + rng.random((n, p))) / n
        lo = np.array([min(a.values) for a in self.axes])
        hi = np.array([max(a.values) for a in self.axes])
        return lo + q * (hi - lo)

    def coords(self) -> dict[str, np.ndarray]:
        """Coordinates: factorial -> each axis's values; sampled -> each parameter per sample."""
        if self.sampling == "factorial":
            return {a.name: np.asarray(a.values) for a in self.axes}
        vals = self.cell_values()
        return {a.name: vals[:, j] for j, a in enumerate(self.axes)}

    def to_dict(self) -> dict:
        return {"axes": [{"name": a.name, "values": list(a.values), "unit": a.unit}
                         for a in self.axes],
                "sampling": self.sampling, "n_samples": self.n_samples, "seed": self.seed,
                "dims": list(self.dims), "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, d: dict) -> Grid:
        return cls(axes=tuple(Axis(a["name"], tuple(a["values"])) for a in d["axes"]),
                   sampling=d["sampling"], n_samples=d["n_samples"], seed=d["seed"])


def make_grid(specs: Sequence[str | Axis], sampling: str = "factorial",
              n_samples: int | None = None, seed: int = 0) -> Grid:
    """Grid from ``NAME=...`` strings (see `parse_axis`) or `Axis` objects."""
    axes = tuple(s if isinstance(s, Axis) else parse_axis(s) for s in specs)
    return Grid(axes=axes, sampling=sampling, n_samples=n_samples, seed=seed)


def validate(grid: Grid, v: Vehicle, analysis: Analysis | None = None) -> None:
    """Check every grid value against its parameter's range and the vehicle, and the
    ``analysis`` options (`hphjax.sweep.check_analysis`) with it; one-line `ConfigError`
    naming the parameter or option path and the range. No JAX, no compute."""
    nr = v.n_rotors
    fo = None if analysis is None else analysis.floquet
    if analysis is not None:
        check_analysis(analysis, v)
    mounted = [rotor_parent(v, i) >= 0 for i in range(nr)]
    for a in grid.axes:  # names, rotor indices and rotor kinds, axis by axis
        rotor = split_name(a.name)[1]
        if rotor is not None and not 0 <= rotor < nr:
            raise ConfigError(f"grid {a.name}: rotor {rotor} does not exist "
                              f"(the vehicle {v.name!r} has rotors 0..{nr - 1})")
        try:
            params_lib.parse_params([a.name], v)
        except ConfigError as err:
            raise ConfigError(f"grid {err}") from None
    # together: two axes writing the same Design entries are refused (params.parse_params)
    try:
        sel = params_lib.parse_params(list(grid.names), v)
    except ConfigError as err:
        raise ConfigError(f"grid: {err}") from None
    for a, p in zip(grid.axes, sel):
        params_lib.check_values([p], np.asarray(a.values)[:, None], what="grid ")
    for a in grid.axes:
        base, rotor = split_name(a.name)
        if base == "rpm" and fo is not None and fo.steps is None:
            raise ConfigError("grid rpm with --floquet: the rotor period changes across "
                              "the grid; drop --floquet or sweep rpm in separate runs")
        if base == "rotor_spacing_m":
            pos = np.asarray([r.position for r in v.rotors], float)
            horiz = np.linalg.norm(pos[:, :2], axis=1)
            if np.any(horiz[[i for i in range(nr) if not mounted[i]]] < 1e-9):
                raise ConfigError(f"grid {a.name}: a rotor sits on the vehicle axis; its "
                                  "spacing cannot be scaled")


def apply_values(sim: Simulator, base: Design, names: tuple[str, ...], vals: jax.Array
                 ) -> Design:
    """Design with the swept values written in (traced; ``vals`` (P,) in user units):
    `hphjax.vehicle.params.set_values`, the one setter."""
    return params_lib.set_values(base, params_lib.parse_params(list(names), sim.vehicle), vals)
