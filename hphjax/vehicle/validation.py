"""Validation of a `hphjax.vehicle.schema.Vehicle`: every value in its range, with an error that
names the field and its allowed range (`ConfigError`), after the blade geometries are resolved
onto the elements (`hphjax.vehicle.blade_geometry.resolve_geometry`)."""

from __future__ import annotations

import dataclasses
import logging
import math
from typing import Any

from hphjax.vehicle.blade_geometry import _pitch_sources, resolve_geometry
from hphjax.vehicle.checks import (
    MAX_BLADES,
    MAX_ELEMENTS,
    MAX_ELEMENTS_TOTAL,
    MAX_ROTORS,
    MAX_SAMPLES,
    SPEED_OF_SOUND,
    _finite,
    _fmt,
    _in,
    _inertia_ok,
    _int_in,
    _per_element,
    _whole,
    ensure,
    warn_once,
)
from hphjax.vehicle.derived import (
    design_axial_velocity,
    design_inflow_angles_deg,
    element_r,
    rotor_parent,
    rotor_rpm,
    stall_angle_deg,
)
from hphjax.vehicle.schema import (
    BLADE_MODELS,
    GROUND_EFFECT_MODELS,
    INFLOW_MODELS,
    PILOT_LAWS,
    POWER_DATASETS,
    Environment,
    Rotor,
    Vehicle,
)
from hphjax.vehicle.units import rad_s_to_rpm

log = logging.getLogger(__name__)

def _validate_rotor_extras(v: Vehicle, i: int) -> None:
    """Blade model, powerplant and mount fields of rotor ``i``."""
    r = v.rotors[i]
    p = f"rotors[{i}]"
    n = r.n_elements
    ensure(r.blade in BLADE_MODELS, f"{p}.blade", r.blade, " | ".join(BLADE_MODELS))
    ensure(isinstance(r.driven, bool), f"{p}.driven", r.driven, "true or false")
    if r.rpm is not None:
        _in(r.rpm, f"{p}.rpm", 0.0, 20000.0, "RPM")
    if r.design_axial_velocity is not None:
        _in(r.design_axial_velocity, f"{p}.design_axial_velocity", -500.0, 500.0, "m/s")
    h = r.hinge
    ensure(_finite(h.offset) and 0.0 <= h.offset < 1.0, f"{p}.hinge.offset", h.offset,
           "0 <= e/R < 1")
    if r.blade == "hinge":
        x_tip = element_r(r)[-1]
        ensure(h.offset < x_tip, f"{p}.hinge.offset", h.offset,
               f"inboard of the outermost element centre, e/R < {x_tip:.4g}")
    for name, hi, unit in (("stiffness", 1e9, "N m/rad"), ("damping", 1e7, "N m s/rad")):
        _in(getattr(h, name), f"{p}.hinge.{name}", 0.0, hi, unit)
    el = r.elastic
    if r.blade == "elastic":
        ensure(el.flap or el.lag or el.feather, f"{p}.elastic.flap", el.flap,
               "at least one of elastic.flap, elastic.lag, elastic.feather true")
    for dof, prof in (("flap", "ei_flap"), ("lag", "ei_lag"), ("feather", "gj")):
        kname = f"{dof}_stiffness"
        kval, pval = getattr(el, kname), getattr(el, prof)
        if kval is not None:
            vals = _per_element(kval, n, f"{p}.elastic.{kname}")
            ensure(all(0 <= x <= 1e9 for x in vals), f"{p}.elastic.{kname}", kval,
                   "0..1e+09 N m/rad")
        if pval is not None:
            vals = _per_element(pval, n, f"{p}.elastic.{prof}")
            ensure(all(0 < x <= 1e12 for x in vals), f"{p}.elastic.{prof}", pval,
                   "0 < x <= 1e+12 N m^2")
        dval = getattr(el, f"{dof}_damping")
        vals = _per_element(dval, n, f"{p}.elastic.{dof}_damping")
        ensure(all(0 <= x <= 1e7 for x in vals), f"{p}.elastic.{dof}_damping", dval,
               "0..1e+07 N m s/rad")
        if r.blade == "elastic" and getattr(el, dof):
            ensure((kval is None) != (pval is None), f"{p}.elastic.{kname}", kval,
                   f"exactly one of elastic.{kname} (per joint) or elastic.{prof} "
                   "(per element) while elastic." + dof + " = true")
    # checked even while unused (mount = "carrier"): no nonsense is stored silently
    _in(r.mount_r, f"{p}.mount_r", 0.0, 1.5, "(r/R of the parent rotor)")
    _int_in(r.mount_blade, f"{p}.mount_blade", 0, MAX_BLADES - 1)
    if r.mount == "carrier":
        return
    k = rotor_parent(v, i)
    names = [x.name for x in v.rotors]
    ensure(k >= 0, f"{p}.mount", r.mount,
           "carrier or the name of exactly one other rotor (" + ", ".join(names) + ")")
    parent = v.rotors[k]
    ensure(parent.mount == "carrier", f"{p}.mount", r.mount,
           "a rotor that is itself mounted on the carrier (one level of nesting)")
    ensure(isinstance(r.mount_blade, int) and 0 <= r.mount_blade < parent.n_blades,
           f"{p}.mount_blade", r.mount_blade, f"0..{parent.n_blades - 1}")
    lo = parent.hinge.offset if parent.blade == "hinge" else 0.0
    ensure(_finite(r.mount_r) and lo < r.mount_r <= 1.5, f"{p}.mount_r", r.mount_r,
           f"{lo} < r/R <= 1.5 of the parent rotor")
    ensure(r.dihedral_deg == 0.0, f"{p}.dihedral_deg", r.dihedral_deg,
           "0 for a rotor mounted on a blade")




