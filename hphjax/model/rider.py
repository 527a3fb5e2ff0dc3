"""A human powerplant: power-duration envelope, crank torque-cadence limit, drivetrain.

Replaces the thesis's unlimited-torque speed PID (appendix A.2; appendix B.5 asks for "power
saturation, endurance, gear ratio") when ``powerplant.mode = "rider"``. Rotor speed is then
an outcome of the power balance, not a command.

Power-duration curve (the published model)
    AeroSandbox ``aerosandbox.library.power_human`` (P. Sharpe), a fit to D. G. Wilson,
    *Bicycling Science* (3rd ed., 2004), fig. 2.4 (NASA SP-3006, Whitt 1971, Wilson):

        P_pd(T) = a m^(b0 + b1 L + b2 L^2),   m = T / 60 s,  L = log10 m          (R1)

    valid for 6 s <= T <= 60,000 s; coefficients in `POWER_HUMAN`. 60 s values: 373 W
    (healthy men), 502 W (first-class athletes), 870 W (world-class athletes).

Fatigue state: the two-parameter critical-power model (Monod & Scherrer 1965, Ergonomics
8:329; Morton 2006, Eur J Appl Physiol 96:339), fitted to (R1):

        P(T) = CP + W' / T          (all-out constant power P lasts T = W' / (P - CP))  (R2)
        dW_bal/dt = -(P - CP),  0 <= W_bal <= W'                                         (R3)

(R3) is the linear "W' balance": above CP the rider spends W', below it recovers at the same
rate. Power available at a balance W_bal (the envelope; a smooth gate, reserve w_r):

        P_env = CP + (P_peak - CP) clip(W_bal / w_r, 0, 1)                              (R4)

so a rider with W' left may produce up to P_peak and an exhausted one CP; a constant effort P
clipped by (R4) ends after T = W'/(P - CP), i.e. (R2). `fit_cp_model` fits (CP, W') to (R1)
over 10-300 s, exact at 60 s (max relative error of (R2) against (R1) in 10-300 s: healthy
men 10 %, first-class 8 %, world-class 17 %; `cp_fit_error`). First-class: CP = 430 W,
W' = 4.37 kJ, P_peak = P_pd(6 s) = 1006 W.

Crank torque limit: the linear torque-cadence relation of maximal cycling (Martin, Wagner &
Coyle 1997, Med Sci Sports Exerc 29:1505; Dorel et al. 2005, Int J Sports Med 26:739):

        tau_max(w_c) = tau0 (1 - w_c / w_max),  P_peak = tau0 w_max / 4 at w_max / 2     (R5)

Rider torque for a power target P* (the pilot's command clipped by (R4)):

        tau_r = clip(min(tau_max(w_c), P* / max(w_c, w_eps)), 0, .)                      (R6)

The rider's body (`on_board`): the rider's mass m_p at p = position + (cg_offset, 0) in the
carrier frame joins the carrier (frame mass m_c, COM (0, 0, z_c), principal inertia I_c) as one
rigid body, by the parallel-axis theorem:

        m = m_c + m_p,   G = (m_c (0, 0, z_c) + m_p p) / m                              (R9)
        I_kk = I_c,kk + m_c |(0, 0, z_c) - G|_perp,k^2 + I_p,kk + m_p |p - G|_perp,k^2      (R10)

(|.|_perp,k: the distance from axis k; products of inertia are dropped: the carrier's inertia
is principal in the schema). A horizontal COM offset G_xy is carried exactly by moving every
carrier-mounted hub by -G_xy (the rigid body is the same; the carrier frame origin then lies
on the vertical through the COM); G_z becomes carrier.com_z.

Drivetrain: one crank (speed w_c, inertia I_c: legs, crank, chain) drives every driven rotor
through a rigid transmission of ratio G_i = Omega_i / w_c and efficiency eta (losses
(1 - eta) tau_r w_c while driving). With Q_i the shaft torques on the rotor hubs:

        I_c dw_c/dt = eta tau_r - sum_i G_i Q_i                                          (R7)
        Omega_i = G_i w_c  (every driven rotor)                                          (R8)

(R8) is imposed at the acceleration level: the Q_i are the constraint torques solved with the
rigid-body equations (`constraint_torques`). The reaction of the crank's own angular momentum
on the carrier (I_c dw_c/dt about the crank axis) is neglected; the rider's pedal force reacts
inside the carrier (internal).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import ArrayLike, DTypeLike

# (a, b0, b1, b2) of (R1), AeroSandbox aerosandbox/library/power_human.py
from hphjax.vehicle.derived import rotor_rpm
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import Vehicle
from hphjax.vehicle.units import rpm_to_rad_s
from hphjax.vehicle.validation import validate

POWER_HUMAN = {
    "healthy_men": (373.153360, -0.173127, 0.083282, -0.042785),
    "first_class": (502.332185, -0.179030, 0.097926, -0.024855),
    "world_class": (869.963370, -0.234291, 0.064395, -0.009197),
}
DATASETS = tuple(POWER_HUMAN)
FIT_RANGE_S = (10.0, 300.0)
RESERVE_FRACTION = 0.02  # w_r of (R4) as a fraction of W'
OMEGA_EPS = 0.05  # rad/s, w_eps of (R6)


def power_human(duration_s: ArrayLike, dataset: str = "first_class") -> jax.Array:
    """Sustainable power (W) for an effort of ``duration_s`` seconds, eq. (R1).

    Args: duration_s: scalar or array, s (fit valid 6..60000 s). Returns: same shape, W.
    """
    a, b0, b1, b2 = POWER_HUMAN[dataset]
    m = jnp.asarray(duration_s) / 60.0
    lg = jnp.log10(m)
    return a * m ** (b0 + b1 * lg + b2 * lg ** 2)


def fit_cp_model(dataset: str = "first_class", p60: float | None = None) -> tuple[float, float]:
    """(CP W, W' J) of (R2) fitted to (R1) over `FIT_RANGE_S`, exact at T = 60 s.

    CP = P60 - W'/60; W' minimises sum_T ((P60 + W'(1/T - 1/60)) / P_pd(T) - 1)^2 (linear least
    squares, 64 log-spaced T). ``p60`` rescales the curve to that 60 s power (a stronger or
    weaker rider of the same curve shape).
    """
    t = np.geomspace(*FIT_RANGE_S, 64)
    p = np.asarray(power_human(t, dataset))
    p60_0 = float(power_human(60.0, dataset))
    x = (1.0 / t - 1.0 / 60.0) / p
    y = 1.0 - p60_0 / p
    wp = float(x @ y / (x @ x))
    s = 1.0 if p60 is None else p60 / p60_0
    return s * (p60_0 - wp / 60.0), s * wp


def cp_fit_error(dataset: str = "first_class") -> float:
    """Max relative error of (R2) against (R1) over `FIT_RANGE_S`."""
    cp, wp = fit_cp_model(dataset)
    t = np.geomspace(*FIT_RANGE_S, 200)
    p = np.asarray(power_human(t, dataset))
    return float(np.max(np.abs((cp + wp / t) / p - 1.0)))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RiderParams:
    """Traced rider, drivetrain and pilot values (SI). nr = number of rotors.

    Attributes:
      cp: () W critical power (R2). wprime: () J anaerobic capacity W' (R2).
      torque0: () N m crank torque at zero cadence (R5). cadence_max: () rad/s (R5).
      gear: (nr,) rotor speed / crank speed G_i (R8) (undriven rotors: unused).
      efficiency: () drivetrain efficiency eta (R7). crank_inertia: () kg m^2 I_c (R7).
      climb_power, climb_time, hold_power: () W, s, W: the commanded-power profile.
      target_height: () m, the height-holding pilot's target (lowest point of the cockpit).
      kp: () W/m, ki: () W/(m s), feedforward: () W: the pilot's PI law.
      rate_limit: () W/s, the pilot's power-rate limit.
    """

    cp: jax.Array
    wprime: jax.Array
    torque0: jax.Array
    cadence_max: jax.Array
    gear: jax.Array
    efficiency: jax.Array
    crank_inertia: jax.Array
    climb_power: jax.Array
    climb_time: jax.Array
    hold_power: jax.Array
    target_height: jax.Array
    kp: jax.Array
    ki: jax.Array
    feedforward: jax.Array
    rate_limit: jax.Array

    def replace(self, **kw: Any) -> RiderParams:
        return dataclasses.replace(self, **kw)

    @property
    def peak_power(self) -> jax.Array:
        """P_peak = tau0 w_max / 4 (R5), W."""
        return self.torque0 * self.cadence_max / 4.0

    @property
    def power_60s(self) -> jax.Array:
        """The 60 s all-out power CP + W'/60 (R2), W: the rider's "level"."""
        return self.cp + self.wprime / 60.0


def scale_level(p: RiderParams, p60: float | jax.Array) -> RiderParams:
    """The same rider scaled to a 60 s power ``p60`` (W; traced): CP, W' and tau0 scale by
    p60 / P60 (the curve's shape, the cadence range and the drivetrain are kept)."""
    s = p60 / p.power_60s
    return p.replace(cp=p.cp * s, wprime=p.wprime * s, torque0=p.torque0 * s)


class RiderState(NamedTuple):
    """Rider/drivetrain/pilot state carried in `hphjax.model.rollout.SimState.rider`
    (scalars ())."""

    crank_omega: jax.Array  # () rad/s crank speed w_c
    wbal: jax.Array  # () J W' balance (R3)
    power_cmd: jax.Array  # () W the pilot's rate-limited command
    integral: jax.Array  # () m s, the pilot's integral of the height error
    delay: jax.Array  # (nd,) m, heights seen by the pilot, oldest first (reaction delay)
    power: jax.Array  # () W rider power tau_r w_c of the last step
    power_env: jax.Array  # () W the envelope (R4) of the last step
    torque: jax.Array  # () N m rider crank torque of the last step
    # energy accounts since t = 0, J (midpoint-rule powers over each step)
    e_rider: jax.Array  # rider work int tau_r w_c
    e_loss: jax.Array  # drivetrain losses (1 - eta) int tau_r w_c
    w_shaft: jax.Array  # shaft work into the rotors int sum Q_i Omega_i
    w_aero: jax.Array  # work of the aero loads on the bodies (negative: work done on the air)
    w_ground: jax.Array  # work of the ground loads on the bodies


def envelope(p: RiderParams, wbal: jax.Array) -> jax.Array:
    """Power available (W) at W' balance ``wbal`` (J), eq. (R4). Shapes: () -> ()."""
    gate = jnp.clip(wbal / (RESERVE_FRACTION * p.wprime), 0.0, 1.0)
    return p.cp + (p.peak_power - p.cp) * gate


def torque_limit(p: RiderParams, crank_omega: jax.Array) -> jax.Array:
    """Crank torque limit tau_max(w_c) (N m), eq. (R5), >= 0."""
    return jnp.maximum(p.torque0 * (1.0 - crank_omega / p.cadence_max), 0.0)


def crank_torque(p: RiderParams, crank_omega: jax.Array, power_target: jax.Array) -> jax.Array:
    """Rider crank torque (N m) for a power target (W), eq. (R6)."""
    tau = power_target / jnp.maximum(crank_omega, OMEGA_EPS)
    return jnp.clip(tau, 0.0, torque_limit(p, crank_omega))


def update_wbal(p: RiderParams, wbal: jax.Array, power: jax.Array, dt: float) -> jax.Array:
    """One explicit step of (R3), clipped to [0, W']."""
    return jnp.clip(wbal - (power - p.cp) * dt, 0.0, p.wprime)


def constraint_torques(minv_b: jax.Array, b: jax.Array, qacc0: jax.Array, gear: jax.Array,
                       tau_r: jax.Array, p: RiderParams) -> tuple[jax.Array, jax.Array]:
    """Shaft torques Q (nd,) N m and crank acceleration (rad/s^2) enforcing (R7)-(R8).

    With the rigid-body equations M qacc = f + B Q (B (nv, nd): column i the spin sign on the
    hub dof of driven rotor i), qacc = qacc0 + M^-1 B Q, and (R8) differentiated,
    B^T qacc = G a_c with a_c = (eta tau_r - G.Q) / I_c:

        (B^T M^-1 B + G G^T / I_c) Q = G eta tau_r / I_c - B^T qacc0

    Args: minv_b (nv, nd) M^-1 B; b (nv, nd); qacc0 (nv,) acceleration with Q = 0;
      gear (nd,) G of the driven rotors; tau_r () rider torque.
    """
    ic = p.crank_inertia
    a = b.T @ minv_b + jnp.outer(gear, gear) / ic
    rhs = gear * p.efficiency * tau_r / ic - b.T @ qacc0
    q = jnp.linalg.solve(a, rhs)
    acc = (p.efficiency * tau_r - gear @ q) / ic
    return q, acc


def default_params(v: Vehicle, dtype: DTypeLike | None = None) -> RiderParams:
    """`RiderParams` from the vehicle's ``[rider]`` and ``[pilot]`` sections."""
    r, pl = v.rider, v.pilot
    cp, wp = fit_cp_model(r.dataset, r.power_60s)
    w_max = rpm_to_rad_s(r.cadence_max_rpm)
    p_peak = r.peak_power if r.peak_power is not None else \
        float(power_human(6.0, r.dataset)) * (1.0 if r.power_60s is None else
                                              r.power_60s / float(power_human(60.0, r.dataset)))
    if r.gear_ratio is not None:
        gear = [r.gear_ratio] * v.n_rotors
    else:
        gear = [rotor_rpm(v, i) / r.cadence_rpm for i in range(v.n_rotors)]

    def f(x: npt.ArrayLike) -> jax.Array:
        return jnp.asarray(np.asarray(x, dtype=float), dtype=dtype)
    return RiderParams(
        cp=f(cp), wprime=f(wp), torque0=f(4.0 * p_peak / w_max), cadence_max=f(w_max),
        gear=f(gear), efficiency=f(r.efficiency), crank_inertia=f(r.crank_inertia),
        climb_power=f(pl.climb_power), climb_time=f(pl.climb_time), hold_power=f(pl.hold_power),
        target_height=f(pl.target_height), kp=f(pl.kp), ki=f(pl.ki),
        feedforward=f(pl.feedforward), rate_limit=f(pl.rate_limit))


RIDER_BOX_M = (0.50, 0.45, 1.20)  # fore-aft x width x height of a seated rider (estimated)


def rider_inertia(mass: float) -> tuple[float, float, float]:
    """Principal inertia (kg m^2) of a uniform box of ``mass`` kg with sides `RIDER_BOX_M`
    (x fore-aft, y width, z height): I_xx = m (w^2 + h^2) / 12, etc."""
    d, w, h = RIDER_BOX_M
    return (mass * (w * w + h * h) / 12, mass * (d * d + h * h) / 12, mass * (d * d + w * w) / 12)


def _carrier_inertia(v: Vehicle) -> tuple[float, float, float]:
    """The carrier's principal inertia as `hphjax.model.model.build` sets it (None: uniform
    arms)."""
    c = v.carrier
    if c.inertia is not None:
        ix, iy, iz = c.inertia
        return float(ix), float(iy), float(iz)
    hubs = [r.position for r in v.rotors if r.mount == "carrier"]
    arm = float(np.mean([math.hypot(p[0], p[1]) for p in hubs])) if hubs else 0.0
    L = max(arm, 1.0)
    return (c.mass * L ** 2 / 6.0, c.mass * L ** 2 / 6.0, c.mass * L ** 2 / 3.0)


def on_board(v: Vehicle) -> tuple[Vehicle, dict[str, float | list[float]]]:
    """The vehicle with its rider's body joined to the carrier, eqs. (R9)-(R10).

    Returns (vehicle, summary): the vehicle whose carrier is frame + rider (mass, COM height,
    inertia) with every carrier-mounted hub moved by -G_xy, and a dict of what was added.
    Raises `hphjax.vehicle.errors.ConfigError` where ``rider.mass`` is not stated (None).
    """
    r = v.rider
    if r.mass is None:
        raise ConfigError(
            f"rider.mass is not set: {v.name} has no pilot on board (carrier.mass = "
            f"{v.carrier.mass:g} kg is the carrier alone); give --pilot-mass KG or --set "
            "rider.mass=KG (0: the carrier mass already holds the pilot)")
    c = v.carrier
    mc, mp = float(c.mass), float(r.mass)
    zc = float(c.com_z)
    pos = np.array(r.position if r.position is not None else (0.0, 0.0, zc), float)
    pos[:2] += np.asarray(r.cg_offset, float)
    ip = np.array(r.inertia if r.inertia is not None else rider_inertia(mp), float)
    ic = np.array(_carrier_inertia(v), float)
    m = mc + mp
    pc = np.array([0.0, 0.0, zc])
    g = (mc * pc + mp * pos) / m  # (R9)

    def perp(d: np.ndarray,
             ) -> np.ndarray:  # squared distances from the x, y, z axes of a displacement d
        return np.array([d[1] ** 2 + d[2] ** 2, d[0] ** 2 + d[2] ** 2, d[0] ** 2 + d[1] ** 2])
    inertia = ic + mc * perp(pc - g) + ip + mp * perp(pos - g)  # (R10)
    summary = {"pilot_mass_kg": mp, "carrier_mass_kg": mc, "gross_mass_kg": m + _rotor_mass(v),
               "pilot_position_m": pos.tolist(), "pilot_inertia_kg_m2": ip.tolist(),
               "com_offset_m": g.tolist(), "cg_offset_m": list(r.cg_offset)}
    if mp == 0.0:
        return v, summary
    rotors = tuple(dataclasses.replace(x, position=(float(x.position[0] - g[0]),
                                                    float(x.position[1] - g[1]),
                                                    float(x.position[2])))
                   if x.mount == "carrier" else x for x in v.rotors)
    carrier = dataclasses.replace(c, mass=m, com_z=float(g[2]),
                                  inertia=(float(inertia[0]), float(inertia[1]),
                                           float(inertia[2])))
    return validate(dataclasses.replace(v, carrier=carrier, rotors=rotors)), summary


def _rotor_mass(v: Vehicle) -> float:
    """Mass of every rotor (hubs and blade elements), kg."""
    total = 0.0
    for x in v.rotors:
        em = x.element_mass
        per_blade = sum(em) if isinstance(em, tuple | list) else em * x.n_elements
        total += x.hub_mass + x.n_blades * per_blade
    return total
