"""The per-cell analysis options of a sweep (`Analysis`, part of the manifest) and their
range checks (`check_analysis`)."""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

import numpy as np

from hphjax.analysis.excitation import Excitation
from hphjax.analysis.identification import IdentifyOptions, lifted_inputs, min_record_samples
from hphjax.vehicle.checks import ensure
from hphjax.vehicle.config import MAX_PERIOD_STEPS

if TYPE_CHECKING:
    from hphjax.vehicle.schema import Vehicle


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
    floquet: also the exact Floquet multipliers of the hover orbit (`hphjax.analysis.orbit.floquet`,
      the one orbit solver): each cell's orbit starts from its hover trim (the multipliers
      belong to the orbit, not to the initial condition).
    floquet_settle: s simulated before Newton (0, the default: Newton from the trim; > 0:
      the thesis's way, a settle from the design's initial state at rest, started at
      ``floquet_start_height``); floquet_newton: the most Newton iterations;
    floquet_start_height: m, carrier height a settle starts from (None: the design's; a
      fixed carrier, the test stand, always keeps its height);
    floquet_steps: steps per period (None: `hphjax.analysis.orbit.period_steps`);
    floquet_residual_tol: orbit residual above which the cell's verdict is "no-trim".
    id_repeats, id_noise: identify each cell's data again ``id_repeats`` times with the
      data multiplied by (1 + id_noise * N(0, 1)) (fixed draws): ``rho_id_repeats`` and
      ``rho_id_spread`` (max - min, the original included) measure how much of the
      identified spectral radius is round-off.
    excite: also identify each cell from a designed excitation (`hphjax.analysis.excitation`, from
      the cell's level hover trim; the thesis's free-response identification above stays,
      side by side): fields ``*_xid`` (`hphjax.analysis.identification.identify_excited`) and the
      records ``exc_u``, ``exc_y``; with ``floquet`` also ``s_xid_match``, the nearest exact
      exponent to each identified one. exc_channels, exc_signal, exc_amplitude,
      exc_periods, exc_records, exc_samples_per_period, exc_hold, exc_seed, exc_paired,
      exc_start: the `Excitation` (paired: +u / -u records, the odd part of the response;
      start: from the trim or the periodic orbit); xid_max_order, xid_cv_tol, xid_noise,
      xid_phase, xid_stroboscopic, xid_lifted (the lifted period-to-period system): the
      `IdentifyOptions`.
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
    floquet_settle: float = 0.0
    floquet_newton: int = 8
    floquet_start_height: float | None = 2.0
    floquet_steps: int | None = None
    floquet_residual_tol: float = 1e-6
    neutral_tol: float = 1e-6
    id_repeats: int = 0
    id_noise: float = 1e-12
    excite: bool = False
    exc_channels: tuple[str, ...] = ("fz", "mx", "my", "mz")
    exc_signal: str = "prbs"
    exc_amplitude: float = 1e-8
    exc_periods: int = 30
    exc_records: int = 4
    exc_samples_per_period: int = 1
    exc_hold: int | None = None
    exc_seed: int = 0
    exc_paired: bool = True
    exc_start: str = "trim"
    xid_max_order: int = 12
    xid_cv_tol: float = 0.05
    xid_noise: float = 0.0
    xid_phase: int = 0
    xid_stroboscopic: bool = True
    xid_lifted: bool = False

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["exc_channels"] = list(self.exc_channels)
        return d

    def excitation(self) -> Excitation:
        """The designed experiment (`hphjax.analysis.excitation.Excitation`) of these options."""
        return Excitation(channels=tuple(self.exc_channels), signal=self.exc_signal,
                          amplitude=float(self.exc_amplitude), periods=int(self.exc_periods),
                          records=int(self.exc_records),
                          samples_per_period=int(self.exc_samples_per_period),
                          hold=None if self.exc_hold is None else int(self.exc_hold),
                          seed=int(self.exc_seed), paired=bool(self.exc_paired),
                          start=str(self.exc_start))

    def identify_options(self) -> IdentifyOptions:
        """`hphjax.analysis.identification.IdentifyOptions` of these options."""
        return IdentifyOptions(max_order=int(self.xid_max_order), cv_tol=float(self.xid_cv_tol),
                               noise=float(self.xid_noise),
                               samples_per_period=int(self.exc_samples_per_period),
                               phase=int(self.xid_phase),
                               stroboscopic=bool(self.xid_stroboscopic),
                               lifted=bool(self.xid_lifted),
                               hold=None if self.exc_hold is None else int(self.exc_hold))


