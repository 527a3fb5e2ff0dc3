"""Human-readable text of every command's result (what ``hphjax CMD`` prints without ``--json``).

One home for the text output: `render(command, result)` turns the dict a command returns (the
same dict ``--json`` prints) into aligned tables: verdicts, eigenvalues / multipliers with
|.|, frequency, damping and time to double or half, figures of merit with units, files
written. Pure Python + numpy (no jax, no matplotlib).
"""

from __future__ import annotations

import math
import tomllib
from importlib import resources
from typing import Any

from hphjax.analysis.verdicts import (
    DIVERGED,
    FLOQUET_VERDICT,
    LEFT_BOX,
    NOT_IDENTIFIED,
    OK,
    STATUS,
)

#: multipliers / eigenvalues with |z| below this are numerically zero (the neutral and PID
#: directions give |mu| ~ 1e-17): tables and figures leave them out and say how many
MU_FLOOR = 1e-8

# key -> (label, unit) for figures of merit (simulate, stability's summary, performance, ...)
_LABELS: dict[str, tuple[str, str]] = {
    "duration_s": ("duration", "s"), "finite": ("finite (no NaN)", ""),
    "final_height_m": ("final height", "m"), "steady_height_m": ("steady height (last 10 %)", "m"),
    "min_height_m": ("min height", "m"), "max_height_m": ("max height", "m"),
    "final_climb_rate_m_s": ("final climb rate", "m/s"),
    "peak_torque_Nm": ("peak drive torque", "N m"),
    "steady_torque_Nm": ("steady torque per rotor", "N m"),
    "torque_settle_time_s": ("torque within 2 % of steady from", "s"),
    "rotor_steady_thrust_N": ("steady thrust per rotor", "N"),
    "steady_thrust_N": ("total steady thrust", "N"),
    "steady_power_W": ("total steady shaft power", "W"),
    "rotor_steady_rpm": ("steady speed per rotor", "RPM"),
    "steady_rpm": ("steady speed, mean of the rotors", "RPM"),
    "max_drift_m": ("max horizontal drift", "m"), "final_drift_m": ("final drift", "m"),
    "final_speed_m_s": ("final speed", "m/s"),
    "max_attitude_deg": ("max |roll| or |pitch|", "deg"),
    "max_roll_deg": ("max |roll|", "deg"), "max_pitch_deg": ("max |pitch|", "deg"),
    "max_rate_rad_s": ("max |body rate|", "rad/s"),
    "compile_s": ("compile time", "s"), "run_s": ("run time", "s"),
    # performance
    "rotor": ("rotor", ""), "rpm": ("speed", "RPM"), "pitch_deg": ("mean pitch", "deg"),
    "height_ratio": ("hub height / R", ""), "inflow": ("inflow model", ""),
    "elements_per_blade": ("elements per blade", ""), "thrust_N": ("thrust", "N"),
    "torque_Nm": ("torque", "N m"), "power_W": ("shaft power", "W"), "CT": ("CT", ""),
    "CP": ("CP", ""), "figure_of_merit": ("figure of merit (vs OGE ideal power)", ""),
    "ideal_power_W": ("ideal (momentum) power, OGE", "W"),
    "tip_reynolds": ("tip Reynolds number", ""),
    "kG_hub": ("ground-effect factor kG at the hub", ""),
    "stalled_elements": ("stalled elements", ""),
    "hub_height_m": ("hub height above the ground", "m"),
    "ground_effect": ("ground-effect model", ""), "regime": ("regime", ""),
    "ideal_power_ige_W": ("ideal power IGE (kG x OGE ideal)", "W"),
    "figure_of_merit_ige_ideal": ("figure of merit (vs IGE ideal power)", ""),
    "figure_of_merit_note": ("figure of merit, note", ""),
    # the same rotor with the ground removed (kG = 1)
    "thrust_oge_N": ("thrust, OGE", "N"), "torque_oge_Nm": ("torque, OGE", "N m"),
    "power_oge_W": ("shaft power, OGE", "W"), "CT_oge": ("CT, OGE", ""),
    "CP_oge": ("CP, OGE", ""), "figure_of_merit_oge": ("figure of merit, OGE", ""),
    # tune / sensitivity / sweep
    "seconds": ("time", "s"), "total_s": ("total time", "s"),
    "spectral_radius": ("spectral radius", ""),
}


