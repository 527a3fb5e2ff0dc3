"""Blade geometries given at stations (chord, pitch or a target lift coefficient, polar
coefficients along the span) resolved onto the element centres (`resolve_geometry`), each
station value checked against its range (`ConfigError` naming the field)."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

from hphjax.vehicle.checks import (
    MAX_BLADES,
    MAX_ELEMENTS,
    _finite,
    _fmt,
    _in,
    _int_in,
    _per_element,
    _short,
    ensure,
    warn_once,
)
from hphjax.vehicle.derived import (
    _inflow_angles_deg,
    design_axial_velocity,
    element_r,
    rotor_rpm,
)
from hphjax.vehicle.interpolation import MAX_STATIONS, interpolate_stations
from hphjax.vehicle.schema import (
    GEOMETRY_INTERPOLATION,
    Airfoil,
    Geometry,
    Rotor,
    Vehicle,
)
from hphjax.vehicle.units import rpm_to_rad_s

log = logging.getLogger(__name__)

STATION_RANGES = {  # field: (lo, hi, lo_open, unit) of values at the stations
    "chord": (1e-3, 20.0, False, "m"), "pitch_deg": (-90.0, 90.0, True, "deg, |x| < 90"),
    "cl_alpha": (0.0, 20.0, True, "1/rad"), "cd0": (0.0, 1.0, False, ""),
    "k": (0.0, 1.0, False, ""),
}


def _pitch_sources(g: Geometry) -> list[str]:
    """Names of the geometry fields that give the pitch (at most one is allowed)."""
    out = ["pitch_deg"] if g.pitch_deg else []
    if g.pitch_75_deg is not None or g.twist_deg is not None:
        out.append("pitch_75_deg" if g.pitch_75_deg is not None else "twist_deg")
    out += [n for n in ("pitch_tip_deg", "target_cl") if getattr(g, n) is not None]
    return out


def _check_geometry(g: Geometry, p: str, x0: float) -> None:
    """Validate the stations and law parameters of one rotor's geometry (path ``p``)."""
    ensure(g.interpolation in GEOMETRY_INTERPOLATION, f"{p}.interpolation", g.interpolation,
           " | ".join(GEOMETRY_INTERPOLATION))
    xs = g.r
    lists = [n for n in STATION_RANGES if getattr(g, n)]
    if xs:
        ok = (2 <= len(xs) <= MAX_STATIONS and all(_finite(x) and 0 <= x <= 1 for x in xs)
              and all(b > a for a, b in zip(xs, xs[1:])))
        ensure(ok, f"{p}.r", list(xs), f"2..{MAX_STATIONS} increasing stations r/R in 0..1")
        ensure(xs[0] <= x0 and xs[-1] == 1.0, f"{p}.r", list(xs),
               f"stations covering the blade from r/R <= root_cutout={x0:g} to 1 (no "
               "extrapolation)")
        ensure(bool(lists), f"{p}.r", list(xs), "stations with at least one of "
               + ", ".join(f"geometry.{n}" for n in STATION_RANGES) + " given at them")
    for name in lists:
        vals = getattr(g, name)
        ensure(len(vals) == len(xs), f"{p}.{name}", list(vals),
               f"as many values as {p}.r ({len(xs)} stations)")
        lo, hi, lo_open, unit = STATION_RANGES[name]
        ok = all(_finite(x) and (lo < x if lo_open else lo <= x) and (x < hi if name ==
                 "pitch_deg" else x <= hi) for x in vals)
        rng = f"{_fmt(lo)} < x <= {_fmt(hi)}" if lo_open else f"{_fmt(lo)}..{_fmt(hi)}"
        ensure(ok, f"{p}.{name}", list(vals), f"{rng} {unit}".rstrip())
    if g.root_chord is not None:
        _in(g.root_chord, f"{p}.root_chord", 1e-3, 20.0, "m")
        ensure(not g.chord, f"{p}.root_chord", g.root_chord,
               f"unset while {p}.chord gives the chord at stations (one of the two)")
    if g.taper_ratio is not None:
        _in(g.taper_ratio, f"{p}.taper_ratio", 0.01, 10.0, "(c_tip / c_root)")
        ensure(g.root_chord is not None, f"{p}.taper_ratio", g.taper_ratio,
               f"together with {p}.root_chord (the chord at r = root_cutout R)")
    for name, lo, hi in (("pitch_75_deg", -90.0, 90.0), ("twist_deg", -90.0, 90.0),
                         ("pitch_tip_deg", -90.0, 90.0), ("target_cl", -3.0, 3.0)):
        val = getattr(g, name)
        if val is not None:
            _in(val, f"{p}.{name}", lo, hi, "deg" if name.endswith("_deg") else "")
    if g.twist_deg is not None:
        ensure(g.pitch_75_deg is not None, f"{p}.twist_deg", g.twist_deg,
               f"together with {p}.pitch_75_deg (the pitch at r = 0.75 R)")
    src = _pitch_sources(g)
    if len(src) > 1:
        ensure(False, f"{p}.{src[1]}", getattr(g, src[1]),
               f"unset while {p}.{src[0]} gives the pitch (one of pitch_deg stations, "
               "pitch_75_deg/twist_deg, pitch_tip_deg, target_cl)")


