"""Vehicle configuration files: TOML presets and user files -> ``dict`` -> a validated
`hphjax.vehicle.schema.Vehicle`, ``a.b=v`` overrides, stored airfoil polars, and the period
check of the exact (Floquet) analysis.

Every value is validated (`hphjax.vehicle.validation.validate`) with an error that names the
field and its allowed range (`ConfigError`).
"""

from __future__ import annotations

import dataclasses
import logging
import sys
import tomllib
import types
import typing
from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from hphjax.vehicle import polars
from hphjax.vehicle.assignments import parse_override
from hphjax.vehicle.checks import MAX_ROTORS, _finite, _short, ensure
from hphjax.vehicle.derived import rotor_rpm
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import AirfoilTable, Rotor, Vehicle
from hphjax.vehicle.validation import validate

log = logging.getLogger(__name__)


def _convert_union(tp: Any, value: Any, path: str) -> Any:
    """Convert ``value`` to the first member of union ``tp`` that accepts it."""
    args = typing.get_args(tp)
    if value is None and type(None) in args:
        return None
    errors = []
    for a in args:
        if a is type(None):
            continue
        try:
            return _convert(a, value, path)
        except ConfigError as err:
            errors.append(err)
    raise errors[0] if errors else ConfigError(f"{path}: bad value {value!r}")


def _convert_dataclass(tp: Any, value: Any, path: str) -> Any:
    """Convert a TOML table to dataclass ``tp`` (an instance of it passes through)."""
    if isinstance(tp, type) and isinstance(value, tp):
        return value
    if not isinstance(value, dict):
        raise ConfigError(f"{path}={_short(value)} is invalid: allowed a table of fields")
    return from_dict(tp, value, path)


def _convert_tuple(tp: Any, value: Any, path: str) -> tuple:
    """Convert a TOML list to tuple type ``tp`` (``tuple[X, ...]`` or fixed length)."""
    args = typing.get_args(tp)
    if not isinstance(value, list | tuple):
        raise ConfigError(f"{path}={_short(value)} is invalid: allowed a list")
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_convert(args[0], x, f"{path}[{i}]") for i, x in enumerate(value))
    if len(value) != len(args):
        raise ConfigError(f"{path}={_short(value)} is invalid: allowed a list of {len(args)}")
    return tuple(_convert(a, x, f"{path}[{i}]") for i, (a, x) in enumerate(zip(args, value)))


def _convert_scalar(tp: Any, value: Any, path: str) -> Any:
    """Convert a TOML value to ``float``, ``int``, ``bool`` or ``str``."""
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed a number")
        try:
            return float(value)
        except OverflowError:  # an integer beyond the float range
            raise ConfigError(f"{path}={str(value)[:20]}... is invalid: allowed a number "
                              "below 1.8e308") from None
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed an integer")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed a string")
        return value
    raise ConfigError(f"{path}: unsupported type {tp}")


def _convert(tp: Any, value: Any, path: str) -> Any:
    """Convert a TOML value to the annotated type ``tp``; raise ConfigError naming ``path``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _convert_union(tp, value, path)
    if dataclasses.is_dataclass(tp):
        return _convert_dataclass(tp, value, path)
    if origin is tuple:
        return _convert_tuple(tp, value, path)
    return _convert_scalar(tp, value, path)


def from_dict(cls: type, data: dict, path: str = "") -> Any:
    """Build dataclass ``cls`` from a nested dict; unknown keys raise `ConfigError`."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in data.items():
        p = f"{path}.{key}" if path else key
        if key not in names:
            raise ConfigError(f"{p}: unknown key (allowed: {', '.join(sorted(names))})")
        kwargs[key] = _convert(hints[key], value, p)
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in kwargs
               and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        where = f"{path}." if path else ""
        raise ConfigError(f"{where}{missing[0]}: missing (allowed: a table with all of "
                          f"{', '.join(missing)})")
    return cls(**kwargs)


