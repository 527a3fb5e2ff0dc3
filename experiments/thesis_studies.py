"""The thesis's chapter 4: time responses (4.1) and parameter studies (4.2), identified and exact.

Chapter 4.1 cases (``--cases``; experiments/configs/*.toml, no ground, from rest as the
thesis): the Gamera base case (figs. 4.6-4.7), its five perturbations (figs. 4.8-4.13) and
the Da Vinci III base case (fig. 4.5). Per case `hphjax stability`: the time response (thesis
fig. 4.6 layout), N4SID with the order chosen from the singular values (as the thesis's
perturbation studies), and the exact Floquet multipliers of the hover orbit (Newton from the
hover trim); the thesis's verdict beside both, in ``chapter4.json``.

Chapter 4.2, the two parameter studies:

- fig. 4.14: Gamera quadrotor, rotor dihedral -5..5 deg (all rotors), initial roll 5 deg,
  50 s from rest, no ground (as the thesis);
- fig. 4.15: Da Vinci III (tip-propeller-driven single rotor), carrier vertical location
  -1..1 m, 30 s, no ground, not perturbed (as the thesis).

Each study runs on the thesis's 11-point grid and on a fine grid (default 101 points). Per
cell: N4SID of order 3 on the thesis's data (u = drive torques of the driven rotors, y =
carrier velocity, displacement and body rates, from 5 s), its eigenvalues, and the exact
Floquet multipliers of the hover orbit (`hphjax.analysis.orbit`, Newton shooting + jacfwd of the
period map). The identification is repeated with 1e-12 relative data noise (``--id-repeats``)
to show how much of the identified radius is round-off. Identified |z| is per sample
(dt = 0.05 s); the Floquet radius is shown per period and as the per-sample equivalent
|mu|^(dt/T); growth rates ln(radius)/time compare both directly.

Outputs in --out: one sweep store per study and grid (resumable: re-running continues),
``<study>.png`` (both grids, identified and exact), the standard sweep figures per store,
and ``thesis_studies.json`` (values, verdicts, the thesis's claims checked, timings);
``chapter4/<case>/`` (time_response.png, zplane.png, stability.npz) and ``chapter4.json``.

    python experiments/thesis_studies.py --out runs/thesis_studies [--smoke] [--fine 101]
    python experiments/thesis_studies.py --out DIR --studies --cases   (chapter 4.1 only)
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

STUDIES = {
    "gamera_dihedral": dict(
        preset="gamera", sets=["ground.enabled=false", "initial.roll_deg=5"],
        param="dihedral_deg", lo=-5.0, hi=5.0, figure="4.14",
        label="rotor dihedral (deg)",
        claim="stable at 0 and -5 deg, unstable near -3 deg and at large positive dihedral"),
    "da_vinci_carrier_z": dict(
        preset="da_vinci_iii", sets=["ground.enabled=false"],
        param="carrier_z_m", lo=-1.0, hi=1.0, figure="4.15",
        label="carrier vertical location (m)",
        claim="unstable at every carrier location, less so with the carrier below the rotor",
        # strongly unstable orbit (growth ~0.5-0.8 /s): Newton from the hover trim (a
        # settle from rest departs from it: round-off grows by e^40 in 60 s)
        ),
}


CONFIGS = Path(__file__).resolve().parent / "configs"
# chapter 4.1: config, thesis figure, the thesis's identified verdict (True stable, False
# unstable, None: none stated) and its words on the response (sec. 4.1.1-4.1.6, 4 intro)
CASES = {
    "gamera_base": dict(
        config="baseline.toml", figure="4.6, 4.7", thesis_stable=True,
        thesis_verdict="stable: eigenvalues just inside the unit circle",
        thesis_response="quick drop, then climbs to a steady height of about 5 m; rotor "
                        "torque peaks about 1250 N m, steady by 5 s"),
    "inertia_plus10": dict(
        config="inertia_plus10.toml", figure="4.8", thesis_stable=False,
        thesis_verdict="one eigenvalue > 1 (attributed to the slow lateral drift)",
        thesis_response="climbs to about 4 m and hovers level; no significant stability "
                        "issue"),
    "mass_plus10": dict(
        config="mass_plus10.toml", figure="4.9", thesis_stable=False,
        thesis_verdict="two unstable eigenvalues",
        thesis_response="climbs for 5 s, then sinks and translates laterally; divergent "
                        "high-frequency oscillation about the lateral x axis"),
    "collective_plus5": dict(
        config="collective_plus5.toml", figure="4.10", thesis_stable=False,
        thesis_verdict="two unstable eigenvalues",
        thesis_response="lateral displacement of about 75 m; high-amplitude oscillation "
                        "about the x axis"),
    "roll5": dict(
        config="roll5.toml", figure="4.11, 4.12", thesis_stable=None,
        thesis_verdict="none stated",
        thesis_response="oscillation bounded by 20 s; yaw-rate noise from reversed flow; "
                        "x velocity settles at about 5 m/s"),
    "lateral_velocity": dict(
        config="lateral_velocity.toml", figure="4.13", thesis_stable=False,
        thesis_verdict="one unstable eigenvalue (attributed to the lateral displacement)",
        thesis_response="recovers the initial velocity, level; slow climb past 4 m; small "
                        "sustained lateral velocity"),
    "da_vinci_base": dict(
        config="da_vinci_base.toml", figure="4.5", thesis_stable=False,
        thesis_verdict="highly unstable",
        thesis_response="high instability of the tip-propeller-driven main rotor"),
}
SUMMARY_KEYS = ("duration_s", "finite", "min_height_m", "max_height_m", "final_height_m",
                "steady_height_m", "peak_torque_Nm", "torque_settle_time_s", "max_drift_m",
                "final_drift_m", "max_roll_deg", "max_pitch_deg", "max_rate_rad_s",
                "steady_power_W", "steady_thrust_N")


def _git_revision() -> dict:
    """HEAD and whether hphjax/ differs from it (None where git is not available).

    Outside a checkout (a ``git archive`` export) HPHJAX_SOURCE_REV names the exported commit.
    """
    import subprocess

    exported = os.environ.get("HPHJAX_SOURCE_REV")
    if exported:
        return {"head": exported, "hphjax_modified": False, "source": "git archive export"}
    root = Path(__file__).resolve().parents[1]
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                              text=True, timeout=20).stdout.strip() or None
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "hphjax"], cwd=root,
                               capture_output=True, text=True, timeout=20).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"head": None, "hphjax_modified": None}
    return {"head": head, "hphjax_modified": bool(dirty) if head else None}


def run_case(name: str, spec: dict, args, out: Path) -> dict:
    """One chapter-4.1 case through `hphjax stability` (identified and exact)."""
    from hphjax.cli import build_parser, command

    folder = out / "chapter4" / name
    argv = ["stability", "--config", str(CONFIGS / spec["config"]), "--out", str(folder)]
    for s_ in args.case_set:
        argv += ["--set", s_]
    if args.no_floquet:
        argv.append("--no-floquet")
    a = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    res = command(a)(a)
    wall = time.perf_counter() - t0
    ident = res["identified"]
    fl = res.get("floquet", {"available": False, "reason": "not run (--no-floquet)"})
    exact = ({"available": True, "verdict": fl["verdict"], "spectral_radius":
              fl["spectral_radius"], "period_s": fl["period_s"],
              "orbit_residual": fl["orbit_residual"]} if fl.get("available") else
             {"available": False, "reason": fl.get("reason", "")})
    ts = spec["thesis_stable"]
    out_ = {
        "config": f"experiments/configs/{spec['config']}", "thesis_figure": spec["figure"],
        "thesis_verdict": spec["thesis_verdict"], "thesis_response": spec["thesis_response"],
        "thesis_stable": ts,
        "identified": {"order": res["order"], "spectral_radius": ident["spectral_radius"],
                       "verdict": ident["verdict"], "sample_dt_s": res["sample_dt_s"],
                       "window_s": res["window_s"]},
        "exact": exact,
        "summary": {k: res["summary"][k] for k in SUMMARY_KEYS if k in res["summary"]},
        "figures": [str(Path(f).relative_to(out)) for f in res["files"]
                    if str(f).endswith(".png")],
        "wall_s": wall,
    }
    return derive_agreement(out_)


def _agrees(thesis_stable: bool | None, verdict: str | None) -> bool | None:
    """Our verdict vs the thesis's; None where either has none (e.g. "no-trim")."""
    if thesis_stable is None or verdict not in ("stable", "unstable"):
        return None
    return (verdict == "stable") == thesis_stable


