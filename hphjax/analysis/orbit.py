"""The periodic hover orbit and its Floquet multipliers: one solver for every command.

Near hover the vehicle is a periodic system: two-bladed rotors' inertia and loads repeat
every 1/Nb revolution. With the state x = (qpos, qvel, PID states) and the step map
x_{k+1} = Phi(x_k) (`hphjax.model.rollout.Simulator.step`), one period is N steps (`period_steps`:
the longest rotor period 2 pi / (Nb Omega), when every other rotor's period divides it).
The orbit x* solves r(x, p) = Phi^N(x; p) (-) x = 0 on the non-neutral tangent directions
(the blades swap places after N steps: an exact symmetry). The monodromy matrix
M = d Phi^N / dx at x* has the Floquet multipliers mu = eig(M) (Floquet theory, e.g.
Johnson, Helicopter Theory, sec. 15.3.3; thesis sec. 4.5 compares with its identified
eigenvalues); the orbit is stable iff every |mu| < 1 on the reduced state, and the
characteristic exponents s = ln(mu) / T compare with an identified discrete model's ln(z) / dt.

Tangent coordinates (`tangent_names`), free carrier:
  [x, y, z] position | rotation vector (body frame) | every other qpos entry (hub azimuths,
  blade joints) | qvel | PID integral (nr) | PID previous error (nr)
and for a fixed carrier (test stand) the same without the position and attitude block.
Neutral directions (`neutral_mask`), held out of the reduced state, multipliers exactly 1 or
0: x, y and heading (the dynamics do not depend on them); the hub azimuths (the orbit's
phase); the PID previous errors when Kd = 0 (they do not feed back); the PID integrals of
undriven rotors (a free bearing: nothing regulates that speed error).

The solver (`solve`): start from the hover trim (`hphjax.model.hover`; no spin-up transient, so
strongly unstable or heavy vehicles need no hand-tuned settle), optionally settle a few
periods, then damped Newton: the step solves (M - I) dx = -r in the minimum-norm least-squares
sense (M - I is singular when the orbit is not isolated, e.g. a tilted drifting family), every
fraction in ``backtrack`` is tried at once (``vmap``) and the best one kept if it lowers the
residual; a ``while_loop`` stops at ``tol``. It is pure (jit, vmap over designs) and
differentiated by the implicit function theorem (``jax.custom_jvp``): at r(x*, p) = 0,
dx*/dp = -(dr/dx)^+ dr/dp on the reduced state, so derivatives never pass through the Newton
iterations, forward (``jax.jvp``, ``jacfwd``) and reverse (``jax.grad``) alike.
`floquet` adds the monodromy at x*, the multipliers and the verdict.

optimistix.root_find (with ImplicitAdjoint) was considered for the Newton + IFT part; it is
not used because the unknown lives on a manifold (the quaternion part of x is updated by the
retraction x (+) dx, not by addition), the residual is a least-squares problem on a subset
of the tangent directions, and the vmapped backtracking picks among step fractions in
parallel; all three would need wrapping that is longer than the 30 lines here, and optimistix
is not among the project's dependencies.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.analysis import linalg, stability
from hphjax.analysis.verdicts import VERDICTS, floquet_code
from hphjax.model import hover as trim_lib
from hphjax.model.design import Design
from hphjax.model.precision import require_float64
from hphjax.model.rollout import _layout, pack, unpack
from hphjax.model.rotations import quat_exp, quat_log, quat_mul
from hphjax.vehicle.config import MAX_PERIOD_STEPS
from hphjax.vehicle.derived import rotor_rpm
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.units import rad_s_to_rpm, rpm_to_rad_s

if TYPE_CHECKING:
    from hphjax.model.rollout import SimState, Simulator

BACKTRACK = (1.0, 0.5, 0.25, 0.125, 0.0625)
NEUTRAL_TOL = 1e-6
ORBIT_TOL = 1e-6


# --------------------------------------------------------------------------- coordinates


def tangent_names(sim: Simulator) -> list[str]:
    """Names of the tangent coordinates (see the module docstring)."""
    nq, nv, nr, free = _layout(sim)
    hub_q = {int(j): i for i, j in enumerate(np.asarray(sim.index.hub_qpos))}
    hub_v = {int(j): i for i, j in enumerate(np.asarray(sim.index.hub_dof))}
    q0 = 7 if free else 0
    qn = [f"hub{hub_q[j]}_azimuth" if j in hub_q else f"qpos{j}" for j in range(q0, nq)]
    vn = [f"hub{hub_v[j]}_rate" if j in hub_v else f"qvel{j}" for j in range(nv)]
    if free:
        vn[:6] = ["u", "v", "w", "p", "q", "r"]
    head = ["x", "y", "z", "roll_vec", "pitch_vec", "yaw_vec"] if free else []
    return (head + qn + vn + [f"pid{i}_integral" for i in range(nr)]
            + [f"pid{i}_prev_error" for i in range(nr)])


def neutral_mask(sim: Simulator) -> np.ndarray:
    """True for the tangent directions held out of the reduced state (module docstring)."""
    names = tangent_names(sim)
    drop = {"x", "y", "yaw_vec"} | {n for n in names if n.endswith("_azimuth")}
    if sim.gains.kd == 0.0:
        drop |= {n for n in names if n.endswith("_prev_error")}
    drop |= {f"pid{i}_integral" for i, d in enumerate(sim.index.driven_mask()) if not d}
    return np.array([n in drop for n in names])


def retract(sim: Simulator, x: jax.Array, delta: jax.Array) -> jax.Array:
    """x (+) delta: a tangent perturbation (n_tangent,) applied to a packed state."""
    nq, nv, nr, free = _layout(sim)
    if not free:
        return x + delta
    quat = quat_mul(x[3:7], quat_exp(delta[3:6]))
    return jnp.concatenate([x[:3] + delta[:3], quat, x[7:] + delta[6:]])


def difference(sim: Simulator, a: jax.Array, b: jax.Array) -> jax.Array:
    """a (-) b in tangent coordinates (n_tangent,)."""
    nq, nv, nr, free = _layout(sim)
    if not free:
        return a - b
    dq = quat_log(quat_mul(b[3:7] * jnp.array([1.0, -1.0, -1.0, -1.0]), a[3:7]))
    return jnp.concatenate([a[:3] - b[:3], dq, a[7:] - b[7:]])


# --------------------------------------------------------------------------- period


# Two rotor periods are commensurate when the longer is an integer multiple of the shorter
# within this relative tolerance (one orbit of the common period then exists).
COMMENSURATE_RTOL = 0.01


def commensurate(period: float | np.ndarray | jax.Array,
                 rotor_periods: np.ndarray | jax.Array) -> np.bool_ | jax.Array:
    """Whether ``period`` is an integer multiple of every rotor period (2 pi / (Nb Omega),
    the same units) within `COMMENSURATE_RTOL` (the one rule; numpy or traced JAX arrays)."""
    xp = jnp if isinstance(period, jax.Array) or isinstance(rotor_periods, jax.Array) else np
    ratio = period / rotor_periods  # numpy stays numpy (concrete under a trace too)
    return xp.all(xp.abs(ratio - xp.round(ratio)) <= COMMENSURATE_RTOL * ratio)


def check_period_steps(steps: float, max_steps: int = MAX_PERIOD_STEPS, name: str = "steps") -> int:
    """``steps`` as an int, or `ConfigError` naming ``name`` and the range 1..``max_steps``."""
    try:
        ok = int(steps) == steps and 1 <= int(steps) <= max_steps
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ConfigError(f"{name}={steps} is invalid: allowed an integer 1..{max_steps} "
                          f"(steps per rotor period; max_steps={max_steps}, "
                          "`hphjax.vehicle.config.MAX_PERIOD_STEPS` unless passed)")
    return int(steps)


def period_steps(sim: Simulator, design: Design | None = None, override: int | None = None,
                 max_steps: int = MAX_PERIOD_STEPS) -> int:
    """Steps of one common period of every rotor (the one rotor-period rule).

    Each rotor repeats after 2 pi / (Nb Omega) (its nominal speed command; concrete values).
    The period is the longest of them, rounded to steps, provided it is `commensurate` with
    every other one (Da Vinci III: a main-rotor half revolution of 5 s holds 62
    tip-propeller periods); else `ConfigError`. ``override``: the steps, given (checked
    against 1..``max_steps``). ``max_steps``: the longest period accepted, default
    `MAX_PERIOD_STEPS` (its docstring gives the reason). ``design`` None: the vehicle's own
    design.
    """
    if override is not None:
        return check_period_steps(override, max_steps, "override")
    v = sim.vehicle
    om = np.array([rpm_to_rad_s(rotor_rpm(v, i)) for i in range(v.n_rotors)])
    if design is not None:
        try:
            om = np.asarray(design.omega_cmd, float)
        except jax.errors.TracerArrayConversionError:
            pass  # traced: the vehicle's nominal speeds (see `floquet`)
    nb = np.asarray(sim.index.n_blades, float)
    if not np.all(np.isfinite(om)) or np.any(om <= 0):
        raise ConfigError(f"rotor speeds {np.round(rad_s_to_rpm(om), 4).tolist()} rpm: the "
                          "Floquet period needs every rotor speed > 0")
    per = 2 * np.pi / (nb * om) / sim.dt
    longest = float(per.max())
    if not bool(commensurate(longest, per)):
        raise ConfigError("floquet: the rotor periods 2 pi/(Nb Omega) are not commensurate "
                          f"({np.round(per * sim.dt, 6).tolist()} s): give the period steps")
    if longest > max_steps:
        raise ConfigError(f"floquet: one period is {longest:.3g} steps (rotor speed too low "
                          f"for a Floquet analysis): allowed max_steps={max_steps} (an "
                          "argument of period_steps; raise it to analyse this period)")
    return int(round(longest))


def period_map(sim: Simulator, design: Design,
               steps: int) -> Callable[[jax.Array], tuple[jax.Array, jax.Array]]:
    """x -> (Phi^N(x) packed, period means [total thrust N, shaft power W, carrier z m])."""
    phi = _period_map_jit(sim, steps)
    return lambda x: phi(x, design)


@functools.lru_cache(maxsize=32)
def _period_map_jit(sim: Simulator, steps: int
                    ) -> Callable[[jax.Array, Design], tuple[jax.Array, jax.Array]]:
    """One jitted (x, design) -> `period_map` per simulator and period: every solver stage
    and every derivative of it (jvp, vmap) traces the period's steps once."""

    @jax.jit
    def phi(x: jax.Array, design: Design) -> tuple[jax.Array, jax.Array]:
        return _period_map(sim, design, steps)(x)

    return phi


