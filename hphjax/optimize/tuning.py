"""Gradient-based design tuning with optax.

Minimise a stability objective, the spectral radius of the Floquet multipliers (or of the
identified model's eigenvalues) or its smooth max (log-sum-exp), over a few design
parameters subject to what matters to an HPH team:

* hover: thrust >= weight at the required hover height h_min. In ground effect the
  thrust of a fixed design falls with height, so this holds iff the free hover height z*
  (the periodic orbit's mean carrier height, where the period-mean thrust equals the
  weight) is at least h_min: the constraint g_h = (h_min - z*) / h_min <= 0;
* a human power budget: period-mean total shaft power P <= P_max,
  g_P = (P - P_max) / P_max <= 0. Defaults: ``DEFAULT_POWER_BUDGET_W``
  (`hphjax.optimize.limits`);
* parameter bounds: projection (clipping) after every step.

Scheme: quadratic exterior penalty, loss = J + mu sum_c max(0, g_c + margin)^2 (the margin
keeps the penalty's equilibrium inside the feasible set), minimised by ``optax.adam``
(exponentially decaying step) in normalised coordinates u = (theta - theta_0) / scale
(`TUNE_SCALES`: a typical step per parameter), projected onto the bounds. Each iteration costs one
gradient evaluation (`hphjax.optimize.gradients.floquet_grad_fn`: the orbit by Newton, warm-started
from the previous iterate's orbit, implicit-function gradient). An iterate whose orbit does
not converge (residual above ``orbit_tol``) is re-solved from its own hover trim; if it
still fails the step is halved.

`grid_floquet` evaluates a grid of designs (one compiled cell per row, or ``vmap``) for the
comparison with a sweep.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from hphjax.analysis import identification
from hphjax.analysis import orbit as orbit_lib
from hphjax.model.design import Design
from hphjax.model.precision import require_float64
from hphjax.model.rollout import Simulator
from hphjax.optimize import gradients as G
from hphjax.optimize.limits import (
    DEFAULT_MIN_HOVER_HEIGHT_M,
    DEFAULT_POWER_BUDGET_W,
    OBJECTIVES,
    PATHS,
)
from hphjax.vehicle import params as params_lib

# normalised coordinates: one unit of the optimiser is this step of the parameter (the
# table's tuning scale, `hphjax.vehicle.params`)
TUNE_SCALES = {name: p.tune_scale for name, p in params_lib.PARAMETERS.items()}


@dataclasses.dataclass(frozen=True)
class Constraints:
    """HPH constraints; None switches one off."""

    min_hover_height: float | None = DEFAULT_MIN_HOVER_HEIGHT_M  # m
    max_power: float | None = DEFAULT_POWER_BUDGET_W  # W

    def values(self, out: dict) -> dict[str, jax.Array]:
        """Normalised constraint values g (feasible where g <= 0)."""
        g = {}
        if self.min_hover_height is not None:
            g["hover_height"] = (self.min_hover_height - out["hover_z"]) / self.min_hover_height
        if self.max_power is not None:
            g["power"] = (out["power"] - self.max_power) / self.max_power
        return g


@dataclasses.dataclass
class TuneResult:
    params: tuple[G.Param, ...]
    history: list[dict]
    theta: np.ndarray  # final (best feasible, else last) design values, user units
    outputs: dict  # outputs at theta
    x_orbit: np.ndarray | None
    n_gradient_evals: int
    n_function_evals: int
    seconds: float
    objective: str
    path: str
    constraints: Constraints
    best_iter: int

    @property
    def feasible(self) -> bool:
        return bool(self.history[self.best_iter]["feasible"])

    @property
    def stable(self) -> bool:
        return float(self.outputs["radius"]) < 1.0


def resolve_bounds(params: Sequence[G.Param], overrides: dict[str, tuple[float, float]] | None
                   ) -> np.ndarray:
    """(P, 2) bounds in user units: the parameter's own, narrowed by ``overrides``."""
    b = np.array([p.bounds for p in params], dtype=float)
    for k, p in enumerate(params):
        if overrides and p.name in overrides:
            lo, hi = overrides[p.name]
            if not lo < hi:
                raise ValueError(f"bounds of {p.name}: low {lo} must be below high {hi}")
            b[k] = (max(b[k, 0], lo), min(b[k, 1], hi))
            if not b[k, 0] < b[k, 1]:
                raise ValueError(f"bounds of {p.name} ({lo}..{hi}) do not meet its allowed "
                                 f"range {p.bounds[0]}..{p.bounds[1]}")
    return b