def derive_agreement(case: dict) -> dict:
    """Set the agreement fields of a chapter-4.1 case from its stored verdicts."""
    ex = case["exact"]
    case["identified_agrees_with_thesis"] = _agrees(case["thesis_stable"],
                                                    case["identified"]["verdict"])
    case["exact_agrees_with_thesis"] = _agrees(case["thesis_stable"], ex.get("verdict")
                                               if ex.get("available") else None)
    return case


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/thesis_studies", help="output folder")
    p.add_argument("--studies", nargs="*", default=list(STUDIES), choices=list(STUDIES),
                   help="parameter studies (ch. 4.2; none: --studies with no names)")
    p.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES),
                   help="chapter-4.1 time-response cases (none: --cases with no names)")
    p.add_argument("--case-set", action="append", default=[], metavar="PATH=VALUE",
                   help="extra overrides for the chapter-4.1 cases")
    p.add_argument("--rederive", action="store_true",
                   help="only recompute the agreement fields of --out/chapter4.json (no runs)")
    p.add_argument("--coarse", type=int, default=11, help="points of the thesis grid")
    p.add_argument("--fine", type=int, default=101, help="points of the fine grid (0: none)")
    p.add_argument("--no-floquet", action="store_true", help="identified spectra only")
    p.add_argument("--no-fine-floquet", action="store_true",
                   help="Floquet on the thesis grid only (it dominates the CPU time)")
    p.add_argument("--floquet-settle", type=float, default=None,
                   help="s settled from rest before Newton (default 0: Newton from the hover trim)")
    p.add_argument("--floquet-newton", type=int, default=None,
                   help="most Newton iterations (default 8)")
    p.add_argument("--id-repeats", type=int, default=4)
    p.add_argument("--batch", type=int, default=None, help="cells per device")
    p.add_argument("--host-devices", type=int, default=None, help="CPU devices (default: cores)")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="extra vehicle overrides (every study)")
    p.add_argument("--smoke", action="store_true", help="tiny run for CI (minutes on a CPU)")
    a = p.parse_args(argv)
    if a.smoke:
        a.coarse, a.fine = 3, 5
        a.floquet_settle, a.floquet_newton, a.id_repeats = 0.0, 4, 1
        a.set = [*a.set, "sim.duration=14"]
        a.case_set = [*a.case_set, "sim.duration=12", "sim.dt=0.01"]
        a.cases = [c for c in a.cases if c in ("gamera_base", "da_vinci_base")]
    return a