def _period_map(sim: Simulator, design: Design,
                steps: int) -> Callable[[jax.Array], tuple[jax.Array, jax.Array]]:
    mx, props = sim.model(design)
    template = sim.init_state(mx, design)
    idx = sim.index
    spin = jnp.asarray(idx.spin)
    driven = jnp.asarray(idx.driven_mask())

    def body(st: SimState, _: None) -> tuple[SimState, jax.Array]:
        st = sim.step(mx, props, design, st)
        omega = spin * st.data.qvel[idx.hub_dof]
        power = jnp.sum(jnp.where(driven, st.drive, 0.0) * omega)
        z = st.data.qpos[2] if idx.carrier_free else design.height
        return st, jnp.stack([jnp.sum(st.thrust), power, z])

    def phi(x: jax.Array) -> tuple[jax.Array, jax.Array]:
        st, means = jax.lax.scan(body, unpack(sim, x, template), None, length=steps)
        return pack(st), jnp.mean(means, axis=0)

    return phi


def start_state(sim: Simulator, design: Design, start: str = "trim") -> jax.Array:
    """Packed initial guess of the orbit: ``trim`` (the hover trim, level and at rest) or
    ``initial`` (the design's own initial state, e.g. the thesis's start from rest)."""
    if start == "trim":
        level = design.replace(attitude=design.attitude * jnp.array([0.0, 0.0, 1.0]),
                               velocity=jnp.zeros_like(design.velocity),
                               rates=jnp.zeros_like(design.rates))
        free = "height" if sim.index.carrier_free else "none"
        tr = trim_lib.trim(sim, level, free)
        design = trim_lib.trimmed_design(sim, level, tr)
    elif start != "initial":
        raise ConfigError(f"orbit start={start!r} is invalid: allowed trim, initial")
    mx, _ = sim.model(design)
    return pack(sim.init_state(mx, design))