def _loss(out: dict, jac: dict, objective: str, constraints: Constraints, penalty: float,
          margin: float) -> tuple[float, np.ndarray, dict[str, float]]:
    """(loss, d loss / d theta (P,), constraint values) from outputs and their Jacobian.

    The penalty acts on g + margin, so that its equilibrium (where the penalty's pull
    balances the objective's, a violation of about |dJ| / (2 mu |dg|)) lies inside.
    """
    J = float(out[objective])
    dJ = np.asarray(jac[objective], dtype=float)
    g = {k: float(v) for k, v in constraints.values(out).items()}
    gj = constraints.values(jac)  # affine in the outputs: remove the constant part
    zero = constraints.values({k: jnp.zeros_like(v) for k, v in jac.items()})
    loss, grad = J, dJ.copy()
    for k, gv in g.items():
        ge = gv + margin
        if ge > 0:
            dg = np.asarray(gj[k], dtype=float) - np.asarray(zero[k], dtype=float)
            loss += penalty * ge * ge
            grad += 2.0 * penalty * ge * dg
    return loss, grad, g


def tune(sim: Simulator, base: Design, params: Sequence[G.Param], *,
         objective: str = "smooth_radius", path: str = "floquet",
         constraints: Constraints = Constraints(), bounds: np.ndarray | None = None,
         iters: int = 30, lr: float = 1.0, lr_decay: float = 0.9, penalty: float = 100.0,
         margin: float = 2e-3, temperature: float = 0.01,
         scales: Sequence[float] | None = None, settle_periods: int = 0,
         newton_iters: int = 8, orbit_tol: float = 1e-7,
         step_tol: float = 0.02, target_radius: float | None = None,
         sysid_kw: dict | None = None, callback: Callable[[dict], None] | None = None
         ) -> TuneResult:
    """Minimise ``objective`` over ``params`` from the base design's values.

    Args:
      sim, base: the simulator and the start design (its values of ``params`` are theta_0).
      objective: ``smooth_radius`` (log-sum-exp over all |mu|, temperature ``temperature``)
        or ``radius`` (max |mu|).
      path: ``floquet`` (exact multipliers; the default) or ``sysid`` (identified model).
      constraints: hover height and power budget (`Constraints`).
      bounds: (P, 2) user-unit bounds (default: each parameter's own).
      iters: maximum gradient evaluations; stops earlier when the normalised step is below
        ``step_tol`` and the iterate is feasible, or (``target_radius``) once a feasible
        iterate has radius below it.
      lr, lr_decay: Adam step size in normalised units (`TUNE_SCALES`), multiplied by
        ``lr_decay`` every iteration (floored at 5 % of ``lr``); Adam's moments restart
        whenever the set of active constraints changes.
      penalty, margin: mu of the quadratic penalty on max(0, g + margin).
    Returns: `TuneResult` (the best feasible iterate by loss, else the last one).
    """
    if objective not in OBJECTIVES:
        raise ValueError(f"objective {objective!r}: allowed {', '.join(OBJECTIVES)}")
    if path not in PATHS:
        raise ValueError(f"path {path!r}: allowed {', '.join(PATHS)}")
    require_float64("tune", "eigenvalue derivatives", base.height.dtype)
    params = tuple(params)
    P = len(params)
    theta0 = np.asarray(G.get_values(base, params), dtype=float)
    bounds = resolve_bounds(params, None) if bounds is None else np.asarray(bounds, float)
    theta0 = np.clip(theta0, bounds[:, 0], bounds[:, 1])
    scale = np.asarray([TUNE_SCALES[p.kind] for p in params] if scales is None else scales,
                       dtype=float)
    evaluate = _evaluator(sim, base, params, path, temperature, settle_periods,
                          newton_iters, orbit_tol, sysid_kw)
    # Adam's moment estimates, with the step size scheduled outside them: when the set of
    # active constraints changes, the moments are reset (not the schedule). Otherwise one
    # penalty gradient, much larger than the objective's, keeps steering the first moment
    # for tens of iterations after the constraint is satisfied (seen on Gamera: the
    # collective kept rising against its gradient after the hover-height penalty fired once).
    opt = optax.scale_by_adam()
    u = np.zeros(P)
    state = opt.init(jnp.asarray(u))
    active_prev = None
    lo_u, hi_u = (bounds[:, 0] - theta0) / scale, (bounds[:, 1] - theta0) / scale
    history: list[dict] = []
    x_prev = None
    n_grad = n_fun = 0
    t_start = time.perf_counter()
    best, best_key = 0, None
    step_u = np.zeros(P)
    for it in range(iters):
        theta = theta0 + scale * u
        t0 = time.perf_counter()
        out, jac, x, n_calls, ok = evaluate(theta, x_prev)
        n_grad += 1
        n_fun += n_calls - 1
        if not ok and it > 0:  # halve the last step until the orbit converges
            for _ in range(4):
                u = u - 0.5 * step_u
                step_u = 0.5 * step_u
                theta = theta0 + scale * u
                out, jac, x, n_calls, ok = evaluate(theta, x_prev)
                n_grad += 1
                n_fun += n_calls - 1
                if ok:
                    break
        assert jac is not None, "evaluate without values_only gives the Jacobian"
        loss, grad, g = _loss(out, jac, objective, constraints, penalty, margin)
        feasible = all(v <= 1e-9 for v in g.values())
        row = {"iter": it, "theta": theta.tolist(), "loss": loss,
               "objective": float(out[objective]), "radius": float(out["radius"]),
               "smooth_radius": float(out["smooth_radius"]),
               "abs_z": np.asarray(out["abs_z"], float)[:6].tolist(),
               "power_W": float(out["power"]), "hover_z_m": float(out["hover_z"]),
               "thrust_N": float(out["thrust"]), "weight_N": float(out["weight"]),
               "residual": float(out.get("residual", 0.0)), "orbit_ok": bool(ok),
               "constraints": g, "feasible": feasible,
               "grad": grad.tolist(), "grad_objective": np.asarray(jac[objective]).tolist(),
               "seconds": time.perf_counter() - t0}
        history.append(row)
        if callback is not None:
            callback(row)
        key = (not feasible, loss)
        if ok and (best_key is None or key < best_key):
            best, best_key = it, key
        x_prev = x if ok else x_prev
        if target_radius is not None and feasible and row["radius"] < target_radius:
            break
        gu = grad * scale
        if not np.all(np.isfinite(gu)):
            break
        active = tuple(v + margin > 0 for v in g.values())
        if active_prev is not None and active != active_prev:
            state = opt.init(jnp.asarray(u))
        active_prev = active
        upd, state = opt.update(jnp.asarray(gu), state)
        lr_it = max(lr * lr_decay ** it, 0.05 * lr)
        u_new = np.clip(u - lr_it * np.asarray(upd), lo_u, hi_u)
        step_u = u_new - u
        u = u_new
        if it > 0 and np.max(np.abs(step_u)) < step_tol and feasible:
            break
    b = history[best]
    theta_b = np.asarray(b["theta"])
    out_b, _, x_b, _, _ = evaluate(theta_b, None, values_only=True)
    n_fun += 1
    return TuneResult(params=params, history=history, theta=theta_b,
                      outputs={k: np.asarray(v) for k, v in out_b.items()},
                      x_orbit=None if x_b is None else np.asarray(x_b),
                      n_gradient_evals=n_grad, n_function_evals=n_fun,
                      seconds=time.perf_counter() - t_start, objective=objective, path=path,
                      constraints=constraints, best_iter=best)