def setup(args) -> None:
    from hphjax.model.api import configure

    configure(True, host_devices=args.host_devices or None)  # None: one device per core


def run_study(name: str, spec: dict, n: int, floquet: bool, args, out: Path) -> dict:
    from hphjax import ProgressBar, sweep
    from hphjax.io import plots_sweep
    from hphjax.vehicle import config

    sets = [*spec["sets"], *args.set]
    if args.smoke and spec["preset"] == "gamera":
        sets.append("sim.dt=0.01")
    v = config.load_vehicle(preset=spec["preset"], overrides=sets)
    grid = sweep.make_grid([f"{spec['param']}={spec['lo']}:{spec['hi']}:{n}"])
    settle = args.floquet_settle if args.floquet_settle is not None else \
        spec.get("floquet_settle", 0.0)
    newton = args.floquet_newton if args.floquet_newton is not None else \
        spec.get("floquet_newton", 8)
    an = sweep.Analysis(floquet=sweep.FloquetOptions(settle=settle, newton=newton)
                        if floquet else None, id_repeats=args.id_repeats)
    store = out / f"{name}_n{n}"
    t0 = time.perf_counter()
    res = sweep.run_sweep(v, grid, store, an, batch=args.batch, resume=True,
                          progress=ProgressBar(),
                          run_meta={"experiment": "thesis_studies", "study": name,
                                    "overrides": sets})
    wall = time.perf_counter() - t0
    plots_sweep.plot_sweep(store, res.arrays, res.meta)
    a = res.arrays
    row = {
        "n": n, "store": str(store), "floquet": floquet, "wall_s": wall,
        "timing": res.meta["timing"],
        "values": a[f"coord:{spec['param']}"].tolist(),
        "rho_id": a["rho_id"].tolist(),
        "status": [res.meta["status_codes"][str(int(s))] for s in a["status"]],
        "identified_stable": a["stable_id"].tolist(),
    }
    if "rho_id_spread" in a:
        row["rho_id_spread"] = a["rho_id_spread"].tolist()
    if floquet:
        # cells whose hover orbit was not found (verdict "failed") carry no exact radius
        failed = a["floquet_verdict"] == 3
        for k in ("rho_fl", "rho_fl_per_sample", "sigma_fl"):
            a[k] = np.where(failed, np.nan, a[k])
        row.update(rho_fl=a["rho_fl"].tolist(), rho_fl_per_sample=a["rho_fl_per_sample"].tolist(),
                   floquet_residual=a["floquet_residual"].tolist(),
                   floquet_verdict=[res.meta["floquet_verdict_codes"][str(int(c))]
                                    for c in a["floquet_verdict"]],
                   period_s=res.meta["floquet_steps"] * v.sim.dt,
                   sigma_fl=a["sigma_fl"].tolist())
    row["sigma_id"] = a["sigma_id"].tolist()
    row["dt_sample"] = res.meta["dt_sample"]
    return row


