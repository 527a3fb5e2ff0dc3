"""Per-cell evaluation: the compiled stages and memory sizing.

`Evaluator` holds the compiled pieces of one sweep (stage 1: vmapped rollouts sharded over
a 1-D device mesh, figures of merit [+ Floquet]; stage 2: single-device identification),
for the options of `hphjax.sweep.options.Analysis`.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.analysis import excitation, identification, linalg, orbit, stability, summary, sysid
from hphjax.analysis.verdicts import DIVERGED, LEFT_BOX, NOT_IDENTIFIED, OK
from hphjax.model.api import shard_batch
from hphjax.sweep.grid import Grid, apply_values, split_name, validate
from hphjax.sweep.options import Analysis
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    from hphjax.model.design import Design
    from hphjax.model.rollout import Simulator, Trajectory

# Smallest vmap width per device: XLA compiles a batch of 1 differently on a multi-device
# mesh (round-off differs at 1e-14, which N4SID amplifies); from 2 up the cells are
# bit-identical whatever the device count (tests/test_sweep.py).
MIN_BATCH = 2


@dataclasses.dataclass(frozen=True, eq=False)
class Evaluator:
    """The compiled pieces of one sweep: the vehicle, the swept names, the options.

    ``stage1(values (n, P)) -> dict`` (n = batch x devices, sharded) and
    ``stage2(u, y) -> dict`` (identification), with `evaluate` running both on host
    numpy values.
    """

    sim: Any
    base: Any
    names: tuple[str, ...]
    analysis: Analysis
    batch: int
    devices: tuple
    fused: bool  # identification inside stage 1 (GPU) instead of a single-device stage 2
    steps_fl: int | None
    settle_periods: int
    window: slice
    thumb_idx: np.ndarray
    dt_sample: float
    input_rotors: np.ndarray
    steps_exc: int | None = None  # steps per rotor period of the designed excitation
    _compiled: dict = dataclasses.field(default_factory=dict)

    @property
    def step_cells(self) -> int:
        return self.batch * len(self.devices)

    # ---- per-cell pure pieces
    def _reduce(self, tr: Trajectory, design: Design
                ) -> tuple[dict[str, jax.Array], jax.Array, jax.Array]:
        """One cell's trajectory -> figures of merit, flags, thumbs and the identification data
        (`hphjax.analysis.identification.thesis_io` of the driven rotors over the window)."""
        a = self.analysis
        finite = jnp.all(tr.finite) & jnp.all(jnp.isfinite(tr.pos)) & \
            jnp.all(jnp.isfinite(tr.vel)) & jnp.all(jnp.isfinite(tr.rates)) & \
            jnp.all(jnp.isfinite(tr.torque))
        clean = {k: jnp.where(finite, getattr(tr, k), 0.0)
                 for k in ("pos", "vel", "euler", "rates", "torque", "thrust", "power",
                           "torque_peak", "omega")}
        pos, vel = clean["pos"], clean["vel"]
        horiz = pos[:, :2] - pos[0, :2]
        runaway = (jnp.max(jnp.linalg.norm(vel, axis=1)) > a.runaway_speed) | \
            (jnp.max(jnp.abs(clean["rates"])) > a.runaway_rate)
        below = pos[:, 2] < self.sim.vehicle.env.ground_z
        outside = jnp.any(jnp.abs(horiz) > a.box_half_width, axis=1) | below
        t_exit = jnp.where(jnp.any(outside), tr.time[jnp.argmax(outside)], jnp.nan)
        nanif = lambda x: jnp.where(finite, x, jnp.nan)  # noqa: E731
        fom = summary.figures_of_merit({**clean, "time": tr.time}, a.tail, xp=jnp)
        out = {k: nanif(x) for k, x in fom.items()}
        out.update(finite=finite, runaway=runaway & finite, left_box=jnp.any(outside) & finite,
                   below_ground=jnp.any(below) & finite,
                   box_exit_time_s=nanif(t_exit))
        if a.thumb_samples:
            ti = self.thumb_idx
            out.update(thumb_pos=jnp.where(finite, tr.pos[ti], jnp.nan),
                       thumb_euler=jnp.where(finite, tr.euler[ti], jnp.nan))
        u, y = identification.thesis_io(clean, self.window, self.input_rotors)
        return out, u, y

    def _identify(self, u: jax.Array, y: jax.Array, ok: jax.Array) -> dict[str, jax.Array]:
        """N4SID of one cell's (u, y) window -> eigenvalues, spectral radius, validity."""
        ss = sysid.n4sid(u, y, order=self.analysis.order, dt=self.dt_sample)
        valid = sysid.is_valid(ss) & ok
        A = jnp.where(valid, ss.A, jnp.zeros_like(ss.A))
        z = linalg.eigvals(A)  # off the CPU: one host call for the batch
        z = z[jnp.argsort(-jnp.abs(z))]
        z = jnp.where(valid, z, jnp.nan + 0j)
        rho = jnp.where(valid, jnp.max(jnp.abs(z)), jnp.nan)
        out = dict(eig_id=z, rho_id=rho, identified=valid,
                   sigma_id=jnp.log(rho) / self.dt_sample)
        R = self.analysis.id_repeats
        if R:
            eps = self.analysis.id_noise
            # One identification at a time (a scan, ordered after the first through the
            # barrier): concurrent large LAPACK calls hang jaxlib 0.10's CPU thread pool.
            ub, yb, _ = jax.lax.optimization_barrier((u, y, rho))

            def again(_: None, key: jax.Array) -> tuple[None, jax.Array]:
                ku, ky = jax.random.split(key)
                nu = 1 + eps * jax.random.normal(ku, ub.shape, ub.dtype)
                ny = 1 + eps * jax.random.normal(ky, yb.shape, yb.dtype)
                s2 = sysid.n4sid(ub * nu, yb * ny, order=self.analysis.order,
                                 dt=self.dt_sample)
                A2 = jnp.where(valid, s2.A, jnp.zeros_like(s2.A))
                return None, jnp.where(valid & sysid.is_valid(s2),
                                       jnp.max(jnp.abs(linalg.eigvals(A2))), jnp.nan)

            _, reps = jax.lax.scan(again, None, jax.random.split(jax.random.PRNGKey(0), R))
            allr = jnp.concatenate([rho[None], reps])
            out.update(rho_id_repeats=reps, rho_id_spread=jnp.max(allr) - jnp.min(allr))
        return out

    def floquet_start(self, design: Design) -> tuple[Design, str]:
        """A cell's design for the Floquet stage and the orbit's start (``"trim"``, or
        ``"initial"`` with settle periods): the initial roll, pitch, velocity and rates
        zeroed (the periodic orbit is that of the level vehicle at the design's heading, the
        one the designed experiment starts from), and with settle periods the
        carrier height set to ``floquet.start_height`` where given (free carriers)."""
        fo = self.analysis.floquet
        if fo is None:
            raise ValueError("floquet_start: this sweep has no Floquet stage")
        d0 = design.replace(attitude=design.attitude.at[:2].set(0.0),  # the heading kept
                            velocity=jnp.zeros_like(design.velocity),
                            rates=jnp.zeros_like(design.rates))
        if not self.settle_periods:
            return d0, "trim"
        if fo.start_height is not None and self.sim.index.carrier_free:
            # (a test stand's height is a design value of its own: left as it is)
            d0 = d0.replace(height=jnp.full_like(design.height, fo.start_height))
        return d0, "initial"

    @property
    def shared_orbit(self) -> bool:
        """Whether the designed experiment starts from the Floquet stage's orbit: both stages
        on, the experiment started at the orbit (``excitation.start = "orbit"``) and the
        Floquet stage's Newton started from the hover trim (no settle), so both would solve
        the same orbit of the same level design from the same start; it is solved once."""
        exc = self.analysis.excitation
        return (self.analysis.floquet is not None and exc is not None
                and exc.start == "orbit" and not self.settle_periods)

    def _floquet(self, design: Design) -> tuple[dict[str, jax.Array], jax.Array]:
        """One cell's Floquet fields and its orbit state x* (packed)."""
        fo = self.analysis.floquet
        assert fo is not None
        d0, start = self.floquet_start(design)
        fl = orbit.floquet(self.sim, d0, steps=self.steps_fl, start=start,
                           settle_periods=self.settle_periods, max_iter=fo.newton,
                           orbit_tol=fo.residual_tol, neutral_tol=fo.neutral_tol)
        T = fl.period
        return dict(floquet_mu=fl.multipliers, rho_fl=fl.radius, floquet_residual=fl.residual,
                    floquet_verdict=fl.verdict, sigma_fl=fl.growth_rate,
                    rho_fl_per_sample=fl.radius ** (self.dt_sample / T)), fl.orbit_state

    # ---- batched stages
    def _local_stage1(self, values: jax.Array) -> dict[str, jax.Array]:
        designs = jax.vmap(lambda v: apply_values(self.sim, self.base, self.names, v))(values)
        trs = jax.vmap(self.sim.rollout)(designs)
        out, u, y = jax.vmap(self._reduce)(trs, designs)
        if self.fused:
            out.update(jax.vmap(self._identify)(u, y, out["finite"]))
        else:
            out.update(u=u, y=y)
        x_orbit = None
        if self.analysis.floquet is not None:
            bmap = jax.vmap if self.fused else (lambda f: lambda x: jax.lax.map(f, x))
            fl, x_orbit = bmap(self._floquet)(designs)
            out.update(fl)
        if self.analysis.excitation is not None:
            exc, steps = self.analysis.excitation, self.steps_exc
            assert steps is not None  # (make_evaluator sets it with the excitation)
            if self.shared_orbit:
                xu, xy = jax.vmap(lambda d, x: excitation.excite(self.sim, d, exc, steps,
                                                                 state0=x))(designs, x_orbit)
            else:
                xu, xy = jax.vmap(lambda d: excitation.excite(self.sim, d, exc, steps))(designs)
            out.update(exc_u=xu, exc_y=xy)
        return out

    @property
    def dt_exc(self) -> float:
        """Sample time of the excitation records (s)."""
        exc = self.analysis.excitation
        if exc is None or self.steps_exc is None:
            raise ValueError("dt_exc: this sweep has no designed excitation")
        return self.steps_exc // exc.samples_per_period * self.sim.dt

    def identify_excited(self, out: dict) -> dict:
        """The designed-excitation identification of a step's records (host arrays in
        ``out``: ``exc_u``, ``exc_y``; ``floquet_mu`` for the mode matching)."""
        res = identification.identify_excited(out["exc_u"], out["exc_y"], self.dt_exc,
                                              self.analysis.identify_options())
        r = {_xid(k): np.asarray(v) for k, v in res.items()}
        if "floquet_mu" in out:
            assert self.steps_fl is not None  # (the Floquet stage ran)
            T = self.steps_fl * self.sim.dt
            with np.errstate(all="ignore"):
                s_fl = np.log(out["floquet_mu"].astype(complex)) / T
            r["s_xid_match"] = stability.match_exponents(r["s_xid"], s_fl)[0].astype(
                r["s_xid"].dtype)
        return r

    def stage1(self) -> Callable[[jax.Array], dict[str, jax.Array]]:
        """Jitted stage 1 over the device mesh; input (batch x n_devices, P)."""
        if "stage1" not in self._compiled:
            # shard_map even on one device: the per-device program is then the same
            # whatever the device count (bit-identical cells)
            f, self._compiled["put"] = shard_batch(self._local_stage1, self.devices,
                                                   always=True)
            self._compiled["stage1"] = jax.jit(f)
        return self._compiled["stage1"]

    def stage2(self) -> Callable[[jax.Array, jax.Array, jax.Array], dict[str, jax.Array]]:
        """Jitted single-device identification of a batch of (u, y) windows (lax.map)."""
        if "stage2" not in self._compiled:
            def f(u: jax.Array, y: jax.Array, ok: jax.Array) -> dict[str, jax.Array]:
                return jax.lax.map(lambda a: self._identify(*a), (u, y, ok))

            self._compiled["stage2"] = jax.jit(f)
        return self._compiled["stage2"]

    def pad(self, values: np.ndarray) -> np.ndarray:
        """``values`` (n, P) padded with copies of the last row to whole device steps."""
        n, step = values.shape[0], self.step_cells
        n_pad = -(-n // step) * step
        return np.concatenate([values, np.repeat(values[-1:], n_pad - n, axis=0)]) \
            if n_pad > n else values

    def evaluate(self, values: np.ndarray, progress: Callable[[dict], None] | None = None
                 ) -> dict[str, np.ndarray]:
        """Per-cell results of ``values`` (n, P) (any n; padded to whole device steps).

        ``progress``: called with ``{"event": "compile", ...}`` around the first device step
        (which compiles the stages: the jit cache keeps one program per stage) and
        ``{"event": "step", "cells": done, "of": n}`` after each device step.
        """
        first = not self._compiled.get("ran", False)
        t0 = time.perf_counter()
        if first and progress:
            progress({"event": "compile", "stage": "start"})
        n = values.shape[0]
        step = self.step_cells
        vals = self.pad(values)
        n_pad = vals.shape[0]
        dtype = self.base.height.dtype
        parts = []
        for s in range(0, n_pad, step):
            stage1 = self.stage1()
            dev_out = stage1(self._compiled["put"](np.asarray(vals[s:s + step], dtype)))
            out = {k: np.asarray(v) for k, v in dev_out.items()}
            if not self.fused:
                u, y = out.pop("u"), out.pop("y")
                dev = self.devices[0]
                ident = self.stage2()(jax.device_put(u, dev), jax.device_put(y, dev),
                                      jax.device_put(out["finite"], dev))
                out.update({k: np.asarray(v) for k, v in ident.items()})
            if self.analysis.excitation is not None:
                out.update(self.identify_excited(out))
            parts.append(out)
            if first:
                first = False
                self._compiled["ran"] = True
                if progress:
                    progress({"event": "compile", "stage": "done",
                              "seconds": time.perf_counter() - t0})
            if progress:
                progress({"event": "step", "cells": min(s + step, n), "of": n})
        res = {k: np.concatenate([p[k] for p in parts])[:n] for k in parts[0]}
        st = np.full(n, OK, np.int8)
        st[res["left_box"]] = LEFT_BOX
        st[~res["identified"]] = NOT_IDENTIFIED
        st[~res["finite"] | res["runaway"]] = DIVERGED
        res["status"] = st
        res["stable_id"] = res["identified"] & (res["rho_id"] < 1.0)
        return res

    def _excited_shapes(self, s1: dict[str, jax.ShapeDtypeStruct]) -> dict:
        """Shapes of `identify_excited`'s fields (traced, no compute), renamed *_xid."""
        opts = self.analysis.identify_options()
        r = jax.eval_shape(lambda u, y: identification.identify_excited(u, y, self.dt_exc,
                                                                        opts),
                           s1["exc_u"], s1["exc_y"])
        out = {_xid(k): (tuple(v.shape[1:]), str(v.dtype)) for k, v in r.items()}
        if self.analysis.floquet is not None:
            out["s_xid_match"] = out["s_xid"]
        return out

    def result_shapes(self) -> dict[str, tuple[tuple[int, ...], str]]:
        """Per-cell trailing shape and dtype of every result field (no compile)."""
        # the shapes of the program `evaluate` runs, on an input placed as its inputs are: JAX's
        # trace cache then serves its first device step (no second trace of stage 1)
        stage1 = self.stage1()
        x = self._compiled["put"](np.zeros((self.step_cells, len(self.names)),
                                           self.base.height.dtype))
        s1 = jax.eval_shape(stage1, x)
        if not self.fused:
            u, y = s1.pop("u"), s1.pop("y")
            s1.update(jax.eval_shape(self.stage2(), u, y, s1["finite"]))
        out = {k: (tuple(v.shape[1:]), str(v.dtype)) for k, v in s1.items()}
        if self.analysis.excitation is not None:
            out.update(self._excited_shapes(s1))
        out["status"] = ((), "int8")
        out["stable_id"] = ((), "bool")
        return out


def _xid(key: str) -> str:
    """`identify_excited`'s field name -> the sweep's (``rho_id`` -> ``rho_xid``, ...)."""
    return f"{key[:-3]}_xid" if key.endswith("_id") else f"{key}_xid"


def make_evaluator(sim: Simulator, grid: Grid, analysis: Analysis = Analysis(),
                   batch: int | None = None, devices: Sequence | None = None,
                   fused: bool | None = None) -> Evaluator:
    """Build the sweep's compiled pieces for a simulator (validates the grid first)."""
    v = sim.vehicle
    validate(grid, v, analysis)
    devices = tuple(jax.local_devices() if devices is None else devices)
    cpu = devices[0].platform == "cpu"
    fused = (not cpu) if fused is None else bool(fused)
    if batch is None:
        batch = default_batch(sim, analysis, devices)
    if int(batch) < MIN_BATCH:
        raise ConfigError(f"batch={batch} is invalid: allowed >= {MIN_BATCH} cells per device "
                          "(a width-1 vmap compiles differently with the device count)")
    dt_s = v.sim.sample_dt if v.sample_every * v.sim.dt == v.sim.sample_dt else \
        v.sample_every * v.sim.dt
    S = sim.n_steps // sim.sample_every + 1
    k0 = int(round(analysis.t_start / dt_s))
    k1 = S if analysis.t_stop is None else min(S, int(round(analysis.t_stop / dt_s)))
    if not 0 <= k0 < k1:
        raise ConfigError(f"identification window {analysis.t_start}..{analysis.t_stop} s is "
                          f"empty for sim.duration={v.sim.duration} s")
    i = sysid.default_block_rows(analysis.order)
    driven = sim.index.driven_mask()
    m, l = int(driven.sum()), 9
    need = sysid.min_samples(i, m, l)
    if k1 - k0 < need:
        raise ConfigError(f"identification window {analysis.t_start}..{analysis.t_stop} s "
                          f"holds {k1 - k0} samples; order {analysis.order} needs {need}: "
                          "lengthen sim.duration or shorten sim.sample_dt")
    base = sim.default_design()
    steps_fl, settle = None, 0
    fo, exc = analysis.floquet, analysis.excitation
    if fo is not None:  # (a grid of rpm without fixed steps: refused by `validate`)
        steps_fl = orbit.period_steps(sim, base, fo.steps)
        settle = int(math.ceil(fo.settle / (steps_fl * sim.dt)))
    steps_exc = None
    if exc is not None:
        if any(split_name(n)[0] == "rpm" for n in grid.names):
            raise ConfigError("grid rpm with excite: the rotor period (the sample time of "
                              "the excitation) changes across the grid")
        exc.check(sim)
        steps_exc = steps_fl or orbit.period_steps(sim, base, None)
        if steps_exc % exc.samples_per_period:
            raise ConfigError(f"excitation.samples_per_period={exc.samples_per_period} "
                              f"does not divide the period's {steps_exc} steps")
    ts = analysis.thumb_samples
    thumb_idx = (np.unique(np.round(np.linspace(0, S - 1, ts)).astype(int)) if ts
                 else np.zeros(0, int))
    return Evaluator(sim=sim, base=base, names=grid.names, analysis=analysis, batch=int(batch),
                     devices=devices, fused=fused, steps_fl=steps_fl, settle_periods=settle,
                     window=slice(k0, k1), thumb_idx=thumb_idx, dt_sample=float(dt_s),
                     input_rotors=np.nonzero(driven)[0], steps_exc=steps_exc)


def cell_bytes(sim: Simulator, analysis: Analysis) -> int:
    """Rough working memory of one cell (bytes): the sampled trajectory, the N4SID Hankel
    factorisation and, with Floquet, the tangent lanes of the period map."""
    S = sim.n_steps // sim.sample_every + 1
    nq, nv = sim.built.mj_model.nq, sim.built.mj_model.nv
    nr = sim.index.n_rotors
    per_sample = 3 * 5 + 6 * nr + nq + nv + 1
    i = 2 * analysis.order
    rows = 2 * i * (nr + 9)
    b = 8 * (S * per_sample * 3 + S * rows * 2)
    if analysis.floquet is not None:
        b += 8 * 40 * (nq + nv + 3 * nr) * 64  # jacfwd lanes x carried state, generous
    return int(b)


def default_batch(sim: Simulator, analysis: Analysis, devices: Sequence[jax.Device]) -> int:
    """Cells per device per step: half of the device memory (GPU) or a quarter of the host
    memory shared by the host devices (CPU), capped at 4096 (GPU) / 32 (CPU: throughput
    is flat beyond, and smaller steps checkpoint more often)."""
    dev = devices[0]
    per = cell_bytes(sim, analysis)
    if dev.platform == "cpu":
        try:
            mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 4 / len(devices)
        except (ValueError, OSError, AttributeError):
            mem = 4e9
        cap = 32
    else:
        stats = dev.memory_stats() or {}
        mem = 0.5 * stats.get("bytes_limit", 16e9)
        cap = 4096
    return int(max(MIN_BATCH, min(cap, mem // max(per, 1))))

