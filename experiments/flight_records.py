"""Validation against the flights that happened: hphjax's predictions beside the records.

Vehicles (presets, each field's public source in its TOML): Gamera II (``gamera_ii``, 2012),
Atlas (``atlas``, 2013), Da Vinci III (``da_vinci_iii_1989``, 1989), Yuri I (``yuri_i``,
1994), every one with its pilot on board (`hphjax.model.rider.on_board`) and the pilot's
centre-of-gravity offset ``rider.cg_offset`` (1 cm sideways by default) as the disturbance
that lets the flight drift.

Per vehicle:
  1. hover: the pilot power (shaft power / drivetrain efficiency) of the hover trim at the
     recorded height and rotor speed (`hphjax.model.hover.trim`, collective free), beside the
     reported pilot power; the same under every ground-effect curve (sensitivity);
  2. flights of the coupled model (rider drive, ground contact, 70 s): the Sikorsky mission
     (hold pilot, hub target 3.5 m: verdict and margins), the flight at the recorded height
     (hold pilot at it: flight time until the rider can no longer hold it, drift), the
     greatest height (hold pilot with a 30 m target: the rider's whole envelope);
     Atlas also with the reported power history (profile pilot: 1100 W for 10 s, then 700 W);
  3. sensitivity of the greatest height and of the flight at the recorded height to the
     rider's 60 s power (central differences, +-5 %, on the same compiled rollout).

    python experiments/flight_records.py            # full: experiments/results/flight_records/
    python experiments/flight_records.py --smoke    # 3 elements a blade, 4 s flights, one
        vehicle, no ground-effect variants (writes into runs/flight_records_smoke/)
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
log = logging.getLogger("flight_records")

VEHICLES = ("atlas", "gamera_ii", "yuri_i", "da_vinci_iii_1989")
GROUND_EFFECT = ("atlas", "hayden", "cheeseman_bennett", "none")
MISSION_TARGET_M = 3.5  # hub-plane target of the mission's hold pilot (above the 3 m bar)
CEILING_TARGET_M = 30.0  # the greatest-height flight: a target the rider cannot reach
P60_STEP = 0.05  # relative step of the rider-power differences
TILT_LIMIT_DEG = 15.0  # a flight has ended once the carrier tilts past this (upset)

# what ended each record flight, beyond the model (the sources of the EXTRA table and presets)
ENDED = {"atlas": "the drive lines hold 85-90 s of line (aerovelo.com mission log 2013-09), "
                  "the pilot's own descent and drift control",
         "gamera_ii": "the pilot's fatigue cranking with arms and legs, and the drift",
         "yuri_i": "the drift (9.95 m recorded)",
         "da_vinci_iii_1989": "balance"}

# Published numbers beyond each preset's [record]: (what, value, unit, source). The hover
# heights (hub plane) say where each pilot-power figure is compared.
EXTRA = {
    "atlas": {
        "low_hover_power": ("pilot power to hold a low hover, 160 lb pilot", 425.0, "W",
                            "aerovelo.com mission log 2013-09 (410-440 W)", 0.5),
        "sustained_power": ("pilot power after the 10 s climb, at about 3.3 m", 700.0, "W",
                            "Reichert, theengineerscyclist interview; Aviation Week "
                            "2013-07-15 (1.1 kW peak, 600 W at the end)", 3.3),
        "low_hover_pilot_kg": 72.6,  # 160 lb
    },
    "gamera_ii": {
        "low_hover_power": ("pilot power to hover at 2 ft, 20 RPM: less than 1 hp", 746.0,
                            "W", "techeblog.com 2012 (upper bound)", 0.6),
        "greatest_height": ("greatest height of 2012 (Henry Enerson, 25 s)", 2.44, "m",
                            "Huffington Post 2012-09-04 (8 ft)"),
    },
    "yuri_i": {
        "greatest_height": ("greatest height (unofficial, 24 s flight)", 0.7, "m",
                            "humanpoweredhelicopters.org/yuri1"),
    },
    "da_vinci_iii_1989": {},
}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="small shapes, short flights")
    p.add_argument("--out", default=None, help="folder (default experiments/results/"
                   "flight_records; smoke: runs/flight_records_smoke)")
    p.add_argument("--vehicles", nargs="+", default=None, choices=VEHICLES)
    p.add_argument("--replot", action="store_true", help="rebuild the findings and the "
                   "figure from the JSON and the trajectories (.npz) of an earlier run")
    return p.parse_args(argv)


def _vehicle(name: str, sets: list[str]):
    from hphjax.model import rider
    from hphjax.vehicle import config

    v, board = rider.on_board(config.load_vehicle(preset=name, overrides=sets))
    return v, board


def hover_power(name: str, sets: list[str], heights: dict[str, float],
                curves: tuple[str, ...]) -> dict:
    """Pilot power W of the hover trim (collective free) at each hub height, per curve."""
    import jax

    from hphjax.model import hover, rollout
    from hphjax.vehicle.units import rad_s_to_rpm

    out = {}
    for curve in curves:
        v, _ = _vehicle(name, [*sets, f'aero.ground_effect="{curve}"'])
        sim = rollout.make_simulator(v)
        d = sim.default_design()
        trim = jax.jit(lambda x, sim=sim: hover.trim(sim, x, free="collective"))
        eta = float(d.rider.efficiency)
        row = {}
        for key, h in heights.items():
            tr = trim(d.replace(height=jax.numpy.asarray(h, d.height.dtype)))
            row[key] = {"hub_height_m": h, "ok": bool(tr.ok),
                        "pilot_power_W": float(np.sum(tr.power)) / eta,
                        "collective_factor": float(tr.value),
                        "kG": float(np.min(tr.kg)),
                        "rpm": rad_s_to_rpm(np.asarray(tr.omega)).round(3).tolist()}
        out[curve] = row
        log.info("%s hover (%s): %s", name, curve,
                 {k: round(r["pilot_power_W"], 1) for k, r in row.items()})
    return out


def _flight_summary(m: dict, tr, c: float) -> dict:
    """Mission figures (Python scalars) plus the rotor speed and the rider's power while
    aloft (the measured point, ``c`` below the hub, above 5 cm)."""
    from hphjax.analysis import mission
    from hphjax.vehicle.units import rad_s_to_rpm

    res = mission.to_python(m)
    omega = np.asarray(tr.omega)
    aloft = np.asarray(tr.pos)[:, 2] - c > 0.05
    res["rotor_rpm_aloft"] = (float(rad_s_to_rpm(np.mean(np.abs(omega[aloft]))))
                              if aloft.any() else None)
    if tr.rider is not None:
        p = np.asarray(tr.rider["power"])
        res["rider_mean_power_W"] = float(np.mean(p[aloft])) if aloft.any() else None
        res["rider_peak_power_W"] = float(p.max())
    res["drift_m"] = res["max_excursion"]
    fin = np.asarray(tr.finite)
    t = np.asarray(tr.time)
    res["diverged_at_s"] = None if fin.all() else float(t[int(np.argmin(fin))])
    # upright: before the carrier first tilts past TILT_LIMIT_DEG (a flight that tips over
    # has ended, whatever its state does after)
    e = np.asarray(tr.euler)
    with np.errstate(invalid="ignore"):
        tilt = np.degrees(np.arccos(np.clip(np.cos(e[:, 0]) * np.cos(e[:, 1]), -1, 1)))
    bad = ~np.isfinite(tilt) | (tilt > TILT_LIMIT_DEG) | ~fin
    n = int(np.argmax(bad)) if bad.any() else len(t)
    res["upset_at_s"] = float(t[n]) if n < len(t) else None
    h = np.asarray(tr.pos)[:n, 2] - c
    xy = np.asarray(tr.pos)[:n, :2]
    res["max_height_upright"] = float(h.max()) if n else None
    res["drift_upright_m"] = float(np.max(np.hypot(*(xy - xy[0]).T))) if n else None
    run, best = 0, 0
    for flag in h > 0.05:
        run = run + 1 if flag else 0
        best = max(best, run)
    res["flight_time_upright"] = best * float(t[1] - t[0])
    return res


def _f(x, fmt: str) -> str:
    """``format(x, fmt)``, or "n/a" where the flight diverged (None)."""
    return "n/a" if x is None else format(x, fmt)


def flights(name: str, sets: list[str], record_h: float, profile: tuple | None) -> dict:
    """The coupled flights of one vehicle on one compiled rollout (the pilot's target and
    the rider's level are traced design values)."""
    import jax
    import jax.numpy as jnp

    from hphjax.analysis import mission
    from hphjax.model import rollout

    v, board = _vehicle(name, sets)
    sim = rollout.make_simulator(v)
    d0 = sim.default_design()
    c = float(mission.default_below_hub(d0))
    t0 = time.perf_counter()
    run = jax.jit(sim.rollout).lower(d0).compile()
    compile_s = time.perf_counter() - t0
    rules = mission.PrizeRules()
    dtype = d0.height.dtype

    def fly(target: float, p60: float | None = None):
        d = d0.replace(rider=d0.rider.replace(target_height=jnp.asarray(target + c, dtype)))
        if p60 is not None:
            d = mission.with_power(d, p60)
        t = time.perf_counter()
        tr = run(d)
        m = mission.evaluate(tr, rules, d.rider, c)
        s = _flight_summary(m, tr, c)
        s["wall_s"] = time.perf_counter() - t
        return s, tr

    p60 = float(d0.rider.power_60s)
    out = {"pilot_on_board": board, "compile_s": compile_s, "cockpit_below_hub_m": c,
           "rider": {"power_60s_W": p60, "cp_W": float(d0.rider.cp),
                     "wprime_J": float(d0.rider.wprime),
                     "peak_power_W": float(d0.rider.peak_power),
                     "dataset": v.rider.dataset}}
    out["mission"], tr_m = fly(MISSION_TARGET_M)
    out["at_record_height"], tr_r = fly(record_h)
    out["greatest_height"], tr_g = fly(CEILING_TARGET_M)
    sens = {}
    for key, h in (("greatest_height", CEILING_TARGET_M), ("at_record_height", record_h)):
        hi, _ = fly(h, p60 * (1 + P60_STEP))
        lo, _ = fly(h, p60 * (1 - P60_STEP))
        dp = 2 * P60_STEP * p60

        def diff(k, hi=hi, lo=lo, dp=dp):
            return None if hi[k] is None or lo[k] is None else (hi[k] - lo[k]) / dp
        sens[key] = {"d_max_height_d_p60_m_per_W": diff("max_height"),
                     "d_flight_time_d_p60_s_per_W": diff("flight_time"),
                     "d_drift_d_p60_m_per_W": diff("drift_m")}
    out["rider_power_sensitivity"] = sens
    traces = {"mission": tr_m, "at_record_height": tr_r, "greatest_height": tr_g}
    if profile is not None:
        climb_p, climb_t, hold_p = profile
        vp, _ = _vehicle(name, [*sets, 'pilot.law="profile"', f"pilot.climb_power={climb_p}",
                                f"pilot.climb_time={climb_t}", f"pilot.hold_power={hold_p}"])
        simp = rollout.make_simulator(vp)
        dp_ = simp.default_design()
        trp = jax.jit(simp.rollout)(dp_)
        out["reported_power_profile"] = _flight_summary(
            mission.evaluate(trp, rules, dp_.rider, c), trp, c)
        out["reported_power_profile"]["profile_W_s_W"] = list(profile)
        traces["reported_power_profile"] = trp
    return out, traces, c


def comparisons(name: str, v, res: dict) -> list[dict]:
    """Rows (quantity, record, source, predicted, ratio) of one vehicle."""
    rec = v.record
    rows = []

    def add(what, record, unit, source, predicted, note=""):
        ratio = predicted / record if (predicted is not None and record) else None
        rows.append({"vehicle": name, "quantity": what, "record": record, "unit": unit,
                     "source": source, "predicted": predicted, "ratio": ratio, "note": note})
    fl = res["flights"]
    hov = res["hover"][v.aero.ground_effect]
    ex = EXTRA[name]
    window = float(v.sim.duration)
    def at(key):  # a hover point, or the record height's where it is the same point
        return hov[key if key in hov else "record_height"]["pilot_power_W"]
    if "low_hover_power" in ex:
        what, val, unit, src, _ = ex["low_hover_power"]
        add(what, val, unit, src, at("low_hover"),
            f"hover trim, hub at {ex['low_hover_power'][4]} m, {v.powerplant.rpm:g} RPM")
    if "sustained_power" in ex:
        what, val, unit, src, _ = ex["sustained_power"]
        add(what, val, unit, src, at("sustained"),
            f"hover trim at {ex['sustained_power'][4]} m, {v.powerplant.rpm:g} RPM (the record "
            "climbed then sank slowly)")
    if rec.flight_time is not None:
        # the longest upright flight of the rider model: held at the recorded height, or
        # flying all out (a start from zero power can sink a heavy rotor before the pilot
        # catches it)
        key = max(("at_record_height", "greatest_height"),
                  key=lambda k: fl[k]["flight_time_upright"])
        f = fl[key]["flight_time_upright"]
        up = fl[key]["upset_at_s"]
        add(f"flight time ({rec.date}, {rec.pilot or 'pilot'})", rec.flight_time, "s",
            rec.source, f, f"longest upright flight: {key.replace('_', ' ')} flight"
            + (f"; tips past {TILT_LIMIT_DEG:g} deg at {up:.2f} s" if up is not None else "")
            + (f"; the {window:g} s window: a lower bound" if f >= window - 2 else ""))
    if rec.max_height is not None:
        add(f"height ({rec.date})", rec.max_height, "m", rec.source,
            fl["greatest_height"]["max_height_upright"], "greatest height of the rider model")
    if rec.drift is not None:
        key = "reported_power_profile" if "reported_power_profile" in fl else "at_record_height"
        add(f"drift ({rec.date})", rec.drift, "m", rec.source, fl[key]["drift_upright_m"],
            f"{key.replace('_', ' ')} flight, pilot 1 cm off the centre line")
    if "reported_power_profile" in fl:
        pr = fl["reported_power_profile"]
        add("height with the reported power history", rec.max_height, "m", rec.source,
            pr["max_height"], "profile pilot: 1100 W for 10 s, then 700 W")
        add("flight time with the reported power history", rec.flight_time, "s", rec.source,
            pr["flight_time"], "profile pilot")
    if rec.rotor_rpm is not None and fl["mission"]["rotor_rpm_aloft"] is not None:
        add("rotor speed in flight", rec.rotor_rpm, "RPM", rec.source,
            fl["mission"]["rotor_rpm_aloft"], "mean while aloft, mission flight")
    if "greatest_height" in ex:
        what, val, unit, src = ex["greatest_height"]
        add(what, val, unit, src, fl["greatest_height"]["max_height_upright"],
            "greatest height of the rider model (its pilot, not the record's)")
    ms = fl["mission"]
    rows.append({"vehicle": name, "quantity": "Sikorsky mission", "record":
                 "PASS" if name == "atlas" else "not attempted / FAIL", "unit": "",
                 "source": rec.source, "predicted": "PASS" if ms["passed"] else "FAIL",
                 "ratio": None, "note": (
                     f"margins: height {_f(ms['margin_height'], '+.2f')} m, duration "
                     f"{_f(ms['margin_duration'], '+.1f')} s, box "
                     f"{_f(ms['margin_box'], '+.2f')} m, energy "
                     f"{_f(ms['margin_energy'], '+.0f')} J"
                     + (f"; diverged at {ms['diverged_at_s']:.2f} s"
                        if ms["diverged_at_s"] is not None else ""))})
    return rows


def trajectories(traces: dict) -> dict[str, np.ndarray]:
    """The flights' sampled time and hub position, flat ``{vehicle__flight__time|pos}``."""
    out = {}
    for name, tr in traces.items():
        for key, t in tr.items():
            out[f"{name}__{key}__time"] = np.asarray(t.time)
            out[f"{name}__{key}__pos"] = np.asarray(t.pos)
    return out


def findings(result: dict) -> list[str]:
    """Where the model and the records differ, and why: sentences built from the results."""
    out = []
    veh = result["vehicles"]
    rows = {(r["vehicle"], r["quantity"]): r for r in result["rows"]}
    if "atlas" in veh:
        hv = veh["atlas"]["hover"]
        low = {c: hv[c]["low_hover"]["pilot_power_W"] for c in hv if "low_hover" in hv[c]}
        kg = hv["atlas"]["low_hover"]["kG"] if "atlas" in hv else None
        if low:
            out.append(
                "Atlas low hover (hub 0.5 m, z/R = 0.049, the 160 lb pilot): hphjax needs "
                + ", ".join(f"{p:.0f} W ({c})" for c, p in low.items())
                + " against the measured 410-440 W. AeroVelo's own ground-effect curve "
                f"(`atlas`, kG = {kg:.3f} here) removes almost all the induced power this close "
                "to the ground, where the thesis's fitted data (fig. 2.6) fall only to about "
                "0.25-0.3; the model's low-hover power is profile power alone and too small. "
                "Out of ground effect (`none`) the same rotor is the upper bracket.")
        sus = rows.get(("atlas", "pilot power after the 10 s climb, at about 3.3 m"))
        if sus:
            where = ("inside" if 700 <= sus["predicted"] <= 1100 else
                     "below" if sus["predicted"] < 700 else "above")
            out.append(
                f"Atlas at 3.3 m: {sus['predicted']:.0f} W of hover power, {where} the bracket "
                "of the record: the 700 W the pilot held after the climb (while sinking "
                "slowly, so less than hover power) and the 1100 W peak of the climb. The "
                "model's rotor at z/R = 0.32 is cheaper than Atlas's: rigid blades at their "
                "design twist, no blade bending (AeroVelo's rotors deflect under load), "
                "estimated section drag.")
        pr = veh["atlas"]["flights"].get("reported_power_profile")
        if pr:
            out.append(
                f"Atlas flown with the reported power history (1100 W for 10 s, then 700 W): "
                f"{pr['max_height']:.2f} m and {pr['flight_time']:.1f} s of flight against "
                "3.3 m and 64.11 s; the flexible rotors and truss of the real machine (tilted "
                "by the pilot's lean for control), the thrust lost to blade bending and the "
                "vortex-ring descent the team reports are outside the rigid model.")
    for name, v in veh.items():
        fl = v["flights"]
        ms = fl["mission"]
        rh = fl["at_record_height"]
        line = (f"{name}: mission {'PASS' if ms['passed'] else 'FAIL'} (height margin "
                f"{_f(ms['margin_height'], '+.2f')} m, duration "
                f"{_f(ms['margin_duration'], '+.1f')} s, box {_f(ms['margin_box'], '+.2f')} m, "
                f"energy {_f(ms['margin_energy'], '+.0f')} J); held at the recorded height the "
                f"rider flies {_f(rh['flight_time'], '.1f')} s")
        if rh["flight_time"] is not None and rh["flight_time"] >= 68.0:
            line += (" (the whole window: the rider's critical power "
                     f"{fl['rider']['cp_W']:.0f} W exceeds the hover power there, so the model's "
                     "flight is not power-limited; the record ended on what the model lacks: "
                     f"{ENDED[name]})")
        if rh["flight_time_upright"] < 1.0:
            hp = v["hover"][next(iter(v["hover"]))]["record_height"]["pilot_power_W"]
            line += (f" (the rider starts from zero power, rate-limited, and the {hp:.0f} W "
                     "rotor sinks before the pilot catches it; flown all out it stays up "
                     f"{fl['greatest_height']['flight_time_upright']:.2f} s)")
        if rh["upset_at_s"] is not None:
            line += (f"; it tips past {TILT_LIMIT_DEG:g} deg at {rh['upset_at_s']:.2f} s "
                     "(the divergent oscillation of the single rotor, thesis fig. 4.5; the real "
                     "machine flew steadied by two helpers)")
        line += f"; drift {_f(rh['drift_upright_m'], '.2f')} m from the 1 cm CG offset."
        out.append(line)
        sens = fl["rider_power_sensitivity"]["greatest_height"]
        dh = sens["d_max_height_d_p60_m_per_W"]
        out.append(f"{name}: the greatest height changes by "
                   f"{_f(None if dh is None else 100 * dh, '.3f')} m per 100 W of the rider's "
                   "60 s power; the ground-effect curve moves the hover power at the recorded "
                   "height from "
                   + " to ".join(f"{p['record_height']['pilot_power_W']:.0f} W ({c})"
                                 for c, p in v["hover"].items()) + ".")
    return out


def figure(rows: list[dict], arrays: dict, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    num = [r for r in rows if isinstance(r["ratio"], float)]
    fig, (a, b) = plt.subplots(1, 2, figsize=(15, 7), gridspec_kw={"width_ratios": [1.4, 1]})
    y = np.arange(len(num))
    colors = {"atlas": "C0", "gamera_ii": "C1", "yuri_i": "C2", "da_vinci_iii_1989": "C3"}
    a.barh(y, [r["ratio"] for r in num], color=[colors[r["vehicle"]] for r in num])
    a.axvline(1.0, color="k", lw=1)
    a.set_xscale("log")
    ticks = [0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50]
    a.set_xticks(ticks, [f"{t:g}" for t in ticks])
    a.minorticks_off()
    lo = min(r["ratio"] for r in num) if num else 1.0
    hi = max(r["ratio"] for r in num) if num else 1.0
    a.set_xlim(min(0.8, lo / 1.5), max(1.25, hi * 3.0))
    a.set_yticks(y, [f"{r['vehicle']}: {r['quantity'][:50]}" for r in num], fontsize=7)
    a.invert_yaxis()
    a.set_xlabel("hphjax prediction / record (log)")
    a.set_title("Prediction beside the record (1 = agreement)")
    for yi, r in zip(y, num):
        a.text(r["ratio"], yi, f"  {r['predicted']:.3g} vs {r['record']:.3g} {r['unit']}",
               va="center", fontsize=7)
    for key in sorted(k for k in arrays if k.endswith("__time")):
        name, flight, _ = key.split("__")
        if flight not in ("reported_power_profile", "at_record_height", "mission"):
            continue
        if flight == "mission" and name != "atlas":
            continue
        style = {"reported_power_profile": "-", "at_record_height": "--", "mission": ":"}[flight]
        b.plot(arrays[key], arrays[f"{name}__{flight}__pos"][:, 2], style, color=colors[name],
               label=f"{name}: {flight.replace('_', ' ')}")
    b.set_ylim(-0.5, 6.0)  # a flight that tips over and falls (no ground) leaves the panel
    b.axhline(3.0, color="k", lw=0.8, ls=":")
    b.plot([64.11], [3.3], "k*", ms=12, label="Atlas record: 3.3 m, 64.11 s")
    b.set_xlabel("time (s)")
    b.set_ylabel("hub-plane height (m)")
    b.set_title("Coupled flights, pilots on board")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(argv=None) -> dict:
    a = parse(argv)
    logging.basicConfig(level=logging.WARNING, format="[flight_records] %(message)s")
    log.setLevel(logging.INFO)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from hphjax import cli
    from hphjax.io.results import write_json
    from hphjax.vehicle import config

    out = Path(a.out or (ROOT / ("runs/flight_records_smoke" if a.smoke
                                 else "experiments/results/flight_records")))
    out.mkdir(parents=True, exist_ok=True)
    tag = "flight_records_smoke" if a.smoke else "flight_records"
    if a.replot:
        result = json.loads((out / f"{tag}.json").read_text())
        arrays = dict(np.load(out / f"{tag}_trajectories.npz"))
        result["findings"] = findings(result)
        fig = figure(result["rows"], arrays, out / f"{tag}.png")
        result["figure"] = str(fig.relative_to(ROOT) if fig.is_relative_to(ROOT) else fig)
        write_json(out / f"{tag}.json", result)
        return result
    cli.setup_jax(True)
    names = a.vehicles or (("gamera_ii",) if a.smoke else VEHICLES)
    sets = (["rotors.all.n_elements=3", "sim.duration=4"] if a.smoke else [])
    curves = ("atlas",) if a.smoke else GROUND_EFFECT
    t_all = time.perf_counter()
    result: dict = {"smoke": a.smoke, "vehicles": {}, "rows": []}
    traces = {}
    for name in names:
        t0 = time.perf_counter()
        v = config.load_vehicle(preset=name, overrides=sets)
        c = max(0.0, -_vehicle(name, sets)[0].carrier.com_z)  # lowest point below the hub
        # the recorded height of the lowest point (else the preset's hold target)
        rec_h = v.record.max_height if v.record.max_height is not None else \
            v.pilot.target_height - c
        ex = EXTRA[name]
        heights = {"record_height": rec_h + c}
        if "sustained_power" in ex and ex["sustained_power"][4] != rec_h:
            heights["sustained"] = ex["sustained_power"][4] + c
        cv = curves if name != "da_vinci_iii_1989" else curves[:1]
        hov = hover_power(name, sets, heights, cv)
        if "low_hover_power" in ex:  # at its own pilot's mass where the report names one
            hv_sets = list(sets)
            if "low_hover_pilot_kg" in ex:
                hv_sets.append(f"rider.mass={ex['low_hover_pilot_kg']}")
            if hv_sets != sets or ex["low_hover_power"][4] != rec_h:
                low = hover_power(name, hv_sets, {"low_hover": ex["low_hover_power"][4] + c}, cv)
                for k in hov:
                    hov[k].update(low[k])
        res = {"hover": hov, "record_height_m": rec_h}
        profile = (1100.0, 10.0, 700.0) if name == "atlas" else None
        res["flights"], tr, _ = flights(name, sets, rec_h, profile)
        traces[name] = tr
        res["wall_s"] = time.perf_counter() - t0
        res["rows"] = comparisons(name, v, res)
        result["vehicles"][name] = res
        result["rows"] += res["rows"]
        log.info("%s done in %.0f s", name, res["wall_s"])
        write_json(out / f"{tag}.partial.json", result)
    result["wall_s"] = time.perf_counter() - t_all
    result["comparable_numbers"] = sum(isinstance(r["ratio"], float) for r in result["rows"])
    result["findings"] = findings(result)
    arrays = trajectories(traces)
    np.savez_compressed(out / f"{tag}_trajectories.npz", **arrays)
    fig = figure(result["rows"], arrays, out / f"{tag}.png")
    result["figure"] = str(fig.relative_to(ROOT) if fig.is_relative_to(ROOT) else fig)
    write_json(out / f"{tag}.json", result)
    (out / f"{tag}.partial.json").unlink(missing_ok=True)
    log.info("%d comparable numbers, %.0f s; %s", result["comparable_numbers"],
             result["wall_s"], out)
    return result


if __name__ == "__main__":
    main()