def _check_overlap(v: Vehicle) -> None:
    """Refuse carrier-mounted rotors whose discs overlap in plan (hub distance in the carrier's
    x-y plane below R_i + R_j; tilt ignored, so tilted discs count as their full circles)
    unless ``aero.allow_overlap``, then warn: the BEMT of each rotor sees only its own wake."""
    free = [i for i, r in enumerate(v.rotors) if r.mount == "carrier"]
    for a, i in enumerate(free):
        for j in free[a + 1:]:
            ri, rj = v.rotors[i], v.rotors[j]
            dist = math.hypot(ri.position[0] - rj.position[0], ri.position[1] - rj.position[1])
            if dist >= ri.radius + rj.radius:
                continue
            what = (f"rotors[{j}] ({rj.name}) and rotors[{i}] ({ri.name}): discs overlap in "
                    f"plan, hub distance {dist:.4g} m < R{i} + R{j} = "
                    f"{ri.radius + rj.radius:.4g} m")
            ensure(v.aero.allow_overlap, f"rotors[{j}].position", rj.position,
                   f"a hub at least R{i} + R{j} = {ri.radius + rj.radius:.4g} m in plan from "
                   f"rotors[{i}]'s ({rj.name}'s disc overlaps {ri.name}'s; the model has no "
                   "rotor-rotor interference; aero.allow_overlap = true accepts it with a "
                   "warning)")
            warn_once(log, f"{what}; accepted by aero.allow_overlap = true, but the model has no "
                            "rotor-rotor interference: each rotor's BEMT sees only its own wake")


LABEL_RULE = ("1..80 printable characters, not starting with '.', without $ / or \\ (a label "
              "for plots and reports, never a file name)")


def _label_ok(name: Any) -> bool:
    return (isinstance(name, str) and 1 <= len(name) <= 80 and name.isprintable()
            and not set(name) & set("$\\/") and not name.startswith("."))


def validate(v: Vehicle) -> Vehicle:
    """Check every field; raise `ConfigError` naming the first bad one. Returns ``v`` with its
    blade geometry resolved onto the elements (`resolve_geometry`; ``v`` itself without one)."""
    ensure(_label_ok(v.name), "name", v.name, LABEL_RULE)
    ensure(1 <= len(v.rotors) <= MAX_ROTORS, "rotors", len(v.rotors),
           f"1..{MAX_ROTORS} rotors")
    v = resolve_geometry(v)
    total = 0
    for i in range(len(v.rotors)):
        total = _validate_rotor(v, i, total)
    _validate_carrier(v)
    _validate_powerplant(v)
    _validate_aero(v)
    _validate_ground(v)
    v = _validate_env(v)
    _validate_sim(v)
    _validate_initial(v)
    _validate_rider(v)
    return v


