"""The Sikorsky-prize mission check of a time response, and the flight's energy budget.

The AHS Igor I. Sikorsky Human Powered Helicopter Competition (rules as flown by AeroVelo
Atlas, 13 June 2013): a momentary height of 3 m of the lowest part of the vehicle, 60 s of
flight, a fixed point of the vehicle (the point under the cockpit) inside a 10 m x 10 m
square, no stored energy.

The point measured here (`cockpit_point`): on the carrier's vertical axis through the carrier
frame origin (the hub-plane centre), ``c`` below the hub plane in the carrier frame,

    p(t) = x(t) + R(euler(t)) (0, 0, -c)                                                 (M1)

with ``c = cockpit_below_hub``, by default the lowest of the model's own ground-contact points
below the hub plane (`default_below_hub`): the carrier COM (where the model's pilot and frame
mass sit) if it is below the hub plane, else the hub plane itself, c = max(0, -carrier_z).
The vehicle rests on that point (Gamera: c = 0, the hub plane). The presets start at 0.65 m
hub height and settle onto the ground during spin-up (the contact points are at the hub
plane and the carrier COM); the flight time counts from the liftoff after that.

Criteria and margins (pass iff every margin >= 0 and the run stayed finite):
    height    max_t p_z - 3 m                                                           (M2)
    duration  longest continuous time with p_z > aloft_height, minus 60 s               (M3)
    box       5 m - max_t max(|p_x - p_x(0)|, |p_y - p_y(0)|) (square centred at the start,
              sides along the world axes)                                               (M4)
    energy    rider budget CP T + W' (eqs. R2-R3 over the simulated time T) minus the rider
              energy used (rider mode; PID mode: the shaft energy, no budget)            (M5)

Smooth margin (for tuning, differentiable): the same four with the max replaced by a
softmax-weighted mean (temperature ``tau_h``), the continuous flight time by the soft time
aloft int sigmoid((p_z - aloft_height) / w) dt, each normalised (1 m, 10 s, 1 m, W') and
combined by a soft minimum -t log sum exp(-m_i / t) (t = 0.05; a lower bound of the minimum).

Everything is pure jnp on one trajectory's arrays, so ``jax.vmap(evaluate)`` checks a batch of
cells (a sweep's "passes the prize" map).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Protocol

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.model._mjx import mjx
from hphjax.model.rider import RiderParams, scale_level
from hphjax.model.rotations import euler_to_matrix

if TYPE_CHECKING:
    from hphjax.model.design import Design
    from hphjax.model.rollout import Simulator, Trajectory

CRITERIA = ("height", "duration", "box", "energy")


@dataclasses.dataclass(frozen=True)
class PrizeRules:
    """Prize limits and measuring choices (static).

    Attributes: height m (M2); duration s (M3); box m side (M4); cockpit_below_hub m, ``c``
      of (M1) (None: the design's initial height); aloft_height m, the point's height above
      which the vehicle counts as flying; tau_h m, softmax temperature of the smooth maxima;
      aloft_width m, sigmoid width of the soft time aloft.
    """

    height: float = 3.0
    duration: float = 60.0
    box: float = 10.0
    cockpit_below_hub: float | None = None
    aloft_height: float = 0.05
    tau_h: float = 0.05
    aloft_width: float = 0.02


class TrajectoryFields(Protocol):
    # the fields of a `hphjax.model.rollout.Trajectory` that `evaluate` reads (any object
    # with them will do)
    @property
    def time(self) -> jax.Array: ...

    @property
    def pos(self) -> jax.Array: ...

    @property
    def euler(self) -> jax.Array: ...

    @property
    def finite(self) -> jax.Array: ...

    @property
    def power(self) -> jax.Array: ...

    @property
    def rider(self) -> dict[str, jax.Array] | None: ...


def cockpit_point(pos: jax.Array, euler: jax.Array, below_hub: float | jax.Array) -> jax.Array:
    """(M1): the point under the cockpit (S, 3) m from pos (S, 3), euler (S, 3), c () m."""
    off = jnp.stack([0.0 * below_hub, 0.0 * below_hub, -below_hub]).astype(pos.dtype)
    return pos + jnp.einsum("sij,j->si", euler_to_matrix(jnp.asarray(euler)), off)


def _longest_run(flag: jax.Array) -> jax.Array:
    """Longest run of consecutive True samples (integer count) of flag (S,)."""
    def f(c: tuple[jax.Array, jax.Array],
          x: jax.Array) -> tuple[tuple[jax.Array, jax.Array], None]:
        run = jnp.where(x, c[0] + 1, 0)
        return (run, jnp.maximum(c[1], run)), None
    (_, best), _ = jax.lax.scan(f, (jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32)), flag)
    return best


def _softmax_mean(x: jax.Array, tau: float) -> jax.Array:
    """Smooth max of x (S,): sum softmax(x / tau) x (<= max x)."""
    w = jax.nn.softmax(x / tau)
    return jnp.sum(w * x)


def default_below_hub(design: Design) -> jax.Array:
    """c of (M1) for a design: max(0, -carrier_z) m (the lowest ground-contact point)."""
    return jnp.maximum(0.0, -design.carrier_z)


def evaluate(traj: TrajectoryFields, rules: PrizeRules = PrizeRules(),
             rider: RiderParams | None = None,
             below_hub: float | jax.Array | None = None) -> dict[str, jax.Array]:
    """Mission figures, margins, verdict and smooth margin of one trajectory (pure jnp).

    Args:
      traj: `hphjax.model.rollout.Trajectory` (or an object with its fields): time (S,), pos (S, 3),
        euler (S, 3), finite (S,), power (S, nr), and in rider mode ``rider`` (dict of (S,)).
      rules: the limits. rider: the rider's parameters (the energy budget; None: none).
      below_hub: () m, ``c`` of (M1) when ``rules.cockpit_below_hub`` is None (None: 0; pass
        `default_below_hub` (design)).
    Returns: dict of () arrays: max_height m, time_above s (p_z >= rules.height), time_aloft
      s (total), flight_time s (longest continuous), max_excursion m (radial),
      box_excursion m (Chebyshev), left_box bool, energy_used J, energy_budget J,
      margin_<criterion>, pass_<criterion> bool, passed bool, finite bool, smooth_margin.
    """
    t = traj.time
    dt = t[1] - t[0]
    c: float | jax.Array | None = rules.cockpit_below_hub
    if c is None:
        c = 0.0 if below_hub is None else below_hub
    p = cockpit_point(traj.pos, traj.euler, jnp.asarray(c, traj.pos.dtype))
    finite = jnp.all(traj.finite) & jnp.all(jnp.isfinite(p))
    p = jnp.where(jnp.isfinite(p), p, 0.0)
    h = p[:, 2]
    r = p[:, :2] - p[0, :2]
    cheb = jnp.max(jnp.abs(r), axis=1)
    aloft = h > rules.aloft_height
    out = dict(
        max_height=jnp.max(h),
        time_above=jnp.sum(h >= rules.height) * dt,
        time_aloft=jnp.sum(aloft) * dt,
        flight_time=_longest_run(aloft).astype(dt.dtype) * dt,
        max_excursion=jnp.max(jnp.sqrt(jnp.sum(r ** 2, axis=1))),
        box_excursion=jnp.max(cheb),
    )
    out["left_box"] = out["box_excursion"] > rules.box / 2
    if traj.rider is not None:
        used = traj.rider["e_rider"][-1]
    else:  # PID: the shaft energy of the driven rotors
        used = jnp.sum(0.5 * (traj.power[1:] + traj.power[:-1])) * dt
    budget = (rider.cp * t[-1] + rider.wprime) if rider is not None else jnp.inf + 0.0 * used
    out.update(energy_used=used, energy_budget=budget)
    m = dict(height=out["max_height"] - rules.height,
             duration=out["flight_time"] - rules.duration,
             box=rules.box / 2 - out["box_excursion"],
             energy=budget - used)
    for k in CRITERIA:
        out[f"margin_{k}"] = m[k]
        out[f"pass_{k}"] = m[k] >= 0
    out["finite"] = finite
    out["passed"] = finite & jnp.all(jnp.stack([out[f"pass_{k}"] for k in CRITERIA]))
    # smooth margin
    soft_t = jnp.sum(jax.nn.sigmoid((h - rules.aloft_height) / rules.aloft_width)) * dt
    sm = [(_softmax_mean(h, rules.tau_h) - rules.height) / 1.0,
          (soft_t - rules.duration) / 10.0,
          (rules.box / 2 - _softmax_mean(jnp.sqrt(jnp.sum(r ** 2, axis=1) + 1e-6),
                                         rules.tau_h)) / 1.0]
    if rider is not None:
        sm.append((budget - used) / rider.wprime)
    smv = jnp.stack(sm)
    out["smooth_margin"] = jnp.where(finite, -0.05 * jax.nn.logsumexp(-smv / 0.05), -10.0)
    return out


def mechanical_energy(sim: Simulator, design: Design, qpos: jax.Array,
                      qvel: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Kinetic 1/2 v^T M(q) v and potential -sum_b m_b g . x_com,b energies (J) of samples
    qpos (S, nq), qvel (S, nv), computed from MuJoCo's mass matrix and body COMs (independent
    of the step's energy accounts). Returns (ke (S,), pe (S,))."""
    mx, _ = sim.model(design)
    d0 = mjx.make_data(mx)
    grav = mx.opt.gravity

    def one(q: jax.Array, v: jax.Array) -> tuple[jax.Array, jax.Array]:
        d = mjx.fwd_position(mx, d0.replace(qpos=q.astype(d0.qpos.dtype)))
        m = mjx.full_m(mx, d)
        ke = 0.5 * v @ (m @ v)
        pe = -jnp.sum(mx.body_mass * (d.xipos @ grav))
        return ke, pe
    return jax.vmap(one)(qpos, qvel)


def energy_balance(sim: Simulator, design: Design, traj: Trajectory) -> dict[str, np.ndarray]:
    """The flight's energy budget, each term computed on its own (J, at every sample):

        E_rider = E_loss + W_air + W_ground,diss + dKE + dPE + dKE_crank + residual

    E_rider, E_loss, W_air = -(work of the aero loads on the bodies), W_ground,diss = -(work
    of the ground loads) come from the step's accounts (midpoint-rule powers); dKE and dPE
    from `mechanical_energy` of the sampled states; dKE_crank = 1/2 I_c (w_c^2 - w_c0^2). Also
    the two halves: crank side E_rider - E_loss - dKE_crank - W_shaft and body side
    W_shaft - (W_air + W_ground,diss + dKE + dPE)."""
    if traj.rider is None:
        raise ValueError("energy_balance needs a rider-mode trajectory (powerplant.mode = "
                         "'rider': the step's energy accounts)")
    r = {k: np.asarray(v) for k, v in traj.rider.items()}
    ke, pe = (np.asarray(x) for x in jax.jit(lambda q, v: mechanical_energy(sim, design, q, v))(
        traj.qpos, traj.qvel))
    ic = float(design.rider.crank_inertia)
    kec = 0.5 * ic * r["crank_omega"] ** 2
    out = dict(time=np.asarray(traj.time), e_rider=r["e_rider"], e_loss=r["e_loss"],
               w_air=-r["w_aero"], w_ground_diss=-r["w_ground"], w_shaft=r["w_shaft"],
               d_ke=ke - ke[0], d_pe=pe - pe[0], d_ke_crank=kec - kec[0])
    out["residual"] = out["e_rider"] - (out["e_loss"] + out["w_air"] + out["w_ground_diss"]
                                        + out["d_ke"] + out["d_pe"] + out["d_ke_crank"])
    out["residual_crank"] = out["e_rider"] - out["e_loss"] - out["d_ke_crank"] - out["w_shaft"]
    out["residual_body"] = out["w_shaft"] - (out["w_air"] + out["w_ground_diss"] + out["d_ke"]
                                             + out["d_pe"])
    return out


def to_python(result: dict) -> dict:
    """Mission dict of () arrays -> JSON-friendly Python scalars."""
    out = {}
    for k, v in result.items():
        a = np.asarray(v)
        out[k] = a.item() if a.ndim == 0 else a.tolist()
        if isinstance(out[k], float) and not np.isfinite(out[k]):
            out[k] = None
    return out


def with_power(design: Design, p60: float | jax.Array) -> Design:
    """The design with its rider scaled to a 60 s power ``p60`` W
    (`hphjax.model.rider.scale_level`)."""
    return design.replace(rider=scale_level(design.rider, p60))


def required_power(run: Callable[[Design], Trajectory], design: Design,
                   rules: PrizeRules = PrizeRules(), lo: float = 200.0, hi: float = 2000.0,
                   tol: float = 2.0) -> tuple[float | None, list[tuple[float, bool, float]]]:
    """Least rider 60 s power (W) that passes, by bisection on the verdict.

    ``run(design) -> Trajectory`` (compiled once; the rider level is traced). Assumes the
    verdict is monotone in power over [lo, hi]. Returns (p60 or None if ``hi`` fails,
    [(p60, passed, smooth_margin), ...] the evaluations).
    """
    c = default_below_hub(design)
    hist = []

    def ok(p: float) -> bool:
        d = with_power(design, p)
        m = evaluate(run(d), rules, d.rider, c)
        hist.append((float(p), bool(m["passed"]), float(m["smooth_margin"])))
        return bool(m["passed"])
    if not ok(hi):
        return None, hist
    if ok(lo):
        return lo, hist
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        if ok(mid):
            hi = mid
        else:
            lo = mid
    return hi, hist


def flight_start(time: np.ndarray, height: np.ndarray,
                 aloft_height: float = 0.05) -> float | None:
    """Start time (s) of the longest continuous flight (numpy; for figures), None if none."""
    a = np.asarray(height) > aloft_height
    best, start, cur = 0, None, 0
    for i, f in enumerate(a):
        cur = cur + 1 if f else 0
        if cur > best:
            best, start = cur, i - cur + 1
    return None if start is None else float(np.asarray(time)[start])
