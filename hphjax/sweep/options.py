"""The per-cell analysis options of a sweep (`Analysis`, part of the manifest), their range
checks (`check_analysis`) and the one ``path=value`` parser that fills them (`with_values`).

The options nest as the analysis does: the thesis's identification from the free response
(`Analysis`'s own fields), the exact Floquet analysis of the hover orbit
(``floquet=FloquetOptions(...)``, None: off), and a designed excitation with its
identification (``excitation=Excitation(...)``, None: off; ``identify=IdentifyOptions(...)``).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from hphjax.analysis.excitation import OUTPUTS, Excitation
from hphjax.analysis.identification import IdentifyOptions, lifted_inputs, min_record_samples
from hphjax.analysis.orbit import NEUTRAL_TOL, ORBIT_TOL
from hphjax.vehicle.assignments import parse_like, split_assignment
from hphjax.vehicle.checks import ensure
from hphjax.vehicle.config import MAX_PERIOD_STEPS
from hphjax.vehicle.errors import ConfigError

if TYPE_CHECKING:
    from hphjax.vehicle.schema import Vehicle


@dataclasses.dataclass(frozen=True)
class FloquetOptions:
    """The exact Floquet multipliers of each cell's hover orbit (`hphjax.analysis.orbit.floquet`,
    the one orbit solver): each cell's orbit starts from its hover trim (the multipliers
    belong to the orbit, not to the initial condition).

    settle: s simulated before Newton (0, the default: Newton from the trim; > 0: the
      thesis's way, a settle from the design's initial state at rest, started at
      ``start_height``).
    newton: the most Newton iterations.
    start_height: m, carrier height a settle starts from (None: the design's; a fixed
      carrier, the test stand, always keeps its height).
    steps: steps per period (None: `hphjax.analysis.orbit.period_steps`).
    residual_tol: orbit residual above which the cell's verdict is "no-trim".
    neutral_tol: multipliers within this of |mu| = 1 count as neutral.
    """

    settle: float = 0.0
    newton: int = 8
    start_height: float | None = 2.0
    steps: int | None = None
    residual_tol: float = ORBIT_TOL
    neutral_tol: float = NEUTRAL_TOL


_SECTIONS: dict[str, type] = {"floquet": FloquetOptions, "excitation": Excitation,
                              "identify": IdentifyOptions}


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
    id_repeats, id_noise: identify each cell's data again ``id_repeats`` times with the
      data multiplied by (1 + id_noise * N(0, 1)) (fixed draws): ``rho_id_repeats`` and
      ``rho_id_spread`` (max - min, the original included) measure how much of the
      identified spectral radius is round-off.
    floquet: also the exact Floquet multipliers of the hover orbit (`FloquetOptions`;
      None: not computed).
    excitation: also identify each cell from a designed excitation
      (`hphjax.analysis.excitation.Excitation`, from the cell's level hover trim; None: not
      run). The thesis's free-response identification above stays, side by side: fields
      ``*_xid`` (`hphjax.analysis.identification.identify_excited`) and the records
      ``exc_u``, ``exc_y``; with ``floquet`` also ``s_xid_match``, the nearest exact
      exponent to each identified one.
    identify: the options of that identification (`IdentifyOptions`); its samples per
      period and hold are the experiment's (`identify_options`).
    """

    order: int = 3
    t_start: float = 5.0
    t_stop: float | None = None
    tail: float = 0.1
    box_half_width: float = 5.0
    runaway_speed: float = 50.0
    runaway_rate: float = 10.0
    thumb_samples: int = 100
    id_repeats: int = 0
    id_noise: float = 1e-12
    floquet: FloquetOptions | None = None
    excitation: Excitation | None = None
    identify: IdentifyOptions = IdentifyOptions()

    def __post_init__(self) -> None:
        for name, kind in _SECTIONS.items():
            x = getattr(self, name)
            if not (isinstance(x, kind) or (x is None and name != "identify")):
                none = "" if name == "identify" else " or None (off)"
                raise ConfigError(f"{name}={x!r} is invalid: allowed "
                                  f"{_article(kind.__name__)}{none}, "
                                  f"e.g. {name}={kind.__name__}()")

    def to_dict(self) -> dict:
        """The options as plain JSON values, sections nested (None: off)."""
        d: dict[str, Any] = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                             if f.name not in _SECTIONS}
        for name in _SECTIONS:
            x = getattr(self, name)
            d[name] = None if x is None else {
                k: list(v) if isinstance(v, tuple) else v
                for k, v in dataclasses.asdict(x).items()}
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Analysis:
        """The options of `to_dict`'s form, or of the flat form of stores written before the
        options nested (``floquet_*``, ``excite``, ``exc_*``, ``xid_*``, ``neutral_tol``)."""
        d = dict(d)
        if "excite" in d or isinstance(d.get("floquet"), bool):
            d = _nest_flat(d)
        kw: dict[str, Any] = {k: v for k, v in d.items() if k not in _SECTIONS}
        for name, kind in _SECTIONS.items():
            x = d.get(name)
            if x is not None:
                kw[name] = kind(**{k: tuple(v) if isinstance(v, list) else v
                                   for k, v in x.items()})
        return cls(**kw)

    def identify_options(self) -> IdentifyOptions:
        """``identify`` with the experiment's samples per period and hold (what
        `hphjax.analysis.identification.identify_excited` of the records needs)."""
        exc = self.excitation or Excitation()
        return dataclasses.replace(self.identify, samples_per_period=exc.samples_per_period,
                                   hold=exc.hold)

    def with_values(self, values: Mapping[str, Any] | Iterable[str]) -> Analysis:
        """These options with ``values`` set: ``{"floquet.newton": 4, "order": 5}`` or
        ``"path=value"`` strings (``"excitation.channels=mx,my"``, ``"t_stop=none"``), each
        text value read as its field's type.

        A path into a section that is off turns it on with its defaults first; a section's
        own path with ``true`` / ``false`` (``"floquet=true"``) turns it on / off.
        `ConfigError` naming the path for an unknown path or a value of the wrong type
        (ranges: `check_analysis`)."""
        items = values.items() if isinstance(values, Mapping) else \
            [split_assignment(s, "analysis option", "path=value, e.g. floquet.newton=4")
             for s in values]
        new: dict[str, Any] = {}
        for path, value in items:
            head, dot, name = path.partition(".")
            if head in _SECTIONS and not dot and head != "identify":  # on / off
                on = _read(path, value, bool)
                if not isinstance(on, bool):
                    raise ConfigError(f"{path}={value!r} is invalid: allowed true | false")
                cur = new.get(head, getattr(self, head))
                new[head] = (cur or _SECTIONS[head]()) if on else None
                continue
            if dot:
                kind = _SECTIONS.get(head)
            else:
                kind, name = (None if head in _SECTIONS else Analysis), head
            if kind is None or name not in {f.name for f in dataclasses.fields(kind)}:
                raise ConfigError(f"analysis option {path!r} is unknown: allowed "
                                  f"{', '.join(option_paths())}")
            typed = _read(path, value, _hint(kind, name))
            if dot:
                cur = new.get(head, getattr(self, head)) or _SECTIONS[head]()
                new[head] = dataclasses.replace(cur, **{name: typed})
            else:
                new[name] = typed
        return dataclasses.replace(self, **new)