def _validate_rotor(v: Vehicle, i: int, total: int) -> int:
    """Check rotor ``i``; return ``total`` plus its blade elements (n_blades x n_elements)."""
    r = v.rotors[i]
    p = f"rotors[{i}]"
    ensure(_label_ok(r.name), f"{p}.name", r.name, LABEL_RULE)
    # sizes first: everything below allocates per element
    _int_in(r.n_elements, f"{p}.n_elements", 1, MAX_ELEMENTS,
            "every element's BEMT is computed each step; results converge by ~20")
    _int_in(r.n_blades, f"{p}.n_blades", 1, MAX_BLADES,
            "each blade is a body of the multi-body model")
    total += r.n_elements * r.n_blades
    ensure(total <= MAX_ELEMENTS_TOTAL, f"{p}.n_elements", r.n_elements,
           f"at most {MAX_ELEMENTS_TOTAL} blade elements in the whole vehicle "
           f"(n_blades x n_elements summed over rotors; {total} up to rotor {i})")
    _in(r.radius, f"{p}.radius", 0.05, 50.0, "m",
        "the largest helicopter rotors are 17 m; human-powered ones up to 20 m")
    ensure(r.spin in (1, -1) and not isinstance(r.spin, bool), f"{p}.spin", r.spin,
           "+1 or -1")
    ensure(_finite(r.root_cutout) and 0.0 <= r.root_cutout < 1.0, f"{p}.root_cutout",
           r.root_cutout, "0 <= x < 1")
    ensure(len(r.position) == 3 and all(_finite(x) and abs(x) <= 100 for x in r.position),
           f"{p}.position", r.position, "three numbers -100..100 m")
    ensure(_finite(r.dihedral_deg) and abs(r.dihedral_deg) <= 45, f"{p}.dihedral_deg",
           r.dihedral_deg, "-45..45 deg")
    _in(r.hub_mass, f"{p}.hub_mass", 1e-3, 1e3, "kg")
    eff = _check_rotor_elements(r, p)
    _validate_rotor_extras(v, i)
    _check_design_point(v, i, eff)
    if r.element_inertia is not None:
        _inertia_ok(r.element_inertia, f"{p}.element_inertia", 1e-9, 1e4)
    return total


def _check_rotor_elements(r: Rotor, p: str) -> list[float]:
    """Check rotor ``r``'s per-element values and scales; return its effective pitch (deg)."""
    n = r.n_elements
    for name, lo, hi, unit in (("chord", 1e-3, 20.0, "m"),
                               ("element_mass", 1e-4, 1e3, "kg")):
        vals = _per_element(getattr(r, name), n, f"{p}.{name}")
        ensure(all(lo <= x <= hi for x in vals), f"{p}.{name}", getattr(r, name),
               f"{_fmt(lo)}..{_fmt(hi)} {unit}")
    pitch = _per_element(r.pitch_deg, n, f"{p}.pitch_deg")
    af = r.airfoil
    for name, lo, hi, unit, lo_open in (
            ("cl_alpha", 0.0, 20.0, "1/rad (thin-aerofoil theory: 2 pi)", True),
            ("cd0", 0.0, 1.0, "", False), ("k", 0.0, 1.0, "", False),
            ("alpha0_deg", -20.0, 20.0, "deg (zero-lift angle; cambered sections -8..0)",
             False)):
        vals = _per_element(getattr(af, name), n, f"{p}.airfoil.{name}")
        rng = f"{_fmt(lo)} < x <= {_fmt(hi)}" if lo_open else f"{_fmt(lo)}..{_fmt(hi)}"
        ensure(all((lo < x if lo_open else lo <= x) and x <= hi for x in vals),
               f"{p}.airfoil.{name}", getattr(af, name), f"{rng} {unit}".rstrip())
    _in(af.cl_max, f"{p}.airfoil.cl_max", 0.0, 100.0, lo_open=True,
        why="real sections stay below 5; a large value turns stall off")
    _in(af.cd90, f"{p}.airfoil.cd90", 0.0, 3.0, why="a flat plate broadside: 1.98")
    for s, name in ((r.mass_scale, "mass_scale"), (r.inertia_scale, "inertia_scale"),
                    (r.pitch_scale, "pitch_scale")):
        ensure(_finite(s) and 0.1 <= s <= 10, f"{p}.{name}", s, "0.1..10")
    eff = [x * r.pitch_scale for x in pitch]
    for x in eff:
        ensure(abs(x) < 90.0, f"{p}.pitch_deg", x, "|pitch| < 90 deg")
    return eff


