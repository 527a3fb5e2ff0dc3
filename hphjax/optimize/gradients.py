"""Design gradients of eigenvalue magnitudes, thrust and power.

Two paths from the design to the eigenvalues, both pure JAX (jit, vmap over base designs,
forward and reverse derivatives):

* **Identification path** (the thesis's method): simulate from rest -> N4SID on
  u = drive torques (S, nr), y = [carrier velocity, position, body rates] (S, 9) over a
  window after spin-up, order 3 -> eigenvalues z of A. `sysid_metrics` / `sysid_fn`.
  Reverse mode (``jax.grad``) through the rollout stores per-step residuals; the rollout
  wraps each sample block in ``jax.checkpoint`` (``checkpoint=True``), so memory grows
  with the number of samples, not of steps (see ``experiments/grad_memory.py``).
* **Exact Floquet path**: the periodic hover orbit x*(p) and its multipliers
  mu = eig(M(x*, p)) from `hphjax.analysis.orbit.floquet` (the one orbit solver: from the hover
  trim, damped Newton, differentiated by the implicit function theorem). `floquet_grad_fn` takes
  forward-mode derivatives through it (a handful of design parameters against 28 state
  tangents), so memory is that of the forward pass; ``jax.grad`` through
  `hphjax.analysis.orbit.floquet` gives the same numbers in reverse mode.

Design parameters are named at the user edge by the one table, `hphjax.vehicle.params` (re-exported
here: `PARAMS`, `parse_params`, `get_values`, `set_values`, `config_overrides`). An "every
rotor" parameter *sets* every target rotor's value (like ``rotors.all.x=v``).

Outputs (dict of arrays, all differentiable): ``abs_z`` (n,) eigenvalue magnitudes sorted
descending (a complex pair appears twice), ``radius`` (max |z|), ``smooth_radius``
(log-sum-exp, `hphjax.analysis.stability.smooth_spectral_radius`), ``thrust`` (N, total), ``power``
(W, total shaft power), ``hover_z`` (m, carrier height), ``weight`` (N) and, on the
Floquet path, ``residual`` (orbit residual; its derivative means nothing) and
``monodromy`` (the reduced monodromy matrix).

Non-smooth points to expect (reported by ``experiments/grad_memory.py`` and the tests):
a sorted |z| or a max is not differentiable where two modes cross; the quadrotor's roll
and pitch modes are an exactly repeated pair by symmetry, so a parameter of one rotor
splits them like |x| (the derivative of eigvals is then a basis-dependent diagonal, not
a derivative of either branch); stall and reversed flow are switches in the BEMT.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.analysis import identification, stability, summary
from hphjax.analysis import orbit as orbit_lib
from hphjax.analysis import sysid as sysid_lib
from hphjax.model.design import Design
from hphjax.model.precision import require_float64
from hphjax.model.rollout import Simulator
from hphjax.vehicle import params as params_lib
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    from jax.typing import ArrayLike

__all__ = [
    "PARAMS",
    "Param",
    "central_fd",
    "check_floquet_params",
    "compiled_memory",
    "config_overrides",
    "elasticities",
    "floquet_fn",
    "floquet_outputs",
    "floquet_grad_fn",
    "get_values",
    "parse_params",
    "sensitivity",
    "sensitivity_markdown",
    "set_values",
    "sysid_fn",
    "sysid_metrics",
    "value_and_jacfwd",
]

# The parameter table, its selection and setter live in `hphjax.vehicle.params` (one home);
# re-exported here for the gradient API.
Param = params_lib.Param
PARAMS = params_lib.PARAMETERS
get_values = params_lib.get_values
set_values = params_lib.set_values
config_overrides = params_lib.config_overrides
parse_params = params_lib.parse_params

_T = TypeVar("_T")  # a pytree (the outputs of a function and their Jacobian share its form)


def check_bounds(params: Sequence[Param], theta: ArrayLike) -> None:
    params_lib.check_values(params, theta)


# --------------------------------------------------------------------------- outputs


CLUSTER_RTOL = stability.CLUSTER_RTOL


def _radius_outputs(z: jax.Array, temperature: float) -> dict:
    """Sorted |z| with cluster-averaged derivatives, max and smooth max
    (`hphjax.analysis.stability.magnitudes`)."""
    m = stability.magnitudes(z, temperature)
    return dict(abs_z=m["abs"], radius=m["radius"], smooth_radius=m["smooth"])


def _weight(sim: Simulator, design: Design) -> jax.Array:
    mx, _ = sim.model(design)
    return jnp.sum(mx.body_mass) * sim.vehicle.env.g


# --------------------------------------------------------------------------- sysid path


def sysid_window(sim: Simulator, n_steps: int, sample_every: int, spinup_s: float
                 ) -> tuple[int, int]:
    """(start, stop) sample indices: everything after ``spinup_s`` (static;
    `hphjax.analysis.identification.window_slice`)."""
    sl = identification.window_slice(n_steps // sample_every + 1, sample_every * sim.dt,
                                     spinup_s)
    return sl.start, sl.stop


def sysid_metrics(sim: Simulator, design: Design, n_steps: int | None = None,
                  sample_every: int | None = None, order: int = 3, spinup_s: float = 5.0,
                  tail_s: float = 5.0, block_rows: int | None = None,
                  inputs: Sequence[int] | None = None, outputs: Sequence[int] | None = None,
                  temperature: float = 0.01, checkpoint: bool = True) -> dict:
    """Identification-path outputs of one design (pure; jit / vmap / grad).

    Simulate ``n_steps`` from the design's initial state, identify an order-``order`` model
    from the samples after ``spinup_s``; thrust, power and hover height are the steady
    figures of merit over the last ``tail_s`` seconds
    (`hphjax.analysis.summary.figures_of_merit`). The data are
    `hphjax.analysis.identification.thesis_io`'s (round-off output channels zeroed);
    ``inputs`` / ``outputs``: static channel subsets (default all, as the thesis; see
    `hphjax.analysis.identification.active_channels`).
    """
    n_steps = sim.n_steps if n_steps is None else n_steps
    every = sim.sample_every if sample_every is None else sample_every
    tr = sim.rollout(design, n_steps=n_steps, sample_every=every, checkpoint=checkpoint)
    win = sysid_window(sim, n_steps, every, spinup_s)
    u, y = identification.thesis_io(tr, win, inputs, outputs)
    ss = sysid_lib.n4sid(u, y, order, block_rows=block_rows, dt=every * sim.dt)
    out = _radius_outputs(jnp.linalg.eigvals(ss.A), temperature)
    n_tail = max(1, int(round(tail_s / (every * sim.dt))))
    fom = summary.figures_of_merit(
        {k: getattr(tr, k) for k in ("time", "pos", "vel", "euler", "rates", "thrust", "power",
                                     "torque_peak", "omega")}, n_tail=n_tail, xp=jnp)
    out.update(thrust=fom["steady_thrust_N"], power=fom["steady_power_W"],
               hover_z=fom["steady_height_m"], weight=_weight(sim, design),
               singular_values=ss.singular_values)
    return out


def sysid_fn(sim: Simulator, params: Sequence[Param], **kw: Any) -> Callable:
    """(theta (P,), base Design) -> `sysid_metrics` dict; pure. ``kw`` as sysid_metrics."""
    params = tuple(params)

    def f(theta: jax.Array, base: Design) -> dict:
        return sysid_metrics(sim, set_values(base, params, theta), **kw)

    return f


# --------------------------------------------------------------------------- Floquet path


def check_floquet_params(params: Sequence[Param]) -> None:
    """A one-line `ConfigError` when a parameter of ``params`` changes the rotor period
    (such as rpm): the Floquet path needs a fixed period; those vary on the identification path."""
    bad = params_lib.period_changing(params)
    if bad:
        raise ConfigError(f"{', '.join(bad)}: the Floquet path needs a fixed period (static "
                          "steps); vary rpm on the identification path")


def _mask(sim: Simulator) -> np.ndarray:
    return ~orbit_lib.neutral_mask(sim)


def initial_state(sim: Simulator, design: Design) -> jax.Array:
    """The packed state (qpos, qvel, PID) at the design's initial conditions."""
    return orbit_lib.start_state(sim, design, "initial")