def _article(word: str) -> str:
    return f"{'an' if word[0].lower() in 'aeiou' else 'a'} {word}"


def option_paths() -> list[str]:
    """Every path `Analysis.with_values` accepts (``order``, ``floquet.newton``, ...)."""
    out = [f.name for f in dataclasses.fields(Analysis) if f.name not in _SECTIONS]
    for head, kind in _SECTIONS.items():
        out += [f"{head}.{f.name}" for f in dataclasses.fields(kind)]
    return out


def _hint(kind: type, name: str) -> Any:
    return typing.get_type_hints(kind)[name]


def _read(path: str, value: Any, hint: Any) -> Any:
    """``value`` as the type ``hint`` (text parsed with `parse_like`; ``none`` / ``null``
    for an optional field); a typed value is returned as it is."""
    if not isinstance(value, str):
        return value
    args = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    if type(None) in args and value.strip().lower() in ("none", "null"):
        return None
    kind = next(a for a in args if a is not type(None))
    like = {bool: False, int: 0, float: 0.0, str: ""}.get(kind, ())
    if typing.get_origin(kind) is tuple:
        like = ()
    return parse_like(path, value.strip() if kind is not str else value, like)


# the flat names of stores written before the options nested -> (section, field)
_FLAT = {"floquet_settle": ("floquet", "settle"), "floquet_newton": ("floquet", "newton"),
         "floquet_start_height": ("floquet", "start_height"),
         "floquet_steps": ("floquet", "steps"),
         "floquet_residual_tol": ("floquet", "residual_tol"),
         "neutral_tol": ("floquet", "neutral_tol"),
         **{f"exc_{f.name}": ("excitation", f.name) for f in dataclasses.fields(Excitation)},
         **{f"xid_{f.name}": ("identify", f.name) for f in dataclasses.fields(IdentifyOptions)}}


def _nest_flat(d: dict) -> dict:
    """A flat options dict (``floquet`` / ``excite`` flags, ``exc_*`` fields) -> nested."""
    on = {"floquet": bool(d.pop("floquet", False)), "excitation": bool(d.pop("excite", False)),
          "identify": True}
    sec: dict[str, dict] = {"floquet": {}, "excitation": {}, "identify": {}}
    for k in list(d):
        if k in _FLAT:
            head, name = _FLAT[k]
            sec[head][name] = d.pop(k)
    for head, vals in sec.items():
        d[head] = vals if on[head] else None
    return d


def _is_int(x: object) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


def _is_num(x: object) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool)