# --------------------------------------------------------------------------- solver


@dataclasses.dataclass(frozen=True)
class Options:
    """Static options of the orbit solver (hashable)."""

    settle_periods: int = 0
    max_iter: int = 8
    tol: float = 1e-12
    backtrack: tuple[float, ...] = BACKTRACK
    rcond: float = 1e-10


def _pinv(A: jax.Array, rcond: float) -> jax.Array:
    """Minimum-norm pseudo-inverse by SVD (primal values only)."""
    U, s, Vt = jnp.linalg.svd(A, full_matrices=False)
    keep = s > rcond * s[0]
    return (Vt.T * jnp.where(keep, 1.0 / jnp.where(keep, s, 1.0), 0.0)) @ U.T


def _newton(sim: Simulator, design: Design, x0: jax.Array, steps: int,
            opt: Options) -> tuple[jax.Array, jax.Array, jax.Array]:
    """(x*, residual norm, iterations): settle + damped Newton (values only)."""
    phi = period_map(sim, design, steps)
    mask = ~neutral_mask(sim)
    n = int(mask.size)
    fracs = jnp.asarray(opt.backtrack, x0.dtype)
    x = x0
    if opt.settle_periods:
        x = jax.lax.fori_loop(0, opt.settle_periods, lambda _, x: phi(x)[0], x)

    def rnorm(x: jax.Array) -> jax.Array:
        r = difference(sim, phi(x)[0], x)[mask]
        nr = jnp.linalg.norm(r)
        return jnp.where(jnp.isfinite(nr), nr, jnp.inf)

    def body(c: tuple[jax.Array, jax.Array, jax.Array, jax.Array],
             ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        k, x, res, _ = c
        def tangent_map(dl: jax.Array) -> tuple[jax.Array, jax.Array]:
            # d/d(delta) of P(x (+) delta) (-) P(x): the reference point held constant,
            # the primal P(x) returned beside the Jacobian (one period map, not two)
            y = phi(retract(sim, x, dl))[0]
            return difference(sim, y, jax.lax.stop_gradient(y)), y

        J, y = jax.jacfwd(tangent_map, has_aux=True)(jnp.zeros(n, x.dtype))
        r = difference(sim, y, x)
        A = (J - jnp.eye(n, dtype=J.dtype))[np.ix_(mask, mask)]
        A = jnp.where(jnp.isfinite(A), A, 0.0)
        dx_m = -_pinv(A, opt.rcond) @ jnp.where(jnp.isfinite(r), r, 0.0)[mask]
        dx = jnp.zeros(n, x.dtype).at[mask].set(dx_m)
        cands = jax.vmap(lambda a: retract(sim, x, a * dx))(fracs)
        res_c = jax.vmap(rnorm)(cands)
        j = jnp.argmin(res_c)
        better = res_c[j] < res
        return (k + 1, jnp.where(better, cands[j], x), jnp.where(better, res_c[j], res),
                ~better)

    def cond(c: tuple[jax.Array, jax.Array, jax.Array, jax.Array]) -> jax.Array:
        k, _, res, stuck = c
        return (k < opt.max_iter) & (res > opt.tol) & ~stuck

    k, x, res, _ = jax.lax.while_loop(cond, body, (jnp.asarray(0), x, rnorm(x),
                                                   jnp.asarray(False)))
    return x, res, k


def _residual_fn(sim: Simulator, steps: int,
                 ) -> tuple[Callable[[jax.Array, Design, jax.Array], jax.Array], np.ndarray]:
    mask = ~neutral_mask(sim)

    def r(delta: jax.Array, design: Design, xs: jax.Array) -> jax.Array:
        xd = retract(sim, xs, delta)
        return difference(sim, period_map(sim, design, steps)(xd)[0], xd)[mask]

    return r, mask


def solve(sim: Simulator, design: Design, steps: int, x0: jax.Array | None = None,
          options: Options = Options()) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The periodic orbit of one design (pure; jit / vmap; IFT derivatives).

    Args:
      sim: the vehicle's simulator. design: traced design values. steps: steps per period
        (static; `period_steps`). x0: packed start (default: `start_state` from the trim).
      options: `Options` (settle periods, Newton iterations, tolerance, step fractions).
    Returns: (x* packed (nq + nv + 2 nr,), residual norm () on the reduced state,
      Newton iterations ()). Only x* carries derivatives (dx*/d design by the implicit
      function theorem); the start guess has none.
    """
    x0 = start_state(sim, design) if x0 is None else x0
    return _core(design, jax.lax.stop_gradient(x0), _Static((sim, steps, options)))


class _Static:
    """The static solver arguments (simulator, steps, options) as one nondiff argument,
    compared by the simulator's identity."""

    def __init__(self, value: tuple[Simulator, int, Options]) -> None:
        self.value = value

    def __hash__(self) -> int:
        return id(self.value[0]) ^ hash(self.value[1:])

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, _Static) and self.value[0] is other.value[0]
                and self.value[1:] == other.value[1:])