def _target_cl_pitch(v: Vehicle, i: int, x: Any, chord: Any, cla: Any) -> tuple:
    """Rotor ``i``'s per-element pitch (deg) giving its `Geometry.target_cl` at the design
    point; ``chord`` / ``cla`` its resolved values, or None for the rotor's own."""
    r = v.rotors[i]
    g = r.geometry
    assert g is not None and g.target_cl is not None, "called for a rotor with a target_cl"
    n = r.n_elements
    p = f"rotors[{i}]"
    chord = chord or _per_element(r.chord, n, f"{p}.chord")
    cla = cla or _per_element(r.airfoil.cl_alpha, n, f"{p}.airfoil.cl_alpha")
    a0 = _per_element(r.airfoil.alpha0_deg, n, f"{p}.airfoil.alpha0_deg")
    for c, a, z in zip(chord, cla, a0):
        ensure(1e-3 <= c <= 20.0, f"{p}.chord", c, "1e-3..20 m")
        ensure(0 < a <= 20.0, f"{p}.airfoil.cl_alpha", a, "0 < x <= 20 1/rad")
        ensure(-20.0 <= z <= 20.0, f"{p}.airfoil.alpha0_deg", z,
               "-20..20 deg (zero-lift angle; cambered sections -8..0)")
    vax = design_axial_velocity(v, i)
    rpm = rotor_rpm(v, i)
    ensure(vax == 0.0 or (_finite(rpm) and rpm > 0) and _finite(vax), f"{p}.geometry.target_cl",
           g.target_cl, f"with a rotor speed > 0 (the design point's axial velocity "
           f"{vax:g} m/s needs Omega)")
    om = rpm_to_rad_s(rpm) if vax != 0.0 else 1.0
    # angle of attack for target_cl (eq. 2.41 with the zero-lift angle)
    alpha = [math.degrees(g.target_cl / a) + z for a, z in zip(cla, a0)]
    theta = list(alpha)
    for _ in range(200):  # (G4) fixed point theta = alpha + phi(theta): a contraction
        phi = _inflow_angles_deg(r.n_blades, r.radius, x, chord, theta, cla, om, vax, a0)
        nxt = [a + f for a, f in zip(alpha, phi)]
        done = max(abs(u - w) for u, w in zip(nxt, theta)) < 1e-13
        theta = nxt
        if done:
            break
    ensure(all(abs(t) < 90.0 for t in theta), f"{p}.geometry.target_cl", g.target_cl,
           "a target whose design pitch stays below 90 deg at every element")
    return tuple(theta)


