"""Design gradients of eigenvalue magnitudes, thrust and power (issue 6).

Two paths from the design to the eigenvalues, both pure JAX (jit, vmap over base designs,
forward and reverse derivatives):

* **Identification path** (the thesis's method): simulate from rest -> N4SID on
  u = drive torques (S, nr), y = [carrier velocity, position, body rates] (S, 9) over a
  window after spin-up, order 3 -> eigenvalues z of A. `sysid_metrics` / `sysid_fn`.
  Reverse mode (``jax.grad``) through the rollout stores per-step residuals; the rollout
  wraps each sample block in ``jax.checkpoint`` (``checkpoint=True``), so memory grows
  with the number of samples, not of steps (see ``experiments/grad_memory.py``).
* **Exact Floquet path**: the periodic hover orbit x*(p) of the period map Phi^N (Newton
  shooting, `orbit`) and the multipliers mu = eig(M(x*, p)), M = dPhi^N/dx on the reduced
  state (`hphjax.linearize`). Its derivative (`floquet_grad_fn`) uses the implicit
  function theorem on the orbit, dx*/dp = -(dr/dx)^+ dr/dp with r = Phi^N(x) (-) x on the
  reduced state (minimum-norm least squares, as the Newton step), plus the partial
  derivative of eig(M(x*, p)) at the moved orbit. Everything is forward mode (a handful of
  design parameters against 28 state tangents), so memory is that of the forward pass.
  `floquet_jacobian_unrolled` differentiates through the fixed settle + Newton iterations
  instead (the same number once the orbit is converged; a check).

Design parameters are named at the user edge (`PARAMS`): ``dihedral_deg``, ``carrier_z_m``,
``pitch_scale``, ``mass_scale``, ``inertia_scale`` (every rotor, or ``.N`` for rotor N),
``roll_deg``, ``height_m`` (initial conditions), ``rpm``. `parse_params` maps them to
`hphjax.design.Design` leaves; `set_values` writes a vector theta (user units) into a base
design (traced); `config_overrides` turns theta into ``--set`` lines of a vehicle TOML.
An "every rotor" parameter *sets* every rotor's value (like ``rotors.all.x=v``).

Outputs (dict of arrays, all differentiable): ``abs_z`` (n,) eigenvalue magnitudes sorted
descending (a complex pair appears twice), ``radius`` (max |z|), ``smooth_radius``
(log-sum-exp, `hphjax.stability.smooth_spectral_radius`), ``thrust`` (N, total), ``power``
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

import dataclasses
import math
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from hphjax import linearize
from hphjax import sysid as sysid_lib
from hphjax.design import BOUNDS, Design
from hphjax.rollout import Simulator

__all__ = [
    "PARAMS",
    "Y_NAMES",
    "active_channels",
    "Param",
    "central_fd",
    "compiled_memory",
    "config_overrides",
    "elasticities",
    "floquet_fn",
    "floquet_grad_fn",
    "floquet_jacobian_unrolled",
    "get_values",
    "identify",
    "io_data",
    "orbit",
    "orbit_metrics",
    "period_map",
    "parse_params",
    "sensitivity",
    "sensitivity_markdown",
    "set_values",
    "sysid_fn",
    "sysid_metrics",
    "value_and_jacfwd",
]

_DEG = math.pi / 180.0
_RPM = 2.0 * math.pi / 60.0

# name -> (Design leaf, per-rotor?, user unit -> SI factor, config key (rotor fields get
# "rotors.<all|N>." in front), reference step in user units (elasticities of parameters
# whose value is 0), bounds in user units)
PARAMS: dict[str, dict] = {
    "dihedral_deg": dict(leaf="dihedral", per_rotor=True, si=_DEG, key="dihedral_deg",
                         ref=1.0, bounds=(-30.0, 30.0), unit="deg"),
    "carrier_z_m": dict(leaf="carrier_z", per_rotor=False, si=1.0, key="carrier.com_z",
                        ref=1.0, bounds=BOUNDS["carrier_z"], unit="m"),
    "pitch_scale": dict(leaf="pitch_scale", per_rotor=True, si=1.0, key="pitch_scale",
                        ref=1.0, bounds=BOUNDS["pitch_scale"], unit="-"),
    "mass_scale": dict(leaf="mass_scale", per_rotor=True, si=1.0, key="mass_scale",
                       ref=1.0, bounds=BOUNDS["mass_scale"], unit="-"),
    "inertia_scale": dict(leaf="inertia_scale", per_rotor=True, si=1.0, key="inertia_scale",
                          ref=1.0, bounds=BOUNDS["inertia_scale"], unit="-"),
    "roll_deg": dict(leaf="attitude", per_rotor=False, si=_DEG, key="initial.roll_deg",
                     ref=1.0, bounds=(-90.0, 90.0), unit="deg", component=0),
    "height_m": dict(leaf="height", per_rotor=False, si=1.0, key="initial.height",
                     ref=1.0, bounds=BOUNDS["height"], unit="m"),
    "rpm": dict(leaf="omega_cmd", per_rotor=True, si=_RPM, key="rpm", ref=1.0,
                bounds=(1.0, BOUNDS["omega_cmd"][1] / _RPM), unit="RPM"),
}
# the Floquet path needs a fixed period (steps are static): rpm changes it
_NOT_FLOQUET = ("rpm",)
# initial conditions: the orbit (and its multipliers) does not depend on them
INITIAL_CONDITIONS = ("roll_deg", "height_m")


@dataclasses.dataclass(frozen=True)
class Param:
    """One scalar design parameter. ``rotor`` None: every rotor (or a scalar leaf)."""

    name: str
    kind: str
    rotor: int | None = None

    @property
    def spec(self) -> dict:
        return PARAMS[self.kind]

    @property
    def unit(self) -> str:
        return self.spec["unit"]

    @property
    def bounds(self) -> tuple[float, float]:
        return tuple(float(b) for b in self.spec["bounds"])

    @property
    def ref(self) -> float:
        return float(self.spec["ref"])

    def config_key(self) -> str:
        s = self.spec
        if not s["per_rotor"]:
            return s["key"]
        if self.kind == "rpm" and self.rotor is None:
            return "powerplant.rpm"
        return f"rotors.{'all' if self.rotor is None else self.rotor}.{s['key']}"


def parse_params(spec: str | Sequence[str], n_rotors: int) -> tuple[Param, ...]:
    """``"dihedral_deg,carrier_z_m,pitch_scale.0"`` (or a list) -> Params.

    Raises ValueError naming the bad entry and the allowed names.
    """
    names = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec)]
    names = [s for s in names if s]
    if not names:
        raise ValueError("no design parameters given: allowed " + ", ".join(PARAMS))
    out = []
    for n in names:
        kind, _, suffix = n.partition(".")
        if kind not in PARAMS:
            raise ValueError(f"unknown design parameter {n!r}: allowed "
                             + ", ".join(PARAMS) + " (rotor fields also as NAME.N)")
        rotor = None
        if suffix:
            if not PARAMS[kind]["per_rotor"]:
                raise ValueError(f"{n!r}: {kind} is not a per-rotor parameter")
            if not suffix.isdigit() or not 0 <= int(suffix) < n_rotors:
                raise ValueError(f"{n!r}: rotor index must be 0..{n_rotors - 1}")
            rotor = int(suffix)
        out.append(Param(name=n, kind=kind, rotor=rotor))
    if len({p.name for p in out}) != len(out):
        raise ValueError(f"design parameters repeated: {names}")
    return tuple(out)


def get_values(design: Design, params: Sequence[Param]) -> jax.Array:
    """theta (P,) in user units; an every-rotor parameter reads the mean over rotors."""
    vals = []
    for p in params:
        s = p.spec
        leaf = getattr(design, s["leaf"])
        if "component" in s:
            x = leaf[s["component"]]
        elif s["per_rotor"]:
            x = jnp.mean(leaf) if p.rotor is None else leaf[p.rotor]
        else:
            x = leaf
        vals.append(x / s["si"])
    return jnp.stack(vals)


def set_values(design: Design, params: Sequence[Param], theta: jax.Array) -> Design:
    """Write theta (P,) (user units, traced) into ``design``; returns a new Design.

    ``rpm`` also scales ``omega0`` (initial rotor speeds) by the same ratio.
    """
    new = {}
    for k, p in enumerate(params):
        s = p.spec
        leaf_name = s["leaf"]
        leaf = new.get(leaf_name, getattr(design, leaf_name))
        x = (theta[k] * s["si"]).astype(leaf.dtype)
        if "component" in s:
            leaf = leaf.at[s["component"]].set(x)
        elif s["per_rotor"]:
            leaf = jnp.full_like(leaf, x) if p.rotor is None else leaf.at[p.rotor].set(x)
        else:
            leaf = x
        new[leaf_name] = leaf
    if "omega_cmd" in new and design.omega0 is not None:
        old = design.omega_cmd
        ratio = jnp.where(old > 0, new["omega_cmd"] / jnp.where(old > 0, old, 1.0), 1.0)
        new["omega0"] = design.omega0 * ratio
    return design.replace(**new)


def config_overrides(params: Sequence[Param], theta) -> list[str]:
    """``--set`` lines (vehicle TOML ``overrides``) for theta, in order."""
    return [f"{p.config_key()}={float(v):.10g}" for p, v in zip(params, np.asarray(theta))]


def check_bounds(params: Sequence[Param], theta) -> None:
    for p, v in zip(params, np.asarray(theta, dtype=float)):
        lo, hi = p.bounds
        if not lo <= v <= hi:
            raise ValueError(f"{p.name}={v:.6g} is outside its bounds {lo:.6g}..{hi:.6g}")


# --------------------------------------------------------------------------- outputs


CLUSTER_RTOL = 1e-6
"""|z| within this relative distance are one cluster (see `_radius_outputs`)."""


def _radius_outputs(z: jax.Array, temperature: float) -> dict:
    """Sorted |z| with cluster-averaged derivatives, max and smooth max.

    A repeated eigenvalue (the quadrotor's roll and pitch modes, equal by symmetry) has no
    unique eigenvector basis; the derivative rule of ``eigvals``, diag(V^-1 dA V), then
    splits the cluster's derivative between its members in a basis-dependent way, while
    their sum (the trace of the compressed perturbation) is exact. Each member of a
    cluster of |z| within `CLUSTER_RTOL` therefore gets the cluster's mean derivative
    (its value is unchanged): exact while the perturbation keeps the cluster together (the
    symmetric "every rotor" parameters), the mean of the split branches otherwise.
    """
    a = jnp.sort(jnp.abs(z))[::-1]
    s = jax.lax.stop_gradient(a)
    same = jnp.abs(s[:, None] - s[None, :]) <= CLUSTER_RTOL * jnp.maximum(s[:, None], 1e-300)
    w = same / jnp.sum(same, axis=1, keepdims=True)
    a = s + (w @ a - jax.lax.stop_gradient(w @ a))
    return dict(abs_z=a, radius=a[0],
                smooth_radius=temperature * jax.nn.logsumexp(a / temperature))


def _weight(sim: Simulator, design: Design) -> jax.Array:
    mx, _ = sim.model(design)
    return jnp.sum(mx.body_mass) * sim.vehicle.env.g


# --------------------------------------------------------------------------- sysid path


Y_NAMES = ("u", "v", "w", "x", "y", "z", "p", "q", "r")
"""Output channels of the identification: carrier velocity (world), position, body rates."""

# a channel whose standard deviation is below this (SI: m/s, m, rad/s, N m) carries only
# round-off (e.g. the lateral channels of the symmetric baseline, ~1e-15)
NOISE_FLOOR = 1e-9
# an input channel whose scaled column adds less than this (relative) to the span of the
# channels already kept is a duplicate (identical torques of symmetric rotors)
DUPLICATE_RTOL = 1e-6


def identify(u: jax.Array, y: jax.Array, order: int = 3, window: tuple[int, int] | None = None,
             block_rows: int | None = None, dt: float = 1.0) -> sysid_lib.StateSpace:
    """N4SID of the thesis pipeline (detrended, scaled); static order and window."""
    return sysid_lib.n4sid(u, y, order, block_rows=block_rows, dt=dt, window=window)


def io_data(tr) -> tuple[jax.Array, jax.Array]:
    """Thesis identification data of a trajectory: u = drive torques (S, nr), y (S, 9)."""
    return tr.torque, jnp.concatenate([tr.vel, tr.pos, tr.rates], axis=1)


def active_channels(u, y, window: tuple[int, int] | None = None,
                    noise_floor: float = NOISE_FLOOR, dup_rtol: float = DUPLICATE_RTOL
                    ) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(input indices, output indices) that carry signal, from concrete data (eager).

    The thesis identifies from all 4 torques and all 9 outputs. On a symmetric vehicle
    (the Gamera baseline) the lateral outputs are round-off (std ~1e-15) and the torques
    are identical; ``n4sid(scale=True)`` scales round-off to unit variance and the
    duplicates make the LQ factor singular, so the identified model (and its gradient) is
    a function of round-off. This picks the outputs above ``noise_floor`` and a linearly
    independent subset of the inputs (greedy Gram-Schmidt on the scaled columns).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if window is not None:
        u, y = u[window[0]:window[1]], y[window[0]:window[1]]
    u = u - u.mean(0)
    y = y - y.mean(0)
    outs = tuple(int(j) for j in np.flatnonzero(y.std(0) > noise_floor))
    keep, basis = [], []
    for j in np.flatnonzero(u.std(0) > noise_floor):
        c = u[:, j] / np.linalg.norm(u[:, j])
        for b in basis:
            c = c - (b @ c) * b
        if np.linalg.norm(c) > dup_rtol:
            keep.append(int(j))
            basis.append(c / np.linalg.norm(c))
    if not keep or not outs:
        raise ValueError("no excited input or output channel in the identification window")
    return tuple(keep), outs


def sysid_window(sim: Simulator, n_steps: int, sample_every: int, spinup_s: float
                 ) -> tuple[int, int]:
    """(start, stop) sample indices: everything after ``spinup_s`` (static)."""
    S = n_steps // sample_every + 1
    start = int(round(spinup_s / (sample_every * sim.dt)))
    if not 0 <= start < S - 1:
        raise ValueError(f"spin-up {spinup_s} s leaves no samples in a "
                         f"{n_steps * sim.dt:.4g} s record")
    return start, S


def sysid_metrics(sim: Simulator, design: Design, n_steps: int | None = None,
                  sample_every: int | None = None, order: int = 3, spinup_s: float = 5.0,
                  tail_s: float = 5.0, block_rows: int | None = None,
                  inputs: Sequence[int] | None = None, outputs: Sequence[int] | None = None,
                  temperature: float = 0.01, checkpoint: bool = True) -> dict:
    """Identification-path outputs of one design (pure; jit / vmap / grad).

    Simulate ``n_steps`` from the design's initial state, identify an order-``order`` model
    from the samples after ``spinup_s``; thrust, power and hover height are means over
    the last ``tail_s`` seconds. ``inputs`` / ``outputs``: static channel subsets (default
    all, as the thesis; see `active_channels`).
    """
    n_steps = sim.n_steps if n_steps is None else n_steps
    every = sim.sample_every if sample_every is None else sample_every
    tr = sim.rollout(design, n_steps=n_steps, sample_every=every, checkpoint=checkpoint)
    u, y = io_data(tr)
    if inputs is not None:
        u = u[:, np.asarray(inputs)]
    if outputs is not None:
        y = y[:, np.asarray(outputs)]
    win = sysid_window(sim, n_steps, every, spinup_s)
    ss = identify(u, y, order, win, block_rows, every * sim.dt)
    out = _radius_outputs(jnp.linalg.eigvals(ss.A), temperature)
    n_tail = max(1, int(round(tail_s / (every * sim.dt))))
    out.update(thrust=jnp.mean(jnp.sum(tr.thrust[-n_tail:], axis=1)),
               power=jnp.mean(jnp.sum(tr.power[-n_tail:], axis=1)),
               hover_z=jnp.mean(tr.pos[-n_tail:, 2]), weight=_weight(sim, design),
               singular_values=ss.singular_values)
    return out


def sysid_fn(sim: Simulator, params: Sequence[Param], **kw) -> Callable:
    """(theta (P,), base Design) -> `sysid_metrics` dict; pure. ``kw`` as sysid_metrics."""
    params = tuple(params)

    def f(theta, base):
        return sysid_metrics(sim, set_values(base, params, theta), **kw)

    return f


# --------------------------------------------------------------------------- Floquet path


def _check_floquet_params(params: Sequence[Param]) -> None:
    bad = [p.name for p in params if p.kind in _NOT_FLOQUET]
    if bad:
        raise ValueError(f"{', '.join(bad)}: the Floquet path needs a fixed period (static "
                         "steps); vary rpm on the identification path")


def _mask(sim: Simulator) -> np.ndarray:
    return ~linearize.neutral_mask(sim)


def initial_state(sim: Simulator, design: Design) -> jax.Array:
    """The packed state (qpos, qvel, PID) at the design's initial conditions."""
    mx, _ = sim.model(design)
    return linearize._pack(sim, sim.init_state(mx, design))


def period_map(sim: Simulator, design: Design, steps: int) -> Callable:
    """x -> (Phi^N(x) packed, (mean total thrust, mean shaft power, mean carrier z)).

    One scan of ``steps`` steps from the packed state x (`hphjax.linearize` packing); the
    period means come with the end state so that a Jacobian of the map gets them as aux.
    """
    mx, props = sim.model(design)
    template = sim.init_state(mx, design)
    idx = sim.index
    spin = jnp.asarray(idx.spin)
    driven = jnp.asarray(idx.driven_mask())

    def body(st, _):
        st = sim.step(mx, props, design, st)
        omega = spin * st.data.qvel[idx.hub_dof]
        power = jnp.sum(jnp.where(driven, st.drive, 0.0) * omega)
        return st, jnp.stack([jnp.sum(st.thrust), power, st.data.qpos[2]])

    def phi(x):
        st = linearize._unpack(sim, mx, x, template)
        st, means = jax.lax.scan(body, st, None, length=steps)
        return linearize._pack(sim, st), jnp.mean(means, axis=0)

    return phi


def _tangent_jacobians(sim, x, y, JPx, JPp=None):
    """Tangent-space Jacobians from the packed Jacobians of Phi at x (y = Phi(x)).

    M = d(Phi(x (+) d) (-) y)/dd (the monodromy in the convention of `hphjax.linearize`),
    Rx = d(Phi(x (+) d) (-) (x (+) d))/dd (the residual's Jacobian, used by Newton),
    Rp = d(Phi(x; p) (-) x)/dp. Only small maps are differentiated here (no simulation).
    """
    n = int(_mask(sim).size)
    zero = jnp.zeros(n, x.dtype)
    Dy = jax.jacfwd(lambda q: linearize._difference(sim, q, y))(y)  # at q = y
    Dx1 = jax.jacfwd(lambda q: linearize._difference(sim, q, x))(y)
    Dx2 = jax.jacfwd(lambda q: linearize._difference(sim, y, q))(x)
    Ret = jax.jacfwd(lambda d: linearize._retract(sim, x, d))(zero)
    M = Dy @ JPx
    Rx = Dx1 @ JPx + Dx2 @ Ret
    Rp = None if JPp is None else Dx1 @ JPp
    return M, Rx, Rp


def _phi_theta(sim, base, params, steps):
    def phi(x, th):
        return period_map(sim, set_values(base, params, th), steps)(x)
    return phi


def _evaluate(sim, base, params, steps, x, theta, with_params: bool):
    """Simulation Jacobians at (x, theta): one forward pass with n (+ P) tangents."""
    phi = _phi_theta(sim, base, params, steps)
    n = int(_mask(sim).size)

    def f(d, th):
        y, means = phi(linearize._retract(sim, x, d), th)
        return y, (y, means)

    argnums = (0, 1) if with_params else 0
    jac, (y, means) = jax.jacfwd(f, argnums=argnums, has_aux=True)(jnp.zeros(n, x.dtype),
                                                                    theta)
    JPx, JPp = jac if with_params else (jac, None)
    M, Rx, Rp = _tangent_jacobians(sim, x, y, JPx, JPp)
    r = linearize._difference(sim, y, x)
    return dict(M=M, Rx=Rx, Rp=Rp, r=r, means=means)


def _outputs(sim, M, r, means, weight, temperature):
    mask = _mask(sim)
    Mr = M[np.ix_(mask, mask)]
    out = _radius_outputs(jnp.linalg.eigvals(Mr), temperature)
    out.update(thrust=means[0], power=means[1], hover_z=means[2], weight=weight,
               residual=jnp.linalg.norm(r[mask]), monodromy=Mr)
    return out


def _solve(sim, base, params, steps, theta, x0, settle_periods, newton_iters, with_params,
           rcond=1e-10):
    """Settle, Newton (fixed count), and the Jacobians at the final orbit state.

    Every Newton iteration and the final evaluation share one compiled simulation
    Jacobian (a scan over newton_iters + 1 evaluations, the last without a step).
    """
    mask = _mask(sim)
    n = int(mask.size)
    design = set_values(base, params, theta)
    x = initial_state(sim, design) if x0 is None else x0
    if not isinstance(settle_periods, int) or settle_periods:  # a traced count: while_loop
        phi = period_map(sim, design, steps)
        x = jax.lax.fori_loop(0, settle_periods, lambda _, x: phi(x)[0], x)

    def body(x, k):
        ev = _evaluate(sim, base, params, steps, x, theta, with_params)
        A = ev["Rx"][np.ix_(mask, mask)]
        step = jnp.linalg.lstsq(A, -ev["r"][mask], rcond=rcond)[0]
        x_new = linearize._retract(sim, x, jnp.zeros(n, x.dtype).at[mask].set(step))
        return jnp.where(k < newton_iters, x_new, x), ev

    x, evs = jax.lax.scan(body, x, jnp.arange(newton_iters + 1))
    return x, jax.tree.map(lambda a: a[-1], evs)


def orbit(sim: Simulator, design: Design, steps: int, settle_periods: int = 40,
          newton_iters: int = 3, x0: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """Periodic hover orbit by settling + fixed Newton iterations (pure; as `floquet_pure`).

    Args:
      x0: packed start state (e.g. the previous design's orbit: a warm start); default the
        design's initial state.
    Returns: (x* packed (nq + nv + 2 nr,), residual norm on the reduced state).
    """
    theta = jnp.zeros(0, design.height.dtype)
    x, ev = _solve(sim, design, (), steps, theta, x0, settle_periods, newton_iters, False)
    return x, jnp.linalg.norm(ev["r"][_mask(sim)])


def orbit_metrics(sim: Simulator, design: Design, x: jax.Array, steps: int,
                  temperature: float = 0.01) -> dict:
    """Floquet outputs at an orbit state x (pure): multipliers and period means.

    ``thrust``, ``power`` and ``hover_z`` are means over one period from x; ``residual``
    is |Phi^N(x) (-) x| on the reduced state.
    """
    ev = _evaluate(sim, design, (), steps, x, jnp.zeros(0, x.dtype), False)
    return _outputs(sim, ev["M"], ev["r"], ev["means"], _weight(sim, design), temperature)


def floquet_fn(sim: Simulator, params: Sequence[Param], steps: int, settle_periods: int = 40,
               newton_iters: int = 3, temperature: float = 0.01) -> Callable:
    """(theta, base[, x0]) -> (outputs, x*): the whole Floquet path, values only (pure).

    With ``x0`` (a nearby orbit) the settle starts there instead of from the initial state;
    ``settle`` (a traced int) overrides ``settle_periods`` at run time (e.g. fewer periods
    for a warm start without a second compilation).
    """
    params = tuple(params)
    _check_floquet_params(params)

    def f(theta, base, x0=None, settle=None):
        x, ev = _solve(sim, base, params, steps, theta, x0,
                       settle_periods if settle is None else settle, newton_iters, False)
        w = _weight(sim, set_values(base, params, theta))
        return _outputs(sim, ev["M"], ev["r"], ev["means"], w, temperature), x

    return f


def floquet_grad_fn(sim: Simulator, params: Sequence[Param], steps: int,
                    settle_periods: int = 40, newton_iters: int = 3,
                    temperature: float = 0.01, rcond: float = 1e-10) -> Callable:
    """(theta, base[, x0]) -> (outputs, jacobian, x*): Floquet path with IFT gradients.

    The orbit as in `floquet_fn`; then, with the reduced residual r(x, p) = Phi^N(x; p) (-) x
    = 0 at x*, dx*/dp = -(dr/dx)^+ dr/dp (minimum-norm least squares, as the Newton step:
    dr/dx is singular when the orbit is not isolated), and the outputs' total derivative
    is the directional derivative along (dx*/dp_k, e_k), by ``jax.jvp`` of the monodromy
    (forward over forward). Pure: jit and vmap over (theta, base, x0). Jacobian leaves
    have a trailing P axis (user units of the parameters). ``x0`` and ``settle`` as in
    `floquet_fn`.
    """
    params = tuple(params)
    _check_floquet_params(params)
    mask = _mask(sim)
    n = int(mask.size)

    def f(theta, base, x0=None, settle=None):
        x, ev = _solve(sim, base, params, steps, theta, x0,
                       settle_periods if settle is None else settle, newton_iters, True, rcond)
        A = ev["Rx"][np.ix_(mask, mask)]
        dx = -jnp.linalg.lstsq(A, ev["Rp"][mask], rcond=rcond)[0]  # (n_red, P)
        D = jax.lax.stop_gradient(jnp.zeros((n, len(params)), dx.dtype).at[mask].set(dx))
        xs = jax.lax.stop_gradient(x)

        def outputs(th):
            d = set_values(base, params, th)
            xt = linearize._retract(sim, xs, D @ (th - theta))
            ev2 = _evaluate(sim, d, (), steps, xt, jnp.zeros(0, x.dtype), False)
            return _outputs(sim, ev2["M"], ev2["r"], ev2["means"], _weight(sim, d),
                            temperature)

        out, jac = value_and_jacfwd(outputs, theta)
        return out, jac, x

    return f


def floquet_jacobian_unrolled(sim: Simulator, params: Sequence[Param], steps: int,
                              settle_periods: int = 40, newton_iters: int = 3,
                              temperature: float = 0.01) -> Callable:
    """(theta, base) -> (outputs, jacobian): ``jax.jacfwd`` through settle + Newton.

    Differentiates the fixed iterations of the orbit solver (the settle transient and the
    Newton steps, their linear solves included). Converges to `floquet_grad_fn` as the
    orbit converges (Newton's derivative error is O(residual)).
    """
    g = floquet_fn(sim, params, steps, settle_periods, newton_iters, temperature)

    def f(theta, base):
        return value_and_jacfwd(lambda th: g(th, base)[0], theta)

    return f


def value_and_jacfwd(fun: Callable, x: jax.Array):
    """(fun(x), jacfwd(fun)(x)) in one forward pass (the primal comes with the jvps).

    ``x`` (P,); the Jacobian leaves have a trailing P axis.
    """
    basis = jnp.eye(x.shape[0], dtype=x.dtype)

    def one(v):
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
    weight (in the tangent units of `hphjax.linearize`: m, rad, m/s, rad/s, PID states)."""
    names = [n for n, k in zip(linearize.state_names(sim), _mask(sim)) if k]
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
                n_modes: int = 6, settle_periods: int = 40, newton_iters: int = 3,
                temperature: float = 0.01, sysid_kw: dict | None = None) -> dict:
    """Gradients and elasticities of the leading |z|, radius, thrust, power, hover height
    with respect to every parameter (the thesis's "error propagation" future work).

    Floquet path: one `floquet_grad_fn` evaluation (implicit-function gradients); its
    thrust is the period mean at the hover orbit (= the weight: an equilibrium). sysid
    path: forward-mode Jacobian of `sysid_metrics` with the channels of `active_channels`
    unless ``sysid_kw`` names them. Returns a JSON-able dict: ``rows`` (one per output
    with value, derivative and elasticity per parameter), ``E`` (n_out, P), labels.
    """
    params = tuple(params)
    theta = get_values(base, params)
    labels: list[str]
    if path == "floquet":
        steps = linearize.period_steps(sim, base)
        f = jax.jit(floquet_grad_fn(sim, params, steps, settle_periods, newton_iters,
                                    temperature))
        out, jac, x = f(theta, base, initial_state(sim, base), jnp.asarray(settle_periods))
        starts = cluster_starts(np.asarray(out["abs_z"]))[:n_modes]
        labels = mode_labels(sim, np.asarray(out["monodromy"]), starts)
        extra = {"residual": float(out["residual"]), "period_steps": steps}
    elif path == "sysid":
        kw = dict(sysid_kw or {})
        if "inputs" not in kw:
            n_steps = kw.get("n_steps") or sim.n_steps
            every = kw.get("sample_every") or sim.sample_every
            tr = jax.jit(lambda d: sim.rollout(d, n_steps=n_steps, sample_every=every))(base)
            u, y = io_data(tr)
            win = sysid_window(sim, n_steps, every, kw.get("spinup_s", 5.0))
            kw["inputs"], kw["outputs"] = active_channels(u, y, win)
        g = sysid_fn(sim, params, temperature=temperature, **kw)
        out, jac = jax.jit(lambda th: value_and_jacfwd(lambda t: g(t, base), th))(theta)
        starts = cluster_starts(np.asarray(out["abs_z"]))[:n_modes]
        labels = [f"z{i + 1}" for i in range(len(starts))]
        extra = {"inputs": list(kw["inputs"]),
                 "outputs": [Y_NAMES[j] for j in kw["outputs"]]}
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


def central_fd(fun: Callable, theta, steps: Sequence[float] | float) -> list[np.ndarray]:
    """Central differences of fun(theta) -> pytree of arrays, one list entry per step.

    ``steps`` is a scalar or (P,) per-parameter steps (user units); returns the Jacobians
    as pytrees with a trailing P axis (numpy).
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


def compiled_memory(fn: Callable, *args) -> dict:
    """Compile ``jax.jit(fn)`` for args and read XLA's memory analysis (bytes) and times."""
    import time

    t0 = time.perf_counter()
    lowered = jax.jit(fn).lower(*args)
    compiled = lowered.compile()
    t1 = time.perf_counter()
    ma = compiled.memory_analysis()
    out = {"compile_s": t1 - t0}
    for k in ("temp_size_in_bytes", "argument_size_in_bytes", "output_size_in_bytes",
              "generated_code_size_in_bytes", "alias_size_in_bytes"):
        out[k] = int(getattr(ma, k, -1)) if ma is not None else -1
    out["compiled"] = compiled
    return out