def trim_start_fn(sim: Simulator, params: Sequence[Param]) -> Callable:
    """Jitted (theta, base) -> packed hover-trim state of ``set_values(base, params, theta)``
    (`hphjax.analysis.orbit.start_state`): the orbit start that `floquet_fn` and
    `floquet_grad_fn` take by default, as an argument, so that a cold start (from the trim)
    and a warm one (a neighbouring orbit) run one compiled program."""
    params = tuple(params)
    return jax.jit(lambda theta, base: orbit_lib.start_state(sim, set_values(base, params,
                                                                              theta)))


def floquet_outputs(fl: orbit_lib.FloquetResult) -> dict:
    """The gradient API's output dict of a `hphjax.analysis.orbit.FloquetResult`."""
    return dict(abs_z=fl.abs_mu, radius=fl.radius, smooth_radius=fl.smooth_radius,
                thrust=fl.thrust, power=fl.power, hover_z=fl.hover_z, weight=fl.weight,
                residual=fl.residual, monodromy=fl.monodromy)


def floquet_fn(sim: Simulator, params: Sequence[Param], steps: int, newton_iters: int = 8,
               temperature: float = 0.01, settle_periods: int = 0) -> Callable:
    """(theta, base[, x0]) -> (outputs, x*): the Floquet path, values only (pure).

    `hphjax.analysis.orbit.floquet` of ``set_values(base, params, theta)``: the orbit from the hover
    trim (or from ``x0``, e.g. the previous design's orbit: a warm start), damped Newton.
    """
    params = tuple(params)
    check_floquet_params(params)

    def f(theta: jax.Array, base: Design, x0: jax.Array | None = None
          ) -> tuple[dict, jax.Array]:
        fl = orbit_lib.floquet(sim, set_values(base, params, theta), steps=steps, x0=x0,
                               settle_periods=settle_periods, max_iter=newton_iters,
                               temperature=temperature)
        return floquet_outputs(fl), fl.orbit_state

    return f


