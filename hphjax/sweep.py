"""Stability maps: vectorised parameter sweeps, chunked, sharded, resumable.

A sweep evaluates one compiled function over a grid of designs. Each cell is

    simulate (traced design values) -> the thesis's u/y data -> N4SID (static order)
    -> eigenvalues of A -> verdict + figures of merit   [+ exact Floquet multipliers]

Data flow::

    Grid (named axes, user units) --validate--> cell values (n_cells, P)
    --chunk of `chunk_size` cells, padded--> device steps of `batch` cells per device
    --stage 1: shard_map over a 1-D mesh ('batch') of the local devices:
               vmap(rollout) -> window, figures of merit, thumbnails [+ Floquet]
    --stage 2: identification + eigenvalues (one device on CPU; fused into stage 1 on GPU)
    --> OUT/chunks/chunk_NNNNN.npz (atomic) --> OUT/results.npz + OUT/results.json

Numbers do not depend on the number of devices: the per-device batch (``batch``) is part of
the sweep's arguments and every cell sits in the same vmap lane whatever the device count,
so a sharded run computes bit for bit the trajectories of an unsharded one. The
identification runs as one single-device program for the same reason: its result is
sensitive to round-off at the 1e-3 level (the data are smooth and nearly rank-deficient),
and programs compiled for a multi-device mesh fuse differently. On CPU the stage-2 split also
avoids a jaxlib hang: batched LAPACK calls (``ParallelBatchMap``) inside a program that
runs on several forced host devices at once deadlock the intra-op thread pool, so on CPU
every LAPACK call in a sharded program is unbatched (``lax.map``).

Multi-host: when ``jax.process_count() > 1`` (the user called ``jax.distributed.initialize``),
process p evaluates chunks k with k % P == p on its own devices and writes their files into
the shared OUT folder; process 0 writes the manifest and assembles the results once every
chunk file is present.

Per-cell status (``STATUS``): ok, diverged (NaN/inf or runaway speed/rate), left the 10 m box
(the Sikorsky box, centred on the start), not identified (N4SID returned NaN). A bad cell
stays in its own vmap lane: its NaNs are replaced before identification and never reach
another cell.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hphjax.config import ConfigError

FORMAT = "hphjax-sweep/1"
# Smallest vmap width per device: XLA compiles a batch of 1 differently on a multi-device
# mesh (round-off differs at 1e-14, which N4SID amplifies); from 2 up the cells are
# bit-identical whatever the device count (tests/test_sweep.py).
MIN_BATCH = 2

# Status codes, per cell; precedence: diverged > not identified > left box > ok.
OK, DIVERGED, LEFT_BOX, NOT_IDENTIFIED = 0, 1, 2, 3
STATUS = {OK: "ok", DIVERGED: "diverged", LEFT_BOX: "left_box", NOT_IDENTIFIED: "not_identified"}
# Floquet verdict codes (linearize.verdict)
FLOQUET_VERDICT = {0: "stable", 1: "neutral", 2: "unstable", 3: "failed"}


# --------------------------------------------------------------------------- parameters


@dataclasses.dataclass(frozen=True)
class Param:
    """A named sweep parameter: user units, valid range and the Design leaf it writes."""

    unit: str
    bounds: tuple[float, float]
    help: str
    per_rotor: bool = False  # accepts NAME.N for one rotor


def _deg(b):
    return (round(math.degrees(b[0]), 9), round(math.degrees(b[1]), 9))


def _params() -> dict[str, Param]:
    from hphjax.design import BOUNDS

    om = BOUNDS["omega_cmd"]
    return {
        "dihedral_deg": Param("deg", _deg(BOUNDS["dihedral"]),
                              "rotor disc tilt, + = outer edge up (carrier-mounted rotors)", True),
        "carrier_z_m": Param("m", BOUNDS["carrier_z"], "carrier COM height above the hub plane"),
        "pitch_scale": Param("", BOUNDS["pitch_scale"], "collective pitch multiplier", True),
        "mass_scale": Param("", BOUNDS["mass_scale"], "blade element mass multiplier", True),
        "inertia_scale": Param("", BOUNDS["inertia_scale"], "element inertia multiplier", True),
        "stiffness_scale": Param("", BOUNDS["stiffness_scale"], "blade spring multiplier", True),
        "roll_deg": Param("deg", (-60.0, 60.0), "initial roll"),
        "pitch_deg": Param("deg", (-60.0, 60.0), "initial pitch"),
        "height_m": Param("m", BOUNDS["height"], "initial hub-plane height"),
        "vx_m_s": Param("m/s", (-30.0, 30.0), "initial velocity, world x"),
        "vy_m_s": Param("m/s", (-30.0, 30.0), "initial velocity, world y (lateral)"),
        "vz_m_s": Param("m/s", (-30.0, 30.0), "initial velocity, world z"),
        "rpm": Param("rpm", (0.1, om[1] * 60 / (2 * math.pi)),
                     "commanded speed of the driven rotors (initial speeds scale with it)", True),
        "rotor_spacing_m": Param("m", (0.1, 100.0),
                                 "horizontal hub distance from the centre (carrier-mounted)"),
    }


PARAMETERS = _params()


def _split_name(name: str) -> tuple[str, int | None]:
    m = re.fullmatch(r"([a-z_]+)(?:\.(\d+))?", name)
    if not m:
        raise ConfigError(f"grid parameter {name!r} is invalid: allowed NAME or NAME.ROTOR")
    base, rotor = m.group(1), m.group(2)
    if base not in PARAMETERS:
        raise ConfigError(f"grid parameter {base!r} is unknown: allowed "
                          f"{', '.join(PARAMETERS)}")
    if rotor is not None and not PARAMETERS[base].per_rotor:
        raise ConfigError(f"grid parameter {name!r}: {base} is not per rotor (drop .{rotor})")
    return base, None if rotor is None else int(rotor)


# --------------------------------------------------------------------------- grid


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept parameter: its name (e.g. ``dihedral_deg`` or ``mass_scale.1``) and values."""

    name: str
    values: tuple[float, ...]

    @property
    def unit(self) -> str:
        return PARAMETERS[_split_name(self.name)[0]].unit