def _at(row: dict, key: str, x: float) -> float:
    """Value at the grid point nearest x (NaN where the cell has none)."""
    vals = np.asarray(row["values"])
    return float(np.asarray(row[key], float)[int(np.argmin(np.abs(vals - x)))])


def check_claims(name: str, rows: dict) -> dict:
    """The thesis's statements, evaluated on our identified and exact spectra."""
    out = {}
    for kind, key in (("identified", "rho_id"), ("exact", "rho_fl")):
        for grid, row in rows.items():
            if key not in row:
                continue
            rho = np.asarray(row[key], float)
            tag = f"{kind}_{grid}"
            n_missing = int(np.sum(~np.isfinite(rho)))
            if n_missing == rho.size:  # e.g. no hover orbit found: nothing to check
                out[tag] = {"cells_without_value": n_missing}
                continue
            rho = rho[np.isfinite(rho)]
            if name == "gamera_dihedral":
                out[tag] = {
                    "stable_at_0": _at(row, key, 0.0) < 1,
                    "stable_at_-5": _at(row, key, -5.0) < 1,
                    "unstable_near_-3": _at(row, key, -3.0) > 1,
                    "unstable_at_+5": _at(row, key, 5.0) > 1,
                    "stability_changes_along_grid": int(np.sum(np.diff(np.sign(rho - 1)) != 0)),
                }
            else:
                out[tag] = {
                    "unstable_everywhere": bool(np.all(rho > 1)),
                    "less_unstable_with_carrier_below": _at(row, key, -1.0) < _at(row, key, 1.0),
                    "stability_changes_along_grid": int(np.sum(np.diff(np.sign(rho - 1)) != 0)),
                }
    return out


