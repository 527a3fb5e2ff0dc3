"""Exact linearisation of the step map about the periodic hover orbit: Floquet multipliers.

Near hover the vehicle is a periodic system: the two-bladed rotors' inertia and loads repeat
every 1/Nb revolution. With the state x = (qpos, qvel, PID states) and the step map
x_{k+1} = Phi(x_k) of `hphjax.rollout.Simulator.step`, one period is N = round(2 pi /
(Nb Omega dt)) steps. The periodic orbit x* satisfies Phi^N(x*) = x* up to the rotor azimuths
(which advance by 2 pi / Nb: the blades swap places, an exact symmetry). The monodromy matrix
M = d Phi^N / dx at x* (computed with ``jax.jacfwd`` through the N steps) has the Floquet
multipliers mu = eig(M) as eigenvalues; the orbit is stable iff every |mu| < 1 on the reduced
state; characteristic exponents s = log(mu) / T_period are directly comparable with the
continuous-equivalent exponents of an identified discrete model, log(z) / dt_sample.

Tangent coordinates (size 6 + nr + nv + 2 nr):
  [dx, dy, dz] position | [rx, ry, rz] attitude (rotation vector, body frame) |
  hub azimuths (nr) | qvel (nv) | PID integral (nr) | PID previous error (nr)
Neutral directions removed from the reduced state (their multipliers are exactly 1 or 0):
  x and y position and heading (yaw): the dynamics do not depend on them;
  the rotor azimuths: the orbit's phase (and each rotor's relative phase);
  the PID previous-error states when Kd = 0 (they do not feed back: multiplier 0);
  the PID integrals of undriven rotors (a free bearing: the integral of a speed error
  that nothing regulates drifts without feeding back, multiplier 1, and Newton could not
  zero its residual).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np

from hphjax import powerplant
from hphjax.design import Design
from hphjax.integrate import quat_exp as _quat_exp
from hphjax.integrate import quat_mul as _quat_mul
from hphjax.rollout import SimState, Simulator


def _quat_log(q):
    """Unit quaternion -> rotation vector (3,); smooth at identity."""
    q = q * jnp.sign(q[0] + 1e-300)
    v = q[1:]
    s2 = jnp.sum(v * v)
    s = jnp.sqrt(s2 + 1e-300)
    small = s2 < 1e-12
    scale = jnp.where(small, 2.0 / q[0], 2.0 * jnp.arctan2(s, q[0]) / jnp.where(small, 1.0, s))
    return scale * v


@dataclasses.dataclass(frozen=True)
class Floquet:
    """Result of `floquet` (numpy).

    multipliers: (n_red,) complex Floquet multipliers of the reduced monodromy matrix.
    exponents: (n_red,) complex, log(mu) / period, 1/s.
    period: s. steps: steps per period. monodromy: (n, n) full tangent-space matrix.
    reduced_names / neutral_names: labels of the kept and removed tangent directions.
    residual: |Phi^N(x*) - x*| of the orbit (tangent norm). stable: all |mu| < 1.
    verdict: stable | neutral | unstable, or no-trim when no periodic orbit was found.
    """

    multipliers: np.ndarray
    exponents: np.ndarray
    period: float
    steps: int
    monodromy: np.ndarray
    reduced_names: list[str]
    neutral_names: list[str]
    residual: float
    stable: bool
    orbit_state: np.ndarray
    verdict: str

    def table(self) -> list[dict]:
        """Multipliers with exponents, frequency and damping, largest |mu| first."""
        rows = []
        for i in np.argsort(-np.abs(self.multipliers)):
            mu, s = self.multipliers[i], self.exponents[i]
            wn = abs(s)
            rows.append({"mu": complex(mu), "abs_mu": float(abs(mu)), "s_per_s": complex(s),
                         "freq_hz": float(abs(s.imag) / (2 * np.pi)),
                         "damping_ratio": float(-s.real / wn) if wn > 0 else 0.0})
        return rows


def state_names(sim: Simulator) -> list[str]:
    nr, nv = sim.index.n_rotors, sim.built.mj_model.nv
    qv = ["u", "v", "w", "p", "q", "r"] + [f"hub{i}_rate" for i in range(nr)]
    qv += [f"qvel{j}" for j in range(len(qv), nv)]
    return (["x", "y", "z", "roll_vec", "pitch_vec", "yaw_vec"] + [f"hub{i}_azimuth"
            for i in range(nr)] + qv + [f"pid{i}_integral" for i in range(nr)]
            + [f"pid{i}_prev_error" for i in range(nr)])


def neutral_mask(sim: Simulator) -> np.ndarray:
    """True for the tangent directions removed from the reduced state (see module doc)."""
    names = state_names(sim)
    drop = {"x", "y", "yaw_vec"} | {n for n in names if n.endswith("_azimuth")}
    if sim.gains.kd == 0.0:
        drop |= {n for n in names if n.endswith("_prev_error")}
    drop |= {f"pid{i}_integral" for i, d in enumerate(sim.index.driven_mask()) if not d}
    return np.array([n in drop for n in names])


def _pack(sim: Simulator, st: SimState) -> jax.Array:
    d = st.data
    return jnp.concatenate([d.qpos, d.qvel, st.pid.integral, st.pid.prev_error])


def _unpack(sim: Simulator, mx, x: jax.Array, template: SimState) -> SimState:
    nq, nv, nr = sim.built.mj_model.nq, sim.built.mj_model.nv, sim.index.n_rotors
    qpos, qvel = x[:nq], x[nq:nq + nv]
    integ, prev = x[nq + nv:nq + nv + nr], x[nq + nv + nr:]
    d = template.data.replace(qpos=qpos, qvel=qvel)
    return template._replace(data=d, pid=powerplant.PIDState(integral=integ, prev_error=prev))


def _retract(sim: Simulator, x: jax.Array, delta: jax.Array) -> jax.Array:
    """x (+) delta: tangent perturbation applied to a packed state."""
    nr = sim.index.n_rotors
    hub = np.asarray(sim.index.hub_qpos)
    pos = x[:3] + delta[:3]
    quat = _quat_mul(x[3:7], _quat_exp(delta[3:6]))
    qpos = x.at[:3].set(pos).at[3:7].set(quat)
    qpos = qpos.at[hub].add(delta[6:6 + nr])
    rest = qpos[sim.built.mj_model.nq:] + delta[6 + nr:]
    return jnp.concatenate([qpos[:sim.built.mj_model.nq], rest])


def _difference(sim: Simulator, a: jax.Array, b: jax.Array) -> jax.Array:
    """a (-) b in tangent coordinates."""
    nq = sim.built.mj_model.nq
    hub = np.asarray(sim.index.hub_qpos)
    dq = _quat_log(_quat_mul(b[3:7] * jnp.array([1.0, -1.0, -1.0, -1.0]), a[3:7]))
    return jnp.concatenate([a[:3] - b[:3], dq, a[hub] - b[hub], a[nq:] - b[nq:]])


def period_steps(sim: Simulator, design: Design) -> int:
    """Steps in one period 2 pi / (Nb Omega) (concrete design values; all rotors alike)."""
    om = np.asarray(design.omega_cmd)
    nb = np.asarray(sim.index.n_blades)
    periods = 2 * np.pi / (nb * om)
    if np.ptp(periods) > 1e-9 * periods.max():
        raise ValueError("floquet: rotors with different periods 2 pi/(Nb Omega) are not "
                         "periodic together; give them a common period")
    return int(round(periods[0] / sim.dt))


def make_maps(sim: Simulator, design: Design, steps: int):
    """(period map x -> Phi^N(x), retract, difference) for a design."""
    mx, props = sim.model(design)
    template = sim.init_state(mx, design)

    def period_map(x):
        st = _unpack(sim, mx, x, template)
        st, _ = jax.lax.scan(lambda s, _: (sim.step(mx, props, design, s), None), st, None,
                             length=steps)
        return _pack(sim, st)

    return period_map, mx, template


def verdict(mu: np.ndarray, neutral_tol: float = 1e-6) -> str:
    """``unstable`` if any |mu| > 1 + tol, ``stable`` if all |mu| < 1 - tol, else ``neutral``.

    Multipliers within ``tol`` of the unit circle are neutral: with rigid rotors and the COM
    in the hub plane (the Gamera baseline) nothing restores the attitude, so roll and pitch
    (with the matching steady drift) are exactly neutral directions, |mu| = 1 to round-off.
    """
    a = np.abs(mu)
    if np.any(a > 1.0 + neutral_tol):
        return "unstable"
    return "stable" if np.all(a < 1.0 - neutral_tol) else "neutral"


def floquet(sim: Simulator, design: Design, settle_time: float = 60.0, newton_iters: int = 6,
            tol: float = 1e-10, neutral_tol: float = 1e-6, orbit_tol: float = 1e-6,
            level_start: bool = True) -> Floquet:
    """Settle to hover, refine the periodic orbit by Newton shooting, and linearise.

    Args:
      sim: the vehicle's simulator (float64 recommended: jax_enable_x64).
      design: a single (unbatched) design.
      settle_time: seconds simulated from the design's initial state before Newton.
      newton_iters: Newton iterations on Phi^N(x) (-) x = 0 over the non-neutral directions.
      orbit_tol: a residual above this means no periodic hover orbit was found (the vehicle
        departs: no trim); the verdict is then ``no-trim`` and the multipliers are those of
        the last iterate, for diagnosis only.
      level_start: settle from level flight at rest whatever the design's initial state.
    """
    if level_start:
        # the hover orbit does not depend on the initial attitude and velocities (the
        # thesis's initial-condition perturbations): settle from level, at rest
        z3 = jnp.zeros_like(design.attitude)
        design = design.replace(attitude=z3, velocity=z3, rates=z3)
    steps = period_steps(sim, design)
    period_map, mx, template = make_maps(sim, design, steps)
    n_periods = max(1, int(round(settle_time / sim.dt / steps)))

    @jax.jit
    def settle(x0):
        return jax.lax.fori_loop(0, n_periods, lambda _, x: period_map(x), x0)

    x = settle(_pack(sim, template))
    mask = ~neutral_mask(sim)

    @jax.jit
    def newton_step(x):
        y = period_map(x)
        r = _difference(sim, y, x)
        J = jax.jacfwd(lambda dlt: _difference(sim, period_map(_retract(sim, x, dlt)), y))(
            jnp.zeros(r.shape[0], x.dtype))
        A = (J - jnp.eye(J.shape[0], dtype=J.dtype))[np.ix_(mask, mask)]
        # minimum-norm least squares: (J - I) is singular when the orbit is not isolated
        # (e.g. attitude with no restoring moment: a family of tilted drifting orbits)
        step = jnp.linalg.lstsq(A, -r[mask], rcond=1e-10)[0]
        dx = jnp.zeros_like(r).at[mask].set(step)
        return _retract(sim, x, dx), jnp.linalg.norm(r[mask]), J

    # Newton with backtracking: accept a step only if the residual falls (a slow heave mode
    # makes (J - I) nearly singular far from hover, where a full step can leave the orbit)
    x_new, res_j, J = newton_step(x)
    res = float(res_j)
    for _ in range(newton_iters):
        if not np.isfinite(res) or res < tol:
            break
        delta = _difference(sim, x_new, x)
        for _ in range(8):
            cand = _retract(sim, x, delta)
            cand_next, cand_res, cand_J = newton_step(cand)
            if np.isfinite(float(cand_res)) and float(cand_res) < res:
                break
            delta = 0.5 * delta
        else:
            break
        x, x_new, res, J = cand, cand_next, float(cand_res), cand_J
    J = np.asarray(J)
    Mr = J[np.ix_(mask, mask)]
    mu = np.linalg.eigvals(Mr)
    T = steps * sim.dt
    names = state_names(sim)
    return Floquet(multipliers=mu, exponents=np.log(mu.astype(complex)) / T, period=T,
                   steps=steps, monodromy=J, reduced_names=[n for n, k in zip(names, mask) if k],
                   neutral_names=[n for n, k in zip(names, mask) if not k], residual=res,
                   stable=bool(np.all(np.abs(mu) < 1.0)), orbit_state=np.asarray(x),
                   verdict=verdict(mu, neutral_tol) if res <= orbit_tol else "no-trim")


def monodromy_fn(sim: Simulator, design: Design, x_orbit: jax.Array, steps: int):
    """Pure function of the design: reduced monodromy matrix at a fixed orbit state.

    For gradients of Floquet multipliers (`hphjax` issue on design gradients): the orbit state
    is held fixed (first-order: its sensitivity enters through the residual, small when the
    orbit is converged); returns (n_red, n_red).
    """
    mask = ~neutral_mask(sim)
    period_map, _, _ = make_maps(sim, design, steps)
    y = period_map(x_orbit)
    J = jax.jacfwd(lambda dlt: _difference(sim, period_map(_retract(sim, x_orbit, dlt)), y))(
        jnp.zeros(int(len(mask)), x_orbit.dtype))
    return J[np.ix_(mask, mask)]



def floquet_pure(sim: Simulator, design: Design, steps: int, settle_periods: int,
                 newton_iters: int = 3,
                 backtrack: Sequence[float] = (1.0, 0.5, 0.25, 0.125, 0.0625)):
    """Floquet multipliers as a pure function of the design (jit / vmap over designs).

    Fixed iteration counts (for sweeps: compare with `floquet` on a few cells). Each Newton
    step is damped as in `floquet`, but vmappably: the residual is evaluated at every step
    fraction in ``backtrack`` at once (one period map each) and the best one is kept if it
    lowers the residual (else the iterate stays). Without it, a full step from a settle
    that is still far from an unstable orbit can leave the orbit for good.

    Returns (multipliers (n_red,) complex, orbit residual (), reduced monodromy); NaN
    multipliers when the monodromy is not finite.
    """
    period_map, _, template = make_maps(sim, design, steps)
    mask = ~neutral_mask(sim)
    x = jax.lax.fori_loop(0, settle_periods, lambda _, x: period_map(x), _pack(sim, template))
    n = int(mask.size)
    fracs = jnp.asarray(backtrack, x.dtype)

    def residual(x):
        r = _difference(sim, period_map(x), x)[mask]
        nr = jnp.linalg.norm(r)
        return jnp.where(jnp.isfinite(nr), nr, jnp.inf)

    def jac(x):
        y = period_map(x)
        J = jax.jacfwd(lambda dlt: _difference(sim, period_map(_retract(sim, x, dlt)), y))(
            jnp.zeros(n, x.dtype))
        return _difference(sim, y, x), J

    def newton(x, _):
        r, J = jac(x)
        A = (J - jnp.eye(n, dtype=J.dtype))[np.ix_(mask, mask)]
        A = jnp.where(jnp.isfinite(A), A, 0.0)
        step = jnp.linalg.lstsq(A, -jnp.where(jnp.isfinite(r), r, 0.0)[mask], rcond=1e-10)[0]
        dx = jnp.zeros(n, x.dtype).at[mask].set(step)
        cands = jax.vmap(lambda a: _retract(sim, x, a * dx))(fracs)
        res = jax.vmap(residual)(cands)
        k = jnp.argmin(res)
        r0 = jnp.linalg.norm(r[mask])
        better = res[k] < jnp.where(jnp.isfinite(r0), r0, jnp.inf)
        return jnp.where(better, cands[k], x), None

    x, _ = jax.lax.scan(newton, x, None, length=newton_iters)
    r, J = jac(x)
    Mr = J[np.ix_(mask, mask)]
    finite = jnp.all(jnp.isfinite(Mr))
    mu = jnp.linalg.eigvals(jnp.where(finite, Mr, 0.0))  # cuSOLVER geev fails on NaN input
    mu = jnp.where(finite, mu, jnp.nan + 0j)
    return mu, jnp.linalg.norm(r[mask]), Mr