def _check_design_point(v: Vehicle, i: int, eff: list[float]) -> None:
    """Check rotor ``i``'s tip speed and its effective angles of attack at the design point."""
    r = v.rotors[i]
    p = f"rotors[{i}]"
    n = r.n_elements
    af = r.airfoil
    rpm = rotor_rpm(v, i)
    if _finite(rpm) and _finite(r.radius):
        rpm_max = rad_s_to_rpm(SPEED_OF_SOUND / r.radius)
        ensure(rpm <= rpm_max, f"{p}.rpm" if r.rpm is not None else "powerplant.rpm", rpm,
               f"<= {rpm_max:.4g} RPM for {p}.radius={r.radius:g} m: a tip speed Omega R "
               f"below the speed of sound, {SPEED_OF_SOUND:g} m/s (the BEMT here is "
               "incompressible)")
    v_ax = design_axial_velocity(v, i)
    # a blade twisted by its geometry (pitch stations or a twist law) is checked on the
    # effective angle at the design inflow also in hover: its root pitch is large
    twisted = r.geometry is not None and bool(_pitch_sources(r.geometry))
    phi = design_inflow_angles_deg(v, i) if v_ax != 0.0 or twisted else (0.0,) * n
    k = rotor_parent(v, i)
    src = (f" = Omega r of rotors[{k}]'s blade: its rpm and radius, {p}.mount_r"
           if r.design_axial_velocity is None and k >= 0 else "")
    at = (f" at the design point (axial velocity V = {v_ax:.4g} m/s{src}, "
          f"{rotor_rpm(v, i):.4g} RPM, eq. 2.50 inflow)" if v_ax != 0.0 else "")
    if af.table is None:
        _check_stall(r, p, eff, phi, v_ax == 0.0 and not twisted, at)
    else:
        _check_airfoil_table(r, p, eff, phi, at)


def _check_stall(r: Rotor, p: str, eff: list[float], phi: Any, hover: bool,
                 at: str) -> None:
    """Check every element's effective angle of attack stays below the stall angle."""
    af = r.airfoil
    n = r.n_elements
    a0 = _per_element(af.alpha0_deg, n, f"{p}.airfoil.alpha0_deg")
    for j, x in enumerate(eff):
        lim = stall_angle_deg(af, j)
        zl = f" - alpha0 {a0[j]:.2f} deg" if a0[j] != 0.0 else ""
        if hover:
            ensure(abs(x - a0[j]) < lim, f"{p}.pitch_deg", x,
                   f"|pitch{zl}| below the stall angle cl_max/cl_alpha = {lim:.2f} deg")
        else:
            ensure(abs(x - phi[j] - a0[j]) < lim, f"{p}.pitch_deg[{j}]", x,
                   f"|pitch - inflow angle {phi[j]:.2f} deg{zl}| (the effective angle "
                   f"of attack) below the stall angle cl_max/cl_alpha = {lim:.2f} "
                   f"deg{at}")


def _check_airfoil_table(r: Rotor, p: str, eff: list[float], phi: Any, at: str) -> None:
    """Check rotor ``r``'s airfoil table and that its angles of attack fall inside it."""
    af = r.airfoil
    t = af.table
    assert t is not None, "called for a rotor with an airfoil table"
    ensure(len(t.alpha_deg) >= 2 and list(t.alpha_deg) == sorted(t.alpha_deg),
           f"{p}.airfoil.table.alpha_deg", t.alpha_deg, "at least 2 increasing angles")
    ensure(all(_finite(x) and abs(x) <= 180 for x in t.alpha_deg),
           f"{p}.airfoil.table.alpha_deg", t.alpha_deg, "angles -180..180 deg")
    ensure(len(t.reynolds) >= 1 and list(t.reynolds) == sorted(t.reynolds),
           f"{p}.airfoil.table.reynolds", t.reynolds, "increasing Reynolds numbers")
    ensure(all(_finite(x) and 0 < x <= 1e9 for x in t.reynolds),
           f"{p}.airfoil.table.reynolds", t.reynolds, "Reynolds numbers 0 < Re <= 1e9")
    for name in ("cl", "cd"):
        tab = getattr(t, name)
        ok = len(tab) == len(t.reynolds) and all(len(row) == len(t.alpha_deg)
                                                  for row in tab)
        ensure(ok, f"{p}.airfoil.table.{name}", f"{len(tab)} rows",
               f"{len(t.reynolds)} rows of {len(t.alpha_deg)} values")
        lo = -10.0 if name == "cl" else 0.0
        ensure(all(_finite(x) and lo <= x <= 10 for row in tab for x in row),
               f"{p}.airfoil.table.{name}", "a value", f"numbers {_fmt(lo)}..10")
    for j, x in enumerate(eff):
        a = x - phi[j]
        ensure(t.alpha_deg[0] <= a <= t.alpha_deg[-1], f"{p}.pitch_deg", x,
               f"pitch - inflow angle ({a:.2f} deg) inside the airfoil table "
               f"{t.alpha_deg[0]}..{t.alpha_deg[-1]} deg{at}")