def floquet_grad_fn(sim: Simulator, params: Sequence[Param], steps: int,
                    newton_iters: int = 8, temperature: float = 0.01,
                    settle_periods: int = 0) -> Callable:
    """(theta, base[, x0]) -> (outputs, jacobian, x*): the Floquet path with derivatives.

    Forward mode (``jax.jvp`` per parameter, one pass) through `hphjax.analysis.orbit.floquet`,
    whose orbit is differentiated by the implicit function theorem: dx*/dp = -(dr/dx)^+ dr/dp on
    the reduced state, then the monodromy's directional derivative at the moved orbit.
    Pure: jit and vmap over (theta, base, x0). Jacobian leaves have a trailing P axis (user
    units of the parameters).
    """
    f = floquet_fn(sim, params, steps, newton_iters, temperature, settle_periods)

    def g(theta: jax.Array, base: Design, x0: jax.Array | None = None
          ) -> tuple[dict, dict, jax.Array]:
        (out, x), (jac, _) = value_and_jacfwd(lambda th: f(th, base, x0), theta)
        return out, jac, x

    return g


def value_and_jacfwd(fun: Callable[[jax.Array], _T], x: jax.Array) -> tuple[_T, _T]:
    """(fun(x), jacfwd(fun)(x)) in one forward pass (the primal comes with the jvps).

    ``x`` (P,); the Jacobian leaves have a trailing P axis.
    """
    basis = jnp.eye(x.shape[0], dtype=x.dtype)

    def one(v: jax.Array) -> tuple[_T, _T]:
        return jax.jvp(fun, (x,), (v,))

    out, tangents = jax.vmap(one, out_axes=(None, -1))(basis)
    return out, tangents


# --------------------------------------------------------------------------- sensitivity

# outputs of the sensitivity report besides the modes: (key, label)
REPORT_OUTPUTS = (("radius", "spectral radius"), ("thrust", "thrust (N)"),
                  ("power", "shaft power (W)"), ("hover_z", "hover height (m)"))