def _is_int(x: object) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_num(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def check_analysis(a: Analysis, v: Vehicle | None = None) -> None:
    """One-line `ConfigError` for an option outside its range (no JAX, no compute).

    With the vehicle ``v``, the identification window must also start before the end of
    the simulation. The Floquet options are checked when ``a.floquet`` is on (and the
    start height, against the ground, by `hphjax.sweep.validate`).
    """
    def need(ok: bool, field: str, allowed: str) -> None:
        ensure(ok, field, getattr(a, field), allowed)

    need(_is_int(a.order) and 1 <= a.order <= 20, "order", "an integer 1..20")
    need(_is_num(a.t_start) and math.isfinite(a.t_start) and a.t_start >= 0, "t_start",
         "a finite time >= 0 s")
    if v is not None:
        need(a.t_start < v.sim.duration, "t_start", f"< sim.duration={v.sim.duration:g} s")
    need(a.t_stop is None or (_is_num(a.t_stop) and math.isfinite(a.t_stop)
                              and a.t_stop > a.t_start), "t_stop",
         f"None or a finite time > t_start={a.t_start!r} s")
    need(_is_num(a.tail) and 0 < a.tail <= 1, "tail", "a fraction in (0, 1]")
    for f in ("box_half_width", "runaway_speed", "runaway_rate"):
        x = getattr(a, f)
        need(_is_num(x) and 0 < x < math.inf, f, "a finite value > 0")  # NaN fails too
    need(_is_int(a.thumb_samples) and 0 <= a.thumb_samples <= 10_000, "thumb_samples",
         "an integer 0..10000")
    need(_is_int(a.id_repeats) and 0 <= a.id_repeats <= 1000, "id_repeats",
         "an integer 0..1000")
    need(_is_num(a.id_noise) and 0 <= a.id_noise <= 1, "id_noise", "a fraction in [0, 1]")
    if a.excite:
        a.excitation().check()
        need(_is_int(a.xid_max_order) and 1 <= a.xid_max_order <= 40, "xid_max_order",
             "an integer 1..40")
        need(_is_num(a.xid_cv_tol) and 0 <= a.xid_cv_tol <= 10, "xid_cv_tol", "0..10")
        need(_is_num(a.xid_noise) and 0 <= a.xid_noise <= 1, "xid_noise", "a fraction 0..1")
        need(_is_int(a.xid_phase) and 0 <= a.xid_phase < a.exc_samples_per_period,
             "xid_phase", "an integer 0..exc_samples_per_period-1")
        need(a.exc_records >= 2, "exc_records", "an integer >= 2 (held-out records)")
        q, m = a.exc_samples_per_period, len(a.exc_channels)
        l = len(a.excitation().output_names(None))
        opts = a.identify_options()
        if a.xid_lifted:
            need(q % opts.hold_samples == 0, "exc_hold",
                 f"a divisor of exc_samples_per_period={q} with xid_lifted")
            need(a.exc_periods >= 3, "exc_periods", ">= 3 with xid_lifted")
            mL = lifted_inputs(opts, m)
            need(a.exc_records >= mL + 1, "exc_records",
                 f">= (samples per period / hold) x channels + 1 = {mL + 1} with xid_lifted")
            top = min(q * l, (a.exc_periods - 2) * mL) - 1
            need(a.xid_max_order <= top, "xid_max_order",
                 f"<= min(samples per period x outputs, (periods - 2) x lifted inputs) - 1 "
                 f"= {top} with xid_lifted")
        else:
            per = 1 if (q == 1 or a.xid_stroboscopic) else q  # samples per period kept
            s_min = min_record_samples(a.exc_records, m, l, opts)
            need(a.exc_periods * per >= s_min, "exc_periods",
                 f">= {-(-s_min // per)} with exc_records={a.exc_records}, {m} channels and "
                 f"xid_max_order={a.xid_max_order} (the N4SID's Hankel columns)")
    if not a.floquet:
        return
    need(_is_num(a.floquet_settle) and 0 <= a.floquet_settle <= 1e4, "floquet_settle",
         "0..10000 s")
    need(_is_int(a.floquet_newton) and 0 <= a.floquet_newton <= 100, "floquet_newton",
         "an integer 0..100")
    need(a.floquet_steps is None or (_is_int(a.floquet_steps)
                                     and 1 <= a.floquet_steps <= MAX_PERIOD_STEPS),
         "floquet_steps", f"None or an integer 1..{MAX_PERIOD_STEPS} "
         "(`hphjax.vehicle.config.MAX_PERIOD_STEPS`)")
    need(_is_num(a.floquet_residual_tol) and 0 < a.floquet_residual_tol < math.inf,
         "floquet_residual_tol", "a finite tolerance > 0")
    need(_is_num(a.neutral_tol) and 0 <= a.neutral_tol < 1, "neutral_tol", "[0, 1)")