def figure(name: str, spec: dict, rows: dict, path: Path) -> Path:
    """Identified (both grids, with the round-off spread) | exact | growth rates."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hphjax.io.plots import save as _save

    fl = any("rho_fl" in r for r in rows.values())
    fig, ax = plt.subplots(1, 3 if fl else 1, figsize=(16 if fl else 6, 4.6), squeeze=False)
    ax = ax[0]
    for grid, r in rows.items():
        x, y = np.asarray(r["values"]), np.asarray(r["rho_id"], float)
        coarse = grid == "thesis"
        ax[0].plot(x, y, "o-" if coarse else "-", ms=5, lw=1.5 if coarse else 0.8,
                   label=f"identified, {len(x)} points")
        if "rho_id_spread" in r and not coarse:
            s = np.asarray(r["rho_id_spread"], float)
            ax[0].fill_between(x, y - s, y + s, alpha=0.25,
                               label="spread under 1e-12 data noise")
    ax[0].axhline(1, color="k", lw=0.8)
    ax[0].set_xlabel(spec["label"])
    ax[0].set_ylabel(f"identified spectral radius |z| (per {rows['thesis']['dt_sample']} s)")
    ax[0].set_title(f"N4SID order 3 (thesis fig. {spec['figure']})")
    ax[0].legend(fontsize=7)
    ax[0].grid(alpha=0.3)
    if fl:
        for grid, r in rows.items():
            if "rho_fl" not in r:
                continue
            x = np.asarray(r["values"])
            coarse = grid == "thesis"
            ax[1].plot(x, r["rho_fl_per_sample"], "s-" if coarse else "-", ms=4,
                       label=f"exact, {len(x)} points")
            ax[2].plot(x, r["sigma_fl"], "s-" if coarse else "-", ms=4,
                       label=f"exact (Floquet), {len(x)}")
        for grid, r in rows.items():
            x = np.asarray(r["values"])
            ax[2].plot(x, r["sigma_id"], "o--" if grid == "thesis" else ":", ms=3, lw=0.8,
                       label=f"identified, {len(x)}")
        per = next(r["period_s"] for r in rows.values() if "rho_fl" in r)
        ax[1].axhline(1, color="k", lw=0.8)
        ax[1].set_xlabel(spec["label"])
        ax[1].set_ylabel(f"max |mu|^(dt/T)  (T = {per:.3g} s)")
        ax[1].set_title("exact: Floquet multipliers of the hover orbit")
        ax[1].legend(fontsize=7)
        ax[1].grid(alpha=0.3)
        ax[2].axhline(0, color="k", lw=0.8)
        ax[2].set_xlabel(spec["label"])
        ax[2].set_ylabel("growth rate of the least stable mode (1/s)")
        ax[2].set_title("ln(radius) / time: identified vs exact")
        ax[2].legend(fontsize=7)
        ax[2].grid(alpha=0.3)
    fig.suptitle(f"{name}: thesis fig. {spec['figure']} reproduced")
    return _save(fig, path)


def main(argv=None) -> int:
    from hphjax.io.results import write_json

    args = parse(argv)
    if args.rederive:
        path = Path(args.out) / "chapter4.json"
        ch4 = json.loads(path.read_text())
        for c in ch4["cases"].values():
            derive_agreement(c)
        write_json(path, ch4)
        print(f"rederived {path}")
        return 0
    setup(args)
    import jax

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    report = {"device": f"{jax.devices()[0].platform}:{jax.devices()[0].device_kind}",
              "devices": jax.device_count(), "smoke": args.smoke, "studies": {}}
    t_all = time.perf_counter()
    for name in args.studies:
        spec = STUDIES[name]
        rows = {}
        grids = [("thesis", args.coarse, not args.no_floquet)]
        if args.fine:
            grids.append(("fine", args.fine, not (args.no_floquet or args.no_fine_floquet)))
        for grid, n, fl in grids:
            print(f"[thesis_studies] {name}: {n} points, floquet={fl}", file=sys.stderr)
            rows[grid] = run_study(name, spec, n, fl, args, out)
        fig = figure(name, spec, rows, out / f"{name}.png")
        report["studies"][name] = {"thesis_figure": spec["figure"], "thesis_claim": spec["claim"],
                                   "grids": rows, "checks": check_claims(name, rows),
                                   "figure": str(fig)}
        write_json(out / "thesis_studies.json", report)
    report["total_s"] = time.perf_counter() - t_all
    if args.studies:
        write_json(out / "thesis_studies.json", report)
    if args.cases:
        prev = out / "chapter4.json"
        old = json.loads(prev.read_text()).get("cases", {}) if prev.is_file() else {}
        ch4 = {"device": report["device"], "smoke": args.smoke, "case_overrides": args.case_set,
               "floquet": not args.no_floquet, "git": _git_revision(),
               "command": "python experiments/thesis_studies.py --studies --cases "
                          + " ".join(args.cases), "cases": old}
        for name in args.cases:
            print(f"[thesis_studies] chapter 4.1 case {name}", file=sys.stderr)
            ch4["cases"][name] = run_case(name, CASES[name], args, out)
            write_json(out / "chapter4.json", ch4)
        for name, c in ch4["cases"].items():
            ex = c["exact"]
            print(f"{name}: thesis {c['thesis_verdict']}; identified {c['identified']['verdict']}"
                  f" {c['identified']['spectral_radius']:.4f} (order {c['identified']['order']});"
                  f" exact " + (f"{ex['verdict']} {ex['spectral_radius']:.4f}"
                                if ex["available"] else "n/a"))
    for name, st in report["studies"].items():
        print(f"{name}: checks {json.dumps(st['checks'])}")
        for grid, r in st["grids"].items():
            print(f"  {grid} ({r['n']} pts): {r['wall_s']:.0f} s, rho_id "
                  f"{np.nanmin(r['rho_id']):.5f}..{np.nanmax(r['rho_id']):.5f}"
                  + (f", rho_fl {np.nanmin(r['rho_fl']):.4f}..{np.nanmax(r['rho_fl']):.4f}"
                     if "rho_fl" in r else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
