"""Designed excitation for identification: signals, the experiment, the identification data.

The thesis identified its models from the free response after a perturbation, recorded in
closed loop through the rotor-speed PID, with displacement outputs (an integrator at z = 1).
Here the experiment is designed instead (cf. Ljung, "System Identification", 2nd ed.,
sec. 13.3, persistently exciting inputs; Tischler & Remple, "Aircraft and Rotorcraft System
Identification", ch. 5, multi-input PRBS and multisine inputs):

* **start**: the hover trim of the design, level and at rest (`hphjax.model.hover`), the same start
  `hphjax.analysis.orbit.start_state` uses; the PID loop stays closed, so the identified system is
  the closed-loop vehicle from the *known* excitation to the outputs (the excitation is
  independent of the outputs; the PID torque is an internal signal, not an input).
* **inputs**: small persistently exciting signals on ``channels``: an external force
  (``fx fy fz``, N) and moment (``mx my mz``, N m) on the carrier in the world frame at its
  centre of mass, and/or the rotors' speed commands (``omega``: every driven rotor the same,
  ``omega<k>``: rotor k), as a random binary sequence (``prbs``: +-1 per hold interval, a
  seeded draw per record) or a Schroeder-phased multisine (``multisine``, interleaved
  harmonics of the record length per channel, unit peak). Amplitudes are ``amplitude``
  times the vehicle's weight W (forces), W L (moments; L the largest of the hub distances
  from the carrier origin and the rotor radii) and the nominal rotor speed (commands).
* **records**: ``records`` independent records of ``periods`` rotor periods each, all from
  the same start. With ``paired`` (the default) each record is flown twice, with the input
  u and with -u, and the identification data are the odd part of the response,
  y = (y(+u) - y(-u)) / 2: the periodic orbit, the trim's small offset from it and every
  even order of the response cancel exactly (the response is y1 u + y2 (u, u) + ... with
  y2 even in u), leaving the linear response to O(amplitude^3). That matters on an
  unstable design: the Gamera's heave is quadratic in roll and pitch, so its O(a^2) part
  grows at twice the least-stable rate and a fit of excited-minus-reference data takes it
  for the least-stable mode (dihedral -4.5 deg: 0.296 /s identified from excited minus
  reference, 0.1746 /s from the pairs, exact 0.1746 /s). Without ``paired``, one unexcited
  *reference* record (``reference``) is subtracted instead (R + 1 rollouts instead of 2 R;
  linear to O(amplitude^2)). `linearity` measures what is left. Short records keep an
  unstable vehicle's response small (growth e^{sigma P T}); several of them supply the
  Hankel columns (``sysid.n4sid`` with (R, T, k) data).
* **sampling**: the two-bladed rotors make the vehicle periodic with the blade-passage
  period T = 2 pi / (Nb Omega) (`hphjax.analysis.orbit.period_steps`). Sampled once per period at a
  fixed phase with the input held over each period, the linearised system is exactly
  time-invariant, x_{k+1} = M x_k + Gamma u_k with M the monodromy matrix (Floquet theory:
  Johnson, "Helicopter Theory", sec. 15.3.3; Bittanti & Colaneri, "Periodic Systems",
  ch. 3, the sampled/lifted LTI reformulation), so the identified z are Floquet multipliers
  mu and ln z / T the characteristic exponents, with no modulation left to alias: the
  orbit's periodic motion and its harmonics of 1/T fold onto zero frequency, which the
  reference (or detrending) removes. Different sampling phases give similar matrices
  M_phase = P M P^-1 with the same eigenvalues (`phase` picks one; the tests compare them).
  ``samples_per_period`` > 1 records q samples per period (for the phase check, or for the
  *lifted* identification, `hphjax.analysis.identification.identify_excited` step 3', where few
  periods fit in a record: Da Vinci III, T = 5 s and a growth of 12-65x per period). With
  the input held over q / hold sub-intervals, the period-to-period map from the state at
  k T, the period's inputs U_k and its q output samples Y_k is again exactly LTI (the lifted
  system, Bittanti & Colaneri sec. 6.2), so records of 3 periods suffice; an LTI fit at
  dt = T / q is not (it found spurious fast modes, correlation 0.42 over the Da Vinci's
  carrier-height study). Such a vehicle's records start on its periodic orbit (``start``).

Everything is traced data: one compile serves a grid (``vmap`` over designs and records).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING, TypedDict

import jax
import jax.numpy as jnp
import numpy as np
from jax.typing import DTypeLike

from hphjax.analysis import orbit
from hphjax.model import hover as trim_lib
from hphjax.model.design import Design
from hphjax.vehicle.checks import ensure
from hphjax.vehicle.derived import rotor_rpm
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.units import rpm_to_rad_s

if TYPE_CHECKING:
    from hphjax.model.rollout import Simulator, Trajectory

__all__ = ["CHANNELS", "OUTPUTS", "Excitation", "channel_scale", "excite",
           "input_matrix", "linearity", "signals"]

CHANNELS = ("fx", "fy", "fz", "mx", "my", "mz")
"""Carrier wrench channels (world frame); besides them ``omega`` / ``omega<k>``."""

OUTPUTS = {"vel": ("u", "v", "w"), "rates": ("p", "q", "r"), "omega": None}
"""Output groups: carrier velocity (world, m/s), body rates (rad/s), rotor speeds (rad/s)."""


@dataclasses.dataclass(frozen=True)
class Excitation:
    """A designed identification experiment (static, hashable).

    channels: input channels (`CHANNELS`, ``omega``, ``omega<k>``). signal: ``prbs`` or
    ``multisine``. amplitude: fraction of W / W L / Omega (module docstring). periods:
    rotor periods per record. records: excited records (the Hankel columns of all of them
    are used). samples_per_period: q samples per period. hold: samples an input value is
    held (default q: one value per period, what the stroboscopic model assumes). seed: of
    the signals (record r uses ``fold_in(seed, r)``). paired: fly each record with +u and
    -u and keep the odd part of the response (module docstring; 2 R rollouts). reference:
    without ``paired``, subtract an unexcited record (R + 1 rollouts). outputs: groups of
    `OUTPUTS` (velocities and rates: no pure integrators). start: ``trim`` (every record
    from the level hover trim) or ``orbit`` (from the periodic hover orbit x*,
    `hphjax.analysis.orbit.solve` started at that trim: on a strongly unstable design the trim's
    small offset from the orbit grows by e^{sigma P T} during the records, and the response
    is then linearised about a flight that has left the orbit).
    """

    channels: tuple[str, ...] = ("fz", "mx", "my", "mz")
    signal: str = "prbs"
    amplitude: float = 1e-8  # = stability --exc-amplitude: at 1e-5
    # the Gamera's heave, quadratic in roll and pitch, adds a mode at twice the growth rate
    periods: int = 30
    records: int = 4
    samples_per_period: int = 1
    hold: int | None = None
    seed: int = 0
    paired: bool = True
    reference: bool = True
    outputs: tuple[str, ...] = ("vel", "rates")
    start: str = "trim"

    @property
    def n_rollouts(self) -> int:
        """Rollouts per design: 2 R paired, R + 1 with a reference, else R."""
        return 2 * self.records if self.paired else self.records + int(self.reference)

    @property
    def hold_samples(self) -> int:
        return self.samples_per_period if self.hold is None else int(self.hold)

    def check(self, sim: Simulator | None = None) -> None:
        """One-line `ConfigError` for an option outside its range (no compute)."""
        def need(ok: bool, field: str, allowed: str) -> None:
            ensure(ok, f"excitation.{field}", getattr(self, field), allowed)

        nr = None if sim is None else sim.index.n_rotors
        omegas = {"omega"} | ({f"omega{k}" for k in range(nr)} if nr else set())
        ok = all(c in CHANNELS or c in omegas or (nr is None and c.startswith("omega"))
                 for c in self.channels)
        need(len(self.channels) >= 1 and ok and len(set(self.channels)) == len(self.channels),
             "channels", f"distinct names of {', '.join(CHANNELS)}, omega, omega<k>")
        need(self.signal in ("prbs", "multisine"), "signal", "prbs, multisine")
        need(isinstance(self.amplitude, int | float) and 0 < self.amplitude < 0.1,
             "amplitude", "a fraction in (0, 0.1)")
        need(isinstance(self.periods, int) and 2 <= self.periods <= 100_000, "periods",
             "an integer 2..100000")
        need(isinstance(self.records, int) and 1 <= self.records <= 1000, "records",
             "an integer 1..1000")
        need(isinstance(self.samples_per_period, int) and 1 <= self.samples_per_period <= 1000,
             "samples_per_period", "an integer 1..1000")
        need(self.hold is None or (isinstance(self.hold, int) and self.hold >= 1), "hold",
             "None or an integer >= 1")
        need(len(self.outputs) >= 1 and all(o in OUTPUTS for o in self.outputs), "outputs",
             ", ".join(OUTPUTS))
        need(self.start in ("trim", "orbit"), "start", "trim, orbit")

    def output_names(self, sim: Simulator | None) -> list[str]:
        names: list[str] = []
        for o in self.outputs:
            group = OUTPUTS[o]
            if group:
                names += list(group)
            elif sim is None:
                raise ValueError(f"output_names: the {o!r} outputs need the simulator (one "
                                 "per rotor)")
            else:
                names += [f"omega{k}" for k in range(sim.index.n_rotors)]
        return names

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


class ChannelScale(TypedDict):
    force: float  # N
    moment: float  # N m
    omega: np.ndarray  # (nr,) rad/s


def channel_scale(sim: Simulator) -> ChannelScale:
    """Physical size of amplitude 1 per channel kind: W (N), W L (N m), Omega (rad/s each)."""
    v = sim.vehicle
    weight = float(np.sum(sim.built.mj_model.body_mass) * v.env.g)
    arm = max([float(np.max(sim.index.radius))]
              + [math.hypot(r.position[0], r.position[1]) for r in v.rotors])
    om = np.array([rpm_to_rad_s(rotor_rpm(v, i)) for i in range(v.n_rotors)])
    return {"force": weight, "moment": weight * arm, "omega": om}


def input_matrix(sim: Simulator, exc: Excitation) -> np.ndarray:
    """(m, 6 + nr) map from unit channel signals to the rollout's excitation columns."""
    nr = sim.index.n_rotors
    sc = channel_scale(sim)
    driven = sim.index.driven_mask()
    G = np.zeros((len(exc.channels), 6 + nr))
    for c, name in enumerate(exc.channels):
        if name in CHANNELS:
            k = CHANNELS.index(name)
            G[c, k] = exc.amplitude * (sc["force"] if k < 3 else sc["moment"])
        elif name == "omega":
            G[c, 6:] = exc.amplitude * sc["omega"] * driven
        else:
            k = int(name[5:])
            G[c, 6 + k] = exc.amplitude * sc["omega"][k]
    return G