# --------------------------------------------------------------------------- helpers


def _num(x: Any, digits: int = 6) -> str:
    if isinstance(x, bool) or x is None:
        return str(x)
    if isinstance(x, dict) and set(x) >= {"re", "im"}:
        x = complex(x["re"], x["im"])
    if isinstance(x, complex):
        return f"{x.real:.{digits}g}{x.imag:+.{digits}g}j" if x.imag else f"{x.real:.{digits}g}"
    if isinstance(x, float):
        return f"{x:.{digits}g}" if math.isfinite(x) else str(x)
    if isinstance(x, int):
        return str(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_num(v, min(digits, 5)) for v in x) + "]"
    if hasattr(x, "item"):  # numpy scalar
        return _num(x.item(), digits)
    return str(x)


def _c(x: Any) -> complex:
    if isinstance(x, dict):
        return complex(x["re"], x["im"])
    return complex(x)


def table(rows: list[list[str]], head: list[str], indent: str = "  ") -> str:
    """An aligned plain-text table (columns left-aligned, two spaces apart)."""
    cols = [head, *rows]
    w = [max(len(r[j]) for r in cols) for j in range(len(head))]
    fmt = indent + "  ".join(f"{{:<{n}}}" for n in w)
    out = [fmt.format(*head).rstrip(), indent + "  ".join("-" * n for n in w)]
    out += [fmt.format(*r).rstrip() for r in rows]
    return "\n".join(out)


def key_values(d: dict, skip: tuple[str, ...] = ()) -> str:
    """``label: value unit`` lines, labels aligned; unknown keys printed as they are."""
    items = []
    for k, v in d.items():
        if k in skip or k == "mjcf" or isinstance(v, dict) and k not in _LABELS:
            continue
        label, unit = _LABELS.get(k, (k.replace("_", " "), ""))
        items.append((label, f"{_num(v)} {unit}".rstrip()))
    if not items:
        return ""
    w = max(len(a) for a, _ in items)
    return "\n".join(f"  {a:<{w}}  {b}" for a, b in items)


def _files(res: dict, key: str = "files") -> str:
    fs = res.get(key) or []
    return ("files:\n" + "\n".join(f"  {f}" for f in fs)) if fs else ""


def _time_to(s_real: float) -> str:
    if not math.isfinite(s_real) or s_real == 0:
        return "-"
    t = math.log(2) / abs(s_real)
    return f"{'doubles' if s_real > 0 else 'halves'} in {t:.3g} s"


# --------------------------------------------------------------------------- commands


def _mode_cells(m: dict, abs_fmt: str) -> list[str]:
    """|z|, z, Re s, frequency, damping, time to double/half of one
    `hphjax.analysis.stability.mode_table` row ("-": an undefined damping ratio)."""
    z, s = _c(m["z"]), _c(m["s"])
    return [format(m["abs_z"], abs_fmt), _num(z, 5) + (" (pair)" if m.get("pair") else ""),
            f"{s.real:+.4f}", f"{abs(s.imag) / (2 * math.pi):.4f}",
            "-" if not math.isfinite(m["damping_ratio"]) else f"{m['damping_ratio']:.3f}",
            _time_to(s.real)]


