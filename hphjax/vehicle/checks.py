"""The building blocks of validation: one-line `ConfigError` checks that name the field and its
allowed range (`ensure`, the one form every layer raises: ``<field>=<value> is invalid:
allowed <range>``), and the physical limits of the numeric fields."""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import Scalars

_WARNED: set[str] = set()


def warn_once(log: logging.Logger, msg: str) -> None:
    """One warning about a vehicle on ``log`` (the calling module's logger), once per
    process (validation runs at load and again at build)."""
    if msg not in _WARNED:
        _WARNED.add(msg)
        log.warning("%s", msg)


def ensure(cond: bool, path: str, value: Any, allowed: str) -> None:
    """Raise `ConfigError` ``{path}={value!r} is invalid: allowed {allowed}`` unless ``cond``.

    ``path`` names the field or flag (``rotors[0].radius``, ``--exc-records``,
    ``excitation.amplitude``), ``allowed`` its range in words (``0..10 m``, ``an integer
    >= 2``); the value is shown as `repr` (numpy scalars as the Python number), cut to one
    short line.
    """
    if not cond:
        raise ConfigError(f"{path}={_short(value)} is invalid: allowed {allowed}")


def _short(value: Any) -> str:
    """``repr(value)`` (a numpy scalar as its Python number), cut to one short line."""
    text = repr(value.item() if isinstance(value, np.generic) else value)
    return text if len(text) <= 64 else text[:60] + " ..."


def _finite(x: float) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


# Physical ranges of the numeric fields: wide enough for any human-powered (or small
# conventional) rotorcraft, a test stand, or a vacuum check (rho -> 0), narrow enough that
# nonsense (inf, nan, 1e308) never reaches the model and MuJoCo's compiler.
MAX_ROTORS = 16  # rotors per vehicle
MAX_BLADES = 16  # blades per rotor: each blade is its own body for hinged and elastic blades
MAX_ELEMENTS = 200  # elements per blade: BEMT converges by ~20; every element is computed
MAX_ELEMENTS_TOTAL = 6400  # elements of the whole vehicle (all rotors x blades x elements)
MAX_SAMPLES = 500_000  # sim.duration / sim.sample_dt: the trajectory is held in memory
SPEED_OF_SOUND = 343.0  # m/s, air at 20 C: the rotor tip speed stays below it


def _fmt(x: float) -> str:
    return f"{x:g}"


def _whole(x: float, rel: float = 1e-6) -> bool:
    """``x`` a whole number up to round-off of a decimal ratio (1.4 / 0.05 = 27.999...)."""
    return abs(x - round(x)) <= rel * max(1.0, abs(x))


def _in(val: Any, path: str, lo: float, hi: float, unit: str = "", why: str = "",
        lo_open: bool = False) -> None:
    """``val`` a finite number in ``lo..hi`` (``lo < val`` with ``lo_open``)."""
    ok = _finite(val) and (lo < val if lo_open else lo <= val) and val <= hi
    rng = (f"{_fmt(lo)} < x <= {_fmt(hi)}" if lo_open else f"{_fmt(lo)}..{_fmt(hi)}")
    ensure(ok, path, val, rng + (f" {unit}" if unit else "") + (f" ({why})" if why else ""))


def _int_in(val: Any, path: str, lo: int, hi: int, why: str = "") -> None:
    ok = isinstance(val, int) and not isinstance(val, bool) and lo <= val <= hi
    ensure(ok, path, val, f"an integer {lo}..{hi}" + (f" ({why})" if why else ""))


def _inertia_ok(vals: Any, path: str, lo: float, hi: float) -> None:
    """Three principal moments in ``lo..hi`` kg m^2 obeying A + B >= C (a rigid body)."""
    ok = (isinstance(vals, tuple | list) and len(vals) == 3
          and all(_finite(x) and lo <= x <= hi for x in vals))
    ensure(ok, path, vals, f"three values {_fmt(lo)}..{_fmt(hi)} kg m^2")
    a, b, c = sorted(vals)
    ensure(a + b >= c, path, vals,
           "principal moments of a rigid body: each at most the sum of the other two "
           "(A + B >= C)")


def _per_element(value: Scalars, n: int, path: str) -> tuple[float, ...]:
    vals = (value,) if isinstance(value, int | float) else tuple(value)
    ensure(len(vals) in (1, n), path, list(vals), f"a scalar or exactly n_elements={n} values")
    for v in vals:
        ensure(_finite(v), path, v, "finite numbers")
    return vals * n if len(vals) == 1 else vals
