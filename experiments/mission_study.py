"""Can a rider fly the Gamera baseline through the Sikorsky prize?

Vehicle: the Gamera preset (thesis Table 4.1) with ground contact on (it starts at 0.65 m hub
height, settles onto the ground during spin-up and lifts off from it), ``powerplant.mode =
"rider"``: a first-class rider (AeroSandbox power_human fit of Wilson's data, CP/W' model),
gear 20 RPM rotor / 90 RPM cadence, drivetrain efficiency 0.95, the height-holding pilot
(target 3.5 m hub plane, 0.25 s reaction delay, 1 kW/s rate limit). 70 s missions.
The rider's body is NOT on board (``rider.mass = 0``, stated): the thesis's 22.2 kg carrier
with a weightless rider, the thesis's question of power and control; the vehicles that flew,
their pilots aboard, are experiments/flight_records.py's.

Steps (each a JSON entry in the result):
  1. baseline: the mission verdict of the first-class rider (and of the thesis's PID drive
     at 20 RPM, unlimited power), the energy budget of the rider flight;
  2. the least 60 s rider power that passes (bisection on the verdict), for both pilots;
  3. a sweep: rider 60 s power x collective pitch_scale (all rotors), one compiled vmapped
     function; the pass/fail map with the bisected required power per pitch
     (docs/img/mission_boundary.png);
  4. a gradient-based tuning run: from a failing design (pitch_scale 0.75 at the 450 W
     rider), minimise the rider's 60 s power P subject to smooth margin m(P, pitch) >= 0.02.
     The constraint is kept active: each iteration one value-and-gradient of m gives a
     damped Newton step on P towards m = 0.02 and, by the implicit-function theorem, the
     gradient of the required power P*(pitch), dP*/dpitch = -(dm/dpitch) / (dm/dP), on which
     optax Adam steps the pitch (bounded 0.5..2.2). The least passing iterate is checked by
     the hard verdict and a bisection at its pitch.

    python experiments/mission_study.py                 # full: writes
        experiments/results/mission_study.json, docs/img/mission_{baseline,boundary,tune}.png
    python experiments/mission_study.py --smoke         # seconds of simulated time, tiny grid
        (writes into runs/mission_smoke/)
    python experiments/mission_study.py --pid-check 43ded81^   # the thesis PID baseline
        (50 s, no ground) at a revision without the rider code vs this tree, bit for bit:
        experiments/results/mission_pid_check.json
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="short missions, tiny grid")
    p.add_argument("--out", default=None, help="JSON folder (default experiments/results, "
                   "smoke: runs/mission_smoke)")
    p.add_argument("--img", default=None, help="PNG folder (default docs/img; smoke: --out)")
    p.add_argument("--tune-steps", type=int, default=20)
    p.add_argument("--pid-check", default=None, metavar="REV",
                   help="only compare the PID baseline with the one at git revision REV")
    return p.parse_args(argv)


PID_RUN = """
import sys, jax, numpy as np
jax.config.update("jax_enable_x64", True)
import hphjax
from hphjax.vehicle import config
from hphjax.model import rollout
v = config.load_vehicle(preset="gamera", overrides=["ground.enabled=false"])
sim = rollout.make_simulator(v)
tr = jax.jit(sim.rollout)(sim.default_design()).to_numpy()
np.savez(sys.argv[1], **tr)
print(hphjax.__file__)
"""


def pid_check(rev: str, out: Path) -> dict:
    """Thesis baseline (PID, 50 s, no ground) at ``rev`` (a git worktree) and here."""
    import subprocess
    import tempfile

    tmp = Path(tempfile.mkdtemp())
    wt = tmp / "base"
    subprocess.run(["git", "worktree", "add", "--detach", str(wt), rev], cwd=ROOT,
                   check=True, capture_output=True)
    try:
        files = {}
        for name, src in (("base", wt), ("here", ROOT)):
            f = tmp / f"{name}.npz"
            env = {**os.environ, "PYTHONPATH": str(src)}
            r = subprocess.run([sys.executable, "-c", PID_RUN, str(f)], cwd=tmp, env=env,
                               check=True, capture_output=True, text=True)
            files[name] = (f, r.stdout.strip().splitlines()[-1])
        a, b = np.load(files["base"][0]), np.load(files["here"][0])
        same = sorted(a.files) == sorted(b.files) and all(
            np.array_equal(a[k], b[k]) for k in a.files)
        res = {"revision": rev, "package_base": files["base"][1],
               "package_here": files["here"][1], "arrays": sorted(a.files),
               "bit_identical": bool(same),
               "differing": [k for k in a.files if k in b.files
                             and not np.array_equal(a[k], b[k])],
               "peak_torque_Nm": float(b["torque_peak"].max()),
               "steady_torque_Nm": float(b["torque"][-1, 0]),
               "steady_shaft_power_W": float(b["power"][-1].sum()),
               "height_50s_m": float(b["pos"][-1, 2])}
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(wt)], cwd=ROOT,
                       capture_output=True)
    from hphjax.io.results import write_json

    write_json(out / "mission_pid_check.json", res)
    print(f"[mission] PID baseline vs {rev}: bit-identical {res['bit_identical']}",
          file=sys.stderr)
    return res


def main(argv=None) -> dict:
    a = parse(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    import jax
    import jax.numpy as jnp
    import optax

    from hphjax import cli
    from hphjax.analysis import mission
    from hphjax.io import plots_mission
    from hphjax.io.results import write_json
    from hphjax.model import rollout
    from hphjax.vehicle import config
    from hphjax.vehicle.units import rad_s_to_rpm

    cli.setup_jax(True)
    out = Path(a.out or (ROOT / ("runs/mission_smoke" if a.smoke else "experiments/results")))
    img = Path(a.img or (out if a.smoke else ROOT / "docs/img"))
    out.mkdir(parents=True, exist_ok=True)
    img.mkdir(parents=True, exist_ok=True)
    tag = "mission_smoke" if a.smoke else "mission"
    if a.pid_check:
        return pid_check(a.pid_check, out)
    if a.smoke:
        dur, rules = 6.0, mission.PrizeRules(height=1.0, duration=3.0)
        p60s, pitches, steps = np.array([300.0, 600.0]), np.array([0.8, 1.0]), 2
        bis_iters = 3
    else:
        dur, rules = 70.0, mission.PrizeRules()
        p60s = np.linspace(250.0, 750.0, 11)
        pitches = np.linspace(0.6, 2.2, 9)
        steps, bis_iters = a.tune_steps, 9
    sets = ["powerplant.mode=\"rider\"", f"sim.duration={dur}", "rider.mass=0"]
    v = config.load_vehicle(preset="gamera", overrides=sets)
    sim = rollout.make_simulator(v)
    base = sim.default_design()
    c = mission.default_below_hub(base)
    res = {"vehicle": "gamera (ground contact on)", "duration_s": dur,
           "rules": {"height_m": rules.height, "duration_s": rules.duration,
                     "box_m": rules.box, "cockpit_below_hub_m": float(c)},
           "rider": {"dataset": v.rider.dataset, "power_60s_W": float(base.rider.power_60s),
                     "cp_W": float(base.rider.cp), "wprime_J": float(base.rider.wprime),
                     "peak_power_W": float(base.rider.peak_power),
                     "gear": float(base.rider.gear[0]), "efficiency": float(base.rider.efficiency)},
           "pilot": {"law": v.pilot.law, "target_height_m": v.pilot.target_height,
                     "reaction_delay_s": v.pilot.reaction_delay,
                     "rate_limit_W_s": v.pilot.rate_limit}}
    t_all = time.perf_counter()

    def design(p60, ps):
        d = mission.with_power(base, p60)
        return d.replace(pitch_scale=jnp.full_like(base.pitch_scale, ps))

    def metrics(p60, ps):
        d = design(p60, ps)
        return mission.evaluate(sim.rollout(d), rules, d.rider, c)

    # 1. baseline ----------------------------------------------------------------------
    t0 = time.perf_counter()
    run = jax.jit(sim.rollout)
    tr = run(base)
    m = mission.to_python(mission.evaluate(tr, rules, base.rider, c))
    eb = mission.energy_balance(sim, base, tr)
    res["baseline"] = m
    res["energy_balance_J"] = {k: float(x[-1]) for k, x in eb.items() if k != "time"}
    res["energy_balance_J"]["max_abs_residual"] = float(np.max(np.abs(eb["residual"])))
    res["energy_balance_J"]["relative_residual"] = float(
        np.max(np.abs(eb["residual"])) / eb["e_rider"][-1])
    arr = tr.to_numpy()
    point = np.asarray(mission.cockpit_point(tr.pos, tr.euler, c))
    res["baseline"]["mean_rotor_rpm_last_10s"] = float(
        rad_s_to_rpm(np.mean(arr["omega"][arr["time"] > dur - 10])))
    res["baseline"]["peak_rider_power_W"] = float(arr["rider_power"].max())
    res["baseline"]["rider_power_last_10s_W"] = float(
        np.mean(arr["rider_power"][arr["time"] > dur - 10]))
    plots_mission.mission_figure(
        arr["time"], point, {"rider power": arr["rider_power"],
                             "envelope (R4)": arr["rider_power_env"],
                             "shaft power (sum)": arr["power"].sum(axis=1)},
        img / f"{tag}_baseline.png",
        f"Gamera, first-class rider (P60 {float(base.rider.power_60s):.0f} W), hold pilot: "
        f"{'PASS' if m['passed'] else 'FAIL'}", rules.height, rules.duration, rules.box,
        mission.flight_start(arr["time"], point[:, 2], rules.aloft_height))
    vp = config.load_vehicle(preset="gamera", overrides=[f"sim.duration={dur}"])
    simp = rollout.make_simulator(vp)
    dp = simp.default_design()
    trp = jax.jit(simp.rollout)(dp)
    res["baseline_pid_20rpm"] = mission.to_python(mission.evaluate(trp, rules, None, c))
    res["baseline_pid_20rpm"]["steady_shaft_power_W"] = float(np.asarray(trp.power)[-1].sum())
    # the same rider flight from a 1 deg initial roll (the box criterion; same compile)
    att = base.attitude.at[0].set(np.radians(1.0))
    trr = run(base.replace(attitude=att))
    res["baseline_roll_1deg"] = mission.to_python(mission.evaluate(trr, rules, base.rider, c))
    res["timing_baseline_s"] = time.perf_counter() - t0
    print(f"[mission] baseline: {m['passed']} max {m['max_height']:.3f} m, flight "
          f"{m['flight_time']:.1f} s, box {m['box_excursion']:.3g} m; energy residual "
          f"{res['energy_balance_J']['relative_residual']:.2e}", file=sys.stderr)

    # 2 + 3. sweep and bisection (one vmapped compiled function) ------------------------
    t0 = time.perf_counter()
    batch = jax.jit(jax.vmap(metrics))

    def bisect(ps, lo, hi, iters):
        lo, hi = np.full(len(ps), lo), np.full(len(ps), hi)
        ok_hi = np.asarray(batch(jnp.asarray(hi), jnp.asarray(ps))["passed"])
        for _ in range(iters):
            mid = 0.5 * (lo + hi)
            ok = np.asarray(batch(jnp.asarray(mid), jnp.asarray(ps))["passed"])
            hi, lo = np.where(ok, mid, hi), np.where(ok, lo, mid)
        return np.where(ok_hi, hi, np.nan)

    P, S = np.meshgrid(p60s, pitches, indexing="ij")
    g = batch(jnp.asarray(P.ravel()), jnp.asarray(S.ravel()))
    grid = {k: np.asarray(x).reshape(P.shape).T for k, x in g.items()}  # (pitch, p60)
    lo, hi = (250.0, 1000.0)
    req = bisect(pitches, lo, hi, bis_iters)
    res["sweep"] = {"p60_W": p60s.tolist(), "pitch_scale": pitches.tolist(),
                    "passed": grid["passed"].tolist(),
                    "smooth_margin": np.round(grid["smooth_margin"], 5).tolist(),
                    "max_height_m": np.round(grid["max_height"], 4).tolist(),
                    "flight_time_s": np.round(grid["flight_time"], 3).tolist(),
                    "required_p60_W": [None if not np.isfinite(x) else float(x) for x in req],
                    "bisection_resolution_W": (hi - lo) / 2 ** bis_iters}
    ib = int(np.argmin(np.where(np.isfinite(req), req, np.inf)))
    res["sweep"]["best_pitch_scale"] = float(pitches[ib])
    res["sweep"]["best_required_p60_W"] = float(req[ib])
    k1 = int(np.argmin(np.abs(pitches - 1.0)))
    res["required_p60_W_baseline_hold_pilot"] = float(req[k1]) if pitches[k1] == 1.0 else None
    plots_mission.boundary_figure(
        p60s, pitches, grid["smooth_margin"], grid["passed"], img / f"{tag}_boundary.png",
        "collective pitch_scale (all rotors)",
        "Gamera + rider: Sikorsky-prize pass/fail", req)
    res["timing_sweep_s"] = time.perf_counter() - t0
    print(f"[mission] sweep {P.size} cells + bisection in {res['timing_sweep_s']:.1f} s; "
          f"required P60 at pitch 1: {res['required_p60_W_baseline_hold_pilot']}",
          file=sys.stderr)
    # the profile pilot at the baseline pitch (climb power, then hold power)
    vpr = config.load_vehicle(preset="gamera", overrides=[*sets, 'pilot.law="profile"'])
    simpr = rollout.make_simulator(vpr)
    runpr = jax.jit(simpr.rollout)
    p_prof, hist = mission.required_power(runpr, simpr.default_design(), rules, lo=lo, hi=hi,
                                          tol=(hi - lo) / 2 ** bis_iters)
    res["required_p60_W_baseline_profile_pilot"] = p_prof
    res["profile_pilot"] = {"climb_power_W": vpr.pilot.climb_power,
                            "climb_time_s": vpr.pilot.climb_time,
                            "hold_power_W": vpr.pilot.hold_power, "bisection": hist}

    # 4. tuning -------------------------------------------------------------------------
    t0 = time.perf_counter()
    target, pitch_lo, pitch_hi = 0.02, 0.5, 2.2
    x = np.array([450.0, 0.75])  # (p60 W, pitch_scale): fails

    def margin(x):
        mm = metrics(x[0], x[1])
        return mm["smooth_margin"], mm
    vg = jax.jit(jax.value_and_grad(margin, has_aux=True))
    opt = optax.adam(0.1)
    st = opt.init(jnp.asarray(x[1]))
    path = []
    for it in range(steps):
        (mv, mm), gr = vg(jnp.asarray(x))
        gp, gs = float(gr[0]), float(gr[1])
        path.append({"iter": it, "p60_W": float(x[0]), "pitch_scale": float(x[1]),
                     "smooth_margin": float(mv), "dm_dp60_per_W": gp, "dm_dpitch": gs,
                     "passed": bool(mm["passed"]), "max_height_m": float(mm["max_height"]),
                     "flight_time_s": float(mm["flight_time"])})
        print(f"[mission] tune {it}: P60 {x[0]:.1f} W pitch {x[1]:.4f} margin {float(mv):.4f} "
              f"passed {bool(mm['passed'])}", file=sys.stderr)
        dpdpitch = -gs / gp if gp > 1e-9 else 0.0  # IFT: slope of the required power
        up, st = opt.update(jnp.asarray(dpdpitch), st)
        pitch = float(np.clip(x[1] + float(up), pitch_lo, pitch_hi))
        # Newton on P towards m = target at the new pitch (first order in both variables)
        dm = gs * (pitch - x[1])
        dp = (target - float(mv) - dm) / gp if gp > 1e-9 else 50.0
        x = np.array([float(np.clip(x[0] + np.clip(dp, -100.0, 100.0), 100.0, 2000.0)),
                      pitch])
    passing = [q for q in path if q["passed"]]
    best = min(passing, key=lambda q: q["p60_W"]) if passing else None
    res["tune"] = {"start": path[0], "path": path, "best_passing": best,
                   "method": "min P60 s.t. smooth margin >= 0.02: damped Newton on P60, "
                             "Adam (lr 0.1) on pitch_scale with the IFT gradient "
                             "dP*/dpitch = -(dm/dpitch)/(dm/dP60)"}
    if best is not None:
        req_b = bisect(np.array([best["pitch_scale"]]), lo, hi, bis_iters)[0]
        res["tune"]["bisected_p60_at_tuned_pitch_W"] = float(req_b)
    res["timing_tune_s"] = time.perf_counter() - t0
    if path:
        _tune_figure(path, img / f"{tag}_tune.png")
    res["timing_total_s"] = time.perf_counter() - t_all
    res["device"] = str(jax.devices()[0])
    f = out / f"{tag}_study.json"
    write_json(f, res)
    print(f"[mission] wrote {f}; tune best {best}", file=sys.stderr)
    return res


def _tune_figure(path, file):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    it = [q["iter"] for q in path]
    ok = [q["passed"] for q in path]
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.6))
    for a, key, lab in ((ax[0], "p60_W", "rider 60 s power (W)"),
                        (ax[1], "pitch_scale", "pitch_scale"),
                        (ax[2], "smooth_margin", "smooth margin")):
        y = [q[key] for q in path]
        a.plot(it, y, "k.-", lw=1)
        a.plot([i for i, o in zip(it, ok) if o], [v for v, o in zip(y, ok) if o], "go",
               mfc="none", label="passes")
        a.set(xlabel="iteration", ylabel=lab)
    ax[2].axhline(0.02, color="tab:red", ls="--", lw=0.8, label="target 0.02")
    ax[2].legend(fontsize=8)
    fig.suptitle("tuning: least rider power that passes (Newton on power, IFT gradient on "
                 "pitch)")
    fig.tight_layout()
    fig.savefig(file, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