def stability(res: dict) -> str:
    """Verdicts and mode tables of ``hphjax stability``."""
    dt = res.get("sample_dt_s")
    win = res.get("window_s", ["?", "?"])
    ident = res["identified"]
    out = [f"{res.get('vehicle', '')}: stability (identification window {win[0]}-{win[1]} s, "
           f"sample {dt} s)", ""]
    out.append(f"identified (N4SID, order {res.get('order')}): {ident['verdict'].upper()}, "
               f"max |z| = {ident['spectral_radius']:.5f} per {dt} s sample")
    rows = [[str(i), *_mode_cells(m, ".5f"), str(m.get("dominant_output", ""))]
            for i, m in enumerate(ident.get("modes", []), 1)]
    if rows:
        out.append(table(rows, ["mode", "|z|", "z", "Re s (1/s)", "freq (Hz)", "damping",
                                "time to double/half", "dominant output"]))
    fl = res.get("floquet")
    if fl is not None:
        out.append("")
        if not fl.get("available"):
            out.append(f"exact (Floquet): not available ({fl.get('reason', '')})")
        else:
            T = fl["period_s"]
            out.append(f"exact (Floquet multipliers of the hover orbit, period T = {T:.4g} s, "
                       f"orbit residual {fl['orbit_residual']:.2g}): {fl['verdict'].upper()}, "
                       f"max |mu| = {fl['spectral_radius']:.5f} per period")
            rows, zero = [], 0
            for m in fl.get("multipliers", []):
                if m["abs_z"] < MU_FLOOR:
                    zero += 2 if m.get("pair") else 1
                    continue
                rows.append([str(len(rows) + 1), *_mode_cells(m, ".5g")])
            out.append(table(rows, ["mode", "|mu|", "mu", "Re s (1/s)", "freq (Hz)",
                                    "damping", "time to double/half"]))
            if zero:
                out.append(f"  ({zero} multipliers with |mu| < {MU_FLOOR:g}: numerically "
                           "zero, not listed)")
            if fl.get("neutral_directions_removed"):
                out.append("  neutral directions removed (multiplier exactly 1 or 0): "
                           + ", ".join(fl["neutral_directions_removed"]))
            ag = fl.get("agreement") or []
            if ag:
                out.append("  identified vs nearest exact exponent (1/s): " + "; ".join(
                    f"{_num(_c(a['identified_s']), 3)} vs {_num(_c(a['nearest_exact_s']), 3)}"
                    for a in ag))
    s = res.get("summary")
    if s:
        keep = ("peak_torque_Nm", "min_height_m", "final_height_m", "max_drift_m",
                "max_roll_deg", "steady_power_W")
        out += ["", "time response:", key_values({k: s[k] for k in keep if k in s})]
    out += ["", _files(res)]
    return "\n".join(x for x in out if x is not None).rstrip() + "\n"


def simulate(res: dict) -> str:
    head = "time response summary"
    return head + ":\n" + key_values(res, skip=("files",)) + "\n\n" + _files(res) + "\n"


def performance(res: dict) -> str:
    return ("hover performance:\n" + key_values(res, skip=("files",)) + "\n"
            + ("\n" + _files(res) + "\n" if res.get("files") else ""))


def presets(res: dict) -> str:
    desc = res.get("descriptions", {})
    names = res.get("presets", [])
    w = max((len(n) for n in names), default=0)
    return "\n".join(f"{n:<{w}}  {desc.get(n, '')}".rstrip() for n in names) + "\n"


def sweep(res: dict) -> str:
    """``hphjax sweep`` / ``hphjax plot``: grid, status counts, radius ranges, figures."""
    out = []
    if "dims" in res:
        dims = res["dims"]
        shape = res.get("shape", [])
        out.append(f"sweep: {res.get('n_cells')} cells, "
                   + " x ".join(f"{d} ({n})" for d, n in zip(dims, shape)))
    st = res.get("status")
    if st:
        out.append("  cells by status: " + ", ".join(f"{k} {v}" for k, v in st.items()))
    names = {"rho_id_range": "identified max |z| (per sample)",
             "rho_fl_range": "exact max |mu| (per period)",
             "rho_fl_per_sample_range": "exact max |mu|^(dt/T) (per sample)"}
    for k, lab in names.items():
        if k in res:
            lo, hi = res[k]
            out.append(f"  {lab}: {lo:.5f} .. {hi:.5f}")
    if "stable_identified_cells" in res:
        out.append(f"  identified stable (max |z| < 1): {res['stable_identified_cells']} cells")
    if res.get("excited_verdicts"):
        out.append("  designed verdicts: " + ", ".join(f"{k} {v}" for k, v in
                                                      res["excited_verdicts"].items()))
    if res.get("floquet_verdicts"):
        out.append("  exact verdicts: " + ", ".join(f"{k} {v}" for k, v in
                                                   res["floquet_verdicts"].items()))
    if res.get("cells"):
        out.append(cell_table(res["cells"], res.get("dims")))
    tm = res.get("timing") or {}
    if isinstance(tm, dict) and tm:
        out.append("  timing: " + ", ".join(f"{k} {_num(v, 3)}" for k, v in tm.items()))
    if "total_s" in res:
        out.append(f"  total time: {res['total_s']:.1f} s")
    if res.get("results"):
        out.append(f"  results: {res['results']}")
    rest = {k: v for k, v in res.items() if k not in (
        "dims", "shape", "n_cells", "status", "stable_identified_cells", "floquet_verdicts",
        "excited_verdicts",
        "timing", "total_s", "results", "figures", "cells", *names)}
    if rest:
        out.append(key_values(rest))
    if res.get("figures"):
        out.append(_files(res, "figures"))
    return "\n".join(out) + "\n"