def _validate_carrier(v: Vehicle) -> None:
    """The ``[carrier]`` section."""
    c = v.carrier
    _in(c.mass, "carrier.mass", 1e-3, 1e4, "kg")
    ensure(isinstance(c.fixed, bool), "carrier.fixed", c.fixed, "true or false")
    ensure(_finite(c.com_z) and abs(c.com_z) <= 20, "carrier.com_z", c.com_z, "-20..20 m")
    if c.inertia is not None:
        _inertia_ok(c.inertia, "carrier.inertia", 1e-6, 1e6)


def _validate_powerplant(v: Vehicle) -> None:
    """The ``[powerplant]`` section's speed, gains and torque limit."""
    pp = v.powerplant
    ensure(_finite(pp.rpm) and 0 <= pp.rpm <= 2000, "powerplant.rpm", pp.rpm, "0..2000 RPM")
    for name, unit in (("kp", "N m s/rad"), ("ki", "N m/rad"), ("kd", "N m s^2/rad")):
        _in(getattr(pp, name), f"powerplant.{name}", 0.0, 1e6, unit)
    if pp.torque_limit is not None:
        _in(pp.torque_limit, "powerplant.torque_limit", 0.0, 1e6, "N m", lo_open=True)


def _validate_aero(v: Vehicle) -> None:
    """The ``[aero]`` section (and the rotors' disc overlap)."""
    a = v.aero
    ensure(a.inflow in INFLOW_MODELS, "aero.inflow", a.inflow, " | ".join(INFLOW_MODELS))
    ensure(a.ground_effect in GROUND_EFFECT_MODELS, "aero.ground_effect", a.ground_effect,
           " | ".join(GROUND_EFFECT_MODELS))
    _in(a.ge_cb_floor, "aero.ge_cb_floor", 0.0, 1.0, lo_open=True,
        why="the floor of the cheeseman_bennett kG")
    ensure(isinstance(a.allow_overlap, bool), "aero.allow_overlap", a.allow_overlap,
           "true or false")
    _check_overlap(v)
    ensure(a.ground_effect_mode in ("scale_inflow", "momentum"), "aero.ground_effect_mode",
           a.ground_effect_mode, "scale_inflow | momentum")
    ensure(isinstance(a.iterations, int) and 1 <= a.iterations <= 200, "aero.iterations",
           a.iterations, "an integer 1..200")
    _in(a.ge_min_height_ratio, "aero.ge_min_height_ratio", 0.0, 1.0, lo_open=True)
    zr, kg = a.ge_z_over_r, a.ge_kg
    ensure(len(zr) <= 1000 and all(_finite(x) and 0 <= x <= 100 for x in zr),
           "aero.ge_z_over_r", zr, "at most 1000 values 0..100 (z/R)")
    ensure(len(kg) <= 1000 and all(_finite(x) and 0 < x <= 1.5 for x in kg), "aero.ge_kg", kg,
           "at most 1000 values 0 < kG <= 1.5")
    if a.ground_effect == "table":
        ensure(len(zr) >= 2 and len(zr) == len(kg) and list(zr) == sorted(zr),
               "aero.ge_z_over_r", zr, "at least 2 increasing values, as many as aero.ge_kg")


