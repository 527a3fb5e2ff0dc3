"""The thesis's identification data from a time response, and the identified spectrum.

Thesis sec. 3.3 / ch. 4: inputs u = the drive torque of each rotor, outputs y = carrier
linear velocity, displacement and angular velocity, uniformly sampled; order 3 for the
parameter studies (chosen automatically for the perturbation cases). A window after the
spin-up transient is used (default: from 5 s, when the drive torque has settled).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

from hphjax.analysis import linalg, sysid, sysid_metrics
from hphjax.model.precision import require_float64
from hphjax.vehicle.checks import ensure

if TYPE_CHECKING:
    from hphjax.analysis.sysid_data import Detrend
    from hphjax.model.rollout import Trajectory

OUTPUT_NAMES = ["u", "v", "w", "x", "y", "z", "p", "q", "r"]
"""Output channels of the thesis identification: carrier velocity (world), position, body
rates (m/s, m, rad/s)."""

# A channel whose standard deviation over the window is at most this (SI: m/s, m, rad/s,
# N m) is round-off, not motion: the lateral channels of an exactly symmetric flight sit at
# 1e-17..1e-15, float64 round-off of a ~10 m vehicle; a moving channel of a flight is many
# orders of magnitude above. N4SID scales every channel to unit variance, so fitting such a
# channel fits round-off (a NaN A, or a finite one that depends on the last bits of the
# flight: the sweep's vmapped rollout and a plain one gave radii 1.3e-2 apart).
NOISE_FLOOR = 1e-9
# An input whose scaled, mean-free column adds less than this (relative) to the span of the
# inputs already kept is a duplicate: the torques of symmetric rotors are identical or equal
# to round-off, and N4SID's LQ factor of duplicated inputs is singular (NaN) or, for near
# duplicates, a function of round-off.
DUPLICATE_RTOL = 1e-6


def thesis_io(tr: Trajectory | Mapping[str, np.ndarray | jax.Array],
              window: slice | tuple[int, int] | None = None,
              inputs: Sequence[int] | np.ndarray | None = None,
              outputs: Sequence[int] | np.ndarray | None = None,
              noise_floor: float = NOISE_FLOOR) -> tuple[jax.Array, jax.Array]:
    """The thesis's identification data (sec. 3.3): (u (S, m), y (S, l)) of a trajectory.

    u = the drive torque of each rotor, y = [carrier velocity, position, body rates]
    (`OUTPUT_NAMES`), over ``window`` (sample indices: a slice or (start, stop); default
    all), restricted to the static index lists ``inputs`` / ``outputs`` (default all).
    Output channels whose standard deviation over the window is at most ``noise_floor``
    (`NOISE_FLOOR`: round-off) are set to zero, so that N4SID treats them as constant (scale
    1, their rows of C and D zero) instead of scaling round-off to unit variance.

    ``tr``: a `Trajectory` or a dict of its arrays (``torque``, ``vel``, ``pos``,
    ``rates``). Pure: jit, vmap and derivatives (the floor is a selection; a zeroed channel
    has zero derivative, the others pass through unchanged).
    """
    def get(k: str) -> np.ndarray | jax.Array:
        return tr[k] if isinstance(tr, Mapping) else getattr(tr, k)
    u = jnp.asarray(get("torque"))
    y = jnp.concatenate([jnp.asarray(get("vel")), jnp.asarray(get("pos")),
                         jnp.asarray(get("rates"))], axis=-1)
    if window is not None:
        sl = window if isinstance(window, slice) else slice(int(window[0]), int(window[1]))
        u, y = u[..., sl, :], y[..., sl, :]
    if inputs is not None:
        u = u[..., np.asarray(inputs)]
    if outputs is not None:
        y = y[..., np.asarray(outputs)]
    moving = jnp.std(y, axis=-2, keepdims=True) > noise_floor
    return u, jnp.where(moving, y, 0.0)


def active_channels(u: npt.ArrayLike, y: npt.ArrayLike, noise_floor: float = NOISE_FLOOR,
                    dup_rtol: float = DUPLICATE_RTOL
                    ) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(input indices, output indices) that carry signal, from concrete (S, m), (S, l) data
    (eager; e.g. `thesis_io`'s window).

    Outputs: standard deviation above ``noise_floor``. Inputs: standard deviation above
    ``noise_floor`` and linearly independent of the inputs kept before them (greedy
    Gram-Schmidt on the mean-free, unit-norm columns: a column whose residual norm is at
    most ``dup_rtol`` is dropped; identical torques of symmetric rotors, and torques equal
    to round-off).
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    u = u - u.mean(0)
    y = y - y.mean(0)
    outs = tuple(int(j) for j in np.flatnonzero(y.std(0) > noise_floor))
    keep: list[int] = []
    basis: list[np.ndarray] = []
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


def window_slice(n_samples: int, dt_sample: float, t_start: float,
                 t_stop: float | None = None) -> slice:
    """Sample indices of [t_start, t_stop) for a record starting at t = 0."""
    k0 = int(round(t_start / dt_sample))
    k1 = n_samples if t_stop is None else min(n_samples, int(round(t_stop / dt_sample)))
    if k1 - k0 < 2:
        raise ValueError(f"identification window {t_start}..{t_stop} s holds {k1 - k0} samples")
    return slice(k0, k1)


def identify(tr: Trajectory | dict[str, np.ndarray | jax.Array], dt_sample: float,
             order: int | None = 3, t_start: float = 5.0, t_stop: float | None = None,
             inputs: Sequence[int] | np.ndarray | None = None,
             **kw: Any) -> sysid.StateSpace:
    """N4SID model of the thesis's u -> y data (`thesis_io`) of one trajectory (float64).

    ``inputs``: the rotor indices (static) whose drive torque is an input; default all.
    Output channels at round-off (`NOISE_FLOOR`) are zeroed by `thesis_io` (their rows of
    C, D zero). The model is identified from the inputs `active_channels` keeps; each input
    it drops shares the B, D columns of the kept input it duplicates (largest |correlation|)
    equally with that input's other duplicates (the minimum-norm split: B u is the same for
    identical inputs); an input that duplicates none of them singly (constant, or a
    combination of several) gets zero columns. Eager (the selection reads the data).
    """
    require_float64("identify", "N4SID")
    n = len(tr["torque"] if isinstance(tr, dict) else tr.torque)
    u, y = thesis_io(tr, window_slice(n, dt_sample, t_start, t_stop), inputs)
    keep = np.asarray(active_channels(u, y)[0])
    un = np.asarray(u, dtype=float)
    un = un - un.mean(0)
    norm = np.linalg.norm(un, axis=0)
    cos = (un.T @ un[:, keep]) / np.maximum(np.outer(norm, norm[keep]), 1e-300)  # (m, kept)
    col = np.argmax(np.abs(cos), axis=1)
    dup = np.abs(cos[np.arange(len(col)), col]) >= 1.0 - DUPLICATE_RTOL
    if order is None and "max_order" not in kw and "block_rows" not in kw:
        # the largest order search (<= DEFAULT_MAX_ORDER) whose block rows fit the record
        T, m, l = u.shape[0], len(keep), y.shape[1]
        i_max = (T + 1) // (2 * (m + l) + 2)
        kw["max_order"] = max(1, min(sysid.DEFAULT_MAX_ORDER, i_max // 2))
    ss = sysid.n4sid(u[:, keep], y, order=order, dt=dt_sample, **kw)
    if len(keep) < u.shape[1]:  # each kept column shared among the inputs it duplicates
        share = np.where(dup, 1.0 / np.maximum(np.bincount(col, weights=dup)[col], 1), 0.0)
        ss = dataclasses.replace(ss, B=ss.B[:, col] * share, D=ss.D[:, col] * share)
    return ss


# --------------------------------------------------------------------------------------
# Identification from a designed excitation (`hphjax.analysis.excitation`): order by held-out error,
# uncertainty by leaving records out, a three-way verdict.



@dataclasses.dataclass(frozen=True)
class IdentifyOptions:
    """Static options of `identify_excited` (hashable).

    max_order: largest candidate order (every order 1..max_order is fitted). block_rows:
    Hankel block rows (default: the smallest i >= 3 with l (i - 1) >= max_order). cv_tol,
    cv_floor: the selected order is the smallest whose held-out error is at most
    (1 + cv_tol) x the best + cv_floor (the floor: noise-free data, where every order above
    the true one predicts to round-off). detrend: per record (``sysid``). noise: sensor
    noise added to the outputs, a fraction of each channel's standard deviation (fixed draws from
    ``noise_seed``: one draw of a cell's (records, samples, outputs) shape, the same for every
    cell of a batch, so that a cell's noisy answer does not depend on the batch it is
    identified in - common random numbers across designs). samples_per_period, phase: with
    q > 1 samples per period the stroboscopic data are the samples ``phase::q``
    (``stroboscopic``; False: every sample, an LTI fit at dt = T / q). lifted: identify the
    lifted period-to-period system instead (`identify_excited` step 3'; every sample used,
    exact for a periodic system). hold: samples an input value is held (the experiment's;
    default q), for ``lifted``.
    """

    max_order: int = 12
    block_rows: int | None = None
    cv_tol: float = 0.05
    cv_floor: float = 1e-6
    detrend: bool = True
    noise: float = 0.0
    noise_seed: int = 1
    samples_per_period: int = 1
    phase: int = 0
    stroboscopic: bool = True
    lifted: bool = False
    hold: int | None = None

    @property
    def hold_samples(self) -> int:
        """Samples an input value is held (``hold``, default q), as `Excitation`'s."""
        return self.samples_per_period if self.hold is None else int(self.hold)

    def rows(self, l: int) -> int:
        if self.block_rows is not None:
            return int(self.block_rows)
        return max(3, -(-self.max_order // l) + 1)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def _gap_order(s: jax.Array, max_order: int) -> jax.Array:
    """The largest log-gap of the singular values (``sysid.select_order``'s rule), traced."""
    logs = jnp.log(jnp.maximum(s / s[0], sysid._SV_FLOOR_RTOL))
    return jnp.argmax(logs[:max_order] - logs[1:max_order + 1]) + 1


def _padded_modes(ss: sysid.StateSpace, K: int, w: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Eigenvalues (K,) by |z| descending, NaN-padded, and each mode's dominant output (K,):
    argmax over outputs of |C v| / std (v the unit eigenvector, outputs in std units)."""
    n = ss.A.shape[-1]
    ok = jnp.all(jnp.isfinite(ss.A)) & jnp.all(jnp.isfinite(ss.C))
    z, V = linalg.eig(jnp.where(ok, ss.A, 0.0))
    o = jnp.argsort(-jnp.abs(z))
    z, V = z[o], V[:, o]
    dom = jnp.argmax(jnp.abs((ss.C * w[:, None]).astype(V.dtype) @ V), axis=0)
    z = jnp.where(ok, z, jnp.nan + 0j)
    pad = K - n
    return (jnp.concatenate([z, jnp.full(pad, jnp.nan + 0j, z.dtype)]),
            jnp.concatenate([dom, jnp.full(pad, -1, dom.dtype)]))


def _prepare(u: jax.Array, y: jax.Array, dt: float, opts: IdentifyOptions,
             ) -> tuple[jax.Array, jax.Array, float, jax.Array, jax.Array]:
    """Stroboscopic decimation and sensor noise: (u, y, dt, weights (l,), finite ())."""
    q = opts.samples_per_period
    if q > 1 and opts.stroboscopic and not opts.lifted:
        u, y = u[..., opts.phase::q, :], y[..., opts.phase::q, :]
        dt = dt * q
    l = y.shape[-1]
    finite = jnp.all(jnp.isfinite(u), axis=(-3, -2, -1)) & \
        jnp.all(jnp.isfinite(y), axis=(-3, -2, -1))
    y = jnp.where(finite[..., None, None, None], y, 0.0)

    def sd(y: jax.Array) -> jax.Array:
        return jnp.std(y.reshape(y.shape[:-3] + (-1, l)), axis=-2)

    if opts.noise:  # one draw per cell's shape, broadcast over the batch (batch-invariant)
        key = jax.random.PRNGKey(opts.noise_seed)
        y = y + opts.noise * sd(y)[..., None, None, :] * jax.random.normal(key, y.shape[-3:],
                                                                            y.dtype)
    w = 1.0 / jnp.maximum(sd(y), 1e-300)
    return u, y, dt, w, finite


def _folds(R: int) -> np.ndarray:
    return np.array([[k for k in range(R) if k != r] for r in range(R)])  # (R, R - 1)


def _per_cell(f: Callable[..., tuple], batched: bool) -> Callable[..., tuple]:
    """jit of f, over a leading cell axis: on the CPU one call of ``jit(f)`` per cell (one
    cell at a time: concurrent large LAPACK calls hang jaxlib 0.10's CPU thread pool, cf.
    `hphjax.sweep.evaluate`; and one compiled program for any number of cells, the same as
    an unbatched call's), elsewhere by ``vmap`` (one batched kernel per operation for all
    the cells, the eigenvalues one host call, `linalg.eigvals`)."""
    one = jax.jit(f)
    if not batched:
        return one
    every = jax.jit(jax.vmap(f))

    def per_cell(*a: Any) -> tuple:
        if jax.default_backend() != "cpu":
            return every(*a)
        n = jax.tree.leaves(a)[0].shape[0]
        # each cell's call finished before the next starts (no concurrent LAPACK calls)
        outs = [jax.block_until_ready(one(*jax.tree.map(lambda x, c=c: x[c], a)))
                for c in range(n)]
        return jax.tree.map(lambda *x: jnp.stack(x), *outs)

    return per_cell


@functools.lru_cache(maxsize=64)
def _stage_factor(i: int, detrend: Detrend, batched: bool) -> Callable[..., tuple]:
    """jit(vmap?) of the full and leave-one-record-out factorisations (one program)."""
    def f(u: jax.Array, y: jax.Array) -> tuple[sysid._Factor, sysid._Factor]:
        o = _folds(u.shape[0])
        full = sysid._factor(u, y, i, detrend, True)
        # one copy of the factorisation in the program, mapped over the folds in sequence
        # after the full one (the barrier orders them: no concurrent LAPACK calls)
        uo, yo, _ = jax.lax.optimization_barrier((u[o], y[o], full))
        folds = jax.lax.map(lambda a: sysid._factor(a[0], a[1], i, detrend, True), (uo, yo))
        return full, folds

    return _per_cell(f, batched)


@functools.lru_cache(maxsize=256)
def _stage_order(n: int, i: int, K: int, detrend: Detrend, dt: float,
                 batched: bool) -> Callable[..., tuple]:
    """jit(vmap?) of order n: the full model's padded modes, each fold's held-out error and
    spectral radius (one small program per order: compiles stay short)."""
    def fold(fr: sysid._Factor, ur: jax.Array, yr: jax.Array,
             w: jax.Array) -> tuple[jax.Array, jax.Array]:
        m = sysid._model(fr, n, i, dt)
        ok = sysid.is_valid(m)
        err = jnp.where(ok, sysid_metrics.prediction_error(m, ur, yr, detrend, w), jnp.inf)
        A, err = jax.lax.optimization_barrier((m.A, err))  # eigvals after the lstsq
        rad = jnp.where(ok, jnp.max(jnp.abs(linalg.eigvals(jnp.where(ok, A, 0.0)))),
                        jnp.nan)
        return err, rad

    def f(full: sysid._Factor, folds: sysid._Factor, u: jax.Array, y: jax.Array,
          w: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
        ss = sysid._model(full, n, i, dt)
        z, dom = _padded_modes(ss, K, w)
        # fold r left record r out: its model predicts record r (one copy, in sequence)
        folds, u, y, _ = jax.lax.optimization_barrier((folds, u, y, z))
        def one(a: tuple[sysid._Factor, jax.Array, jax.Array]) -> tuple[jax.Array, jax.Array]:
            return fold(*a, w)

        errs, rads = jax.lax.map(one, (folds, u, y))
        return z, dom, errs, rads, sysid.is_valid(ss)

    return _per_cell(f, batched)


def min_record_samples(R: int, m: int, l: int, opts: IdentifyOptions) -> int:
    """Fewest samples per record (after the stroboscopic decimation) that the N4SID of
    `identify_excited` accepts: (R - 1)(S - 2 i + 1) Hankel columns >= 2 i (m + l) rows."""
    i = opts.rows(l)
    return 2 * i - 1 + -(-2 * i * (m + l) // max(R - 1, 1))


def identify_excited(u: jax.Array, y: jax.Array, dt: float,
                     opts: IdentifyOptions = IdentifyOptions()) -> dict[str, jax.Array]:
    """Closed-loop model from designed-excitation records, with order, modes and a band.

    Steps:

    1. (``samples_per_period`` q > 1 and ``stroboscopic``) keep the samples ``phase::q``:
       once per rotor period, where the sampled linearisation is time-invariant with
       A = the monodromy matrix (`hphjax.analysis.excitation` module docstring), dt -> q dt.
    2. (``noise``) add sensor noise.
    3. Every order n = 1..max_order is fitted by N4SID (VO&DM Fig. 4.8 as in ``sysid``:
       float64, channels scaled to unit variance, per-record detrending, QR/SVD) on all R
       records, and on each leave-one-record-out set, whose model predicts the record left
       out (``sysid_metrics.prediction_error``, initial state fitted). The held-out error cv(n) is
       the mean over the R folds.
    3'. (``lifted``) the lifted system instead: with the input held over q / hold
       sub-intervals of each rotor period T and y sampled q times per period, the
       linearised periodic system is exactly the LTI system x_{k+1} = M x_k + G U_k,
       Y_k = C x_k + D U_k, with x_k the state at t = k T, M the monodromy matrix, U_k the
       (q / hold) m inputs and Y_k the q l outputs of period k (Bittanti & Colaneri,
       "Periodic Systems", sec. 6.2, the lifted reformulation; no LTI assumption within a
       period). Every record starts from the same state (x_0 = 0 in the deviation
       variables), so Y_k = D U_k + sum_{j=1..k} H_j U_{k-j} with the Markov parameters
       H_j = C M^{j-1} G, estimated by least squares over all records and periods; then
       ERA (Juang & Pappa 1985, J. Guidance 8(5)): the SVD of [H_1 .. H_J] (J = P - 2
       block columns, P periods) gives C, G and, with the shifted [H_2 .. H_{J+1}], M at
       each order n. The held-out error of fold r is record r predicted through the
       realised Markov parameters. Needs R - 1 >= (q / hold) m records and P >= 3 periods.
       z are then Floquet multipliers and dt = T.
    4. Order criterion: the smallest n with cv(n) <= (1 + cv_tol) min_n cv(n) + cv_floor
       (Ljung sec. 16.4: the validation fit, with parsimony). The largest
       singular-value gap (``sysid.select_order``'s rule) is reported as ``order_gap``.
    5. Uncertainty: the least-stable exponent sigma = ln max|z| / dt of the full model and of
       the R leave-one-out models at the selected order; the band [lo, hi] is their range
       (a jackknife range). Verdict: stable if hi < 0, unstable if lo > 0, else uncertain;
       not-identified if a fit failed.

    Batched: u, y may carry one leading cell axis (C, R, S, k); each stage is one small
    compiled program (the factorisations, then one per order; on the CPU called per cell,
    elsewhere ``jit(vmap(...))``), so the compile stays short and the values do not depend
    on the batch size. Call it eagerly (it compiles its own stages); for a traced,
    differentiable identified radius at a given order use `identified_radius`.

    Args:
      u: ([C,] R, S, m) inputs, y: ([C,] R, S, l) outputs (`hphjax.analysis.excitation.excite`),
        R >= 2 records. dt: sample time of u, y (s). opts: `IdentifyOptions`.

    Returns: dict (leading C axis when batched) of z_id (K,) complex eigenvalues
      (K = max_order, NaN-padded, |z| descending), s_id (K,) ln z / dt (1/s), dominant_id
      (K,) int output index (-1 pad), order_id, order_gap (), cv_error (K,),
      singular_values (l i,), rho_id (), sigma_id () 1/s, sigma_lo, sigma_hi (),
      verdict_id () int into `hphjax.analysis.verdicts.VERDICTS_ID`, identified () bool, dt_id () s.
    """
    require_float64("identify_excited", "N4SID")
    u, y = jnp.asarray(u), jnp.asarray(y)
    batched = u.ndim == 4
    if opts.lifted:
        return _identify_lifted(u, y, dt, opts, batched)
    u, y, dt, w, finite = _prepare(u, y, dt, opts)
    R, S, _ = u.shape[-3:]
    l = y.shape[-1]
    ensure(R >= 2, "records", R, ">= 2 (identify_excited's held-out error)")
    K = int(opts.max_order)
    i = opts.rows(l)
    ensure(K <= l * (i - 1), "max_order", K, f"<= l*(block_rows-1)={l * (i - 1)}")
    cols = (R - 1) * (S - 2 * i + 1)
    ensure(S >= min_record_samples(R, u.shape[-1], l, opts), "record samples", S,
           f"enough for (R-1)*(S-2i+1) >= 2i(m+l)={2 * i * (u.shape[-1] + l)} Hankel columns "
           f"(records too short: {cols} columns; R={R}, i={i})")
    det = opts.detrend
    full, folds = _stage_factor(i, det, batched)(u, y)
    per = [_stage_order(n, i, K, det, float(dt), batched)(full, folds, u, y, w)
           for n in range(1, K + 1)]
    zs, doms, errs, rads, valid = (jnp.stack(a, axis=-2 if a[0].ndim > batched else -1)
                                   for a in zip(*per))
    # zs, doms: ([C,] K orders, K modes); errs, rads: ([C,] R, K orders) -> move orders last
    errs, rads = jnp.swapaxes(errs, -1, -2), jnp.swapaxes(rads, -1, -2)
    return _select(zs, doms, errs, rads, valid, full.s, finite, float(dt), opts)


def _select(zs: jax.Array, doms: jax.Array, errs: jax.Array, rads: jax.Array,
            valid: jax.Array, sv: jax.Array, finite: jax.Array, dt: float,
            opts: IdentifyOptions) -> dict[str, jax.Array]:
    """Order selection, band and verdict from the per-order stage outputs (traced ok)."""
    K = zs.shape[-1]
    cv = jnp.mean(errs, axis=-2)
    cv = jnp.where(jnp.isfinite(cv), cv, jnp.inf)
    best = jnp.min(cv, axis=-1, keepdims=True)
    order = jnp.argmax(cv <= (1.0 + opts.cv_tol) * best + opts.cv_floor, axis=-1) + 1
    take = lambda a: jnp.take_along_axis(a, (order - 1)[..., None, None], axis=-2)[..., 0, :]  # noqa: E731
    z, dom = take(zs), take(doms)
    rho = jnp.nanmax(jnp.abs(z), axis=-1)
    rad_f = take(jnp.swapaxes(rads, -1, -2))  # (..., R) radii of the folds
    sig_all = jnp.log(jnp.concatenate([rho[..., None], rad_f], axis=-1)) / dt
    lo, hi = jnp.min(sig_all, axis=-1), jnp.max(sig_all, axis=-1)
    ok = finite & jnp.all(jnp.isfinite(sig_all), axis=-1) & jnp.isfinite(best[..., 0]) & \
        jnp.all(valid, axis=-1)
    verdict = jnp.where(hi < 0, 0, jnp.where(lo > 0, 2, 1))
    logs = jnp.log(jnp.maximum(sv / sv[..., :1], sysid._SV_FLOOR_RTOL))
    gap = jnp.argmax(logs[..., :K] - logs[..., 1:K + 1], axis=-1) + 1
    nan = jnp.nan
    return dict(z_id=z, s_id=jnp.log(z) / dt, dominant_id=dom, order_id=order,
                order_gap=gap, cv_error=cv, singular_values=sv,
                rho_id=jnp.where(ok, rho, nan), sigma_id=jnp.where(ok, jnp.log(rho) / dt, nan),
                sigma_lo=jnp.where(ok, lo, nan), sigma_hi=jnp.where(ok, hi, nan),
                verdict_id=jnp.where(ok, verdict, 3), identified=ok,
                dt_id=jnp.full(rho.shape, dt))


def identified_radius(u: jax.Array, y: jax.Array, dt: float, order: int,
                      opts: IdentifyOptions = IdentifyOptions()) -> jax.Array:
    """Spectral radius () of the order-``order`` model of (R, S, k) records (pure: jit /
    vmap / grad; the order static, e.g. `identify_excited`'s ``order_id`` of the nominal
    design). Same pre-processing and N4SID (or, ``lifted``, the lifted ERA) as
    `identify_excited`."""
    if opts.lifted:  # the lifted system's monodromy at this order (step 3')
        u, y, _, w, _ = _prepare(u, y, dt, opts)
        U, Y = _lift(u, y * w, opts.samples_per_period, opts.hold_samples)
        M = _era(_era_basis(_markov(U, Y)), int(order), U.shape[-1])[0]
        return jnp.max(jnp.abs(linalg.eigvals(M)))
    u, y, dt, _, _ = _prepare(u, y, dt, opts)
    i = opts.rows(y.shape[-1])
    ss = sysid.n4sid(u, y, order=int(order), block_rows=i, dt=dt, detrend=opts.detrend)
    return jnp.max(jnp.abs(linalg.eigvals(ss.A)))


# --------------------------------------------------------------------------------------
# The lifted (period-to-period) identification (`identify_excited` step 3').


def _lift(u: jax.Array, y: jax.Array, q: int, h: int) -> tuple[jax.Array, jax.Array]:
    """(R, P q, m), (R, P q, l) -> U (R, P, (q / h) m), Y (R, P, q l): period k's held input
    values and its q output samples (y[k] is at the end of u[k]'s interval)."""
    R, S, m = u.shape
    P = S // q
    return (u[:, :P * q:h].reshape(R, P, (q // h) * m),
            y[:, :P * q].reshape(R, P, q * y.shape[-1]))


def _markov(U: jax.Array, Y: jax.Array) -> jax.Array:
    """Markov parameters (P, q l, mL): H_0 = D, H_j = C M^{j-1} G, by least squares of
    Y_k = sum_{j<=k} H_j U_{k-j} over all records and periods (zero initial deviation)."""
    R, P, mL = U.shape
    Phi = jnp.zeros((R, P, P * mL), U.dtype)
    for k in range(P):
        for j in range(k + 1):
            Phi = Phi.at[:, k, j * mL:(j + 1) * mL].set(U[:, k - j])
    Th = jnp.linalg.lstsq(Phi.reshape(R * P, P * mL), Y.reshape(R * P, -1))[0]
    return jnp.swapaxes(Th.reshape(P, mL, -1), -1, -2)


def _era_basis(H: jax.Array) -> tuple[jax.Array, ...]:
    """The SVD of [H_1 .. H_J] and the shifted [H_2 .. H_{J+1}] for H (P, pL, mL), one
    block row and J = P - 2 block columns: (U, s, Vt, shifted), shared by every order."""
    J = H.shape[0] - 2
    Hk = jnp.concatenate(list(H[1:J + 1]), axis=-1)
    Hs = jnp.concatenate(list(H[2:J + 2]), axis=-1)
    Uu, s, Vt = jnp.linalg.svd(Hk, full_matrices=False)
    return Uu, s, Vt, Hs


def _era(basis: tuple[jax.Array, ...], n: int,
         mL: int) -> tuple[jax.Array, jax.Array, jax.Array]:
    """ERA realisation of order n from `_era_basis`: (M (n, n), C (pL, n), G (n, mL))."""
    Uu, s, Vt, Hs = basis
    r = jnp.sqrt(jnp.maximum(s[:n], s[0] * sysid._SV_FLOOR_RTOL))
    M = (Uu[:, :n].T @ Hs @ Vt[:n].T) / r[:, None] / r[None, :]
    return M, Uu[:, :n] * r, (r[:, None] * Vt[:n])[:, :mL]


def _predict(H0: jax.Array, M: jax.Array, C: jax.Array, G: jax.Array,
             U: jax.Array) -> jax.Array:
    """Y_k = D U_k + sum_j C M^{j-1} G U_{k-j} for records U (R, P, mL) (zero start)."""
    def step(x: jax.Array, Uk: jax.Array,
             ) -> tuple[jax.Array, jax.Array]:  # x: state at the period's start, (R, n)
        return x @ M.T + Uk @ G.T, x @ C.T + Uk @ H0.T

    x0 = jnp.zeros((U.shape[0], M.shape[0]), U.dtype)
    return jnp.swapaxes(jax.lax.scan(step, x0, jnp.swapaxes(U, 0, 1))[1], 0, 1)


@functools.lru_cache(maxsize=32)
def _stage_lifted(K: int, q: int, h: int, batched: bool) -> Callable[..., tuple]:
    """One program per cell: every order's modes, the folds' held-out errors and radii."""
    def f(u: jax.Array, y: jax.Array, w: jax.Array,
          ) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array, jax.Array, jax.Array]:
        l = y.shape[-1]
        U, Y = _lift(u, y * w, q, h)
        R = U.shape[0]
        mL = U.shape[-1]
        H = _markov(U, Y)
        basis = _era_basis(H)
        o = _folds(R)
        Hf = jax.vmap(lambda i: _markov(U[i], Y[i]))(jnp.asarray(o))  # (R, P, pL, mL)
        bf = jax.vmap(_era_basis)(Hf)  # the folds' SVDs, once for every order
        zs, doms, valid, errs, rads = [], [], [], [], []
        for n in range(1, K + 1):
            M, C, G = _era(basis, n, mL)
            ok = jnp.all(jnp.isfinite(M))
            z, V = linalg.eig(jnp.where(ok, M, 0.0))
            srt = jnp.argsort(-jnp.abs(z))
            z, V = z[srt], V[:, srt]
            d = jnp.argmax(jnp.abs(C.astype(V.dtype) @ V), axis=0) % l
            zs.append(jnp.concatenate([jnp.where(ok, z, jnp.nan + 0j),
                                       jnp.full(K - n, jnp.nan + 0j, z.dtype)]))
            doms.append(jnp.concatenate([d, jnp.full(K - n, -1, d.dtype)]))
            valid.append(ok)

            def fold(br: tuple[jax.Array, ...], Dr: jax.Array, Ur: jax.Array, Yr: jax.Array,
                     n: int = n) -> tuple[jax.Array, jax.Array]:
                Mr, Cr, Gr = _era(br, n, mL)
                e = jnp.sum((Yr - _predict(Dr, Mr, Cr, Gr, Ur[None])[0]) ** 2) / \
                    jnp.maximum(jnp.sum(Yr ** 2), 1e-300)
                okr = jnp.all(jnp.isfinite(Mr))
                rad = jnp.max(jnp.abs(linalg.eigvals(jnp.where(okr, Mr, 0.0))))
                return jnp.where(okr & jnp.isfinite(e), e, jnp.inf), jnp.where(okr, rad,
                                                                                jnp.nan)

            e, r = jax.lax.map(lambda a, fold=fold: fold(*a), (bf, Hf[:, 0], U, Y))
            errs.append(e)
            rads.append(r)
        return (jnp.stack(zs), jnp.stack(doms), jnp.stack(errs, -1), jnp.stack(rads, -1),
                jnp.stack(valid), basis[1])

    return _per_cell(f, batched)


def lifted_inputs(opts: IdentifyOptions, m: int) -> int:
    """Inputs per period of the lifted system, (q / hold) m."""
    return (opts.samples_per_period // opts.hold_samples) * m


def _identify_lifted(u: jax.Array, y: jax.Array, dt: float, opts: IdentifyOptions,
                     batched: bool) -> dict:
    q, h = opts.samples_per_period, opts.hold_samples
    ensure(q % h == 0, "hold", h,
           f"a divisor of samples_per_period={q} (lifted identification: hold must divide it)")
    u, y, _, w, finite = _prepare(u, y, dt, opts)
    R, S, m = u.shape[-3:]
    P, mL, pL = S // q, lifted_inputs(opts, m), q * y.shape[-1]
    K = int(opts.max_order)
    ensure(P >= 3, "periods", P, ">= 3 per record (lifted identification)")
    ensure(R - 1 >= mL, "records", R, f">= (q/hold) m + 1 = {mL + 1} (lifted identification: "
           "the held-out fits' least squares)")
    ensure(K < min(pL, (P - 2) * mL), "max_order", K,
           f"< min(q l, (periods - 2)(q/hold) m) = {min(pL, (P - 2) * mL)} (lifted "
           "identification)")
    zs, doms, errs, rads, valid, sv = _stage_lifted(K, q, h, batched)(u, y, w)
    return _select(zs, doms, errs, rads, valid, sv, finite, float(dt * q), opts)