STATUS_WORDS = {
    STATUS[OK]: "stayed in the 10 m box",
    STATUS[LEFT_BOX]: "left the 10 m Sikorsky box (or passed below the ground plane) during "
                      "the record: a verdict on the flight, not a failure of the analysis",
    STATUS[DIVERGED]: "non-finite or runaway state: no numbers for this cell",
    STATUS[NOT_IDENTIFIED]: "N4SID gave no model for this record",
}

#: the verdicts that decide (the exact vocabulary's "stable" and "unstable"): an agreement
#: column compares two of these; "neutral", "no-trim", "uncertain", "not-identified" and "-"
#: decide nothing
DECIDED = (FLOQUET_VERDICT[0], FLOQUET_VERDICT[2])

#: per-cell fields of `hphjax.sweep.store.cell_table` that are results, not grid coordinates
CELL_FIELDS = (
    "status", "below_ground", "identified", "rho_id", "sigma_id_per_s", "identified_excited",
    "sigma_xid_per_s", "sigma_xid_band_per_s", "order_xid", "exact", "rho_fl",
    "sigma_fl_per_s", "time_to_double_s", "time_to_half_s", "steady_height_m", "max_drift_m")


def _doubling(r: dict) -> str:
    if r.get("time_to_double_s") is not None:
        return f"doubles in {r['time_to_double_s']:.3g} s"
    if r.get("time_to_half_s") is not None:
        return f"halves in {r['time_to_half_s']:.3g} s"
    return "-"


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _num_or_dash(x: Any, digits: int) -> str:
    return _num(x, digits) if _finite(x) else "-"


def _verdict_value(verdict: str, x: Any, digits: int) -> str:
    """``verdict value``; the verdict alone where the value is missing or not finite."""
    return f"{verdict} {_num(x, digits)}" if _finite(x) else str(verdict)


def agree(a: str, b: str) -> str:
    """``yes`` / ``no`` where both verdicts decide (`DECIDED`), else ``-``."""
    if a not in DECIDED or b not in DECIDED:
        return "-"
    return "yes" if a == b else "no"