def _evaluator(sim: Simulator, base: Design, params: Sequence[G.Param], path: str,
               temperature: float, settle_periods: int, newton_iters: int, orbit_tol: float,
               sysid_kw: dict | None
               ) -> Callable[..., tuple[dict, dict | None, jax.Array | None, int, bool]]:
    """(theta, x_prev[, values_only]) -> (outputs, jacobian, x*, n_calls, ok)."""
    if path == "floquet":
        steps = orbit_lib.period_steps(sim, base)
        grad = jax.jit(G.floquet_grad_fn(sim, params, steps, newton_iters, temperature,
                                         settle_periods))
        val = jax.jit(G.floquet_fn(sim, params, steps, newton_iters, temperature,
                                   settle_periods))
        trim_start = G.trim_start_fn(sim, params)

        def run(theta: np.ndarray, x_prev: jax.Array | None, values_only: bool = False
                ) -> tuple[dict, dict | None, jax.Array, int, bool]:
            th = jnp.asarray(theta)
            # warm: Newton from the previous iterate's orbit; cold: from this design's trim
            # (computed apart, so that both starts run the same compiled program)
            starts: list[jax.Array | None] = [] if x_prev is None else [x_prev]
            starts.append(None)
            calls = 0
            for x0 in starts:
                calls += 1
                x0 = trim_start(th, base) if x0 is None else x0
                if values_only:
                    out, x = val(th, base, x0)
                    jac = None
                else:
                    out, jac, x = grad(th, base, x0)
                ok = bool(np.isfinite(float(out["residual"]))
                          and float(out["residual"]) < orbit_tol)
                if ok:
                    break
            return out, jac, x, calls, ok

        return run

    kw = dict(sysid_kw or {})
    if "inputs" not in kw:  # the channels that carry signal at the start design
        n_steps = kw.get("n_steps") or sim.n_steps
        every = kw.get("sample_every") or sim.sample_every
        tr = jax.jit(lambda d: sim.rollout(d, n_steps=n_steps, sample_every=every))(base)
        win = G.sysid_window(sim, n_steps, every, kw.get("spinup_s", 5.0))
        kw["inputs"], kw["outputs"] = identification.active_channels(
            *identification.thesis_io(tr, win))
    f = G.sysid_fn(sim, params, temperature=temperature, **kw)
    vj = jax.jit(lambda th: G.value_and_jacfwd(lambda t: f(t, base), th))
    vf = jax.jit(lambda th: f(th, base))

    def run_sysid(theta: np.ndarray, x_prev: jax.Array | None, values_only: bool = False
                  ) -> tuple[dict, dict | None, None, int, bool]:
        th = jnp.asarray(theta)
        if values_only:
            out, jac = vf(th), None
        else:
            out, jac = vj(th)
        ok = bool(np.isfinite(float(out["radius"])))
        return out, jac, None, 1, ok

    return run_sysid


