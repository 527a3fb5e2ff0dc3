"""Exact linearisation for reports: the Floquet analysis of `hphjax.analysis.orbit` as numpy.

The orbit solver, the tangent coordinates and the multipliers live in `hphjax.analysis.orbit` (the
one home). This module gives the eager, host-side view the ``stability`` command prints: a
`Floquet` record of numpy arrays with names, a mode table and a verdict string.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from hphjax.analysis import orbit, stability
from hphjax.analysis.verdicts import VERDICTS, floquet_code
from hphjax.model.design import Design
from hphjax.model.rollout import Simulator


@dataclasses.dataclass(frozen=True)
class Floquet:
    """Result of `floquet` (numpy).

    multipliers: (n_red,) complex Floquet multipliers, largest |mu| first.
    exponents: (n_red,) complex, log(mu) / period, 1/s.
    period: s. steps: steps per period. monodromy: (n, n) full tangent-space matrix (the
    reduced one is its [keep, keep] block, keep = ~neutral_mask).
    reduced_names / neutral_names: labels of the kept and removed tangent directions.
    residual: |Phi^N(x*) (-) x*| of the orbit (reduced tangent norm). stable: all |mu| < 1.
    verdict: stable | neutral | unstable, or no-trim when no periodic orbit was found.
    iterations: Newton iterations from the start state.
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
    iterations: int = 0
    hover_z: float = float("nan")
    power: float = float("nan")

    def table(self) -> list[dict]:
        """The mode table of the multipliers (`hphjax.analysis.stability.mode_table`, z = mu
        per period)."""
        return stability.mode_table(self.multipliers, self.period)


def verdict(mu: np.ndarray, neutral_tol: float = orbit.NEUTRAL_TOL) -> str:
    """``unstable`` if any |mu| > 1 + tol, ``stable`` if all |mu| < 1 - tol, else ``neutral``.

    Multipliers within ``tol`` of the unit circle are neutral: with rigid rotors and the COM
    in the hub plane (the Gamera baseline) nothing restores the attitude, so roll and pitch
    (with the matching steady drift) are exactly neutral directions, |mu| = 1 to round-off.
    """
    return VERDICTS[int(floquet_code(np.max(np.abs(mu)), neutral_tol))]


def floquet(sim: Simulator, design: Design | None = None, *, start: str = "trim",
            settle_time: float = 0.0, max_iter: int = 8, steps: int | None = None,
            neutral_tol: float = orbit.NEUTRAL_TOL,
            orbit_tol: float = orbit.ORBIT_TOL) -> Floquet:
    """`hphjax.analysis.orbit.floquet` of one design, run (jit) and returned as numpy.

    ``start``: ``trim`` (default) or ``initial`` (the design's own initial state, e.g. the
    thesis's start from rest, then ``settle_time`` seconds before Newton).
    """
    design = sim.default_design() if design is None else design
    steps = orbit.period_steps(sim, design) if steps is None else int(steps)
    settle = int(round(settle_time / (steps * sim.dt))) if settle_time else 0
    fn = jax.jit(lambda d: orbit.floquet(sim, d, steps=steps, start=start,
                                         settle_periods=settle, max_iter=max_iter,
                                         neutral_tol=neutral_tol, orbit_tol=orbit_tol))
    r = jax.device_get(fn(design))
    mu = np.asarray(r.multipliers)
    kept, neutral = orbit.names_reduced(sim)
    return Floquet(multipliers=mu, exponents=np.log(mu.astype(complex)) / r.period,
                   period=r.period, steps=steps, monodromy=np.asarray(r.monodromy_full),
                   reduced_names=kept, neutral_names=neutral, residual=float(r.residual),
                   stable=bool(np.all(np.abs(mu) < 1.0)),
                   orbit_state=np.asarray(r.orbit_state),
                   verdict=orbit.VERDICTS[int(r.verdict)], iterations=int(r.iterations),
                   hover_z=float(r.hover_z), power=float(r.power))