def _validate_ground(v: Vehicle) -> None:
    """The ``[ground]`` section."""
    gr = v.ground
    for name, hi, unit in (("stiffness", 1e9, "N/m"), ("damping", 1e7, "N s/m"),
                           ("friction", 10.0, "")):
        _in(getattr(gr, name), f"ground.{name}", 0.0, hi, unit)
    if gr.enabled:
        ensure(_finite(gr.stiffness) and gr.stiffness > 0, "ground.stiffness", gr.stiffness,
               "> 0 N/m while ground.enabled")
    ensure(_finite(gr.smoothing) and 1e-6 <= gr.smoothing <= 1.0, "ground.smoothing",
           gr.smoothing, "1e-6..1 m")


def _validate_env(v: Vehicle) -> Vehicle:
    """The ``[env]`` section; ``v`` with ``env.nu`` from ``env.dynamic_viscosity`` if given."""
    e = v.env
    _in(e.rho, "env.rho", 0.0, 100.0, "kg/m^3", "sea-level air 1.225; Venus's surface 65",
        lo_open=True)
    _in(e.g, "env.g", 0.0, 100.0, "m/s^2", "Earth 9.81; Jupiter 24.8")
    _in(e.nu, "env.nu", 1e-8, 1.0, "m^2/s", "air 1.5e-5")
    if e.dynamic_viscosity is not None:
        _in(e.dynamic_viscosity, "env.dynamic_viscosity", 1e-8, 10.0, "Pa s", "air 1.8e-5")
        nu = e.dynamic_viscosity / e.rho  # (V1)
        ensure(e.nu in (Environment().nu, nu), "env.dynamic_viscosity", e.dynamic_viscosity,
               f"unset while env.nu={e.nu:g} m^2/s is given (one of env.nu, kinematic, or "
               "env.dynamic_viscosity, dynamic)")
        ensure(1e-8 <= nu <= 1.0, "env.dynamic_viscosity", e.dynamic_viscosity,
               f"a value giving nu = mu / env.rho in 1e-8..1 m^2/s (here {nu:.4g})")
        v = dataclasses.replace(v, env=dataclasses.replace(e, nu=nu))
    _in(e.ground_z, "env.ground_z", -1e4, 1e4, "m")
    return v


def _validate_sim(v: Vehicle) -> None:
    """The ``[sim]`` section: step, duration and sampling."""
    s = v.sim
    ensure(_finite(s.dt) and 1e-5 <= s.dt <= 0.05, "sim.dt", s.dt, "1e-5..0.05 s")
    ensure(s.integrator in ("euler", "rk4"), "sim.integrator", s.integrator, "euler | rk4")
    ensure(_finite(s.duration) and s.dt <= s.duration <= 3600, "sim.duration", s.duration,
           "dt..3600 s")
    ensure(_finite(s.sample_dt) and s.dt <= s.sample_dt <= s.duration, "sim.sample_dt",
           s.sample_dt, "dt..duration s")
    ensure(s.duration / s.sample_dt <= MAX_SAMPLES, "sim.sample_dt", s.sample_dt,
           f"at least sim.duration / {MAX_SAMPLES} = {s.duration / MAX_SAMPLES:g} s (the "
           "sampled trajectory is held in memory)")
    # the rollout samples every `sample_every` steps: both ratios whole numbers
    per_sample = s.sample_dt / s.dt
    ensure(_whole(per_sample), "sim.dt", s.dt,
           f"a divisor of sim.sample_dt={_fmt(s.sample_dt)} s (here sample_dt / dt = "
           f"{per_sample:.6g}, not a whole number)")
    samples = s.duration / s.sample_dt
    ensure(_whole(samples), "sim.duration", s.duration,
           f"a multiple of sim.sample_dt={_fmt(s.sample_dt)} s (here {samples:.6g} samples, "
           "not a whole number)")


def _validate_initial(v: Vehicle) -> None:
    """The ``[initial]`` section."""
    ini = v.initial
    ensure(_finite(ini.height) and -10 <= ini.height <= 1000, "initial.height", ini.height,
           "-10..1000 m")
    for name in ("roll_deg", "pitch_deg", "yaw_deg"):
        val = getattr(ini, name)
        ensure(_finite(val) and abs(val) <= 90, f"initial.{name}", val, "-90..90 deg")
    for name, hi, unit in (("velocity", 100.0, "m/s"), ("rates", 100.0, "rad/s")):
        val = getattr(ini, name)
        ensure(len(val) == 3 and all(_finite(x) and abs(x) <= hi for x in val),
               f"initial.{name}", val, f"three numbers -{_fmt(hi)}..{_fmt(hi)} {unit}")
    ensure(_finite(ini.rotor_speed_fraction) and 0.0 <= ini.rotor_speed_fraction <= 2.0,
           "initial.rotor_speed_fraction", ini.rotor_speed_fraction, "0..2")