def parse_axis(text: str) -> Axis:
    """``NAME=LO:HI:N`` (N points, ends included), ``NAME=V1,V2,...`` or ``NAME=V``."""
    allowed = "allowed NAME=LO:HI:N, NAME=V1,V2,... or NAME=V"
    if "=" not in text:
        raise ConfigError(f"grid {text!r} is invalid: {allowed}")
    name, spec = (s.strip() for s in text.split("=", 1))
    _split_name(name)
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or (n == 1 and lo != hi):
                raise ValueError
            vals = np.linspace(lo, hi, n) if n > 1 else np.array([lo])
        else:
            vals = np.array([float(s) for s in spec.split(",") if s.strip() != ""])
            if vals.size == 0:
                raise ValueError
    except ValueError:
        raise ConfigError(f"grid {text!r} is invalid: {allowed}") from None
    if not np.all(np.isfinite(vals)):
        raise ConfigError(f"grid {text!r} is invalid: values must be finite")
    return Axis(name, tuple(float(x) for x in vals))


@dataclasses.dataclass(frozen=True)
class Grid:
    """Named axes, full factorial or sampled (``random`` / ``lhs``: Latin hypercube).

    Factorial: dims are the axis names, shape = the axis lengths (C order: the last axis
    varies fastest). Sampled: one dim ``sample`` of ``n_samples`` points drawn in the box
    [min, max] of each axis's values with ``numpy.random.default_rng(seed)``.
    """

    axes: tuple[Axis, ...]
    sampling: str = "factorial"
    n_samples: int | None = None
    seed: int = 0

    def __post_init__(self):
        if not self.axes:
            raise ConfigError("grid is empty: give at least one --grid NAME=...")
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise ConfigError(f"grid names a parameter twice: {names}")
        if self.sampling not in ("factorial", "random", "lhs"):
            raise ConfigError(f"sampling={self.sampling!r} is invalid: allowed factorial, "
                              "random, lhs")
        if self.sampling != "factorial" and (self.n_samples is None or self.n_samples < 1):
            raise ConfigError(f"sampling={self.sampling!r} needs --samples N (N >= 1)")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.axes)

    @property
    def dims(self) -> tuple[str, ...]:
        return self.names if self.sampling == "factorial" else ("sample",)

    @property
    def shape(self) -> tuple[int, ...]:
        if self.sampling == "factorial":
            return tuple(len(a.values) for a in self.axes)
        return (int(self.n_samples),)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    def cell_values(self) -> np.ndarray:
        """(n_cells, P) parameter values of every cell, user units, in storage order."""
        if self.sampling == "factorial":
            mesh = np.meshgrid(*[np.asarray(a.values) for a in self.axes], indexing="ij")
            return np.stack([m.ravel() for m in mesh], axis=1)
        rng = np.random.default_rng(self.seed)
        n, p = int(self.n_samples), len(self.axes)
        if self.sampling == "random":
            q = rng.random((n, p))
        else:  # Latin hypercube: one point per stratum in every dimension
            q = (np.stack([rng.permutation(n) for _ in range(p)], axis=1) + rng.random((n, p))) / n
        lo = np.array([min(a.values) for a in self.axes])
        hi = np.array([max(a.values) for a in self.axes])
        return lo + q * (hi - lo)

    def coords(self) -> dict[str, np.ndarray]:
        """Coordinates: factorial -> each axis's values; sampled -> each parameter per sample."""
        if self.sampling == "factorial":
            return {a.name: np.asarray(a.values) for a in self.axes}
        vals = self.cell_values()
        return {a.name: vals[:, j] for j, a in enumerate(self.axes)}

    def to_dict(self) -> dict:
        return {"axes": [{"name": a.name, "values": list(a.values), "unit": a.unit}
                         for a in self.axes],
                "sampling": self.sampling, "n_samples": self.n_samples, "seed": self.seed,
                "dims": list(self.dims), "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, d: dict) -> Grid:
        return cls(axes=tuple(Axis(a["name"], tuple(a["values"])) for a in d["axes"]),
                   sampling=d["sampling"], n_samples=d["n_samples"], seed=d["seed"])


def make_grid(specs: Sequence[str | Axis], sampling: str = "factorial",
              n_samples: int | None = None, seed: int = 0) -> Grid:
    """Grid from ``NAME=...`` strings (see `parse_axis`) or `Axis` objects."""
    axes = tuple(s if isinstance(s, Axis) else parse_axis(s) for s in specs)
    return Grid(axes=axes, sampling=sampling, n_samples=n_samples, seed=seed)


def validate(grid: Grid, v, analysis: Analysis | None = None) -> None:
    """Check every grid value against its parameter's range and the vehicle; one-line
    `ConfigError` naming the parameter and the range. No JAX, no compute."""
    from hphjax.config import rotor_parent

    nr = v.n_rotors
    h0 = None if analysis is None or not analysis.floquet else analysis.floquet_start_height
    if h0 is not None and not (v.env.ground_z < h0 <= 1000.0 and math.isfinite(h0)):
        raise ConfigError(f"floquet_start_height={h0:g} is invalid: allowed "
                          f"({v.env.ground_z:g}, 1000] m (above the ground plane)")
    mounted = [rotor_parent(v, i) >= 0 for i in range(nr)]
    driven = [bool(getattr(r, "driven", True)) for r in v.rotors]
    for a in grid.axes:
        base, rotor = _split_name(a.name)
        p = PARAMETERS[base]
        lo, hi = p.bounds
        vals = np.asarray(a.values)
        tol = 1e-12 * max(abs(lo), abs(hi), 1.0)
        bad = vals[(vals < lo - tol) | (vals > hi + tol)]
        if bad.size:
            unit = f" {p.unit}" if p.unit else ""
            raise ConfigError(f"grid {a.name}={bad[0]:g} is outside the valid range "
                              f"[{lo:g}, {hi:g}]{unit}")
        if rotor is not None and not 0 <= rotor < nr:
            raise ConfigError(f"grid {a.name}: rotor {rotor} does not exist (the vehicle "
                              f"{v.name!r} has rotors 0..{nr - 1})")
        if base in ("dihedral_deg", "rotor_spacing_m"):
            sel = [rotor] if rotor is not None else [i for i in range(nr) if not mounted[i]]
            if not sel or any(mounted[i] for i in sel):
                raise ConfigError(f"grid {a.name}: applies to carrier-mounted rotors only "
                                  f"({v.name!r} rotor {sel[0] if sel else '-'} is mounted "
                                  "on a blade)")
        if base == "rpm":
            sel = [rotor] if rotor is not None else [i for i in range(nr) if driven[i]]
            if not sel or not all(driven[i] for i in sel):
                raise ConfigError(f"grid {a.name}: rotor {sel[0] if sel else '-'} of "
                                  f"{v.name!r} is not driven (free bearing): no speed command")
            if analysis is not None and analysis.floquet and analysis.floquet_steps is None:
                raise ConfigError("grid rpm with --floquet: the rotor period changes across "
                                  "the grid; drop --floquet or sweep rpm in separate runs")
        if base == "rotor_spacing_m":
            pos = np.asarray([r.position for r in v.rotors], float)
            horiz = np.linalg.norm(pos[:, :2], axis=1)
            if np.any(horiz[[i for i in range(nr) if not mounted[i]]] < 1e-9):
                raise ConfigError(f"grid {a.name}: a rotor sits on the vehicle axis; its "
                                  "spacing cannot be scaled")


def _apply_values(sim, base, names: tuple[str, ...], vals):
    """Design with the swept values written in (traced; ``vals`` (P,) in user units)."""
    import jax.numpy as jnp

    idx = sim.index
    nr = idx.n_rotors
    mounted = (np.zeros(nr, bool) if idx.rotor_parent is None
               else np.asarray(idx.rotor_parent) >= 0)
    driven = idx.driven_mask()
    d = base
    for j, name in enumerate(names):
        kind, rotor = _split_name(name)
        x = vals[j].astype(base.height.dtype)
        every = np.arange(nr) if rotor is None else np.array([rotor])
        if kind == "dihedral_deg":
            sel = every[~mounted[every]]
            d = d.replace(dihedral=d.dihedral.at[sel].set(jnp.deg2rad(x)))
        elif kind == "carrier_z_m":
            d = d.replace(carrier_z=x)
        elif kind in ("pitch_scale", "mass_scale", "inertia_scale", "stiffness_scale"):
            leaf = getattr(d, kind)
            d = d.replace(**{kind: leaf.at[every].set(x)})
        elif kind in ("roll_deg", "pitch_deg"):
            d = d.replace(attitude=d.attitude.at[0 if kind == "roll_deg" else 1]
                          .set(jnp.deg2rad(x)))
        elif kind == "height_m":
            d = d.replace(height=x)
        elif kind in ("vx_m_s", "vy_m_s", "vz_m_s"):
            d = d.replace(velocity=d.velocity.at["xyz".index(kind[1])].set(x))
        elif kind == "rpm":
            sel = every[driven[every]]
            om = x * (2 * math.pi / 60)
            ratio = om / base.omega_cmd[sel]
            d = d.replace(omega_cmd=d.omega_cmd.at[sel].set(om))
            if d.omega0 is not None:
                d = d.replace(omega0=d.omega0.at[sel].set(base.omega0[sel] * ratio))
        elif kind == "rotor_spacing_m":
            sel = np.nonzero(~mounted)[0]
            p0 = base.rotor_pos[sel]
            r0 = jnp.linalg.norm(p0[:, :2], axis=1, keepdims=True)
            xy = p0[:, :2] / r0 * x
            d = d.replace(rotor_pos=d.rotor_pos.at[sel, :2].set(xy))
        else:  # pragma: no cover - _split_name rejects the rest
            raise ConfigError(f"grid parameter {name!r} is unknown")
    return d


# --------------------------------------------------------------------------- analysis


@dataclasses.dataclass(frozen=True)
class Analysis:
    """Options that define the per-cell results (part of the manifest).

    order: N4SID order (static; the thesis's 3 for parameter studies).
    t_start, t_stop: identification window, s (thesis: after the torque has settled).
    tail: fraction of the record averaged for the steady figures of merit.
    box_half_width: m, the Sikorsky box half-width (10 m box) centred on the start; a cell
      whose carrier passes below the ground plane (possible with ground contact off, as in
      the thesis) also counts as having left the box (``below_ground``).
    runaway_speed, runaway_rate: m/s and rad/s above which a cell counts as diverged.
    thumb_samples: samples of the stored thumbnail time responses (0: none).
    floquet: also the exact Floquet multipliers of the hover orbit (`hphjax.linearize`);
      their cell starts from the design with attitude, velocity and rates zeroed (the
      multipliers belong to the orbit, not to the initial condition).
    floquet_settle: s simulated before Newton; floquet_newton: Newton iterations;
    floquet_start_height: m, carrier height the settle starts from (None: the design's;
      a fixed carrier, the test stand, always keeps its height): the orbit does not depend
      on it, but from the presets' 0.65 m the spin-up drop can
      pass through the ground plane when ground contact is off, leaving no orbit to find;
    floquet_steps: steps per period (None: the longest rotor period 2 pi/(Nb Omega));
    floquet_residual_tol: orbit residual above which the cell's Floquet verdict is "failed".
    id_repeats, id_noise: identify each cell's data again ``id_repeats`` times with the
      data multiplied by (1 + id_noise * N(0, 1)) (fixed draws): ``rho_id_repeats`` and
      ``rho_id_spread`` (max - min, the original included) measure how much of the
      identified spectral radius is round-off.
    """

    order: int = 3
    t_start: float = 5.0
    t_stop: float | None = None
    tail: float = 0.1
    box_half_width: float = 5.0
    runaway_speed: float = 50.0
    runaway_rate: float = 10.0
    thumb_samples: int = 100
    floquet: bool = False
    floquet_settle: float = 60.0
    floquet_newton: int = 3
    floquet_start_height: float | None = 2.0
    floquet_steps: int | None = None
    floquet_residual_tol: float = 1e-6
    neutral_tol: float = 1e-6
    id_repeats: int = 0
    id_noise: float = 1e-12

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def floquet_steps(sim, design, override: int | None = None) -> int:
    """Steps of one common period of every rotor (2 pi/(Nb Omega) each, nominal speeds).

    The longest rotor period, rounded to steps, when each other period divides it within
    1 % (Da Vinci III: a main-rotor half revolution of 5 s holds 62 tip-propeller periods).
    """
    if override is not None:
        return int(override)
    om = np.asarray(design.omega_cmd, float)
    nb = np.asarray(sim.index.n_blades, float)
    per = 2 * np.pi / (nb * om) / sim.dt
    longest = float(per.max())
    ratio = longest / per
    if np.any(np.abs(ratio - np.round(ratio)) > 0.01 * ratio):
        raise ConfigError("floquet: the rotor periods 2 pi/(Nb Omega) are not commensurate; "
                          "give --floquet-steps")
    return int(round(longest))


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
    _compiled: dict = dataclasses.field(default_factory=dict)

    @property
    def step_cells(self) -> int:
        return self.batch * len(self.devices)

    # ---- per-cell pure pieces
    def _reduce(self, tr, design):
        """One cell's trajectory -> identification data, figures of merit, flags, thumbs."""
        import jax.numpy as jnp

        a = self.analysis
        S = tr.time.shape[0]
        n = max(1, int(S * a.tail))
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
        dist = jnp.linalg.norm(horiz, axis=1)
        nanif = lambda x: jnp.where(finite, x, jnp.nan)  # noqa: E731
        fom = dict(
            steady_thrust_N=jnp.mean(jnp.sum(clean["thrust"][-n:], axis=1)),
            steady_power_W=jnp.mean(jnp.sum(clean["power"][-n:], axis=1)),
            steady_height_m=jnp.mean(pos[-n:, 2]),
            min_height_m=jnp.min(pos[:, 2]),
            max_height_m=jnp.max(pos[:, 2]),
            max_drift_m=jnp.max(dist),
            final_drift_m=dist[-1],
            final_speed_m_s=jnp.linalg.norm(vel[-1]),
            max_attitude_deg=jnp.rad2deg(jnp.max(jnp.abs(clean["euler"][:, :2]))),
            max_rate_rad_s=jnp.max(jnp.abs(clean["rates"])),
            peak_torque_Nm=jnp.max(jnp.abs(clean["torque_peak"])),
            steady_rpm=jnp.mean(clean["omega"][-n:]) * 60 / (2 * math.pi),
        )
        out = {k: nanif(x) for k, x in fom.items()}
        out.update(finite=finite, runaway=runaway & finite, left_box=jnp.any(outside) & finite,
                   below_ground=jnp.any(below) & finite,
                   box_exit_time_s=nanif(t_exit))
        if a.thumb_samples:
            ti = self.thumb_idx
            out.update(thumb_pos=jnp.where(finite, tr.pos[ti], jnp.nan),
                       thumb_euler=jnp.where(finite, tr.euler[ti], jnp.nan))
        w = self.window
        u = clean["torque"][w][:, self.input_rotors]
        y = jnp.concatenate([vel, pos, clean["rates"]], axis=-1)[w]
        return out, u, y

    def _identify(self, u, y, ok):
        """N4SID of one cell's (u, y) window -> eigenvalues, spectral radius, validity."""
        import jax.numpy as jnp

        from hphjax import sysid

        ss = sysid.n4sid(u, y, order=self.analysis.order, dt=self.dt_sample)
        valid = sysid.is_valid(ss) & ok
        A = jnp.where(valid, ss.A, jnp.zeros_like(ss.A))
        z = jnp.linalg.eigvals(A)
        z = z[jnp.argsort(-jnp.abs(z))]
        z = jnp.where(valid, z, jnp.nan + 0j)
        rho = jnp.where(valid, jnp.max(jnp.abs(z)), jnp.nan)
        out = dict(eig_id=z, rho_id=rho, identified=valid,
                   sigma_id=jnp.log(rho) / self.dt_sample)
        R = self.analysis.id_repeats
        if R:
            import jax

            eps = self.analysis.id_noise
            # One identification at a time (a scan, ordered after the first through the
            # barrier): concurrent large LAPACK calls hang jaxlib 0.10's CPU thread pool.
            ub, yb, _ = jax.lax.optimization_barrier((u, y, rho))

            def again(_, key):
                ku, ky = jax.random.split(key)
                nu = 1 + eps * jax.random.normal(ku, ub.shape, ub.dtype)
                ny = 1 + eps * jax.random.normal(ky, yb.shape, yb.dtype)
                s2 = sysid.n4sid(ub * nu, yb * ny, order=self.analysis.order,
                                 dt=self.dt_sample)
                A2 = jnp.where(valid, s2.A, jnp.zeros_like(s2.A))
                return None, jnp.where(valid & sysid.is_valid(s2),
                                       jnp.max(jnp.abs(jnp.linalg.eigvals(A2))), jnp.nan)

            _, reps = jax.lax.scan(again, None, jax.random.split(jax.random.PRNGKey(0), R))
            allr = jnp.concatenate([rho[None], reps])
            out.update(rho_id_repeats=reps, rho_id_spread=jnp.max(allr) - jnp.min(allr))
        return out

    def _floquet(self, design):
        import jax.numpy as jnp

        from hphjax import linearize

        a = self.analysis
        d0 = design.replace(attitude=jnp.zeros_like(design.attitude),
                            velocity=jnp.zeros_like(design.velocity),
                            rates=jnp.zeros_like(design.rates))
        if a.floquet_start_height is not None and self.sim.index.carrier_free:
            # (a test stand's height is a design value of its own: left as it is)
            d0 = d0.replace(height=jnp.full_like(design.height, a.floquet_start_height))
        mu, res, _ = linearize.floquet_pure(self.sim, d0, self.steps_fl, self.settle_periods,
                                            a.floquet_newton)
        absmu = jnp.abs(mu)
        order = jnp.argsort(-absmu)
        mu = mu[order]
        rho = jnp.max(absmu)
        T = self.steps_fl * self.sim.dt
        ok = jnp.isfinite(rho) & (res < a.floquet_residual_tol)
        verdict = jnp.where(rho > 1 + a.neutral_tol, 2,
                            jnp.where(rho < 1 - a.neutral_tol, 0, 1))
        verdict = jnp.where(ok, verdict, 3)
        return dict(floquet_mu=mu, rho_fl=rho, floquet_residual=res, floquet_verdict=verdict,
                    sigma_fl=jnp.log(rho) / T,
                    rho_fl_per_sample=rho ** (self.dt_sample / T))

    # ---- batched stages
    def _local_stage1(self, values):
        import jax

        designs = jax.vmap(lambda v: _apply_values(self.sim, self.base, self.names, v))(values)
        trs = jax.vmap(self.sim.rollout)(designs)
        out, u, y = jax.vmap(self._reduce)(trs, designs)
        if self.fused:
            out.update(jax.vmap(self._identify)(u, y, out["finite"]))
        else:
            out.update(u=u, y=y)
        if self.analysis.floquet:
            bmap = jax.vmap if self.fused else (lambda f: lambda x: jax.lax.map(f, x))
            out.update(bmap(self._floquet)(designs))
        return out

    def stage1(self):
        """Jitted stage 1 over the device mesh; input (batch x n_devices, P)."""
        if "stage1" not in self._compiled:
            import jax
            from jax.sharding import Mesh
            from jax.sharding import PartitionSpec as P

            # shard_map even on one device: the per-device program is then the same
            # whatever the device count (bit-identical cells)
            mesh = Mesh(np.asarray(self.devices), ("batch",))
            f = jax.shard_map(self._local_stage1, mesh=mesh, in_specs=P("batch"),
                              out_specs=P("batch"), check_vma=False)
            self._compiled["stage1"] = jax.jit(f)
        return self._compiled["stage1"]

    def stage2(self):
        """Jitted single-device identification of a batch of (u, y) windows (lax.map)."""
        if "stage2" not in self._compiled:
            import jax

            def f(u, y, ok):
                return jax.lax.map(lambda a: self._identify(*a), (u, y, ok))

            self._compiled["stage2"] = jax.jit(f)
        return self._compiled["stage2"]

    def input_sharding(self):
        from jax.sharding import Mesh, NamedSharding
        from jax.sharding import PartitionSpec as P

        return NamedSharding(Mesh(np.asarray(self.devices), ("batch",)), P("batch"))

    def evaluate(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """Per-cell results of ``values`` (n, P) (any n; padded to whole device steps)."""
        import jax

        n = values.shape[0]
        step = self.step_cells
        n_pad = -(-n // step) * step
        vals = np.concatenate([values, np.repeat(values[-1:], n_pad - n, axis=0)]) \
            if n_pad > n else values
        dtype = self.base.height.dtype
        parts = []
        for s in range(0, n_pad, step):
            x = jax.device_put(np.asarray(vals[s:s + step], dtype), self.input_sharding())
            out = self.stage1()(x)
            out = {k: np.asarray(v) for k, v in out.items()}
            if not self.fused:
                u, y = out.pop("u"), out.pop("y")
                dev = self.devices[0]
                ident = self.stage2()(jax.device_put(u, dev), jax.device_put(y, dev),
                                      jax.device_put(out["finite"], dev))
                out.update({k: np.asarray(v) for k, v in ident.items()})
            parts.append(out)
        res = {k: np.concatenate([p[k] for p in parts])[:n] for k in parts[0]}
        st = np.full(n, OK, np.int8)
        st[res["left_box"]] = LEFT_BOX
        st[~res["identified"]] = NOT_IDENTIFIED
        st[~res["finite"] | res["runaway"]] = DIVERGED
        res["status"] = st
        res["stable_id"] = res["identified"] & (res["rho_id"] < 1.0)
        return res

    def result_shapes(self) -> dict[str, tuple[tuple[int, ...], str]]:
        """Per-cell trailing shape and dtype of every result field (no compile)."""
        import jax

        x = jax.ShapeDtypeStruct((self.step_cells, len(self.names)), self.base.height.dtype)
        s1 = jax.eval_shape(self._local_stage1, x)
        if not self.fused:
            u, y = s1.pop("u"), s1.pop("y")
            s1.update(jax.eval_shape(self.stage2(), u, y, s1["finite"]))
        out = {k: (tuple(v.shape[1:]), str(v.dtype)) for k, v in s1.items()}
        out["status"] = ((), "int8")
        out["stable_id"] = ((), "bool")
        return out


def make_evaluator(sim, grid: Grid, analysis: Analysis = Analysis(), batch: int | None = None,
                   devices: Sequence | None = None, fused: bool | None = None) -> Evaluator:
    """Build the sweep's compiled pieces for a simulator (validates the grid first)."""
    import jax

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
    from hphjax import sysid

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
    if analysis.floquet:
        if any(_split_name(n)[0] == "rpm" for n in grid.names) and analysis.floquet_steps is None:
            raise ConfigError("grid rpm with --floquet: the rotor period changes across the "
                              "grid; drop --floquet or sweep rpm in separate runs")
        steps_fl = floquet_steps(sim, base, analysis.floquet_steps)
        settle = max(1, int(math.ceil(analysis.floquet_settle / (steps_fl * sim.dt))))
    ts = analysis.thumb_samples
    thumb_idx = (np.unique(np.round(np.linspace(0, S - 1, ts)).astype(int)) if ts
                 else np.zeros(0, int))
    return Evaluator(sim=sim, base=base, names=grid.names, analysis=analysis, batch=int(batch),
                     devices=devices, fused=fused, steps_fl=steps_fl, settle_periods=settle,
                     window=slice(k0, k1), thumb_idx=thumb_idx, dt_sample=float(dt_s),
                     input_rotors=np.nonzero(driven)[0])


def cell_bytes(sim, analysis: Analysis) -> int:
    """Rough working memory of one cell (bytes): the sampled trajectory, the N4SID Hankel
    factorisation and, with Floquet, the tangent lanes of the period map."""
    S = sim.n_steps // sim.sample_every + 1
    nq, nv = sim.built.mj_model.nq, sim.built.mj_model.nv
    nr = sim.index.n_rotors
    per_sample = 3 * 5 + 6 * nr + nq + nv + 1
    i = 2 * analysis.order
    rows = 2 * i * (nr + 9)
    b = 8 * (S * per_sample * 3 + S * rows * 2)
    if analysis.floquet:
        b += 8 * 40 * (nq + nv + 3 * nr) * 64  # jacfwd lanes x carried state, generous
    return int(b)


def default_batch(sim, analysis: Analysis, devices) -> int:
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


# --------------------------------------------------------------------------- the store


def _manifest_key(m: dict) -> dict:
    keys = ("format", "grid", "vehicle", "analysis", "batch", "chunk_size", "n_cells", "dtype")
    return json.loads(json.dumps({k: m.get(k) for k in keys}, default=str))


def _atomic_write_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)


def chunk_path(out: Path, k: int) -> Path:
    return Path(out) / "chunks" / f"chunk_{k:05d}.npz"


@dataclasses.dataclass
class SweepResult:
    """Assembled results: ``arrays`` shaped by the grid dims (+ trailing dims), ``meta``."""

    arrays: dict[str, np.ndarray]
    meta: dict
    path: Path | None = None

    @property
    def dims(self) -> list[str]:
        return self.meta["grid"]["dims"]

    def status_counts(self) -> dict[str, int]:
        st = self.arrays["status"]
        return {name: int(np.sum(st == c)) for c, name in STATUS.items()}


def _dims_of(name: str, trailing: tuple[int, ...], grid_dims: list[str]) -> list[str]:
    extra = {"eig_id": ["mode"], "floquet_mu": ["multiplier"], "rho_id_repeats": ["repeat"],
             "thumb_pos": ["thumb_time", "xyz"], "thumb_euler": ["thumb_time", "rpy"]}
    names = extra.get(name, [f"{name}_dim{j}" for j in range(len(trailing))])
    return grid_dims + names[:len(trailing)]


UNITS = {
    "rho_id": "|z| per sample", "sigma_id": "1/s", "eig_id": "z per sample",
    "rho_id_repeats": "|z| per sample", "rho_id_spread": "|z| per sample",
    "rho_fl": "|mu| per period", "rho_fl_per_sample": "|mu|^(dt_sample/T)", "sigma_fl": "1/s",
    "floquet_mu": "mu per period", "steady_thrust_N": "N", "steady_power_W": "W",
    "steady_height_m": "m", "min_height_m": "m", "max_height_m": "m", "max_drift_m": "m",
    "final_drift_m": "m", "final_speed_m_s": "m/s", "max_attitude_deg": "deg",
    "max_rate_rad_s": "rad/s", "peak_torque_Nm": "N m", "steady_rpm": "rpm",
    "box_exit_time_s": "s", "thumb_pos": "m", "thumb_euler": "rad",
}


def _process_info() -> tuple[int, int]:
    import jax

    return jax.process_index(), jax.process_count()


def run(v, grid: Grid, out: str | Path, analysis: Analysis = Analysis(), *,
        batch: int | None = None, chunk_size: int | None = None, resume: bool = False,
        sim=None, progress: Callable[[dict], None] | None = None, devices=None,
        fused: bool | None = None, run_meta: dict | None = None,
        wait_timeout: float = 24 * 3600.0) -> SweepResult:
    """Run (or resume) a sweep into ``out`` and return the assembled results.

    Args:
      v: the vehicle (`hphjax.config.Vehicle`). Float64 needs ``jax_enable_x64``.
      grid: the cells (`make_grid`); validated before anything is built or compiled.
      out: folder of the chunk store (``manifest.json``, ``chunks/``, ``results.npz``).
      analysis: the per-cell options (part of the manifest).
      batch: cells per device per step (default `default_batch`; part of the manifest,
        because the vmap width sets the round-off of every cell).
      chunk_size: cells per chunk file, a multiple of ``batch`` (default: batch x all devices).
      resume: continue a sweep in ``out`` (the manifest must match these arguments).
      sim: a prebuilt `Simulator` of ``v`` (else built here).
      progress: called after each chunk with a dict (cells done, cells/s, ETA, ...).
      devices: the local devices to shard over (default all local devices).
      run_meta: extra JSON metadata (e.g. the CLI command line).

    Raises:
      ConfigError: a grid value out of range, an inconsistent store, ... (one line).
    """
    import jax

    out = Path(out)
    validate(grid, v, analysis)  # before any compute or file
    pid, nproc = _process_info()
    manifest_path = out / "manifest.json"
    if manifest_path.exists() and not resume and pid == 0:
        raise ConfigError(f"{out} already holds a sweep: pass --resume to continue it or "
                          "choose another --out")
    if resume and manifest_path.exists():  # the stored layout unless given explicitly
        old = json.loads(manifest_path.read_text())
        batch = old.get("batch") if batch is None else batch
        chunk_size = old.get("chunk_size") if chunk_size is None else chunk_size
    if nproc > 1:  # keep every array of this process on its own devices
        with jax.default_device(jax.local_devices()[0]):
            return _run(v, grid, out, analysis, batch, chunk_size, resume, sim, progress,
                        devices, fused, run_meta, wait_timeout, manifest_path, pid, nproc)
    return _run(v, grid, out, analysis, batch, chunk_size, resume, sim, progress, devices,
                fused, run_meta, wait_timeout, manifest_path, pid, nproc)


def _run(v, grid, out, analysis, batch, chunk_size, resume, sim, progress, devices, fused,
         run_meta, wait_timeout, manifest_path, pid, nproc) -> SweepResult:
    import jax

    from hphjax import config as config_lib
    from hphjax import results as results_lib

    if sim is None:
        from hphjax import rollout

        sim = rollout.make_simulator(v)
    if nproc > 1:
        sim = _localise(sim)
    local = tuple(jax.local_devices() if devices is None else devices)
    n_global_dev = jax.device_count() if devices is None else len(local) * nproc
    if batch is None:  # sized to memory, and no more than the grid needs
        batch = max(MIN_BATCH, min(default_batch(sim, analysis, local),
                                   -(-grid.n_cells // n_global_dev)))
    ev = make_evaluator(sim, grid, analysis, batch=batch, devices=local, fused=fused)
    if chunk_size is None:
        chunk_size = ev.batch * n_global_dev
        chunk_size = min(chunk_size, -(-grid.n_cells // ev.batch) * ev.batch)
    if chunk_size % ev.batch:
        raise ConfigError(f"chunk_size={chunk_size} is invalid: allowed a multiple of "
                          f"batch={ev.batch}")
    n_cells = grid.n_cells
    n_chunks = -(-n_cells // chunk_size)
    dtype = str(ev.base.height.dtype)
    shapes = ev.result_shapes()
    manifest = {
        "format": FORMAT, "grid": grid.to_dict(), "vehicle": config_lib.to_dict(v),
        "analysis": analysis.to_dict(), "batch": ev.batch, "chunk_size": int(chunk_size),
        "n_cells": n_cells, "n_chunks": n_chunks, "dtype": dtype,
        "fields": {k: {"shape": list(s), "dtype": t} for k, (s, t) in shapes.items()},
        "status_codes": {str(k): s for k, s in STATUS.items()},
        "floquet_verdict_codes": {str(k): s for k, s in FLOQUET_VERDICT.items()},
        "floquet_steps": ev.steps_fl, "dt_sample": ev.dt_sample,
        "thumb_time": (ev.thumb_idx * ev.dt_sample).tolist(),
        "identification": {"inputs": [f"torque[{r}] ({sim.vehicle.rotors[r].name})"
                                      for r in ev.input_rotors],
                           "outputs": ["u", "v", "w", "x", "y", "z", "p", "q", "r"],
                           "window_samples": [ev.window.start, ev.window.stop]},
        "versions": results_lib.versions(), "git_revision": results_lib.git_revision(),
        "run": run_meta or {},
    }
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    resumed = False
    if pid == 0:
        if manifest_path.exists():
            old = json.loads(manifest_path.read_text())
            a, b = _manifest_key(old), _manifest_key(manifest)
            diff = [k for k in a if a[k] != b[k]]
            if diff:
                raise ConfigError(f"{out} holds a sweep with different arguments "
                                  f"({', '.join(diff)} differ): re-run with the same "
                                  "arguments or choose another --out")
            if old.get("git_revision") != manifest["git_revision"] or \
                    old.get("versions") != manifest["versions"]:
                sys.stderr.write("[hphjax] note: resuming a sweep started with another code "
                                 "revision or package versions\n")
            manifest = old
            resumed = True
        else:
            _atomic_write_text(manifest_path, json.dumps(manifest, indent=2, default=str))
        for t in (out / "chunks").glob("*.tmp*"):  # leftovers of a killed run
            try:
                t.unlink()
            except OSError:
                pass
    else:
        _wait_for([manifest_path], wait_timeout, "the manifest of process 0")
        old = json.loads(manifest_path.read_text())
        if _manifest_key(old) != _manifest_key(manifest):
            raise ConfigError(f"process {pid}: the sweep in {out} has different arguments")

    values = grid.cell_values()
    mine = [k for k in range(n_chunks) if k % nproc == pid]
    todo = [k for k in mine if not chunk_path(out, k).exists()]
    done_cells = sum(min(chunk_size, n_cells - k * chunk_size) for k in mine if k not in todo)
    my_cells = sum(min(chunk_size, n_cells - k * chunk_size) for k in mine)
    t0 = time.perf_counter()
    computed = 0
    info = {"event": "start", "chunks_total": len(mine), "chunks_todo": len(todo),
            "cells_total": my_cells, "cells_done": done_cells, "process": pid,
            "devices": len(ev.devices), "batch": ev.batch, "chunk_size": chunk_size}
    if progress:
        progress(info)
    compile_s = None
    throttle = float(os.environ.get("HPHJAX_SWEEP_THROTTLE_S", "0") or 0)
    for j, k in enumerate(todo):
        lo, hi = k * chunk_size, min(n_cells, (k + 1) * chunk_size)
        tc = time.perf_counter()
        res = ev.evaluate(values[lo:hi])
        if compile_s is None:
            compile_s = time.perf_counter() - tc
        res["cell_index"] = np.arange(lo, hi)
        _atomic_write_npz(chunk_path(out, k), res)
        if throttle:  # HPHJAX_SWEEP_THROTTLE_S: slow a sweep down (demos, kill tests)
            time.sleep(throttle)
        computed += hi - lo
        done_cells += hi - lo
        el = time.perf_counter() - t0
        rate = computed / el if el > 0 else float("nan")
        if progress:
            progress({"event": "chunk", "chunk": k, "chunks_done": j + 1,
                      "chunks_todo": len(todo), "cells_done": done_cells,
                      "cells_total": my_cells, "cells_per_s": rate,
                      "eta_s": (my_cells - done_cells) / rate if rate > 0 else float("nan"),
                      "elapsed_s": el, "first_chunk_s": compile_s})
    wall = time.perf_counter() - t0
    if pid != 0:
        return SweepResult({}, manifest, None)
    _wait_for([chunk_path(out, k) for k in range(n_chunks)], wait_timeout,
              "the chunks of the other processes")
    timing = {"wall_s": wall, "cells_computed": computed,
              "first_chunk_s_incl_compile": compile_s,
              "cells_per_s": computed / wall if wall > 0 and computed else None,
              "processes": nproc, "local_devices": len(ev.devices),
              "device": describe_device(ev.devices[0]), "resumed": resumed}
    return assemble(out, timing=timing)


def _localise(sim):
    """The simulator with its mjx.Model on this process's first device (``mjx.put_model``
    picks global device 0, which another process cannot address)."""
    import jax

    from hphjax._mjx import mjx

    dev = jax.local_devices()[0]
    leaves = [x for x in jax.tree.leaves(sim.built.mjx_model) if isinstance(x, jax.Array)]
    if all(x.is_fully_addressable for x in leaves):
        return sim
    mx = mjx.put_model(sim.built.mj_model, device=dev, impl="jax")
    return dataclasses.replace(sim, built=dataclasses.replace(sim.built, mjx_model=mx))


def _wait_for(paths: list[Path], timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while not all(p.exists() for p in paths):
        if time.monotonic() - t0 > timeout:
            missing = [p.name for p in paths if not p.exists()]
            raise ConfigError(f"timed out after {timeout:.0f} s waiting for {what} "
                              f"({len(missing)} missing, e.g. {missing[0]})")
        time.sleep(0.2)


def describe_device(dev) -> str:
    kind = getattr(dev, "device_kind", "") or ""
    return f"{dev.platform}:{kind}".rstrip(":")


def assemble(out: str | Path, timing: dict | None = None) -> SweepResult:
    """Chunk files -> ``results.npz`` (arrays shaped by the grid dims) + ``results.json``.

    Checks that every cell is present exactly once.
    """
    out = Path(out)
    m = json.loads((out / "manifest.json").read_text())
    n, cs = m["n_cells"], m["chunk_size"]
    flat: dict[str, np.ndarray] = {}
    seen = np.zeros(n, np.int64)
    for k in range(m["n_chunks"]):
        with np.load(chunk_path(out, k)) as f:
            idx = f["cell_index"]
            if idx[0] != k * cs or len(idx) != min(cs, n - k * cs):
                raise ConfigError(f"{chunk_path(out, k)} holds cells {idx[0]}..{idx[-1]}, not "
                                  f"those of chunk {k}: the store is inconsistent")
            seen[idx] += 1
            for key in f.files:
                if key == "cell_index":
                    continue
                a = f[key]
                if key not in flat:
                    flat[key] = np.empty((n, *a.shape[1:]), a.dtype)
                flat[key][idx] = a
    if not np.all(seen == 1):
        raise ConfigError(f"{out}: cells missing or duplicated in the chunks")
    shape = tuple(m["grid"]["shape"])
    arrays = {k: a.reshape(shape + a.shape[1:]) for k, a in flat.items()}
    grid = Grid.from_dict(m["grid"])
    for name, c in grid.coords().items():
        arrays[f"coord:{name}"] = np.asarray(c)
    if m.get("thumb_time"):
        arrays["coord:thumb_time"] = np.asarray(m["thumb_time"])
    gd = list(m["grid"]["dims"])
    meta = {
        "format": FORMAT, "dims": gd, "shape": list(shape), "grid": m["grid"],
        "coords": {name: ("sample" if grid.sampling != "factorial" else name)
                   for name in grid.names},
        "fields": {k: {"dims": _dims_of(k, a.shape[len(shape):], gd),
                       "unit": UNITS.get(k, "")}
                   for k, a in arrays.items() if not k.startswith("coord:")},
        "status_codes": m["status_codes"], "floquet_verdict_codes": m["floquet_verdict_codes"],
        "status_counts": {name: int(np.sum(arrays["status"] == int(c)))
                          for c, name in m["status_codes"].items()},
        "vehicle": m["vehicle"], "analysis": m["analysis"], "batch": m["batch"],
        "chunk_size": cs, "n_cells": n, "dt_sample": m["dt_sample"],
        "floquet_steps": m["floquet_steps"], "identification": m["identification"],
        "versions": m["versions"], "git_revision": m["git_revision"], "run": m.get("run", {}),
        "timing": timing or {},
    }
    np.savez(out / "results.tmp.npz", **arrays)
    os.replace(out / "results.tmp.npz", out / "results.npz")
    _atomic_write_text(out / "results.json", json.dumps(meta, indent=2, default=_json))
    return SweepResult(arrays, meta, out / "results.npz")


def load(out: str | Path) -> SweepResult:
    """Read an assembled sweep (``results.npz`` + ``results.json``); numpy only."""
    out = Path(out)
    if (out / "results.npz").exists() is False and (out / "manifest.json").exists():
        raise ConfigError(f"{out}: the sweep is not finished (no results.npz); resume it")
    if not (out / "results.npz").exists():
        raise ConfigError(f"{out}: no sweep results (results.npz) in this folder")
    with np.load(out / "results.npz") as f:
        arrays = {k: f[k] for k in f.files}
    meta = json.loads((out / "results.json").read_text())
    return SweepResult(arrays, meta, out / "results.npz")


def _json(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    return str(x)


def summary(res: SweepResult) -> dict:
    """Short JSON-able summary: dims, status counts, spectral radius ranges, timing."""
    a = res.arrays
    s: dict[str, Any] = {"dims": res.meta["dims"], "shape": res.meta["shape"],
                         "n_cells": res.meta["n_cells"], "status": res.meta["status_counts"]}
    for k in ("rho_id", "rho_fl", "rho_fl_per_sample"):
        if k in a and np.any(np.isfinite(a[k])):
            s[f"{k}_range"] = [float(np.nanmin(a[k])), float(np.nanmax(a[k]))]
    if "stable_id" in a:
        s["stable_identified_cells"] = int(np.sum(a["stable_id"]))
    if "floquet_verdict" in a:
        fv = a["floquet_verdict"]
        s["floquet_verdicts"] = {n: int(np.sum(fv == int(c)))
                                 for c, n in res.meta["floquet_verdict_codes"].items()}
    s["timing"] = res.meta.get("timing", {})
    if res.path is not None:
        s["results"] = str(res.path)
    return s