def to_dict(obj: Any) -> Any:
    """Dataclass -> plain nested dict/list (JSON/TOML friendly)."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, tuple | list):
        return [to_dict(x) for x in obj]
    return obj


def vehicle_from_dict(data: dict) -> Vehicle:
    """Vehicle from a dict; ``rotor_template`` (a table) is merged under each ``rotors`` entry."""
    data = dict(data)
    template = data.pop("rotor_template", {})
    rotors = data.pop("rotors", [])
    if not isinstance(template, dict):
        raise ConfigError(f"rotor_template={_short(template)} is invalid: allowed a table of rotor "
                          "fields ([rotor_template])")
    if not isinstance(rotors, list):
        raise ConfigError(f"rotors={_short(rotors)} is invalid: allowed an array of tables "
                          "([[rotors]])")
    if len(rotors) > MAX_ROTORS:
        raise ConfigError(f"rotors: {len(rotors)} rotors is invalid: allowed 1..{MAX_ROTORS}")
    merged = []
    for i, r in enumerate(rotors):
        if not isinstance(r, dict):
            raise ConfigError("rotors: allowed an array of tables ([[rotors]])")
        m = _deep_merge(template, r)
        af = m.get("airfoil")
        if isinstance(af, dict) and af.get("polar") is not None:
            m["airfoil"] = {**af, **_named_polar(af["polar"], f"rotors[{i}].airfoil.polar")}
        merged.append(m)
    v = from_dict(Vehicle, {**data, "rotors": merged})
    return validate(v)


def _named_polar(name: Any, path: str) -> dict[str, Any]:
    """``airfoil.polar``: the stored table's airfoil fields (`hphjax.vehicle.polars.airfoil_config`:
    ``table``, ``cl_alpha``, ``alpha0_deg``), or a one-line ConfigError naming ``path``."""
    stored = polars.names()
    ensure(isinstance(name, str) and name in stored, path, name,
           f"one of {', '.join(stored)} (stored tables in hphjax/data/polars; build others "
           "with python -m hphjax.vehicle.polars)")
    return polars.airfoil_config(name)


def _deep_merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _deep_merge(out[k], v) if isinstance(v, dict) and isinstance(
            out.get(k), dict) else v
    return out


def presets() -> list[str]:
    """Names of the presets shipped as TOML in ``hphjax/presets``."""
    files = resources.files("hphjax") / "presets"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def _read_toml(preset: str | None, path: str | Path | None) -> tuple[dict, Path | None, str]:
    """(raw dict, folder for relative ``base`` paths, label) of a preset or a user file."""
    if preset is not None:
        names = presets()
        if preset not in names:  # a name only: never a path into or out of the package
            hint = (" (a file: use --config PATH)" if preset.endswith(".toml")
                    or "/" in preset or "\\" in preset or preset.startswith(".") else "")
            raise ConfigError(f"preset={preset!r} is invalid: allowed {', '.join(names)}{hint}")
        f = resources.files("hphjax") / "presets" / f"{preset}.toml"
        try:
            return tomllib.loads(f.read_text()), None, f"preset {preset}"
        except tomllib.TOMLDecodeError as err:
            raise ConfigError(f"preset={preset!r}: TOML syntax error: {err}") from None
    if path is None:
        raise ValueError("_read_toml: give a preset or a path")
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config={str(p)!r} is invalid: allowed an existing TOML file")
    try:
        if p.stat().st_size > 16 * 2**20:
            raise ConfigError(f"config={str(p)!r} is invalid: allowed a TOML file up to 16 MiB")
        return tomllib.loads(p.read_text(encoding="utf-8")), p.parent, str(p)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"config={str(p)!r}: TOML syntax error: {err}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"config={str(p)!r} is invalid: allowed a UTF-8 TOML text file") \
            from None
    except RecursionError:
        raise ConfigError(f"config={str(p)!r} is invalid: allowed TOML nested less than "
                          f"{sys.getrecursionlimit()} levels deep") from None
    except OSError as err:
        raise ConfigError(f"config={str(p)!r} is invalid: allowed a readable TOML file "
                          f"({err.strerror or type(err).__name__})") from None


def load_dict(preset: str | None = None, path: str | Path | None = None,
              _seen: tuple[str, ...] = ()) -> dict:
    """The raw TOML dict of a preset (by name) or of a user file, with ``base`` resolved.

    Three top-level keys are handled here and never reach the dataclasses:
      ``base = "gamera"`` (a preset name) or ``base = "other.toml"`` (a path relative to this
        file): this file's tables are deep-merged over the base's (arrays such as
        ``[[rotors]]`` replace the base's whole array: a one-line warning on stderr when
        that changes the number of rotors);
      ``description = "..."``: one line for listings (``hphjax presets``);
      ``overrides = ["rotors.0.mass_scale=1.1", ...]``: ``--set`` lines applied after the
        merge (the way to change one rotor of a base).
    """
    if (preset is None) == (path is None):
        raise ConfigError("give exactly one of --preset or --config")
    data, folder, label = _read_toml(preset, path)
    if label in _seen:
        raise ConfigError(f"base: circular reference ({' -> '.join((*_seen, label))})")
    base = data.pop("base", None)
    desc = data.pop("description", "")
    if not isinstance(desc, str):
        raise ConfigError(f"description={desc!r} is invalid: allowed a string")
    sets = data.pop("overrides", [])
    if not isinstance(sets, list) or not all(isinstance(x, str) for x in sets):
        raise ConfigError(f"overrides={sets!r} is invalid: allowed a list of \"path=value\" "
                          "strings")
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"base={base!r} is invalid: allowed a preset name or a TOML path")
        if base.endswith(".toml") or "/" in base:
            bp = Path(base) if folder is None or Path(base).is_absolute() else folder / base
            parent = load_dict(path=bp, _seen=(*_seen, label))
        else:
            parent = load_dict(preset=base, _seen=(*_seen, label))
        own = data.get("rotors")
        n_base, n_own = len(parent.get("rotors") or []), len(own) if isinstance(own, list) else 0
        if isinstance(own, list) and n_own != n_base:
            log.warning("%s: its %d [[rotors]] replace all %d rotors of base %r (an array "
                        "replaces the base's whole array; to change one rotor use overrides = "
                        "[\"rotors.N.field=value\"])", label, n_own, n_base, base)
        data = _deep_merge(parent, data)
    if sets:
        data = apply_overrides(data, sets)
    return data


def apply_overrides(data: dict, overrides: Sequence[str]) -> dict:
    """Apply ``--set`` overrides to a raw vehicle dict. ``rotors.all.x=v`` sets every rotor."""
    data = _deep_merge({}, data)
    rotors = data.get("rotors", [])
    if not isinstance(rotors, list) or not all(isinstance(r, dict) for r in rotors):
        raise ConfigError(f"rotors={_short(rotors)} is invalid: allowed an array of tables "
                          "([[rotors]])")
    data["rotors"] = [dict(r) for r in rotors]
    for text in overrides:
        parts, value = parse_override(text)
        _set_path(data, parts, value, text)
    return data


def _set_path(data: dict, parts: list, value: Any, text: str) -> None:
    key = ".".join(str(p) for p in parts)
    if parts[0] == "rotors":
        if len(parts) < 3:
            raise ConfigError(f"--set {key}: unknown key (allowed rotors.N.field or "
                              "rotors.all.field)")
        idx = parts[1]
        n = len(data["rotors"])
        targets = range(n) if idx == "all" else [idx]
        for i in targets:
            if not isinstance(i, int) or not 0 <= i < n:
                raise ConfigError(f"--set {key}: rotor index {idx!r} is invalid: allowed "
                                  f"0..{n - 1} or all")
            _check_known(Rotor, parts[2:], f"rotors.{i}")
            _nested_set(data["rotors"][i], parts[2:], value)
        return
    _check_known(Vehicle, parts, "")
    _nested_set(data, parts, value)


def _check_known(cls: type, parts: list, prefix: str) -> None:
    tp: Any = cls
    path = prefix
    for p in parts:
        if not (isinstance(tp, type) and dataclasses.is_dataclass(tp)):
            raise ConfigError(f"--set {path}.{p}: unknown key")
        hints = typing.get_type_hints(tp)
        if p not in hints:
            raise ConfigError(f"--set {(path + '.' if path else '') + str(p)}: unknown key "
                              f"(allowed: {', '.join(sorted(hints))})")
        path = f"{path}.{p}" if path else str(p)
        tp = hints[p]
        if typing.get_origin(tp) in (typing.Union, types.UnionType):
            cands = [a for a in typing.get_args(tp) if dataclasses.is_dataclass(a)]
            tp = cands[0] if cands else tp


def _nested_set(d: dict, parts: list, value: Any) -> None:
    for k, p in enumerate(parts[:-1]):
        d = d.setdefault(p, {})
        if not isinstance(d, dict):
            key = ".".join(str(x) for x in parts[:k + 1])
            raise ConfigError(f"{key}={_short(d)} is invalid: allowed a table of fields")
    d[parts[-1]] = value


def load_vehicle(preset: str | None = None, path: str | Path | None = None,
                 overrides: Sequence[str] = ()) -> Vehicle:
    """Load, override and validate a vehicle (preset name or TOML path)."""
    return vehicle_from_dict(apply_overrides(load_dict(preset, path), overrides))


def airfoil_table(name: str) -> AirfoilTable:
    """The stored NeuralFoil table ``name`` (`hphjax.vehicle.polars.load`) as an `AirfoilTable`."""
    t = polars.load(name)
    return AirfoilTable(alpha_deg=tuple(t["alpha_deg"]), reynolds=tuple(t["reynolds"]),
                        cl=tuple(tuple(r) for r in t["cl"]), cd=tuple(tuple(r) for r in t["cd"]))


def load_with_polar(preset: str | None = None, path: str | Path | None = None,
                    polar: str = "e387", overrides: Sequence[str] = (),
                    reynolds: float | None = None) -> Vehicle:
    """`load_vehicle` with every rotor on the stored ``polar`` table
    (`hphjax.vehicle.polars.with_polar`)."""
    data = apply_overrides(load_dict(preset, path), overrides)
    return vehicle_from_dict(polars.with_polar(data, polar, reynolds))


MAX_PERIOD_STEPS = 20_000
"""The most time steps in one period of the hover orbit for a Floquet analysis: the one
limit of the CLI, the API (`hphjax.analysis.orbit.period_steps`, argument ``max_steps``) and
the sweep (``Analysis.floquet_steps``). Every Newton iteration and the monodromy run the
period map with one forward tangent per state through every step, so the cost grows with
the steps; 20,000 steps is 100 s of flight at the presets' dt of 5 ms, 20 times the longest
shipped period (the Da Vinci III main rotor's half revolution, 1,000 steps): a longer
period means a rotor speed near zero. Pass ``max_steps`` to go beyond it."""


def check_floquet(v: Vehicle) -> None:
    """Refuse (`ConfigError`) a vehicle whose hover orbit has no finite period for the exact
    linearisation (`hphjax.analysis.linearize.floquet`): every rotor needs a speed > 0, and one
    period 2 pi / (Nb Omega) at most `MAX_PERIOD_STEPS` steps of ``sim.dt``."""
    for i, r in enumerate(v.rotors):
        rpm = rotor_rpm(v, i)
        path = f"rotors[{i}].rpm" if r.rpm is not None else "powerplant.rpm"
        lo = 60.0 / (r.n_blades * MAX_PERIOD_STEPS * v.sim.dt)
        ensure(_finite(rpm) and rpm >= lo, path, rpm,
               f">= {lo:.4g} RPM for the Floquet analysis (its period 2 pi/(Nb Omega) must "
               f"span at most {MAX_PERIOD_STEPS} steps of sim.dt={v.sim.dt:g} s; 0 RPM has "
               "no period)")