def _validate_rider(v: Vehicle) -> None:
    """``powerplant.mode`` and the ``[rider]`` / ``[pilot]`` sections."""
    ensure(v.powerplant.mode in ("pid", "rider"), "powerplant.mode", v.powerplant.mode,
           "pid | rider")
    r, p = v.rider, v.pilot
    ensure(r.dataset in POWER_DATASETS, "rider.dataset", r.dataset, " | ".join(POWER_DATASETS))
    lo: float  # the bounds below: ints and floats, printed as written
    hi: float
    for name, lo, hi, unit in (("power_60s", 50, 3000, "W"), ("peak_power", 100, 5000, "W"),
                               ("gear_ratio", 1e-3, 100, "")):
        val = getattr(r, name)
        if val is not None:
            ensure(_finite(val) and lo <= val <= hi, f"rider.{name}", val, f"{lo}..{hi} {unit}")
    for name, lo, hi, unit in (("cadence_max_rpm", 30, 1000, "RPM"),
                               ("cadence_rpm", 10, 500, "RPM"), ("efficiency", 0.1, 1.0, ""),
                               ("crank_inertia", 1e-3, 1e3, "kg m^2")):
        val = getattr(r, name)
        ensure(_finite(val) and lo <= val <= hi, f"rider.{name}", val, f"{lo}..{hi} {unit}")
    ensure(r.cadence_rpm < r.cadence_max_rpm, "rider.cadence_rpm", r.cadence_rpm,
           f"below rider.cadence_max_rpm={r.cadence_max_rpm}")
    if r.mass is not None:
        ensure(_finite(r.mass) and 0 <= r.mass <= 200, "rider.mass", r.mass,
               "0..200 kg (0: nobody aboard beyond carrier.mass)")
    if r.position is not None:
        ensure(len(r.position) == 3 and all(_finite(x) and abs(x) <= 50 for x in r.position),
               "rider.position", r.position, "three numbers -50..50 m (carrier frame)")
    if r.inertia is not None:
        _inertia_ok(r.inertia, "rider.inertia", 1e-3, 1e3)
    ensure(len(r.cg_offset) == 2 and all(_finite(x) and abs(x) <= 2 for x in r.cg_offset),
           "rider.cg_offset", r.cg_offset, "two numbers -2..2 m (x, y in the carrier frame)")
    rec = v.record
    for name in ("flight_time", "max_height", "drift", "pilot_power", "rotor_rpm"):
        val = getattr(rec, name)
        if val is not None:
            ensure(_finite(val) and 0 <= val <= 1e5, f"record.{name}", val, "0..1e5")
    ensure(p.law in PILOT_LAWS, "pilot.law", p.law, " | ".join(PILOT_LAWS))
    for name, lo, hi, unit in (("climb_power", 0, 5000, "W"), ("climb_time", 0, 3600, "s"),
                               ("hold_power", 0, 5000, "W"), ("target_height", 0, 100, "m"),
                               ("kp", 0, 1e5, "W/m"), ("ki", 0, 1e5, "W/(m s)"),
                               ("feedforward", 0, 5000, "W"), ("reaction_delay", 0, 2, "s"),
                               ("rate_limit", 1, 1e6, "W/s")):
        val = getattr(p, name)
        ensure(_finite(val) and lo <= val <= hi, f"pilot.{name}", val, f"{lo}..{hi} {unit}")
    if v.powerplant.mode == "rider":
        ensure(v.sim.integrator == "euler", "sim.integrator", v.sim.integrator,
               "euler with powerplant.mode = \"rider\" (the drivetrain constraint is exact "
               "for a step that holds the accelerations)")
        ensure(any(x.driven for x in v.rotors), "rotors", "no driven rotor",
               "at least one driven rotor with powerplant.mode = \"rider\"")