def signals(exc: Excitation, n_samples: int, dtype: DTypeLike = jnp.float64) -> jax.Array:
    """Unit input signals (records, n_samples, m): held over ``hold`` samples.

    prbs: i.i.d. +-1 per hold interval (Ljung sec. 13.3: a random binary signal, persistently
    exciting of any order). multisine: channel c gets the harmonics k = c + 1, c + 1 + m, ...
    of the record length (interleaved, so the channels are uncorrelated over a record) with
    Schroeder phases plus a seeded random phase, normalised to unit peak.
    """
    h = exc.hold_samples
    n_hold = -(-n_samples // h)
    m = len(exc.channels)
    key = jax.random.PRNGKey(exc.seed)
    keys = jax.vmap(lambda r: jax.random.fold_in(key, r))(jnp.arange(exc.records))
    if exc.signal == "prbs":
        s = jax.vmap(lambda k: jnp.where(jax.random.bernoulli(k, 0.5, (n_hold, m)), 1.0,
                                         -1.0))(keys)
    else:
        t = np.arange(n_hold)
        out = []
        for c in range(m):
            ks = np.arange(c + 1, max(c + 2, n_hold // 2), m)
            ph0 = -np.pi * ks * (ks - 1) / max(len(ks), 1)  # Schroeder phases
            nk = len(ks)
            ph = jax.vmap(lambda k, c=c, nk=nk: jax.random.uniform(
                jax.random.fold_in(k, c), (nk,), maxval=2 * np.pi))(keys)
            x = jnp.sum(jnp.cos(2 * np.pi * ks[None, None, :] * t[None, :, None] / n_hold
                                + ph0 + ph[:, None, :]), axis=-1)
            out.append(x / jnp.max(jnp.abs(x), axis=1, keepdims=True))
        s = jnp.stack(out, axis=-1)
    s = jnp.repeat(s, h, axis=1)[:, :n_samples]
    return s.astype(dtype)


def start_design(sim: Simulator, design: Design) -> Design:
    """The design at its level hover trim (attitude, velocity, rates zeroed; heading kept):
    the start of every record (`hphjax.analysis.orbit.start_state` starts there too)."""
    level = design.replace(attitude=design.attitude * jnp.array([0.0, 0.0, 1.0]),
                           velocity=jnp.zeros_like(design.velocity),
                           rates=jnp.zeros_like(design.rates))
    if sim.vehicle.initial.trim:
        return level  # `Simulator.rollout` trims it
    free = "height" if sim.index.carrier_free else "none"
    return trim_lib.trimmed_design(sim, level, trim_lib.trim(sim, level, free))


def _orbit_start(sim: Simulator, d0: Design, exc: Excitation, steps: int) -> jax.Array | None:
    """The packed start of every record: the periodic orbit x* of the level-trim design
    ``d0`` with ``exc.start == "orbit"`` (`hphjax.analysis.orbit.solve`), else None (the trim)."""
    if exc.start != "orbit":
        return None
    return orbit.solve(sim, d0, steps)[0]


def _outputs(tr: Trajectory, exc: Excitation) -> jax.Array:
    parts = {"vel": tr.vel, "rates": tr.rates, "omega": tr.omega}
    return jnp.concatenate([parts[o] for o in exc.outputs], axis=-1)


def excite(sim: Simulator, design: Design, exc: Excitation, steps: int,
           scale: float | jax.Array = 1.0,
           start: Design | None = None,
           state0: jax.Array | None = None) -> tuple[jax.Array, jax.Array]:
    """Run the designed experiment of one design (pure; jit / vmap / grad).

    Args:
      sim: the simulator. design: traced design (started at its level hover trim).
      exc: the experiment. steps: steps per rotor period (static;
        `hphjax.analysis.orbit.period_steps`).
      scale: factor on the amplitude (the linearity check runs 0.5 and 2).
      start: a design whose initial state (height, attitude, velocity, rates, rotor speeds,
        PID integrals) is used instead of the design's own trim (e.g. held fixed for a
        derivative: `hphjax.model.hover.trim`'s bisection carries no derivative).
      state0: a packed state to start every record from instead (default with
        ``exc.start == "orbit"``: `hphjax.analysis.orbit.solve`'s periodic orbit x* of the design,
        so the reference flight is periodic; from the trim it departs from the orbit at the
        growth rate, e^{sigma P T} times the trim's offset from it).

    Returns:
      u: (R, P q, m) unit input signals (the identification inputs; held, so u[k] acts
        between samples k and k + 1); y: (R, P q, l) outputs at samples 1..P q, i.e. y[k]
        at the end of the interval u[k] acts over ((y(+u) - y(-u)) / 2 with ``exc.paired``,
        else excited minus reference when ``exc.reference``), R = records, P = periods,
        q = samples_per_period. With that
        alignment the part of the response that decays within one interval (the rotor-speed
        and inflow modes, |mu| ~ 1e-4 per period) is a direct feedthrough D u[k] instead of
        m near-zero states: the identified order is that of the slow modes.
    """
    q = exc.samples_per_period
    if steps % q:
        raise ConfigError(f"excitation.samples_per_period={q} does not divide the period's "
                          f"{steps} steps")
    every = steps // q
    n = exc.periods * q
    dtype = design.height.dtype
    u = signals(exc, n, dtype)  # (R, n, m)
    G = jnp.asarray(input_matrix(sim, exc), dtype) * scale
    e = u @ G  # (R, n, 6 + nr)
    R = e.shape[0]
    if exc.paired:
        e = jnp.concatenate([e, -e])  # each record with +u and -u
    elif exc.reference:
        e = jnp.concatenate([jnp.zeros_like(e[:1]), e])
    if start is None:
        d0 = start_design(sim, design)
        if state0 is None:
            state0 = _orbit_start(sim, d0, exc, steps)
    else:
        d0 = design.replace(height=start.height, attitude=start.attitude,
                            velocity=start.velocity, rates=start.rates, omega0=start.omega0,
                            pid_integral0=start.pid_integral0)
    trs = jax.vmap(lambda ex: sim.rollout(d0, n_steps=n * every, sample_every=every,
                                          excitation=ex, state0=state0))(e)
    y = _outputs(trs, exc)[:, 1:n + 1]
    finite = jnp.all(trs.finite)
    if exc.paired:
        y = 0.5 * (y[:R] - y[R:])  # the odd part: even orders (the orbit too) cancel
    elif exc.reference:
        y = y[1:] - y[:1]
    y = jnp.where(finite, y, jnp.nan)
    return u, y


def linearity(sim: Simulator, design: Design, exc: Excitation, steps: int) -> dict[str, jax.Array]:
    """Response at half and double amplitude vs the nominal one (pure).

    Returns ``half`` and ``double``: () max over records and samples of
    |y(s a) / s - y(a)| / max |y(a)| for s = 0.5, 2 (0 for an exactly linear response; the
    stated tolerance is 1e-2).
    """
    scales = jnp.asarray([1.0, 0.5, 2.0], design.height.dtype)
    x0 = _orbit_start(sim, start_design(sim, design), exc, steps)  # one solve for all three
    ys = jax.vmap(lambda s: excite(sim, design, exc, steps, s, state0=x0)[1])(scales)
    ref = jnp.max(jnp.abs(ys[0]))
    return {name: jnp.max(jnp.abs(ys[k] / scales[k] - ys[0])) / ref
            for k, name in ((1, "half"), (2, "double"))}
