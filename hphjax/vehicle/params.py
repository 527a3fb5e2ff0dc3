"""The one design-parameter table: every named parameter a sweep, a gradient, a tuning run
or the CLI can vary, and the one function that writes its values into a `Design`.

Each row of `PARAMETERS` says: the user name (``dihedral_deg``), the
`hphjax.model.design.Design` leaf it writes (and the component of a vector leaf), which
rotors an "every rotor" form touches (``carrier`` = carrier-mounted rotors, ``driven`` =
rotors whose motor acts, ``all``), the unit and the SI factor, the bounds (user units), the
vehicle-config key (for the TOML a tuning run writes back), the tuning scale (one normalised
optimiser unit), the reference step of an elasticity at a zero value, whether it changes the
rotor period (then the Floquet path, whose period is a static number of steps, cannot vary
it) and whether it is an initial condition (then the hover orbit, and its multipliers, do
not depend on it).

A `Param` is one selected parameter: a row plus an optional rotor (``pitch_scale.2``) and
the rotor indices it writes, resolved once from the vehicle (`parse_params`). `set_values`
writes a vector of values (user units, traced) into a design: the single setter behind the
sweep's grid, the gradients, the tuner and `hphjax.model.hover`.

Two selections that write the same entries of one leaf (``dihedral_deg.0`` beside
``dihedral_deg``) are refused: the later one would silently overwrite the earlier.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Sequence
from typing import Any, Protocol, Self, TypeVar

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

from hphjax.vehicle.derived import rotor_parent
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.param_table import PARAMETERS, Parameter
from hphjax.vehicle.schema import Vehicle


class HasVehicle(Protocol):
    # a `hphjax.model.rollout.Simulator` (model layer, not importable here)
    @property
    def vehicle(self) -> Vehicle: ...


class DesignLike(Protocol):
    # the part of a `hphjax.model.design.Design` (model layer) read and written here; the
    # other leaves are reached by name with getattr
    @property
    def omega_cmd(self) -> jax.Array: ...

    @property
    def omega0(self) -> jax.Array | None: ...

    def replace(self, **kw: Any) -> Self: ...


_DesignT = TypeVar("_DesignT", bound=DesignLike)


@dataclasses.dataclass(frozen=True)
class Param:
    """A selected parameter: ``name`` as the user wrote it (``pitch_scale.2``), its row
    ``kind``, the rotor (None: the every-rotor form) and ``targets``, the rotor indices it
    writes (static; None for a scalar leaf)."""

    name: str
    kind: str
    rotor: int | None = None
    targets: tuple[int, ...] | None = None

    @property
    def spec(self) -> Parameter:
        return PARAMETERS[self.kind]

    @property
    def unit(self) -> str:
        return self.spec.unit

    @property
    def bounds(self) -> tuple[float, float]:
        return self.spec.bounds

    @property
    def ref(self) -> float:
        return self.spec.ref

    @property
    def tune_scale(self) -> float:
        return self.spec.tune_scale

    def config_key(self) -> str:
        s = self.spec
        if self.kind == "rotor_spacing_m":
            raise ConfigError("rotor_spacing_m has no single config key (it moves every "
                              "carrier-mounted rotor's position)")
        if not s.per_rotor:
            return s.config_key
        if self.kind == "rpm" and self.rotor is None:
            return "powerplant.rpm"
        return f"rotors.{'all' if self.rotor is None else self.rotor}.{s.config_key}"

    def entries(self) -> set[tuple[str, object]]:
        """The (leaf, entry) pairs this selection writes (for the overlap check)."""
        s = self.spec
        if s.component is not None:
            return {(s.leaf, s.component)}
        if self.targets is None:
            return {(s.leaf, None)}
        return {(s.leaf, i) for i in self.targets}


def _rotor_masks(vehicle_or_n: Vehicle | HasVehicle | int | np.integer,
                 ) -> tuple[int, np.ndarray, np.ndarray]:
    """(n_rotors, carrier-mounted (nr,), driven (nr,)) from a Vehicle, Simulator or count."""
    if isinstance(vehicle_or_n, int | np.integer):
        n = int(vehicle_or_n)
        return n, np.ones(n, bool), np.ones(n, bool)
    v = vehicle_or_n if isinstance(vehicle_or_n, Vehicle) else vehicle_or_n.vehicle
    n = v.n_rotors
    mounted = np.array([rotor_parent(v, i) < 0 for i in range(n)])
    driven = np.array([bool(getattr(r, "driven", True)) for r in v.rotors])
    return n, mounted, driven


def describe(width: int = 100) -> str:
    """Help text: one line per parameter with unit, bounds and meaning (CLI --help)."""
    lines = []
    for p in PARAMETERS.values():
        unit = f" {p.unit}" if p.unit else ""
        rotor = " (NAME.N: one rotor)" if p.per_rotor else ""
        lines.append(f"{p.name}: {p.help}, {p.bounds[0]:g}..{p.bounds[1]:g}{unit}{rotor}")
    return "\n".join(line[:width] for line in lines)


def parse_params(spec: str | Sequence[str],
                 vehicle_or_n: Vehicle | HasVehicle | int | np.integer) -> tuple[Param, ...]:
    """``"dihedral_deg,carrier_z_m,pitch_scale.0"`` (or a list) -> selected `Param` s.

    ``vehicle_or_n``: the `Vehicle` (or `Simulator`; resolves which rotors each every-rotor
    form writes: carrier-mounted for dihedral and spacing, driven for rpm) or a rotor count
    (every rotor). Raises `ConfigError` naming the bad entry and the allowed names.
    """
    names = _split_names(spec)
    n, mounted, driven = _rotor_masks(vehicle_or_n)
    out = [_parse_one(name, n, mounted, driven) for name in names]
    if len({p.name for p in out}) != len(out):
        raise ConfigError(f"design parameters repeated: {names}")
    _check_disjoint(out)
    return tuple(out)


def _split_names(spec: str | Sequence[str]) -> list[str]:
    """The non-empty entries of a comma-separated spec (or a list); `ConfigError` if none."""
    names = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec)]
    if isinstance(spec, str) and any(not s for s in names) and spec.strip():
        raise ConfigError(f"design parameters {spec!r}: an empty entry between commas")
    names = [s for s in names if s]
    if not names:
        raise ConfigError("no design parameters given: allowed " + ", ".join(PARAMETERS))
    return names


def _parse_one(name: str, n: int, mounted: np.ndarray, driven: np.ndarray) -> Param:
    """One entry (``KIND`` or ``KIND.N``) -> its `Param`, with the rotors it writes."""
    m = re.fullmatch(r"([a-z_]+)(?:\.(\d+))?", name)
    kind = m.group(1) if m else name
    if not m or kind not in PARAMETERS:
        raise ConfigError(f"unknown design parameter {name!r}: allowed "
                          + ", ".join(PARAMETERS) + " (rotor fields also as NAME.N)")
    row = PARAMETERS[kind]
    rotor = None if m.group(2) is None else int(m.group(2))
    if rotor is not None:
        if not row.per_rotor:
            raise ConfigError(f"{name!r}: {kind} is not a per-rotor parameter")
        if not 0 <= rotor < n:
            raise ConfigError(f"{name!r}: rotor index must be 0..{n - 1}")
    targets: tuple[int, ...] | None = None
    if row.per_rotor or row.rotors != "all":
        targets = _targets(name, row, rotor, n, mounted, driven)
    return Param(name=name, kind=kind, rotor=rotor, targets=targets)


def _targets(name: str, row: Parameter, rotor: int | None, n: int, mounted: np.ndarray,
             driven: np.ndarray) -> tuple[int, ...]:
    """The rotors entry ``name`` writes: ``rotor`` or every rotor its row applies to."""
    sel = np.arange(n) if rotor is None else np.array([rotor])
    if row.rotors == "carrier":
        bad = sel[~mounted[sel]]
        if rotor is not None and bad.size:
            raise ConfigError(f"{name!r}: applies to carrier-mounted rotors only "
                              f"(rotor {rotor} is mounted on a blade)")
        sel = sel[mounted[sel]]
    elif row.rotors == "driven":
        if rotor is not None and not driven[rotor]:
            raise ConfigError(f"{name!r}: rotor {rotor} is not driven (free "
                              "bearing): no speed command")
        sel = sel[driven[sel]]
    if sel.size == 0:
        raise ConfigError(f"{name!r}: no rotor of this vehicle takes it "
                          f"({row.rotors} rotors only)")
    return tuple(int(i) for i in sel)


def _check_disjoint(out: Sequence[Param]) -> None:
    """`ConfigError` where two parameters write the same entries of a `Design` leaf."""
    seen: list[tuple[str, object, str]] = []
    for p in out:
        for leaf, entry in p.entries():
            for leaf2, entry2, owner in seen:
                if leaf2 == leaf and owner != p.name and (
                        entry is None or entry2 is None or entry == entry2):
                    raise ConfigError(f"design parameters {owner!r} and {p.name!r} write "
                                      f"the same entries of Design.{leaf}: give one of them")
        seen.extend((leaf, entry, p.name) for leaf, entry in p.entries())


def check_values(params: Sequence[Param], values: npt.ArrayLike, what: str = "") -> None:
    """Every value inside its parameter's bounds and finite; else one-line `ConfigError`.

    ``values``: (P,) or (n, P) in user units.
    """
    vals = np.asarray(values, dtype=float).reshape(-1, len(params))
    for j, p in enumerate(params):
        col = vals[:, j]
        lo, hi = p.bounds
        tol = 1e-12 * max(abs(lo), abs(hi), 1.0)
        bad = col[~np.isfinite(col) | (col < lo - tol) | (col > hi + tol)]
        if bad.size:
            unit = f" {p.unit}" if p.unit else ""
            raise ConfigError(f"{what}{p.name}={bad[0]:g} is outside the valid range "
                              f"[{lo:g}, {hi:g}]{unit}")


def get_values(design: DesignLike, params: Sequence[Param]) -> jax.Array:
    """theta (P,) in user units from a design; an every-rotor form reads the mean over its
    target rotors (the spacing: their mean horizontal distance)."""
    vals = []
    for p in params:
        s = p.spec
        leaf = getattr(design, s.leaf)
        if p.kind == "rotor_spacing_m":
            t = np.asarray(p.targets)
            x = jnp.mean(jnp.linalg.norm(leaf[t, :2], axis=1))
        elif s.component is not None:
            x = leaf[s.component]
        elif p.targets is not None:
            x = jnp.mean(leaf[np.asarray(p.targets)])
        else:
            x = leaf
        vals.append(x / s.si)
    return jnp.stack(vals)


def set_values(design: _DesignT, params: Sequence[Param],
               theta: jax.Array | np.ndarray) -> _DesignT:
    """Write theta (P,) (user units, traced) into ``design``; returns a new Design.

    ``rpm`` also scales ``omega0`` (the initial rotor speeds) by the same ratio; the spacing
    scales each target hub's horizontal position to the given distance.
    """
    new: dict[str, jax.Array] = {}
    for k, p in enumerate(params):
        s = p.spec
        leaf = new.get(s.leaf, getattr(design, s.leaf))
        x = (theta[k] * s.si).astype(leaf.dtype)
        if p.kind == "rotor_spacing_m":
            t = np.asarray(p.targets)
            p0 = getattr(design, s.leaf)[t]
            r0 = jnp.linalg.norm(p0[:, :2], axis=1, keepdims=True)
            leaf = leaf.at[t, :2].set(p0[:, :2] / r0 * x)
        elif s.component is not None:
            leaf = leaf.at[s.component].set(x)
        elif p.targets is not None:
            leaf = leaf.at[np.asarray(p.targets)].set(x)
        else:
            leaf = x
        new[s.leaf] = leaf
    if "omega_cmd" in new and design.omega0 is not None:
        old = design.omega_cmd
        ratio = jnp.where(old > 0, new["omega_cmd"] / jnp.where(old > 0, old, 1.0), 1.0)
        new["omega0"] = design.omega0 * ratio
    return design.replace(**new)


def config_overrides(params: Sequence[Param], theta: npt.ArrayLike) -> list[str]:
    """``--set`` lines (vehicle TOML ``overrides``) for theta, in order."""
    return [f"{p.config_key()}={float(v):.10g}" for p, v in zip(params, np.asarray(theta))]


def period_changing(params: Sequence[Param]) -> list[str]:
    """Names of the selected parameters that change the rotor period."""
    return [p.name for p in params if p.spec.changes_period]