def check_analysis(a: Analysis, v: Vehicle | None = None) -> None:
    """One-line `ConfigError` for an option outside its range, named by its path
    (``order``, ``floquet.newton``, ``excitation.periods``, ``identify.max_order``; no JAX,
    no compute).

    With the vehicle ``v``, the identification window must also start before the end of
    the simulation, and the Floquet start height lie above the ground. A section is checked
    when it is on. `hphjax.sweep.validate` runs this check with the grid's.
    """
    def need(ok: bool, field: str, allowed: str) -> None:
        head, _, name = field.partition(".")
        obj = getattr(a, head) if name else a
        ensure(ok, field, getattr(obj, name or field), allowed)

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
    if a.excitation is not None:
        _check_excited(a, need, v)
    if a.floquet is not None:
        _check_floquet(a, need, v)


def _check_excited(a: Analysis, need: Any, v: Vehicle | None) -> None:
    exc, idf = a.excitation, a.identify
    assert exc is not None
    exc.check()
    q, m = exc.samples_per_period, len(exc.channels)
    need(idf.samples_per_period in (IdentifyOptions.samples_per_period, q),
         "identify.samples_per_period",
         f"the experiment's excitation.samples_per_period={q} (it is taken from there)")
    need(idf.hold is None or idf.hold == exc.hold, "identify.hold",
         f"None or the experiment's excitation.hold={exc.hold!r} (it is taken from there)")
    need(_is_int(idf.max_order) and 1 <= idf.max_order <= 40, "identify.max_order",
         "an integer 1..40")
    need(idf.block_rows is None or (_is_int(idf.block_rows) and idf.block_rows >= 2),
         "identify.block_rows", "None or an integer >= 2")
    need(_is_num(idf.cv_tol) and 0 <= idf.cv_tol <= 10, "identify.cv_tol", "0..10")
    need(_is_num(idf.cv_floor) and 0 <= idf.cv_floor <= 1, "identify.cv_floor", "0..1")
    need(_is_num(idf.noise) and 0 <= idf.noise <= 1, "identify.noise", "a fraction 0..1")
    need(_is_int(idf.phase) and 0 <= idf.phase < q, "identify.phase",
         "an integer 0..excitation.samples_per_period-1")
    need(exc.records >= 2, "excitation.records", "an integer >= 2 (held-out records)")
    l = 0  # outputs per sample: a rotor-speed output is one per rotor of the vehicle
    for o in exc.outputs:
        group = OUTPUTS[o]
        if group is not None:
            l += len(group)
        elif v is None:
            return  # the record-length checks wait for the vehicle (`make_evaluator`)
        else:
            l += v.n_rotors
    opts = a.identify_options()
    if idf.lifted:
        need(q % opts.hold_samples == 0, "excitation.hold",
             f"a divisor of excitation.samples_per_period={q} with identify.lifted")
        need(exc.periods >= 3, "excitation.periods", ">= 3 with identify.lifted")
        mL = lifted_inputs(opts, m)
        need(exc.records >= mL + 1, "excitation.records",
             f">= (samples per period / hold) x channels + 1 = {mL + 1} with identify.lifted")
        top = min(q * l, (exc.periods - 2) * mL) - 1
        need(idf.max_order <= top, "identify.max_order",
             f"<= min(samples per period x outputs, (periods - 2) x lifted inputs) - 1 "
             f"= {top} with identify.lifted")
    else:
        per = 1 if (q == 1 or idf.stroboscopic) else q  # samples per period kept
        s_min = min_record_samples(exc.records, m, l, opts)
        need(exc.periods * per >= s_min, "excitation.periods",
             f">= {-(-s_min // per)} with excitation.records={exc.records}, {m} channels and "
             f"identify.max_order={idf.max_order} (the N4SID's Hankel columns)")


def _check_floquet(a: Analysis, need: Any, v: Vehicle | None) -> None:
    fo = a.floquet
    assert fo is not None
    need(_is_num(fo.settle) and 0 <= fo.settle <= 1e4, "floquet.settle", "0..10000 s")
    need(_is_int(fo.newton) and 0 <= fo.newton <= 100, "floquet.newton", "an integer 0..100")
    need(fo.steps is None or (_is_int(fo.steps) and 1 <= fo.steps <= MAX_PERIOD_STEPS),
         "floquet.steps", f"None or an integer 1..{MAX_PERIOD_STEPS} "
         "(`hphjax.vehicle.config.MAX_PERIOD_STEPS`)")
    need(_is_num(fo.residual_tol) and 0 < fo.residual_tol < math.inf,
         "floquet.residual_tol", "a finite tolerance > 0")
    need(_is_num(fo.neutral_tol) and 0 <= fo.neutral_tol < 1, "floquet.neutral_tol", "[0, 1)")
    h0, lo = fo.start_height, -math.inf if v is None else v.env.ground_z
    need(h0 is None or (_is_num(h0) and lo < h0 <= 1000.0), "floquet.start_height",
         ("a finite height <= 1000 m" if v is None else f"({lo:g}, 1000] m")
         + " (above the ground plane), or None (the design's height)")