def cell_table(cells: list[dict], dims: list[str] | None = None) -> str:
    """The per-cell verdict table of a small sweep (`hphjax.sweep.store.cell_table`'s rows),
    with what each status means. ``dims``: the grid coordinates (the sweep's ``dims``); without
    it, every field that is not a result (`CELL_FIELDS`) is taken as one."""
    first = cells[0]
    coord = list(dims) if dims is not None else [k for k in first if k not in CELL_FIELDS]
    exact, designed = "exact" in first, "identified_excited" in first
    cols: list[tuple[str, Any]] = [(c, lambda r, c=c: _num(r[c], 4)) for c in coord]
    if designed:
        cols += [
            ("designed, sigma (1/s)",
             lambda r: _verdict_value(r["identified_excited"], r.get("sigma_xid_per_s"), 4)),
            ("sigma band (1/s)",
             lambda r: " .. ".join(_num(x, 4) for x in r["sigma_xid_band_per_s"])
             if all(_finite(x) for x in r.get("sigma_xid_band_per_s") or [None]) else "-"),
            ("order",
             lambda r: str(round(r["order_xid"])) if _finite(r.get("order_xid")) else "-")]
    if exact:
        cols.append(("exact, max |mu|/period",
                     lambda r: _verdict_value(r["exact"], r.get("rho_fl"), 5)))
    cols.append(("thesis, max |z|/sample",
                 lambda r: _verdict_value(r["identified"], r.get("rho_id"), 5)))
    if exact and designed:
        cols.append(("designed = exact", lambda r: agree(r["identified_excited"], r["exact"])))
    if exact:
        cols.append(("thesis = exact", lambda r: agree(r["identified"], r["exact"])))
    cols += [("slowest mode", _doubling),
             ("height (m)", lambda r: _num_or_dash(r.get("steady_height_m"), 4)),
             ("drift (m)", lambda r: _num_or_dash(r.get("max_drift_m"), 3)),
             ("status", lambda r: str(r["status"]))]
    rows = [[fn(r) for _, fn in cols] for r in cells]
    used = sorted({r["status"] for r in cells})
    notes = [f"  {k}: {STATUS_WORDS.get(k, k)}" for k in used]
    if designed:
        notes.append("  designed: identified from the designed experiment (--excite); sigma: the"
                     " least stable growth rate, its band from leaving records out, the order"
                     " chosen by held-out error")
    notes.append("  thesis: the thesis's free-response N4SID, largest eigenvalue per sample")
    if exact:
        notes.append("  exact: the Floquet multipliers of the hover orbit, the reference")
        notes.append(f"  agreement (... = exact): yes or no where both verdicts are "
                     f"{' or '.join(DECIDED)}, - where either decides nothing")
    notes.append("  slowest mode: from the exact multipliers where present, else the identified"
                 " model (time for a perturbation to double or halve)")
    return table(rows, [h for h, _ in cols]) + "\n" + "\n".join(notes)


def bench(res: dict) -> str:
    rows = [[str(r["batch"]), str(r["devices"]), str(r["steps"]), f"{r['compile_s']:.1f}",
             f"{r['run_s']:.3f}", f"{r['steps_per_s']:,.0f}"] for r in res.get("table", [])]
    return (f"{res.get('vehicle', '')} on {res.get('device', '')} ({res.get('dtype', '')}, "
            f"dt {res.get('dt', '')} s)\n"
            + table(rows, ["batch", "devices", "steps", "compile (s)", "run (s)",
                           "steps/s"]) + "\n")


def generic(res: dict) -> str:
    body = key_values(res, skip=("files", "figures", "rows"))
    files = _files(res) or _files(res, "figures")
    return body + ("\n\n" + files if files else "") + "\n"


def trim(res: dict) -> str:
    """``hphjax trim``: the message, totals and the per-rotor table."""
    rows = [[str(i), _num(r["rpm"], 5), _num(r["thrust"], 5), _num(r["drive_torque"], 5),
             _num(r["power"], 5), _num(r["ct"], 4), _num(r["cp"], 4), _num(r["fm"], 3),
             _num(r["kg"], 4)] for i, r in enumerate(res["rotors"])]
    head = ["rotor", "rpm", "thrust N", "torque N m", "power W", "CT", "CP", "FM", "kG"]
    return (res["message"] + "\n" + table(rows, head) + "\n(FM and kG in ground effect at the"
            " hub height; kG = induced-inflow factor)\n\n" + _files(res) + "\n")


RENDERERS = {"trim": trim, "stability": stability, "simulate": simulate, "performance": performance,
             "presets": presets, "sweep": sweep, "plot": sweep, "bench": bench}


def render(command: str | None, res: dict) -> str:
    """The text ``hphjax COMMAND`` prints without ``--json``."""
    if not res:
        return ""
    fn = RENDERERS.get(command or "", generic)
    try:
        return fn(res)
    except (KeyError, TypeError, ValueError):  # a result of another shape: never fail here
        return generic(res)


# --------------------------------------------------------------------------- presets


def preset_description(name: str) -> str:
    """One line describing a shipped preset: its TOML ``description``, else the first comment
    line."""
    f = resources.files("hphjax") / "presets" / f"{name}.toml"
    text = f.read_text()
    try:
        d = tomllib.loads(text).get("description")
    except tomllib.TOMLDecodeError:
        d = None
    if isinstance(d, str) and d.strip():
        return d.strip()
    for line in text.splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
    return ""
