"""Typed vehicle description: frozen dataclasses, TOML loading, ``a.b=v`` overrides.

SI units inside; angles are degrees at the user edge (fields named ``*_deg``) and are
converted to radians by the builder. Every value is validated with an error that names the
field and its allowed range (`ConfigError`).

Data flow: TOML (package preset or user file) -> ``dict`` -> `Vehicle` (this module) ->
`hphjax.model.model.build` (MJCF, MuJoCo, MJX) -> `hphjax.model.design.Design` (traced values).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import tomllib
import types
import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hphjax.vehicle import polars
from hphjax.vehicle.errors import ConfigError

Scalars = float | tuple[float, ...]  # a scalar, or one value per blade element
INFLOW_MODELS = ("uniform", "local", "tiploss", "momentum", "pitt_peters")
GROUND_EFFECT_MODELS = ("atlas", "cheeseman_bennett", "hayden", "none", "table")


@dataclass(frozen=True, kw_only=True)
class AirfoilTable:
    """Tabulated section coefficients Cl(alpha, Re), Cd(alpha, Re), bilinearly interpolated.

    ``cl`` and ``cd`` are nested lists of shape (len(reynolds), len(alpha_deg)).
    """

    alpha_deg: tuple[float, ...]
    reynolds: tuple[float, ...]
    cl: tuple[tuple[float, ...], ...]
    cd: tuple[tuple[float, ...], ...]


@dataclass(frozen=True, kw_only=True)
class Airfoil:
    """Section aerodynamics of a blade element (thesis eq. 2.41-2.45).

    The lift Cl = cl_alpha (alpha - alpha0) (eq. 2.41; the thesis's symmetric section has
    the zero-lift angle ``alpha0_deg`` = 0) and the drag polar Cd = Cd0 + K Cl^2 (eq. 2.44)
    are used unless ``table`` is given. Past ``cl_max`` (|alpha - alpha0| > cl_max /
    cl_alpha) or in reversed flow the element is stalled: no lift and a flat-plate drag
    Cd = Cd0 + cd90 sin^2(alpha) opposing the local velocity (Hoerner, Fluid-Dynamic Drag,
    1965: Cd = 1.98 broadside for a flat plate). The closed-form inflow models (eq. 2.50,
    2.53 and ``momentum``) take ``cl_alpha`` and ``alpha0_deg`` also with a ``table`` (they
    are closed forms of the linear lift curve, evaluated at the pitch from zero lift).

    ``polar``: the name of a stored NeuralFoil table (`hphjax.vehicle.polars.names`); it sets
    ``table``, ``cl_alpha`` and ``alpha0_deg`` from `hphjax.vehicle.polars.airfoil_config`
    (overriding those fields where they are also given).
    """

    cl_alpha: Scalars = 6.45  # 1/rad
    alpha0_deg: Scalars = 0.0  # deg, zero-lift angle (< 0 for positive camber)
    cd0: Scalars = 0.01216
    k: Scalars = 0.013
    cl_max: float = 1.4
    cd90: float = 1.98
    table: AirfoilTable | None = None
    polar: str | None = None  # stored table name (hphjax/data/polars): sets table, cl_alpha


BLADE_MODELS = ("rigid", "hinge", "elastic")


@dataclass(frozen=True, kw_only=True)
class Hinge:
    """Centre-spring flap hinge of each blade (``blade = "hinge"``; thesis appendix B.4).

    Each blade is its own body on a hinge joint at r = offset R whose axis is the blade's
    in-plane axis normal to the span (positive flap = tip up), with a torsional spring
    ``stiffness`` K_beta and a damper. Classic flap frequency of a blade hinged at the centre
    (offset 0), eq. 2.26: lambda_beta^2 = 1 + K_beta / (I_beta Omega^2).
    """

    offset: float = 0.0  # e/R, hinge position as a fraction of R
    stiffness: float = 0.0  # K_beta, N m/rad
    damping: float = 0.0  # N m s/rad


@dataclass(frozen=True, kw_only=True)
class Elastic:
    """Elastic blade as a chain of element bodies (``blade = "elastic"``; thesis appendix B.4).

    Joint j (j = 0..N-1) sits at the inboard edge of element j (joint 0 at the root, on the
    hub). Per degree of freedom (flap, lag, feather) either give the joint stiffness directly
    (``*_stiffness``, N m/rad, one value or one per joint) or a section stiffness profile
    per element (``ei_flap``, ``ei_lag`` N m^2; ``gj`` N m^2); the joint spring then lumps the
    beam between neighbouring element centres (Hencky bar chain of a discretised
    Euler-Bernoulli beam): 1/k_j = dr / (2 EI_{j-1}) + dr / (2 EI_j), i.e. k = EI / dr for a
    uniform beam, and k_0 = 2 EI_0 / dr at the clamped root (half a bay).
    """

    flap: bool = True
    lag: bool = False
    feather: bool = False
    ei_flap: Scalars | None = None  # N m^2, per element
    ei_lag: Scalars | None = None  # N m^2, per element
    gj: Scalars | None = None  # N m^2, per element (torsion)
    flap_stiffness: Scalars | None = None  # N m/rad, per joint (overrides nothing: give one)
    lag_stiffness: Scalars | None = None
    feather_stiffness: Scalars | None = None
    flap_damping: Scalars = 0.0  # N m s/rad, per joint
    lag_damping: Scalars = 0.0
    feather_damping: Scalars = 0.0


GEOMETRY_INTERPOLATION = ("linear", "pchip", "spline")


@dataclass(frozen=True, kw_only=True)
class Geometry:
    """Blade geometry by radial stations or by laws (``[rotors.geometry]``), resolved once
    onto the element centres by `resolve_geometry` (numpy), so that the model sees per-element
    ``chord``, ``pitch_deg`` and airfoil values exactly as if they had been given per element.

    Stations: ``r`` (r/R, increasing, covering the blade root_cutout..1) with any of
    ``chord`` (m), ``pitch_deg``, ``cl_alpha``, ``cd0``, ``k`` at them (as many values as
    ``r``), interpolated onto the element centres x_j = x0 + (j + 1/2)(1 - x0)/N by
    ``interpolation``: linear | pchip (monotone piecewise-cubic Hermite, Fritsch & Carlson
    1980, SIAM J. Numer. Anal. 17(2):238-246: no overshoot between stations) | spline
    (natural cubic spline, zero second derivative at the end stations).

    Laws (x = r/R, x0 = root_cutout, s = (x - x0)/(1 - x0) along the blade):
      chord: linear taper (G1) c(x) = root_chord (1 - (1 - taper_ratio) s), taper_ratio =
        c_tip / c_root [1];
      pitch, one of: linear twist (G2) theta(x) = pitch_75_deg + twist_deg (x - 0.75)
        (twist_deg: tip minus axis, per R; Leishman, Principles of Helicopter Aerodynamics,
        2nd ed., sec. 3.3); ideal twist (G3) theta(x) = pitch_tip_deg / x (uniform inflow in
        hover, Leishman eq. 3.66); or the twist for a uniform section lift coefficient (G4)
        theta(x) = target_cl / cl_alpha(x) + phi(x), phi = atan2(lambda Omega R + V, Omega x R)
        the design inflow angle of `design_inflow_angles_deg` (thesis eq. 2.39, 2.50 at the
        element's solidity, no tip loss, out of ground effect), solved by fixed-point
        iteration; with aero.inflow = "local" the section Cl at the design point then equals
        target_cl at every element.
    """

    r: tuple[float, ...] = ()  # station r/R
    chord: tuple[float, ...] = ()  # m, at the stations
    pitch_deg: tuple[float, ...] = ()  # deg, at the stations (collective + twist)
    cl_alpha: tuple[float, ...] = ()  # 1/rad, at the stations
    cd0: tuple[float, ...] = ()
    k: tuple[float, ...] = ()
    interpolation: str = "linear"  # linear | pchip | spline
    root_chord: float | None = None  # m at r = root_cutout R (G1)
    taper_ratio: float | None = None  # c_tip / c_root (G1); None: 1
    pitch_75_deg: float | None = None  # deg at r = 0.75 R (G2)
    twist_deg: float | None = None  # deg per R, tip minus axis (G2; washout < 0)
    pitch_tip_deg: float | None = None  # deg at the tip (G3)
    target_cl: float | None = None  # section Cl at the design point (G4)


@dataclass(frozen=True, kw_only=True)
class Rotor:
    """One rotor: hub on a hinge in the carrier (or on another rotor's blade), ``n_blades``
    blades of N elements each; the blades are rigid, hinged or elastic (``blade``)."""

    name: str = "rotor"
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  # hub in carrier frame, m
    spin: int = 1  # +1: counter-clockwise seen from above (about +z of the hub), -1: clockwise
    dihedral_deg: float = 0.0  # disc tilt about the axis normal to the arm; + = outer edge up
    n_blades: int = 2
    n_elements: int = 10
    radius: float = 6.5  # m
    root_cutout: float = 0.0  # fraction of R without aero elements
    chord: Scalars = 1.0  # m, per element or scalar
    pitch_deg: Scalars = 5.0  # collective + twist, per element or scalar
    element_mass: Scalars = 0.33125  # kg
    # principal inertia of one element about its own centre, (chordwise, spanwise, normal)
    # axes, kg m^2; None: a box chord x span x 12 % chord thickness of the element's mass
    element_inertia: tuple[float, float, float] | None = None
    hub_mass: float = 0.5  # kg
    airfoil: Airfoil = field(default_factory=Airfoil)
    # chord, pitch and airfoil by radial stations or laws, resolved onto the elements
    # (replacing chord, pitch_deg, airfoil.cl_alpha/cd0/k where it gives them)
    geometry: Geometry | None = None
    # perturbation scalings (thesis ch. 4): traced design values
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    pitch_scale: float = 1.0
    # blade model: rigid (one body per rotor) | hinge (one body per blade on a flap hinge)
    # | elastic (one body per element, spring-damper joints)
    blade: str = "rigid"
    hinge: Hinge = field(default_factory=Hinge)
    elastic: Elastic = field(default_factory=Elastic)
    # powerplant: a driven rotor has the speed PID on its hub joint; an undriven one spins
    # freely on its bearing (e.g. a tip-propeller-driven main rotor)
    driven: bool = True
    rpm: float | None = None  # commanded (driven) or nominal (undriven) speed; None: powerplant
    # where the hub sits: "carrier", or the name of another rotor, on whose blade
    # ``mount_blade`` the hub sits at r = mount_r R with its axis along that blade's
    # direction of travel (a tip propeller); ``position`` and ``dihedral_deg`` then unused
    mount: str = "carrier"
    mount_blade: int = 0
    mount_r: float = 1.0
    # axial velocity through the disc at the design operating point, m/s, for the pitch check
    # (effective angle of attack); None: 0, or for a mounted rotor the parent's Omega r
    design_axial_velocity: float | None = None


@dataclass(frozen=True, kw_only=True)
class Carrier:
    """Everything that is not rotor: frame, drive and pilot, as one rigid body."""

    mass: float = 22.2  # kg
    # principal inertia (Ixx, Iyy, Izz) about the COM, kg m^2; None: four uniform arms reaching
    # the rotor hubs (Izz = m L^2 / 3, Ixx = Iyy = m L^2 / 6, L = mean hub distance)
    inertia: tuple[float, float, float] | None = None
    com_z: float = 0.0  # COM height relative to the hub plane, m (design value carrier_z)
    # fixed = true: no free joint, the carrier is welded to the world at (0, 0,
    # initial.height) with the initial attitude (a test stand; Design.height sets the height)
    fixed: bool = False


@dataclass(frozen=True, kw_only=True)
class Powerplant:
    """Hub speed loop: PID on each hub joint (thesis appendix A.2, "force actuated joint")."""

    rpm: float = 20.0  # commanded rotor speed
    kp: float = 600.0  # N m s/rad
    ki: float = 300.0  # N m/rad
    kd: float = 0.0  # N m s^2/rad
    torque_limit: float | None = None  # N m per rotor; None = unlimited, as in the thesis
    # pid: the speed loop above (the thesis mode) | rider: a human on one crank driving every
    # driven rotor ([rider], [pilot]; hphjax.model.rider), rotor speed an outcome of the power
    # balance
    mode: str = "pid"


POWER_DATASETS = ("healthy_men", "first_class", "world_class")
PILOT_LAWS = ("profile", "hold")


@dataclass(frozen=True, kw_only=True)
class Rider:
    """Human powerplant (``powerplant.mode = "rider"``; `hphjax.model.rider`, eqs. R1-R8)."""

    dataset: str = "first_class"  # power-duration curve of AeroSandbox power_human (Wilson)
    power_60s: float | None = None  # W, rescales the curve to this 60 s power; None: dataset's
    peak_power: float | None = None  # W at the optimal cadence; None: the curve at 6 s
    cadence_max_rpm: float = 240.0  # cadence of zero crank torque (R5)
    cadence_rpm: float = 90.0  # crank cadence at powerplant.rpm (sets the gear ratio)
    gear_ratio: float | None = None  # rotor / crank speed; None: rotor rpm / cadence_rpm
    efficiency: float = 0.95  # drivetrain (chain + shafts)
    crank_inertia: float = 1.0  # kg m^2 at the crank (legs, cranks, chainring)
    # the rider's body on board (`hphjax.model.rider.on_board`: every mission run adds it to the
    # carrier). mass None: not stated, and `hphjax mission` refuses to fly (no silent zero);
    # 0: nobody aboard beyond carrier.mass (a carrier mass that already holds the pilot)
    mass: float | None = None  # kg
    # COM in the carrier frame (hub-plane centre origin), m; None: (0, 0, carrier.com_z)
    position: tuple[float, float, float] | None = None
    # principal inertia about the rider's COM, kg m^2; None: a uniform box of the rider's
    # mass, 0.50 x 0.45 x 1.20 m (fore-aft x width x height; a seated rider, estimated)
    inertia: tuple[float, float, float] | None = None
    # m, (x, y) added to the position: a pilot sitting off the centre line, the disturbance
    # that lets a mission flight drift (default 1 cm sideways: centred to a centimetre)
    cg_offset: tuple[float, float] = (0.0, 0.01)


@dataclass(frozen=True, kw_only=True)
class Pilot:
    """Power command of the rider (`hphjax.model.pilot`, eqs. P1-P4)."""

    law: str = "hold"  # profile (climb power, then hold power) | hold (PI on height error)
    climb_power: float = 1100.0  # W (profile)
    climb_time: float = 10.0  # s (profile)
    hold_power: float = 650.0  # W (profile)
    target_height: float = 3.5  # m, hub-plane height (hold)
    kp: float = 400.0  # W/m (hold)
    ki: float = 40.0  # W/(m s) (hold)
    feedforward: float = 500.0  # W (hold)
    reaction_delay: float = 0.25  # s (hold)
    rate_limit: float = 1000.0  # W/s (both)


@dataclass(frozen=True, kw_only=True)
class Record:
    """A flight that happened, printed by `hphjax mission` beside its prediction (None: not
    published). Heights are of the vehicle's lowest point, drift the greatest distance of
    its reference point from the start."""

    date: str = ""  # ISO date of the flight
    pilot: str = ""
    flight_time: float | None = None  # s
    max_height: float | None = None  # m
    drift: float | None = None  # m
    pilot_power: float | None = None  # W, the reported mean pilot power
    rotor_rpm: float | None = None  # the reported rotor speed
    source: str = ""  # where the numbers are published


@dataclass(frozen=True, kw_only=True)
class Aero:
    """BEMT options (thesis sec. 2.4).

    Inflow models: ``uniform`` (2.49), ``local`` (2.50, the thesis's), ``tiploss``
    (2.51-2.53); beyond the thesis ``momentum``: the climb-consistent annulus inflow of
    Leishman eq. 3.131 with each element's own axial velocity (= ``local`` at zero climb), and
    ``pitt_peters``: 1-state dynamic inflow per rotor, m_a dnu/dt + 2 rho A nu |Vc + nu| = T
    with m_a = 8/3 rho R^3 (Pitt & Peters 1981; `hphjax.model.aero.inflow_dynamic`), its state
    carried in the rollout. ``ground_effect_mode`` says how kG enters each (see
    `hphjax.model.aero.ground`).
    """

    # uniform (2.49) | local (2.50) | tiploss (2.51-2.53) | momentum (climb-consistent) |
    # pitt_peters (dynamic, uniform 1-state)
    inflow: str = "local"
    iterations: int = 12  # fixed-point iterations of the uniform and tip-loss models
    momentum_tip_loss: bool = False  # momentum model: iterate Prandtl's F (2.51-2.53)
    # atlas | cheeseman_bennett | hayden | none | table (hphjax.model.aero.ground)
    ground_effect: str = "atlas"
    ground_effect_mode: str = "scale_inflow"  # scale_inflow (thesis 2.55) | momentum
    ge_z_over_r: tuple[float, ...] = ()  # user kG curve, with ground_effect = "table"
    ge_kg: tuple[float, ...] = ()
    ge_min_height_ratio: float = 0.02  # kG's argument is clamped below at this z/R
    ge_cb_floor: float = 0.1  # cheeseman_bennett: kG >= this floor (the curve is <= 0 below
    # z/R = 0.25)
    # rotor discs that overlap in plan (hub distance < R_i + R_j between carrier-mounted
    # rotors, e.g. a coaxial pair) are refused unless true: then a warning says that the
    # model has no rotor-rotor interference (each rotor's BEMT sees only its own wake)
    allow_overlap: bool = False


@dataclass(frozen=True, kw_only=True)
class Ground:
    """Smooth penalty ground contact computed in JAX (differentiable; no MJX constraint solver).

    `hphjax.model.ground_contact`: contact points at the carrier's COM and at each rotor hub;
    normal force k s softplus(d/s) plus a damper c d' gated by sigmoid(d/s), smoothly clamped
    at >= 0 (no pulling); smooth Coulomb friction mu N tanh(|v_t| / v_eps). On by default;
    ``enabled = false`` reproduces the thesis, which had no ground and let the vehicle fall
    during spin-up (every thesis reproduction sets it explicitly).
    Rest penetration of a level vehicle of weight W on n points: W / (n k) when that is much
    larger than ``smoothing``. Explicit Euler needs c dt / m_point < 2 (m_point: mass per point).
    """

    enabled: bool = True
    stiffness: float = 2.0e4  # N/m per contact point
    damping: float = 2.0e3  # N s/m per contact point
    friction: float = 0.5  # smooth Coulomb coefficient
    smoothing: float = 0.001  # m, softplus width of the penetration
    blade_tips: bool = False  # also contact points at the blade tips (pushing on their body)


@dataclass(frozen=True, kw_only=True)
class Environment:
    rho: float = 1.225  # kg/m^3
    g: float = 9.81  # m/s^2
    nu: float = 1.5236e-5  # m^2/s, kinematic viscosity (thesis sec. 3.4)
    # Pa s: give the viscosity as dynamic instead; validate then sets nu = mu / rho (eq. V1)
    dynamic_viscosity: float | None = None
    ground_z: float = 0.0  # m


@dataclass(frozen=True, kw_only=True)
class Initial:
    """Initial state (traced design values): hub plane height, attitude and velocities."""

    height: float = 0.65  # m, carrier frame origin (hub plane) above ground
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    yaw_deg: float = 0.0
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, world frame
    rates: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, body frame (p, q, r)
    # rotor speeds at t = 0 as a fraction of each rotor's commanded / nominal speed
    # (0: from rest, as in the thesis)
    rotor_speed_fraction: float = 0.0
    # start on the hover trim (hphjax.model.hover, free height for a free carrier): height, rotor
    # speeds and PID integrals at their equilibrium, no spin-up transient; roll, pitch,
    # velocity and rates above act as a perturbation on top (height and
    # rotor_speed_fraction are replaced by the trim's)
    trim: bool = False


@dataclass(frozen=True, kw_only=True)
class Sim:
    dt: float = 0.005  # s
    integrator: str = "euler"  # euler | rk4
    duration: float = 50.0  # s
    sample_dt: float = 0.05  # s, output sampling (a multiple of dt)


@dataclass(frozen=True, kw_only=True)
class Vehicle:
    name: str = "vehicle"
    rotors: tuple[Rotor, ...] = ()
    carrier: Carrier = field(default_factory=Carrier)
    powerplant: Powerplant = field(default_factory=Powerplant)
    aero: Aero = field(default_factory=Aero)
    env: Environment = field(default_factory=Environment)
    ground: Ground = field(default_factory=Ground)
    initial: Initial = field(default_factory=Initial)
    sim: Sim = field(default_factory=Sim)
    rider: Rider = field(default_factory=Rider)
    pilot: Pilot = field(default_factory=Pilot)
    record: Record = field(default_factory=Record)

    @property
    def n_rotors(self) -> int:
        return len(self.rotors)

    @property
    def n_steps(self) -> int:
        return int(round(self.sim.duration / self.sim.dt))

    @property
    def sample_every(self) -> int:
        return max(1, int(round(self.sim.sample_dt / self.sim.dt)))


# --------------------------------------------------------------------------- validation


def _check(cond: bool, path: str, value: Any, allowed: str) -> None:
    if not cond:
        raise ConfigError(f"{path}={_short(value)} is invalid: allowed {allowed}")


def _short(value: Any) -> str:
    """``repr(value)``, cut to one short line."""
    text = repr(value)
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
    _check(ok, path, val, rng + (f" {unit}" if unit else "") + (f" ({why})" if why else ""))


def _int_in(val: Any, path: str, lo: int, hi: int, why: str = "") -> None:
    ok = isinstance(val, int) and not isinstance(val, bool) and lo <= val <= hi
    _check(ok, path, val, f"an integer {lo}..{hi}" + (f" ({why})" if why else ""))


def _inertia_ok(vals: Any, path: str, lo: float, hi: float) -> None:
    """Three principal moments in ``lo..hi`` kg m^2 obeying A + B >= C (a rigid body)."""
    ok = (isinstance(vals, tuple | list) and len(vals) == 3
          and all(_finite(x) and lo <= x <= hi for x in vals))
    _check(ok, path, vals, f"three values {_fmt(lo)}..{_fmt(hi)} kg m^2")
    a, b, c = sorted(vals)
    _check(a + b >= c, path, vals,
           "principal moments of a rigid body: each at most the sum of the other two "
           "(A + B >= C)")


def _per_element(value: Scalars, n: int, path: str) -> tuple[float, ...]:
    vals = (value,) if isinstance(value, int | float) else tuple(value)
    _check(len(vals) in (1, n), path, list(vals), f"a scalar or exactly n_elements={n} values")
    for v in vals:
        _check(_finite(v), path, v, "finite numbers")
    return vals * n if len(vals) == 1 else vals


def stall_angle_deg(af: Airfoil, i: int = 0) -> float:
    """Attached-flow limit of the drag-polar airfoil, deg: cl_max / cl_alpha."""
    # a scalar, one value for every element, or one per element (see _per_element)
    vals = (af.cl_alpha,) if isinstance(af.cl_alpha, int | float) else tuple(af.cl_alpha)
    cla = vals[0] if len(vals) == 1 else vals[i]
    return math.degrees(af.cl_max / cla)


def rotor_rpm(v: Vehicle, i: int) -> float:
    """Commanded (driven) or nominal (undriven) speed of rotor ``i``, RPM."""
    r = v.rotors[i]
    return v.powerplant.rpm if r.rpm is None else r.rpm


MAX_PERIOD_STEPS = 20_000  # Floquet: time steps in one period of the hover orbit


def check_floquet(v: Vehicle) -> None:
    """Refuse (`ConfigError`) a vehicle whose hover orbit has no finite period for the exact
    linearisation (`hphjax.analysis.linearize.floquet`): every rotor needs a speed > 0, and one
    period 2 pi / (Nb Omega) at most `MAX_PERIOD_STEPS` steps of ``sim.dt``."""
    for i, r in enumerate(v.rotors):
        rpm = rotor_rpm(v, i)
        path = f"rotors[{i}].rpm" if r.rpm is not None else "powerplant.rpm"
        lo = 60.0 / (r.n_blades * MAX_PERIOD_STEPS * v.sim.dt)
        _check(_finite(rpm) and rpm >= lo, path, rpm,
               f">= {lo:.4g} RPM for the Floquet analysis (its period 2 pi/(Nb Omega) must "
               f"span at most {MAX_PERIOD_STEPS} steps of sim.dt={v.sim.dt:g} s; 0 RPM has "
               "no period)")


def rotor_parent(v: Vehicle, i: int) -> int:
    """Index of the rotor that rotor ``i`` is mounted on, or -1 for the carrier."""
    m = v.rotors[i].mount
    if m == "carrier":
        return -1
    hits = [k for k, r in enumerate(v.rotors) if r.name == m]
    return hits[0] if len(hits) == 1 and hits[0] != i else -2  # -2: invalid (validate says)


def element_r(r: Rotor) -> tuple[float, ...]:
    """r/R of the element centres of one blade (midpoints of N equal spans past the cutout)."""
    dr = (1.0 - r.root_cutout) / r.n_elements
    return tuple(r.root_cutout + (j + 0.5) * dr for j in range(r.n_elements))


def design_axial_velocity(v: Vehicle, i: int) -> float:
    """Axial velocity through rotor ``i``'s disc at its design point, m/s.

    ``design_axial_velocity`` if given; else, for a rotor mounted on another rotor's blade
    (tip propeller), that blade's speed Omega_parent mount_r R_parent (the main rotor's
    motion seen as axial inflow); else 0 (hover).
    """
    r = v.rotors[i]
    if r.design_axial_velocity is not None:
        return float(r.design_axial_velocity)
    k = rotor_parent(v, i)
    if k < 0:
        return 0.0
    return rotor_rpm(v, k) * 2.0 * math.pi / 60.0 * r.mount_r * v.rotors[k].radius


def _inflow_angles_deg(n_blades: int, radius: float, x: Sequence[float],
                      chord: Sequence[float], pitch_deg: Sequence[float],
                      cl_alpha: Sequence[float], omega: float, v_axial: float,
                      alpha0_deg: Sequence[float] | None = None) -> tuple[float, ...]:
    """phi_j = atan2(lambda_j Omega R + V, Omega x_j R), deg, per element (N,): lambda_j of
    eq. 2.50 at the element's whole-rotor solidity sigma = Nb c / (pi R), Cl_alpha and pitch
    from zero lift, theta - alpha0 (``alpha0_deg`` None: 0, the symmetric section)."""
    out = []
    a0s = (0.0,) * len(x) if alpha0_deg is None else alpha0_deg
    for xj, c, th_deg, cla, a0 in zip(x, chord, pitch_deg, cl_alpha, a0s):
        a = n_blades * c / (math.pi * radius) * cla  # sigma Cl_alpha
        th = math.radians(th_deg - a0)
        lam = a / 16.0 * (math.sqrt(max(1.0 + 32.0 * th * xj / a, 0.0)) - 1.0) if a > 0 else 0.0
        out.append(math.degrees(math.atan2(lam * omega * radius + v_axial, omega * xj * radius)))
    return tuple(out)


def design_inflow_angles_deg(v: Vehicle, i: int) -> tuple[float, ...]:
    """Inflow angle phi = atan2(lambda Omega R + V, Omega r R) per element of one blade, deg,
    at the design point: axial velocity V (`design_axial_velocity`), speed `rotor_rpm`,
    induced inflow lambda(r) of the thesis's local model (eq. 2.50, whole-rotor solidity,
    no tip loss, out of ground effect) at the described pitch (from zero lift: minus
    ``airfoil.alpha0_deg``).

    Used by `validate` for rotors in axial flow (V != 0, e.g. tip propellers): the effective
    angle of attack pitch - phi (eq. 2.40) must stay below stall there.
    """
    r = v.rotors[i]
    n = r.n_elements
    vax = design_axial_velocity(v, i)
    rpm = rotor_rpm(v, i)
    om = rpm * 2.0 * math.pi / 60.0 if _finite(rpm) else 0.0
    chord = _per_element(r.chord, n, f"rotors[{i}].chord")
    pitch = _per_element(r.pitch_deg, n, f"rotors[{i}].pitch_deg")
    cla = _per_element(r.airfoil.cl_alpha, n, f"rotors[{i}].airfoil.cl_alpha")
    a0 = _per_element(r.airfoil.alpha0_deg, n, f"rotors[{i}].airfoil.alpha0_deg")
    return _inflow_angles_deg(r.n_blades, r.radius, element_r(r), chord,
                              [x * r.pitch_scale for x in pitch], cla, om, vax, a0)


MAX_STATIONS = 1000  # radial stations of a blade geometry


def pchip_interpolate(xs: Sequence[float], ys: Sequence[float], x: Sequence[float]
                      ) -> np.ndarray:
    """Monotone piecewise-cubic Hermite interpolant (Fritsch & Carlson 1980) at ``x``.

    Slopes: weighted harmonic mean of the neighbouring secant slopes where they have the same
    sign, else 0 (interior); the shape-preserving three-point formula at the ends (Moler,
    Numerical Computing with MATLAB, 2004, sec. 3.4; the rule of SciPy's PchipInterpolator).
    xs: (m,) increasing; ys: (m,); x: (n,) inside [xs[0], xs[-1]]. Returns (n,).
    """
    xs, ys, x = (np.asarray(a, dtype=float) for a in (xs, ys, x))
    h = np.diff(xs)
    delta = np.diff(ys) / h
    m = len(xs)
    d = np.zeros(m)
    if m == 2:
        d[:] = delta[0]
    else:
        w1, w2 = 2 * h[1:] + h[:-1], h[1:] + 2 * h[:-1]
        same = delta[:-1] * delta[1:] > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            hm = (w1 + w2) / (w1 / delta[:-1] + w2 / delta[1:])
        d[1:-1] = np.where(same, hm, 0.0)
        for end, (h0, h1, d0, d1) in ((0, (h[0], h[1], delta[0], delta[1])),
                                      (-1, (h[-1], h[-2], delta[-1], delta[-2]))):
            e = ((2 * h0 + h1) * d0 - h0 * d1) / (h0 + h1)
            if np.sign(e) != np.sign(d0):
                e = 0.0
            elif np.sign(d0) != np.sign(d1) and abs(e) > abs(3 * d0):
                e = 3 * d0
            d[end] = e
    k = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, m - 2)
    t = (x - xs[k]) / h[k]
    h00, h10 = (1 + 2 * t) * (1 - t) ** 2, t * (1 - t) ** 2
    h01, h11 = t**2 * (3 - 2 * t), t**2 * (t - 1)
    return h00 * ys[k] + h10 * h[k] * d[k] + h01 * ys[k + 1] + h11 * h[k] * d[k + 1]


def natural_spline_interpolate(xs: Sequence[float], ys: Sequence[float], x: Sequence[float]
                               ) -> np.ndarray:
    """Natural cubic spline (second derivative 0 at both end stations) at ``x``.

    Second derivatives M from h_{i-1} M_{i-1} + 2 (h_{i-1} + h_i) M_i + h_i M_{i+1} =
    6 (delta_i - delta_{i-1}) (de Boor, A Practical Guide to Splines, 1978, ch. IV).
    xs: (m,) increasing; ys: (m,); x: (n,). Returns (n,).
    """
    xs, ys, x = (np.asarray(a, dtype=float) for a in (xs, ys, x))
    h = np.diff(xs)
    delta = np.diff(ys) / h
    m = len(xs)
    M = np.zeros(m)
    if m > 2:
        A = (np.diag(2 * (h[:-1] + h[1:])) + np.diag(h[1:-1], 1) + np.diag(h[1:-1], -1))
        M[1:-1] = np.linalg.solve(A, 6 * np.diff(delta))
    k = np.clip(np.searchsorted(xs, x, side="right") - 1, 0, m - 2)
    a, b, hk = xs[k + 1] - x, x - xs[k], h[k]
    return (M[k] * a**3 / (6 * hk) + M[k + 1] * b**3 / (6 * hk)
            + (ys[k] / hk - M[k] * hk / 6) * a + (ys[k + 1] / hk - M[k + 1] * hk / 6) * b)


def interpolate_stations(method: str, xs: Sequence[float], ys: Sequence[float],
                         x: Sequence[float]) -> tuple[float, ...]:
    """Station values ``ys`` at r/R ``xs`` (m,) interpolated at ``x`` (n,) by ``method``
    (linear | pchip | spline, see `Geometry`). Returns n floats."""
    if method == "linear":
        out = np.interp(np.asarray(x, float), np.asarray(xs, float), np.asarray(ys, float))
    elif method == "pchip":
        out = pchip_interpolate(xs, ys, x)
    elif method == "spline":
        out = natural_spline_interpolate(xs, ys, x)
    else:
        raise ValueError(f"interpolation={method!r}: allowed "
                         + " | ".join(GEOMETRY_INTERPOLATION))
    return tuple(float(y) for y in out)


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
    _check(g.interpolation in GEOMETRY_INTERPOLATION, f"{p}.interpolation", g.interpolation,
           " | ".join(GEOMETRY_INTERPOLATION))
    xs = g.r
    lists = [n for n in STATION_RANGES if getattr(g, n)]
    if xs:
        ok = (2 <= len(xs) <= MAX_STATIONS and all(_finite(x) and 0 <= x <= 1 for x in xs)
              and all(b > a for a, b in zip(xs, xs[1:])))
        _check(ok, f"{p}.r", list(xs), f"2..{MAX_STATIONS} increasing stations r/R in 0..1")
        _check(xs[0] <= x0 and xs[-1] == 1.0, f"{p}.r", list(xs),
               f"stations covering the blade from r/R <= root_cutout={x0:g} to 1 (no "
               "extrapolation)")
        _check(bool(lists), f"{p}.r", list(xs), "stations with at least one of "
               + ", ".join(f"geometry.{n}" for n in STATION_RANGES) + " given at them")
    for name in lists:
        vals = getattr(g, name)
        _check(len(vals) == len(xs), f"{p}.{name}", list(vals),
               f"as many values as {p}.r ({len(xs)} stations)")
        lo, hi, lo_open, unit = STATION_RANGES[name]
        ok = all(_finite(x) and (lo < x if lo_open else lo <= x) and (x < hi if name ==
                 "pitch_deg" else x <= hi) for x in vals)
        rng = f"{_fmt(lo)} < x <= {_fmt(hi)}" if lo_open else f"{_fmt(lo)}..{_fmt(hi)}"
        _check(ok, f"{p}.{name}", list(vals), f"{rng} {unit}".rstrip())
    if g.root_chord is not None:
        _in(g.root_chord, f"{p}.root_chord", 1e-3, 20.0, "m")
        _check(not g.chord, f"{p}.root_chord", g.root_chord,
               f"unset while {p}.chord gives the chord at stations (one of the two)")
    if g.taper_ratio is not None:
        _in(g.taper_ratio, f"{p}.taper_ratio", 0.01, 10.0, "(c_tip / c_root)")
        _check(g.root_chord is not None, f"{p}.taper_ratio", g.taper_ratio,
               f"together with {p}.root_chord (the chord at r = root_cutout R)")
    for name, lo, hi in (("pitch_75_deg", -90.0, 90.0), ("twist_deg", -90.0, 90.0),
                         ("pitch_tip_deg", -90.0, 90.0), ("target_cl", -3.0, 3.0)):
        val = getattr(g, name)
        if val is not None:
            _in(val, f"{p}.{name}", lo, hi, "deg" if name.endswith("_deg") else "")
    if g.twist_deg is not None:
        _check(g.pitch_75_deg is not None, f"{p}.twist_deg", g.twist_deg,
               f"together with {p}.pitch_75_deg (the pitch at r = 0.75 R)")
    src = _pitch_sources(g)
    if len(src) > 1:
        _check(False, f"{p}.{src[1]}", getattr(g, src[1]),
               f"unset while {p}.{src[0]} gives the pitch (one of pitch_deg stations, "
               "pitch_75_deg/twist_deg, pitch_tip_deg, target_cl)")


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
    _check(_finite(r.root_cutout) and 0.0 <= r.root_cutout < 1.0, f"{p}.root_cutout",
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
        chord = new.get("chord") or _per_element(r.chord, n, f"{p}.chord")
        cla = af.get("cl_alpha") or _per_element(r.airfoil.cl_alpha, n,
                                                 f"{p}.airfoil.cl_alpha")
        a0 = _per_element(r.airfoil.alpha0_deg, n, f"{p}.airfoil.alpha0_deg")
        for c, a, z in zip(chord, cla, a0):
            _check(1e-3 <= c <= 20.0, f"{p}.chord", c, "1e-3..20 m")
            _check(0 < a <= 20.0, f"{p}.airfoil.cl_alpha", a, "0 < x <= 20 1/rad")
            _check(-20.0 <= z <= 20.0, f"{p}.airfoil.alpha0_deg", z,
                   "-20..20 deg (zero-lift angle; cambered sections -8..0)")
        vax = design_axial_velocity(v, i)
        rpm = rotor_rpm(v, i)
        _check(vax == 0.0 or (_finite(rpm) and rpm > 0) and _finite(vax), f"{p}.geometry.target_cl",
               g.target_cl, f"with a rotor speed > 0 (the design point's axial velocity "
               f"{vax:g} m/s needs Omega)")
        om = rpm * 2.0 * math.pi / 60.0 if vax != 0.0 else 1.0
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
        _check(all(abs(t) < 90.0 for t in theta), f"{p}.geometry.target_cl", g.target_cl,
               "a target whose design pitch stays below 90 deg at every element")
        new["pitch_deg"] = tuple(theta)
    if af:
        new["airfoil"] = dataclasses.replace(r.airfoil, **af)
    out = dataclasses.replace(r, **new)
    replaced = [k for k in ("chord", "pitch_deg") if k in new]
    replaced += [f"airfoil.{k}" for k in af]
    for k in replaced:  # say so where a differing per-element value is replaced
        old = getattr(r.airfoil, k[8:]) if k.startswith("airfoil.") else getattr(r, k)
        fresh = getattr(out.airfoil, k[8:]) if k.startswith("airfoil.") else getattr(out, k)
        default = getattr(Airfoil(), k[8:]) if k.startswith("airfoil.") else getattr(Rotor(), k)
        if old != default and tuple(old if isinstance(old, tuple) else (old,) * n) != fresh:
            _warn_once(f"{p}.{k}={_short(old)} is replaced by {p}.geometry (the stations "
                       "or laws given there)")
    return out


def resolve_geometry(v: Vehicle) -> Vehicle:
    """``v`` with every rotor's `Geometry` resolved onto its elements (idempotent: a resolved
    vehicle resolves to itself). Raises `ConfigError` naming a bad geometry field."""
    if all(r.geometry is None for r in v.rotors):
        return v
    return dataclasses.replace(v, rotors=tuple(_resolve_rotor(v, i)
                                               for i in range(len(v.rotors))))


def _validate_rotor_extras(v: Vehicle, i: int) -> None:
    """Blade model, powerplant and mount fields of rotor ``i``."""
    r = v.rotors[i]
    p = f"rotors[{i}]"
    n = r.n_elements
    _check(r.blade in BLADE_MODELS, f"{p}.blade", r.blade, " | ".join(BLADE_MODELS))
    _check(isinstance(r.driven, bool), f"{p}.driven", r.driven, "true or false")
    if r.rpm is not None:
        _in(r.rpm, f"{p}.rpm", 0.0, 20000.0, "RPM")
    if r.design_axial_velocity is not None:
        _in(r.design_axial_velocity, f"{p}.design_axial_velocity", -500.0, 500.0, "m/s")
    h = r.hinge
    _check(_finite(h.offset) and 0.0 <= h.offset < 1.0, f"{p}.hinge.offset", h.offset,
           "0 <= e/R < 1")
    if r.blade == "hinge":
        x_tip = element_r(r)[-1]
        _check(h.offset < x_tip, f"{p}.hinge.offset", h.offset,
               f"inboard of the outermost element centre, e/R < {x_tip:.4g}")
    for name, hi, unit in (("stiffness", 1e9, "N m/rad"), ("damping", 1e7, "N m s/rad")):
        _in(getattr(h, name), f"{p}.hinge.{name}", 0.0, hi, unit)
    el = r.elastic
    if r.blade == "elastic":
        _check(el.flap or el.lag or el.feather, f"{p}.elastic.flap", el.flap,
               "at least one of elastic.flap, elastic.lag, elastic.feather true")
    for dof, prof in (("flap", "ei_flap"), ("lag", "ei_lag"), ("feather", "gj")):
        kname = f"{dof}_stiffness"
        kval, pval = getattr(el, kname), getattr(el, prof)
        if kval is not None:
            vals = _per_element(kval, n, f"{p}.elastic.{kname}")
            _check(all(0 <= x <= 1e9 for x in vals), f"{p}.elastic.{kname}", kval,
                   "0..1e+09 N m/rad")
        if pval is not None:
            vals = _per_element(pval, n, f"{p}.elastic.{prof}")
            _check(all(0 < x <= 1e12 for x in vals), f"{p}.elastic.{prof}", pval,
                   "0 < x <= 1e+12 N m^2")
        dval = getattr(el, f"{dof}_damping")
        vals = _per_element(dval, n, f"{p}.elastic.{dof}_damping")
        _check(all(0 <= x <= 1e7 for x in vals), f"{p}.elastic.{dof}_damping", dval,
               "0..1e+07 N m s/rad")
        if r.blade == "elastic" and getattr(el, dof):
            _check((kval is None) != (pval is None), f"{p}.elastic.{kname}", kval,
                   f"exactly one of elastic.{kname} (per joint) or elastic.{prof} "
                   "(per element) while elastic." + dof + " = true")
    # checked even while unused (mount = "carrier"): no nonsense is stored silently
    _in(r.mount_r, f"{p}.mount_r", 0.0, 1.5, "(r/R of the parent rotor)")
    _int_in(r.mount_blade, f"{p}.mount_blade", 0, MAX_BLADES - 1)
    if r.mount == "carrier":
        return
    k = rotor_parent(v, i)
    names = [x.name for x in v.rotors]
    _check(k >= 0, f"{p}.mount", r.mount,
           "carrier or the name of exactly one other rotor (" + ", ".join(names) + ")")
    parent = v.rotors[k]
    _check(parent.mount == "carrier", f"{p}.mount", r.mount,
           "a rotor that is itself mounted on the carrier (one level of nesting)")
    _check(isinstance(r.mount_blade, int) and 0 <= r.mount_blade < parent.n_blades,
           f"{p}.mount_blade", r.mount_blade, f"0..{parent.n_blades - 1}")
    lo = parent.hinge.offset if parent.blade == "hinge" else 0.0
    _check(_finite(r.mount_r) and lo < r.mount_r <= 1.5, f"{p}.mount_r", r.mount_r,
           f"{lo} < r/R <= 1.5 of the parent rotor")
    _check(r.dihedral_deg == 0.0, f"{p}.dihedral_deg", r.dihedral_deg,
           "0 for a rotor mounted on a blade")


_WARNED: set[str] = set()


def _warn_once(msg: str) -> None:
    """One line on stderr, once per process (validation runs at load and again at build)."""
    if msg not in _WARNED:
        _WARNED.add(msg)
        sys.stderr.write(f"hphjax: warning: {msg}\n")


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
            _check(v.aero.allow_overlap, f"rotors[{j}].position", rj.position,
                   f"a hub at least R{i} + R{j} = {ri.radius + rj.radius:.4g} m in plan from "
                   f"rotors[{i}]'s ({rj.name}'s disc overlaps {ri.name}'s; the model has no "
                   "rotor-rotor interference; aero.allow_overlap = true accepts it with a "
                   "warning)")
            _warn_once(f"{what}; accepted by aero.allow_overlap = true, but the model has no "
                       "rotor-rotor interference: each rotor's BEMT sees only its own wake")


LABEL_RULE = ("1..80 printable characters, not starting with '.', without $ / or \\ (a label "
              "for plots and reports, never a file name)")


def _label_ok(name: Any) -> bool:
    return (isinstance(name, str) and 1 <= len(name) <= 80 and name.isprintable()
            and not set(name) & set("$\\/") and not name.startswith("."))


def validate(v: Vehicle) -> Vehicle:
    """Check every field; raise `ConfigError` naming the first bad one. Returns ``v`` with its
    blade geometry resolved onto the elements (`resolve_geometry`; ``v`` itself without one)."""
    _check(_label_ok(v.name), "name", v.name, LABEL_RULE)
    _check(1 <= len(v.rotors) <= MAX_ROTORS, "rotors", len(v.rotors),
           f"1..{MAX_ROTORS} rotors")
    v = resolve_geometry(v)
    total = 0
    for i, r in enumerate(v.rotors):
        p = f"rotors[{i}]"
        _check(_label_ok(r.name), f"{p}.name", r.name, LABEL_RULE)
        # sizes first: everything below allocates per element
        _int_in(r.n_elements, f"{p}.n_elements", 1, MAX_ELEMENTS,
                "every element's BEMT is computed each step; results converge by ~20")
        _int_in(r.n_blades, f"{p}.n_blades", 1, MAX_BLADES,
                "each blade is a body of the multi-body model")
        total += r.n_elements * r.n_blades
        _check(total <= MAX_ELEMENTS_TOTAL, f"{p}.n_elements", r.n_elements,
               f"at most {MAX_ELEMENTS_TOTAL} blade elements in the whole vehicle "
               f"(n_blades x n_elements summed over rotors; {total} up to rotor {i})")
        _in(r.radius, f"{p}.radius", 0.05, 50.0, "m",
            "the largest helicopter rotors are 17 m; human-powered ones up to 20 m")
        _check(r.spin in (1, -1) and not isinstance(r.spin, bool), f"{p}.spin", r.spin,
               "+1 or -1")
        _check(_finite(r.root_cutout) and 0.0 <= r.root_cutout < 1.0, f"{p}.root_cutout",
               r.root_cutout, "0 <= x < 1")
        _check(len(r.position) == 3 and all(_finite(x) and abs(x) <= 100 for x in r.position),
               f"{p}.position", r.position, "three numbers -100..100 m")
        _check(_finite(r.dihedral_deg) and abs(r.dihedral_deg) <= 45, f"{p}.dihedral_deg",
               r.dihedral_deg, "-45..45 deg")
        _in(r.hub_mass, f"{p}.hub_mass", 1e-3, 1e3, "kg")
        n = r.n_elements
        for name, lo, hi, unit in (("chord", 1e-3, 20.0, "m"),
                                   ("element_mass", 1e-4, 1e3, "kg")):
            vals = _per_element(getattr(r, name), n, f"{p}.{name}")
            _check(all(lo <= x <= hi for x in vals), f"{p}.{name}", getattr(r, name),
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
            _check(all((lo < x if lo_open else lo <= x) and x <= hi for x in vals),
                   f"{p}.airfoil.{name}", getattr(af, name), f"{rng} {unit}".rstrip())
        _in(af.cl_max, f"{p}.airfoil.cl_max", 0.0, 100.0, lo_open=True,
            why="real sections stay below 5; a large value turns stall off")
        _in(af.cd90, f"{p}.airfoil.cd90", 0.0, 3.0, why="a flat plate broadside: 1.98")
        for s, name in ((r.mass_scale, "mass_scale"), (r.inertia_scale, "inertia_scale"),
                        (r.pitch_scale, "pitch_scale")):
            _check(_finite(s) and 0.1 <= s <= 10, f"{p}.{name}", s, "0.1..10")
        eff = [x * r.pitch_scale for x in pitch]
        for x in eff:
            _check(abs(x) < 90.0, f"{p}.pitch_deg", x, "|pitch| < 90 deg")
        _validate_rotor_extras(v, i)
        rpm = rotor_rpm(v, i)
        if _finite(rpm) and _finite(r.radius):
            rpm_max = SPEED_OF_SOUND / r.radius * 60.0 / (2.0 * math.pi)
            _check(rpm <= rpm_max, f"{p}.rpm" if r.rpm is not None else "powerplant.rpm", rpm,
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
            a0 = _per_element(af.alpha0_deg, n, f"{p}.airfoil.alpha0_deg")
            for j, x in enumerate(eff):
                lim = stall_angle_deg(af, j)
                zl = f" - alpha0 {a0[j]:.2f} deg" if a0[j] != 0.0 else ""
                if v_ax == 0.0 and not twisted:
                    _check(abs(x - a0[j]) < lim, f"{p}.pitch_deg", x,
                           f"|pitch{zl}| below the stall angle cl_max/cl_alpha = {lim:.2f} deg")
                else:
                    _check(abs(x - phi[j] - a0[j]) < lim, f"{p}.pitch_deg[{j}]", x,
                           f"|pitch - inflow angle {phi[j]:.2f} deg{zl}| (the effective angle "
                           f"of attack) below the stall angle cl_max/cl_alpha = {lim:.2f} "
                           f"deg{at}")
        else:
            t = af.table
            _check(len(t.alpha_deg) >= 2 and list(t.alpha_deg) == sorted(t.alpha_deg),
                   f"{p}.airfoil.table.alpha_deg", t.alpha_deg, "at least 2 increasing angles")
            _check(all(_finite(x) and abs(x) <= 180 for x in t.alpha_deg),
                   f"{p}.airfoil.table.alpha_deg", t.alpha_deg, "angles -180..180 deg")
            _check(len(t.reynolds) >= 1 and list(t.reynolds) == sorted(t.reynolds),
                   f"{p}.airfoil.table.reynolds", t.reynolds, "increasing Reynolds numbers")
            _check(all(_finite(x) and 0 < x <= 1e9 for x in t.reynolds),
                   f"{p}.airfoil.table.reynolds", t.reynolds, "Reynolds numbers 0 < Re <= 1e9")
            for name in ("cl", "cd"):
                tab = getattr(t, name)
                ok = len(tab) == len(t.reynolds) and all(len(row) == len(t.alpha_deg)
                                                          for row in tab)
                _check(ok, f"{p}.airfoil.table.{name}", f"{len(tab)} rows",
                       f"{len(t.reynolds)} rows of {len(t.alpha_deg)} values")
                lo = -10.0 if name == "cl" else 0.0
                _check(all(_finite(x) and lo <= x <= 10 for row in tab for x in row),
                       f"{p}.airfoil.table.{name}", "a value", f"numbers {_fmt(lo)}..10")
            for j, x in enumerate(eff):
                a = x - phi[j]
                _check(t.alpha_deg[0] <= a <= t.alpha_deg[-1], f"{p}.pitch_deg", x,
                       f"pitch - inflow angle ({a:.2f} deg) inside the airfoil table "
                       f"{t.alpha_deg[0]}..{t.alpha_deg[-1]} deg{at}")
        if r.element_inertia is not None:
            _inertia_ok(r.element_inertia, f"{p}.element_inertia", 1e-9, 1e4)
    c = v.carrier
    _in(c.mass, "carrier.mass", 1e-3, 1e4, "kg")
    _check(isinstance(c.fixed, bool), "carrier.fixed", c.fixed, "true or false")
    _check(_finite(c.com_z) and abs(c.com_z) <= 20, "carrier.com_z", c.com_z, "-20..20 m")
    if c.inertia is not None:
        _inertia_ok(c.inertia, "carrier.inertia", 1e-6, 1e6)
    pp = v.powerplant
    _check(_finite(pp.rpm) and 0 <= pp.rpm <= 2000, "powerplant.rpm", pp.rpm, "0..2000 RPM")
    for name, unit in (("kp", "N m s/rad"), ("ki", "N m/rad"), ("kd", "N m s^2/rad")):
        _in(getattr(pp, name), f"powerplant.{name}", 0.0, 1e6, unit)
    if pp.torque_limit is not None:
        _in(pp.torque_limit, "powerplant.torque_limit", 0.0, 1e6, "N m", lo_open=True)
    a = v.aero
    _check(a.inflow in INFLOW_MODELS, "aero.inflow", a.inflow, " | ".join(INFLOW_MODELS))
    _check(a.ground_effect in GROUND_EFFECT_MODELS, "aero.ground_effect", a.ground_effect,
           " | ".join(GROUND_EFFECT_MODELS))
    _in(a.ge_cb_floor, "aero.ge_cb_floor", 0.0, 1.0, lo_open=True,
        why="the floor of the cheeseman_bennett kG")
    _check(isinstance(a.allow_overlap, bool), "aero.allow_overlap", a.allow_overlap,
           "true or false")
    _check_overlap(v)
    _check(a.ground_effect_mode in ("scale_inflow", "momentum"), "aero.ground_effect_mode",
           a.ground_effect_mode, "scale_inflow | momentum")
    _check(isinstance(a.iterations, int) and 1 <= a.iterations <= 200, "aero.iterations",
           a.iterations, "an integer 1..200")
    _in(a.ge_min_height_ratio, "aero.ge_min_height_ratio", 0.0, 1.0, lo_open=True)
    zr, kg = a.ge_z_over_r, a.ge_kg
    _check(len(zr) <= 1000 and all(_finite(x) and 0 <= x <= 100 for x in zr),
           "aero.ge_z_over_r", zr, "at most 1000 values 0..100 (z/R)")
    _check(len(kg) <= 1000 and all(_finite(x) and 0 < x <= 1.5 for x in kg), "aero.ge_kg", kg,
           "at most 1000 values 0 < kG <= 1.5")
    if a.ground_effect == "table":
        _check(len(zr) >= 2 and len(zr) == len(kg) and list(zr) == sorted(zr),
               "aero.ge_z_over_r", zr, "at least 2 increasing values, as many as aero.ge_kg")
    gr = v.ground
    for name, hi, unit in (("stiffness", 1e9, "N/m"), ("damping", 1e7, "N s/m"),
                           ("friction", 10.0, "")):
        _in(getattr(gr, name), f"ground.{name}", 0.0, hi, unit)
    if gr.enabled:
        _check(_finite(gr.stiffness) and gr.stiffness > 0, "ground.stiffness", gr.stiffness,
               "> 0 N/m while ground.enabled")
    _check(_finite(gr.smoothing) and 1e-6 <= gr.smoothing <= 1.0, "ground.smoothing",
           gr.smoothing, "1e-6..1 m")
    e = v.env
    _in(e.rho, "env.rho", 0.0, 100.0, "kg/m^3", "sea-level air 1.225; Venus's surface 65",
        lo_open=True)
    _in(e.g, "env.g", 0.0, 100.0, "m/s^2", "Earth 9.81; Jupiter 24.8")
    _in(e.nu, "env.nu", 1e-8, 1.0, "m^2/s", "air 1.5e-5")
    if e.dynamic_viscosity is not None:
        _in(e.dynamic_viscosity, "env.dynamic_viscosity", 1e-8, 10.0, "Pa s", "air 1.8e-5")
        nu = e.dynamic_viscosity / e.rho  # (V1)
        _check(e.nu in (Environment().nu, nu), "env.dynamic_viscosity", e.dynamic_viscosity,
               f"unset while env.nu={e.nu:g} m^2/s is given (one of env.nu, kinematic, or "
               "env.dynamic_viscosity, dynamic)")
        _check(1e-8 <= nu <= 1.0, "env.dynamic_viscosity", e.dynamic_viscosity,
               f"a value giving nu = mu / env.rho in 1e-8..1 m^2/s (here {nu:.4g})")
        v = dataclasses.replace(v, env=dataclasses.replace(e, nu=nu))
    _in(e.ground_z, "env.ground_z", -1e4, 1e4, "m")
    s = v.sim
    _check(_finite(s.dt) and 1e-5 <= s.dt <= 0.05, "sim.dt", s.dt, "1e-5..0.05 s")
    _check(s.integrator in ("euler", "rk4"), "sim.integrator", s.integrator, "euler | rk4")
    _check(_finite(s.duration) and s.dt <= s.duration <= 3600, "sim.duration", s.duration,
           "dt..3600 s")
    _check(_finite(s.sample_dt) and s.dt <= s.sample_dt <= s.duration, "sim.sample_dt",
           s.sample_dt, "dt..duration s")
    _check(s.duration / s.sample_dt <= MAX_SAMPLES, "sim.sample_dt", s.sample_dt,
           f"at least sim.duration / {MAX_SAMPLES} = {s.duration / MAX_SAMPLES:g} s (the "
           "sampled trajectory is held in memory)")
    # the rollout samples every `sample_every` steps: both ratios whole numbers
    per_sample = s.sample_dt / s.dt
    _check(_whole(per_sample), "sim.dt", s.dt,
           f"a divisor of sim.sample_dt={_fmt(s.sample_dt)} s (here sample_dt / dt = "
           f"{per_sample:.6g}, not a whole number)")
    samples = s.duration / s.sample_dt
    _check(_whole(samples), "sim.duration", s.duration,
           f"a multiple of sim.sample_dt={_fmt(s.sample_dt)} s (here {samples:.6g} samples, "
           "not a whole number)")
    ini = v.initial
    _check(_finite(ini.height) and -10 <= ini.height <= 1000, "initial.height", ini.height,
           "-10..1000 m")
    for name in ("roll_deg", "pitch_deg", "yaw_deg"):
        val = getattr(ini, name)
        _check(_finite(val) and abs(val) <= 90, f"initial.{name}", val, "-90..90 deg")
    for name, hi, unit in (("velocity", 100.0, "m/s"), ("rates", 100.0, "rad/s")):
        val = getattr(ini, name)
        _check(len(val) == 3 and all(_finite(x) and abs(x) <= hi for x in val),
               f"initial.{name}", val, f"three numbers -{_fmt(hi)}..{_fmt(hi)} {unit}")
    _check(_finite(ini.rotor_speed_fraction) and 0.0 <= ini.rotor_speed_fraction <= 2.0,
           "initial.rotor_speed_fraction", ini.rotor_speed_fraction, "0..2")
    _validate_rider(v)
    return v


def _validate_rider(v: Vehicle) -> None:
    """``powerplant.mode`` and the ``[rider]`` / ``[pilot]`` sections."""
    _check(v.powerplant.mode in ("pid", "rider"), "powerplant.mode", v.powerplant.mode,
           "pid | rider")
    r, p = v.rider, v.pilot
    _check(r.dataset in POWER_DATASETS, "rider.dataset", r.dataset, " | ".join(POWER_DATASETS))
    for name, lo, hi, unit in (("power_60s", 50, 3000, "W"), ("peak_power", 100, 5000, "W"),
                               ("gear_ratio", 1e-3, 100, "")):
        val = getattr(r, name)
        if val is not None:
            _check(_finite(val) and lo <= val <= hi, f"rider.{name}", val, f"{lo}..{hi} {unit}")
    for name, lo, hi, unit in (("cadence_max_rpm", 30, 1000, "RPM"),
                               ("cadence_rpm", 10, 500, "RPM"), ("efficiency", 0.1, 1.0, ""),
                               ("crank_inertia", 1e-3, 1e3, "kg m^2")):
        val = getattr(r, name)
        _check(_finite(val) and lo <= val <= hi, f"rider.{name}", val, f"{lo}..{hi} {unit}")
    _check(r.cadence_rpm < r.cadence_max_rpm, "rider.cadence_rpm", r.cadence_rpm,
           f"below rider.cadence_max_rpm={r.cadence_max_rpm}")
    if r.mass is not None:
        _check(_finite(r.mass) and 0 <= r.mass <= 200, "rider.mass", r.mass,
               "0..200 kg (0: nobody aboard beyond carrier.mass)")
    if r.position is not None:
        _check(len(r.position) == 3 and all(_finite(x) and abs(x) <= 50 for x in r.position),
               "rider.position", r.position, "three numbers -50..50 m (carrier frame)")
    if r.inertia is not None:
        _inertia_ok(r.inertia, "rider.inertia", 1e-3, 1e3)
    _check(len(r.cg_offset) == 2 and all(_finite(x) and abs(x) <= 2 for x in r.cg_offset),
           "rider.cg_offset", r.cg_offset, "two numbers -2..2 m (x, y in the carrier frame)")
    rec = v.record
    for name in ("flight_time", "max_height", "drift", "pilot_power", "rotor_rpm"):
        val = getattr(rec, name)
        if val is not None:
            _check(_finite(val) and 0 <= val <= 1e5, f"record.{name}", val, "0..1e5")
    _check(p.law in PILOT_LAWS, "pilot.law", p.law, " | ".join(PILOT_LAWS))
    for name, lo, hi, unit in (("climb_power", 0, 5000, "W"), ("climb_time", 0, 3600, "s"),
                               ("hold_power", 0, 5000, "W"), ("target_height", 0, 100, "m"),
                               ("kp", 0, 1e5, "W/m"), ("ki", 0, 1e5, "W/(m s)"),
                               ("feedforward", 0, 5000, "W"), ("reaction_delay", 0, 2, "s"),
                               ("rate_limit", 1, 1e6, "W/s")):
        val = getattr(p, name)
        _check(_finite(val) and lo <= val <= hi, f"pilot.{name}", val, f"{lo}..{hi} {unit}")
    if v.powerplant.mode == "rider":
        _check(v.sim.integrator == "euler", "sim.integrator", v.sim.integrator,
               "euler with powerplant.mode = \"rider\" (the drivetrain constraint is exact "
               "for a step that holds the accelerations)")
        _check(any(x.driven for x in v.rotors), "rotors", "no driven rotor",
               "at least one driven rotor with powerplant.mode = \"rider\"")


# --------------------------------------------------------------------------- dict <-> dataclass


def _convert(tp: Any, value: Any, path: str) -> Any:
    """Convert a TOML value to the annotated type ``tp``; raise ConfigError naming ``path``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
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
    if dataclasses.is_dataclass(tp):
        if isinstance(tp, type) and isinstance(value, tp):
            return value
        if not isinstance(value, dict):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed a table of fields")
        return from_dict(tp, value, path)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed a list")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], x, f"{path}[{i}]") for i, x in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{path}={_short(value)} is invalid: allowed a list of {len(args)}")
        return tuple(_convert(a, x, f"{path}[{i}]") for i, (a, x) in enumerate(zip(args, value)))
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
    _check(isinstance(name, str) and name in stored, path, name,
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
            sys.stderr.write(f"hphjax: warning: {label}: its {n_own} [[rotors]] replace all "
                             f"{n_base} rotors of base {base!r} (an array replaces the base's "
                             "whole array; to change one rotor use overrides = "
                             "[\"rotors.N.field=value\"])\n")
        data = _deep_merge(parent, data)
    if sets:
        data = apply_overrides(data, sets)
    return data


def parse_override(text: str) -> tuple[list[str | int], Any]:
    """``"rotors.0.pitch_deg=5.25"`` -> (["rotors", 0, "pitch_deg"], 5.25) (TOML value syntax)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r} is invalid: allowed path=value, e.g. sim.duration=20")
    key, raw = text.split("=", 1)
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # bare string
    except RecursionError:
        raise ConfigError(f"--set {key.strip()}: value nested too deeply") from None
    parts: list[str | int] = [int(p) if p.isdigit() else p for p in key.strip().split(".")]
    return parts, value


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


def load(preset: str | None = None, path: str | Path | None = None,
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
    """`load` with every rotor on the stored ``polar`` table
    (`hphjax.vehicle.polars.with_polar`)."""
    data = apply_overrides(load_dict(preset, path), overrides)
    return vehicle_from_dict(polars.with_polar(data, polar, reynolds))