def cluster_starts(abs_z: np.ndarray, rtol: float = CLUSTER_RTOL) -> list[int]:
    """Indices of the first member of each cluster of equal |z| (sorted descending)."""
    a = np.asarray(abs_z, dtype=float)
    out = [0]
    for i in range(1, a.size):
        if abs(a[i] - a[out[-1]]) > rtol * max(a[out[-1]], 1e-300):
            out.append(i)
    return out


def mode_labels(sim: Simulator, M_red: np.ndarray, starts: Sequence[int]) -> list[str]:
    """A short name per cluster: the two reduced-state components of largest eigenvector
    weight (in the tangent units of `hphjax.analysis.orbit`: m, rad, m/s, rad/s, PID states)."""
    names = orbit_lib.names_reduced(sim)[0]
    w, V = np.linalg.eig(np.asarray(M_red))
    order = np.argsort(-np.abs(w), kind="stable")
    labels = []
    for s in starts:
        v = np.abs(V[:, order[s]])
        top = np.argsort(-v)[:2]
        kind = "pair" if abs(w[order[s]].imag) > 1e-12 else "real"
        labels.append(f"{'/'.join(names[j] for j in top)} ({kind})")
    return labels


def sensitivity(sim: Simulator, base: Design, params: Sequence[Param], path: str = "floquet",
                n_modes: int = 6, newton_iters: int = 8,
                temperature: float = 0.01, sysid_kw: dict | None = None) -> dict:
    """Gradients and elasticities of the leading |z|, radius, thrust, power, hover height
    with respect to every parameter (the thesis's "error propagation" future work).

    Floquet path: one `floquet_grad_fn` evaluation (implicit-function gradients); its
    thrust is the period mean at the hover orbit (= the weight: an equilibrium). sysid
    path: forward-mode Jacobian of `sysid_metrics` with the channels of
    `hphjax.analysis.identification.active_channels`
    unless ``sysid_kw`` names them. Returns a JSON-able dict: ``rows`` (one per output
    with value, derivative and elasticity per parameter), ``E`` (n_out, P), labels.
    """
    require_float64("sensitivity", "eigenvalue derivatives", base.height.dtype)
    params = tuple(params)
    theta = get_values(base, params)
    labels: list[str]
    if path == "floquet":
        steps = orbit_lib.period_steps(sim, base)
        f = jax.jit(floquet_grad_fn(sim, params, steps, newton_iters, temperature))
        out, jac, x = f(theta, base, trim_start_fn(sim, params)(theta, base))
        starts = cluster_starts(np.asarray(out["abs_z"]))[:n_modes]
        labels = mode_labels(sim, np.asarray(out["monodromy"]), starts)
        extra: dict[str, Any] = {"residual": float(out["residual"]), "period_steps": steps}
    elif path == "sysid":
        kw = dict(sysid_kw or {})
        if "inputs" not in kw:
            n_steps = kw.get("n_steps") or sim.n_steps
            every = kw.get("sample_every") or sim.sample_every
            tr = jax.jit(lambda d: sim.rollout(d, n_steps=n_steps, sample_every=every))(base)
            win = sysid_window(sim, n_steps, every, kw.get("spinup_s", 5.0))
            kw["inputs"], kw["outputs"] = identification.active_channels(
                *identification.thesis_io(tr, win))
        g = sysid_fn(sim, params, temperature=temperature, **kw)
        out, jac = jax.jit(lambda th: value_and_jacfwd(lambda t: g(t, base), th))(theta)
        starts = cluster_starts(np.asarray(out["abs_z"]))[:n_modes]
        labels = [f"z{i + 1}" for i in range(len(starts))]
        extra = {"inputs": list(kw["inputs"]),
                 "outputs": [identification.OUTPUT_NAMES[j] for j in kw["outputs"]]}
    else:
        raise ValueError(f"path {path!r}: allowed floquet, sysid")
    th = np.asarray(theta, dtype=float)
    names, vals, jacs = [], [], []
    for lab, s in zip(labels, starts):
        names.append(f"|z| {lab}")
        vals.append(float(out["abs_z"][s]))
        jacs.append(np.asarray(jac["abs_z"][s], dtype=float))
    for key, lab in REPORT_OUTPUTS:
        names.append(lab)
        vals.append(float(out[key]))
        jacs.append(np.asarray(jac[key], dtype=float))
    vals_a, jac_a = np.asarray(vals), np.stack(jacs)
    E, ref = elasticities(vals_a, jac_a, th, params)
    rows = [{"output": n, "value": v, "gradient": dict(zip([p.name for p in params],
                                                             j.tolist())),
             "elasticity": dict(zip([p.name for p in params], e.tolist()))}
            for n, v, j, e in zip(names, vals, jac_a, E)]
    ref_labels = [(f"per {r:g} {p.unit}" if abs(t) <= 1e-9 * max(p.ref, 1.0) else "log")
                  for p, t, r in zip(params, th, ref)]
    return {"path": path, "params": [p.name for p in params], "theta": th.tolist(),
            "units": [p.unit for p in params], "theta_ref": ref.tolist(),
            "ref_labels": ref_labels, "outputs": names, "values": vals_a.tolist(),
            "jacobian": jac_a.tolist(), "E": E.tolist(), "rows": rows, **extra}