def _core_primal(design: Design, x0: jax.Array,
                 static: _Static) -> tuple[jax.Array, jax.Array, jax.Array]:
    sim, steps, opt = static.value
    x, res, k = _newton(sim, design, x0, steps, opt)
    return x, res, k.astype(x.dtype)


_core = jax.custom_jvp(_core_primal, nondiff_argnums=(2,))


@_core.defjvp
def _core_jvp(static: _Static, primals: tuple[Design, jax.Array],
              tangents: tuple[Design, jax.Array],
              ) -> tuple[tuple[jax.Array, jax.Array, jax.Array],
                         tuple[jax.Array, jax.Array, jax.Array]]:
    design, x0 = primals
    ddesign, _ = tangents
    sim, steps, opt = static.value
    xs, res, k = _core_primal(design, x0, static)
    r, mask = _residual_fn(sim, steps)
    n = int(mask.size)
    zero = jnp.zeros(n, xs.dtype)
    Rx = jax.jacfwd(lambda dl: r(dl, design, xs))(zero)[:, mask]  # (n_red, n_red)
    _, Rp = jax.jvp(lambda d: r(zero, d, xs), (design,), (ddesign,))
    E = jnp.asarray(np.eye(n)[:, mask], xs.dtype)  # embedding (a matmul: transposable)
    dl = E @ (-_pinv(Rx, opt.rcond) @ Rp)
    _, dxs = jax.jvp(lambda d: retract(sim, xs, d), (zero,), (dl,))
    return (xs, res, k), (dxs, jnp.zeros_like(res), jnp.zeros_like(k))


