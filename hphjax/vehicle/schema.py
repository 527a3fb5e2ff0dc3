"""The vehicle schema: frozen dataclasses of every TOML section and the names of the models a
field may choose (inflow, ground effect, blade models, geometry interpolation, power data
sets, pilot laws).

SI units inside; angles are degrees at the user edge (fields named ``*_deg``) and are
converted to radians by the builder. Data flow: TOML (package preset or user file) ->
``dict`` -> `Vehicle` (`hphjax.vehicle.config`, checked by `hphjax.vehicle.validation`) ->
`hphjax.model.model.build` (MJCF, MuJoCo, MJX) -> `hphjax.model.design.Design` (traced values).
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