# --------------------------------------------------------------------------- grid


def grid_floquet(sim: Simulator, base: Design, params: Sequence[G.Param],
                 thetas: np.ndarray, settle_periods: int = 0, newton_iters: int = 8,
                 temperature: float = 0.01, vmap_batch: int | None = None,
                 continuation: bool = True, orbit_tol: float = 1e-7,
                 callback: Callable[[int, dict], None] | None = None) -> dict:
    """Floquet outputs of every row of ``thetas`` (N, P) (a grid sweep for comparison).

    ``vmap_batch`` None: one compiled cell called per row (fastest on CPU); an int:
    ``jax.vmap`` over chunks of that many rows (the GPU setting), starts from trim only.

    ``continuation`` (sequential mode): a cell whose orbit from its own trim does not
    converge (residual > ``orbit_tol``) is retried from the previous converged cell's orbit;
    order the rows so that neighbours are close (a snake through a 2-D grid). Returns numpy
    arrays with a leading N axis plus ``cold_ok`` (N,) bool and ``attempts`` (N,).
    """
    params = tuple(params)
    steps = orbit_lib.period_steps(sim, base)
    f = G.floquet_fn(sim, params, steps, newton_iters, temperature, settle_periods)
    thetas = np.asarray(thetas, dtype=float)
    rows = []
    if vmap_batch is None:
        # base as an argument and the trim start computed apart: cold and warm starts run
        # one compiled program, tune's values program
        cell = jax.jit(f)
        trim_start = G.trim_start_fn(sim, params)
        x_prev = None
        for i, row in enumerate(thetas):
            th = jnp.asarray(row)
            o, x = cell(th, base, trim_start(th, base))
            o = jax.tree.map(np.asarray, o)
            cold_ok = bool(o["residual"] < orbit_tol)
            attempts = 1
            if not cold_ok and continuation and x_prev is not None:
                o2, x2 = cell(th, base, x_prev)
                attempts = 2
                if float(o2["residual"]) < orbit_tol:
                    o, x = jax.tree.map(np.asarray, o2), x2
            if float(o["residual"]) < orbit_tol:
                x_prev = x
            o["cold_ok"], o["attempts"] = np.asarray(cold_ok), np.asarray(attempts)
            rows.append(o)
            if callback is not None:
                callback(i, o)
        return jax.tree.map(lambda *a: np.stack(a), *rows)
    batched = jax.jit(jax.vmap(lambda th: f(th, base)[0]))
    parts = []
    for s in range(0, len(thetas), vmap_batch):
        blk = thetas[s:s + vmap_batch]
        nb = len(blk)
        pad = vmap_batch - nb
        arr = jnp.asarray(np.concatenate([blk, np.repeat(blk[-1:], pad, 0)]) if pad else blk)
        o = jax.tree.map(np.asarray, batched(arr))
        parts.append({k: v[:nb] for k, v in o.items()})
        if callback is not None:
            callback(s + nb - 1, parts[-1])
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def grid_optimum(thetas: np.ndarray, out: dict, objective: str,
                 constraints: Constraints) -> int:
    """Index of the best feasible grid cell (lowest objective; converged orbits only)."""
    ok = np.isfinite(out[objective]) & (out["residual"] < 1e-7)
    for g in constraints.values(out).values():
        ok &= np.asarray(g) <= 1e-9
    if not np.any(ok):
        return -1
    vals = np.where(ok, out[objective], np.inf)
    return int(np.argmin(vals))


# --------------------------------------------------------------------------- output


def design_toml(result: TuneResult, base_ref: str, name: str, sets: Sequence[str],
                comment: str = "") -> str:
    """A vehicle TOML (``base`` + ``overrides``) of the tuned design, for ``--config``.

    ``sets``: the ``--set`` lines of the start design (kept first); the tuned values follow
    and win.
    """
    tuned = G.config_overrides(result.params, result.theta)
    lines = [f"# {line}" for line in comment.splitlines()] if comment else []
    lines += [f"base = {_toml_str(base_ref)}", f"name = {_toml_str(name)}", "overrides = ["]
    lines += [f"  {_toml_str(s)}," for s in [*sets, *tuned]]
    lines.append("]")
    return "\n".join(lines) + "\n"


def _toml_str(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'