# --------------------------------------------------------------------------- Floquet


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class FloquetResult:
    """Floquet analysis of the hover orbit of one design (arrays; batched under vmap).

    multipliers: (n_red,) complex, sorted by |mu| descending. abs_mu: (n_red,) |mu|, with
    derivatives averaged over clusters of equal |mu| (`stability.magnitudes`). radius: ()
    max |mu| per period. smooth_radius: () log-sum-exp of |mu|. growth_rate: () ln(radius)
    / T, 1/s. residual: () orbit residual on the reduced state. iterations: () Newton
    iterations. orbit_state: (n_pack,) x*. monodromy: (n_red, n_red) reduced;
    monodromy_full: (n, n) on every tangent direction (neutral ones included). thrust,
    power: () period means (N, W; total). hover_z: () m mean carrier height. weight: () N.
    verdict: () int code into `VERDICTS`. steps, dt: static; period = steps dt.
    """

    multipliers: jax.Array
    abs_mu: jax.Array
    radius: jax.Array
    smooth_radius: jax.Array
    growth_rate: jax.Array
    residual: jax.Array
    iterations: jax.Array
    orbit_state: jax.Array
    monodromy: jax.Array
    monodromy_full: jax.Array
    thrust: jax.Array
    power: jax.Array
    hover_z: jax.Array
    weight: jax.Array
    verdict: jax.Array
    steps: int = dataclasses.field(default=0, metadata=dict(static=True))
    dt: float = dataclasses.field(default=0.0, metadata=dict(static=True))

    @property
    def period(self) -> float:
        return self.steps * self.dt

    @property
    def exponents(self) -> jax.Array:
        """(n_red,) complex characteristic exponents ln(mu) / T, 1/s."""
        return jnp.log(self.multipliers.astype(jnp.complex128
                                               if self.multipliers.dtype == jnp.complex128
                                               else jnp.complex64)) / self.period

    @property
    def verdict_name(self) -> str:
        return VERDICTS[int(self.verdict)]


def floquet(sim: Simulator, design: Design | None = None, *, steps: int | None = None,
            start: str = "trim", x0: jax.Array | None = None, settle_periods: int = 0,
            max_iter: int = 8, tol: float = 1e-12, orbit_tol: float = ORBIT_TOL,
            neutral_tol: float = NEUTRAL_TOL, temperature: float = 0.01) -> FloquetResult:
    """Floquet multipliers of the hover orbit of a design (pure; jit / vmap / grad).

    ``jax.grad(lambda d: floquet(sim, d).radius)(design)`` differentiates through the orbit
    by the implicit function theorem. Needs float64 (``jax_enable_x64``: `hphjax.configure`):
    the orbit residual must reach 1e-12.

    Args:
      sim: the vehicle's `hphjax.model.rollout.Simulator`. design: default the vehicle's own.
      steps: steps per period (default `period_steps` of the design's nominal speeds; under
        a trace the vehicle's own: parameters that change the period cannot be traced here).
      start: ``trim`` (default) or ``initial``; or give ``x0`` (a packed state, e.g. the
        orbit of a neighbouring design). settle_periods: periods simulated before Newton.
      max_iter, tol: Newton iterations and residual tolerance. orbit_tol: a residual above
        it means no periodic orbit was found: verdict ``no-trim``. neutral_tol: |mu| within
        it of 1 is ``neutral``. temperature: of ``smooth_radius``.
    Returns: `FloquetResult`.
    """
    design = sim.default_design() if design is None else design
    require_float64("floquet", "the orbit residual must reach 1e-12", design.height.dtype)
    steps = period_steps(sim, design) if steps is None else int(steps)
    opt = Options(settle_periods=int(settle_periods), max_iter=int(max_iter), tol=float(tol))
    x_start = start_state(sim, design, start) if x0 is None else x0
    xs, res, k = solve(sim, design, steps, x_start, opt)
    return floquet_at(sim, design, xs, steps, residual=res, iterations=k,
                      orbit_tol=orbit_tol, neutral_tol=neutral_tol, temperature=temperature)