def _resolve_rotor(v: Vehicle, i: int) -> Rotor:
    """Rotor ``i`` with its `Geometry` resolved onto the element centres (per-element tuples
    in ``chord``, ``pitch_deg``, ``airfoil.cl_alpha/cd0/k``); unchanged without one."""
    r = v.rotors[i]
    g = r.geometry
    if g is None:
        return r
    p = f"rotors[{i}]"
    # sizes first, as in validate: everything below allocates per element
    _int_in(r.n_elements, f"{p}.n_elements", 1, MAX_ELEMENTS,
            "every element's BEMT is computed each step; results converge by ~20")
    ensure(_finite(r.root_cutout) and 0.0 <= r.root_cutout < 1.0, f"{p}.root_cutout",
           r.root_cutout, "0 <= x < 1")
    _in(r.radius, f"{p}.radius", 0.05, 50.0, "m")
    _int_in(r.n_blades, f"{p}.n_blades", 1, MAX_BLADES)
    x0 = r.root_cutout
    _check_geometry(g, f"{p}.geometry", x0)
    x = element_r(r)
    n = r.n_elements
    new: dict[str, Any] = {}
    af: dict[str, Any] = {}
    if g.chord:
        new["chord"] = interpolate_stations(g.interpolation, g.r, g.chord, x)
    elif g.root_chord is not None:
        lam = 1.0 if g.taper_ratio is None else g.taper_ratio
        new["chord"] = tuple(g.root_chord * (1.0 - (1.0 - lam) * (xj - x0) / (1.0 - x0))
                             for xj in x)  # (G1)
    for name in ("cl_alpha", "cd0", "k"):
        if getattr(g, name):
            af[name] = interpolate_stations(g.interpolation, g.r, getattr(g, name), x)
    if g.pitch_deg:
        new["pitch_deg"] = interpolate_stations(g.interpolation, g.r, g.pitch_deg, x)
    elif g.pitch_75_deg is not None:
        tw = 0.0 if g.twist_deg is None else g.twist_deg
        new["pitch_deg"] = tuple(g.pitch_75_deg + tw * (xj - 0.75) for xj in x)  # (G2)
    elif g.pitch_tip_deg is not None:
        new["pitch_deg"] = tuple(g.pitch_tip_deg / xj for xj in x)  # (G3)
    elif g.target_cl is not None:
        new["pitch_deg"] = _target_cl_pitch(v, i, x, new.get("chord"), af.get("cl_alpha"))
    if af:
        new["airfoil"] = dataclasses.replace(r.airfoil, **af)
    out = dataclasses.replace(r, **new)
    replaced: list[str] = [k for k in ("chord", "pitch_deg") if k in new]
    replaced += [f"airfoil.{k}" for k in af]
    for k in replaced:  # say so where a differing per-element value is replaced
        old = getattr(r.airfoil, k[8:]) if k.startswith("airfoil.") else getattr(r, k)
        fresh = getattr(out.airfoil, k[8:]) if k.startswith("airfoil.") else getattr(out, k)
        default = getattr(Airfoil(), k[8:]) if k.startswith("airfoil.") else getattr(Rotor(), k)
        if old != default and tuple(old if isinstance(old, tuple) else (old,) * n) != fresh:
            warn_once(log, f"{p}.{k}={_short(old)} is replaced by {p}.geometry (the stations "
                            "or laws given there)")
    return out


def resolve_geometry(v: Vehicle) -> Vehicle:
    """``v`` with every rotor's `Geometry` resolved onto its elements (idempotent: a resolved
    vehicle resolves to itself). Raises `ConfigError` naming a bad geometry field."""
    if all(r.geometry is None for r in v.rotors):
        return v
    return dataclasses.replace(v, rotors=tuple(_resolve_rotor(v, i)
                                               for i in range(len(v.rotors))))