def sensitivity_markdown(rep: dict, digits: int = 3) -> str:
    """The report as a markdown table: value, then elasticity per parameter."""
    head = ["output", "value"] + [f"{p} [{r}]" for p, r in zip(rep["params"],
                                                                 rep["ref_labels"])]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, v, e in zip(rep["outputs"], rep["values"], rep["E"]):
        cells = [name, f"{v:.6g}"] + [f"{x:+.{digits}g}" for x in e]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- helpers


def central_fd(fun: Callable[[jax.Array], _T], theta: ArrayLike,
               steps: Sequence[float] | float) -> _T:
    """Central differences of fun(theta) -> pytree of arrays: the Jacobian as the same
    pytree (numpy leaves) with a trailing P axis.

    ``steps`` is a scalar or (P,) per-parameter steps (user units).
    """
    theta = np.asarray(theta, dtype=float)
    h = np.broadcast_to(np.asarray(steps, dtype=float), theta.shape)
    cols = []
    for k in range(theta.size):
        e = np.zeros_like(theta)
        e[k] = h[k]
        fp = jax.tree.map(np.asarray, fun(jnp.asarray(theta + e)))
        fm = jax.tree.map(np.asarray, fun(jnp.asarray(theta - e)))
        cols.append(jax.tree.map(lambda a, b, hk=h[k]: (a - b) / (2 * hk), fp, fm))
    return jax.tree.map(lambda *c: np.stack(c, axis=-1), *cols)


def elasticities(values: np.ndarray, jac: np.ndarray, theta: np.ndarray,
                 params: Sequence[Param]) -> tuple[np.ndarray, np.ndarray]:
    """Normalised sensitivities E[i, k] = (dy_i/dtheta_k) theta_ref_k / y_i.

    theta_ref_k = |theta_k| (then E = d ln y / d ln theta) unless theta_k is 0 (dihedral,
    COM offset, initial roll of the baseline), where it is the parameter's reference step
    (1 deg, 1 m: then E is the relative change of y per reference step). Returns (E (n, P),
    theta_ref (P,)).
    """
    values = np.asarray(values, dtype=float).reshape(-1)
    jac = np.asarray(jac, dtype=float).reshape(values.size, -1)
    theta = np.asarray(theta, dtype=float)
    ref = np.array([abs(t) if abs(t) > 1e-9 * max(p.ref, 1.0) else p.ref
                    for t, p in zip(theta, params)])
    with np.errstate(divide="ignore", invalid="ignore"):
        E = jac * ref[None, :] / values[:, None]
    return E, ref


def compiled_memory(fn: Callable, *args: Any) -> dict:
    """Compile ``jax.jit(fn)`` for args and read XLA's memory analysis (bytes) and times."""
    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    compiled = lowered.compile()
    t1 = time.perf_counter()
    ma = compiled.memory_analysis()
    out: dict[str, Any] = {"compile_s": t1 - t0}
    for k in ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes",
              "generated_code_size_in_bytes", "alias_size_in_bytes"):
        out[k] = int(getattr(ma, k, -1)) if ma is not None else -1
    out["compiled"] = compiled
    return out