def floquet_at(sim: Simulator, design: Design, xs: jax.Array, steps: int, *,
               residual: jax.Array | None = None, iterations: jax.Array | None = None,
               orbit_tol: float = ORBIT_TOL, neutral_tol: float = NEUTRAL_TOL,
               temperature: float = 0.01) -> FloquetResult:
    """Floquet outputs at a given orbit state x* (the monodromy by ``jacfwd`` through one
    period; pure). ``residual`` None: recomputed at x*."""
    phi = period_map(sim, design, steps)
    mask = ~neutral_mask(sim)
    n = int(mask.size)

    def f(dl: jax.Array) -> tuple[jax.Array, tuple[jax.Array, jax.Array]]:
        y, means = phi(retract(sim, xs, dl))
        return y, (y, means)

    J, (y, means) = jax.jacfwd(f, has_aux=True)(jnp.zeros(n, xs.dtype))
    # monodromy in tangent coordinates: d(Phi(x* (+) d) (-) y)/dd = Dy J
    Dy = jax.jacfwd(lambda q: difference(sim, q, y))(y)
    M_full = Dy @ J
    M = M_full[np.ix_(mask, mask)]
    r = difference(sim, y, xs)[mask]
    res = jnp.linalg.norm(r) if residual is None else residual
    finite = jnp.all(jnp.isfinite(M))
    mu = linalg.eigvals(jnp.where(finite, M, 0.0))  # batched off the CPU; NaN-free input
    mu = jnp.where(finite, mu, jnp.nan + 0j)
    mu = mu[jnp.argsort(-jnp.abs(mu))]
    mag = stability.magnitudes(mu, temperature)
    rho = mag["radius"]
    T = steps * sim.dt
    # the period is static: a traced design whose rotor periods do not divide it (a traced
    # rpm) has no orbit of this length; flagged (no-trim, NaN radius), never silently wrong
    per = 2 * jnp.pi / (jnp.asarray(sim.index.n_blades, xs.dtype) * design.omega_cmd)
    period_ok = commensurate(T, per)
    rho = jnp.where(period_ok, rho, jnp.nan)
    ok = jnp.isfinite(rho) & jnp.isfinite(res) & (res <= orbit_tol) & period_ok
    v = floquet_code(rho, neutral_tol)
    mx, _ = sim.model(design)
    weight = jnp.sum(mx.body_mass) * sim.vehicle.env.g
    it = jnp.zeros((), xs.dtype) if iterations is None else iterations
    return FloquetResult(multipliers=mu, abs_mu=mag["abs"], radius=rho,
                         smooth_radius=mag["smooth"], growth_rate=jnp.log(rho) / T,
                         residual=res, iterations=it, orbit_state=xs, monodromy=M,
                         monodromy_full=M_full,
                         thrust=means[0], power=means[1], hover_z=means[2], weight=weight,
                         verdict=jnp.where(ok, v, 3), steps=int(steps), dt=float(sim.dt))


def names_reduced(sim: Simulator) -> tuple[list[str], list[str]]:
    """(kept, neutral) tangent names."""
    names = tangent_names(sim)
    mask = neutral_mask(sim)
    return ([n for n, k in zip(names, mask) if not k], [n for n, k in zip(names, mask) if k])


__all__: Sequence[str] = ("VERDICTS", "FloquetResult", "Options", "difference", "floquet",
                          "check_period_steps", "commensurate", "floquet_at", "neutral_mask",
                          "pack", "period_map", "period_steps",
                          "retract", "solve", "start_state", "tangent_names", "unpack")
