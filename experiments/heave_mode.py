"""Heave (vertical) mode of the Gamera baseline under each inflow model.

For aero.inflow in local | momentum | pitt_peters | tiploss: simulate the thesis baseline
(Table 4.1, ground contact off as in the thesis) until it has settled into its ground-effect
hover, then continue two copies side by side, one with a vertical velocity kick dv. The
difference of the two responses, dw(t) = w_kicked - w_reference, is the heave mode's free
response with the slow drift of the baseline removed. It is fitted by
  - first order: log |dw| = c - sigma t over its first decay (rate sigma, tau = 1/sigma),
    (the heave damping, tens of ms),
  - second order on the height offset dz after that transient (the slow height mode set by
    the ground-effect gradient dkG/dz and, for pitt_peters, the inflow lag):
    dz[k] = a1 dz[k-1] + a2 dz[k-2] (least squares, Prony); poles s = ln(z) / dt_sample,
    with natural frequency and damping ratio when complex.
The fitted first-order rate is compared with the quasi-steady heave damping of the force
function alone, Z_w = -(sum_rotors dT/dVc) / M at the hover (jax.grad of hover_loads).
A model whose no-ground baseline does not hover (it falls through z = 0 during spin-up,
e.g. pitt_peters: the blades stall in the fast initial drop and the state stays in the
windmill-brake branch) is rerun with ground contact during spin-up; once it has lifted off
the ground force is ~exp(-z/s) = 0, and the table notes it.
Prints a table and writes heave_mode.png and heave_mode.json to --out.

    python experiments/heave_mode.py --out runs/heave_mode [--smoke]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

MODELS = ("local", "momentum", "pitt_peters", "tiploss")
HEIGHT_FIT_START = 1.0  # s after the kick: the fast heave transient (tau < 0.1 s) is over


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/heave_mode", help="output folder")
    p.add_argument("--models", nargs="+", default=list(MODELS), choices=MODELS)
    p.add_argument("--settle", type=float, default=50.0, help="s before the kick")
    p.add_argument("--window", type=float, default=30.0, help="s of response after the kick")
    p.add_argument("--chunk", type=float, default=10.0, help="s per compiled chunk")
    p.add_argument("--dv", type=float, default=0.05, help="vertical velocity kick, m/s")
    p.add_argument("--set", action="append", default=[], metavar="PATH=VALUE",
                   help="extra vehicle overrides")
    p.add_argument("--smoke", action="store_true", help="tiny run for CI (seconds)")
    a = p.parse_args(argv)
    if a.smoke:
        a.settle, a.window, a.chunk = 1.0, 1.0, 1.0
        a.set = [*a.set, "rotors.all.n_elements=2"]
    return a


def fit_first_order(t: np.ndarray, dw: np.ndarray) -> float:
    """Decay rate sigma (1/s) of |dw| from its peak down to 5 % of it (log-linear fit)."""
    a = np.abs(dw)
    k0 = int(np.argmax(a))
    below = np.nonzero(a[k0:] < 0.05 * a[k0])[0]
    k1 = k0 + (int(below[0]) if below.size else len(a) - k0)
    if k1 - k0 < 3:
        return float("nan")
    slope = np.polyfit(t[k0:k1], np.log(a[k0:k1] + 1e-300), 1)[0]
    return float(-slope)


def fit_second_order(dt: float, dw: np.ndarray) -> np.ndarray:
    """Continuous poles (2,) complex of dw[k] = a1 dw[k-1] + a2 dw[k-2] (least squares)."""
    A = np.stack([dw[1:-1], dw[:-2]], axis=1)
    coef, *_ = np.linalg.lstsq(A, dw[2:], rcond=None)
    z = np.roots([1.0, -coef[0], -coef[1]]).astype(complex)
    return np.log(z) / dt


def _settle_and_kick(sim, design, args):
    """Settle a pair of identical states, kick the second one; return the traces."""
    import jax
    import jax.numpy as jnp

    mx, props = sim.model(design)
    n_chunk = int(round(args.chunk / sim.dt))

    def chunk(st):
        def step(s, _):
            s = sim.step(mx, props, design, s)
            return s, (s.data.qpos[2], s.data.qvel[2])
        return jax.lax.scan(step, st, None, length=n_chunk)

    f = jax.jit(jax.vmap(chunk))
    st0 = sim.init_state(mx, design)
    st = jax.tree.map(lambda x: jnp.stack([x, x]), st0)
    zs = []
    for _ in range(max(1, round(args.settle / args.chunk))):
        st, (z, w) = f(st)
        zs.append(np.asarray(z[0]))
    settled = jax.tree.map(lambda x: x[0], st)
    data = st.data
    st = st._replace(data=data.replace(qvel=data.qvel.at[1, 2].add(args.dv)))
    dz, dw = [], []
    for _ in range(max(1, round(args.window / args.chunk))):
        st, (z, w) = f(st)
        dz.append(np.asarray(z[1] - z[0]))
        dw.append(np.asarray(w[1] - w[0]))
    return settled, np.concatenate(zs), np.concatenate(dz), np.concatenate(dw), props


def quasi_steady_rate(sim, props, settled) -> float:
    """-(sum_rotors dT/dVc) / M at the settled hover: the heave damping Z_w of the force
    function alone (thrust derivative with rotor speed, height and any inflow state frozen)."""
    import dataclasses

    import jax
    import jax.numpy as jnp

    from hphjax.model import aero

    idx = sim.index
    d = settled.data
    omega = jnp.asarray(idx.spin) * d.qvel[idx.hub_dof]
    zr = d.qpos[2] / jnp.asarray(idx.radius)
    if sim.opts.inflow == "pitt_peters":
        props = dataclasses.replace(props, inflow_state=settled.inflow[idx.el_rotor])

    def thrust(vc):
        return aero.hover_loads(props, sim.opts, idx, omega, zr, vc)[0].sum()

    mass = float(sim.built.mj_model.body_mass.sum())
    return float(-jax.grad(thrust)(jnp.asarray(0.0, d.qpos.dtype)) / mass)


def run_model(inflow: str, args) -> dict:
    from hphjax.model import rollout
    from hphjax.vehicle import config

    t0 = time.perf_counter()
    for ground in ("false", "true"):
        v = config.load_vehicle("gamera", overrides=[f'aero.inflow="{inflow}"',
                                                     f"ground.enabled={ground}", *args.set])
        sim = rollout.make_simulator(v)
        design = sim.default_design()
        settled, zs, dz, dw, props = _settle_and_kick(sim, design, args)
        hover_z = float(zs[-1])
        if hover_z > 0.3 or args.smoke:  # hovering (in the thesis's sense: no ground needed)
            break
        sys.stderr.write(f"[heave_mode] {inflow}: no hover without ground (z = {hover_z:.1f} m "
                         "after settling): spin up on the ground instead\n")
    wall = time.perf_counter() - t0
    ts = sim.dt
    t = ts * np.arange(1, len(dw) + 1)
    sigma1 = fit_first_order(t, dw)
    # height mode: second-order (Prony) fit of dz after the fast heave transient, 0.05 s samples
    dec = max(1, int(round(0.05 / ts)))
    k0 = int(round(HEIGHT_FIT_START / ts))
    poles = fit_second_order(ts * dec, dz[k0::dec]) if len(dz) > k0 + 6 * dec else np.full(
        2, np.nan + 0j)
    slow = poles[np.argmax(poles.real)] if np.all(np.isfinite(poles)) else complex("nan")
    wn = float(abs(slow))
    return dict(inflow=inflow, ground_during_spinup=ground == "true", hover_z=hover_z,
                hover_w=float(settled.data.qvel[2]), rate_1st=sigma1,
                tau_1st=1.0 / sigma1 if sigma1 > 0 else float("inf"),
                rate_qs=quasi_steady_rate(sim, props, settled),
                poles_height=[[float(p.real), float(p.imag)] for p in poles],
                rate_slow=float(-slow.real),
                tau_slow=float(-1.0 / slow.real) if slow.real < 0 else float("inf"),
                omega_n=wn, zeta=float(-slow.real / wn) if wn > 0 else float("nan"),
                wall_s=wall, t=t[::dec].tolist(), dw=dw[::dec].tolist(), dz=dz[::dec].tolist())


def plot(results: list[dict], path: Path, dv: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True)
    for r in results:
        t = np.asarray(r["t"])
        lab = (f"{r['inflow']}: z={r['hover_z']:.2f} m, rate_w={r['rate_1st']:.3g}/s, "
               f"tau_z={r['tau_slow']:.3g} s")
        ax[0].plot(t, np.asarray(r["dw"]) / dv, label=lab)
        ax[1].plot(t, np.asarray(r["dz"]), label=r["inflow"])
    ax[0].set_ylabel("dw / dv")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"Gamera baseline, heave response to a {dv} m/s kick (ground off)")
    ax[1].set_ylabel("dz (m)")
    ax[0].set_xscale("symlog", linthresh=1.0)
    ax[0].set_xlim(0.0, max(float(np.asarray(r["t"])[-1]) for r in results))
    ax[1].set_xlabel("time after kick (s)")
    ax[1].axhline(0, color="k", lw=0.5)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    args = parse(argv)
    import jax

    jax.config.update("jax_enable_x64", True)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for m in args.models:
        sys.stderr.write(f"[heave_mode] {m} ...\n")
        results.append(run_model(m, args))
    head = (f"{'inflow':>12s} {'hover z':>8s} {'rate_w':>8s} {'tau_w':>8s} {'Z_w qs':>8s} "
            f"{'pole 1':>8s} {'pole 2':>8s} {'tau_z':>8s}  note")
    lines = [head, " " * 12 + f" {'m':>8s} {'1/s':>8s} {'s':>8s} {'1/s':>8s} {'1/s':>8s} "
             f"{'1/s':>8s} {'s':>8s}"]
    for r in results:
        note = "spin-up on the ground" if r["ground_during_spinup"] else ""
        (p1r, p1i), (p2r, p2i) = r["poles_height"]
        if abs(p1i) > 0:
            note += f" complex: wn {r['omega_n']:.3g} rad/s zeta {r['zeta']:.3g}"
        lines.append(f"{r['inflow']:>12s} {r['hover_z']:8.3f} {r['rate_1st']:8.3f} "
                     f"{r['tau_1st']:8.4f} {r['rate_qs']:8.3f} {p1r:8.4f} {p2r:8.4f} "
                     f"{r['tau_slow']:8.2f}  {note}")
    lines.append("rate_w, tau_w: first-order fit of the vertical-velocity decay dw (peak to 5 %); "
                 "Z_w qs: -(sum dT/dVc)/M of the force function at the hover; pole 1, 2: "
                 f"real parts of a second-order (Prony) fit of the height response dz from "
                 f"{HEIGHT_FIT_START:g} s on; tau_z = -1/(slowest pole)")
    print("\n".join(lines))
    plot(results, out / "heave_mode.png", args.dv)
    summary = [{k: v for k, v in r.items() if k not in ("t", "dw", "dz")} for r in results]
    np.savez(out / "heave_mode.npz", **{f"{r['inflow']}_{k}": np.asarray(r[k]) for r in results
                                        for k in ("t", "dw", "dz")})
    from hphjax.io.results import write_json

    write_json(out / "heave_mode.json",
               dict(settle_s=args.settle, window_s=args.window, dv=args.dv, smoke=args.smoke,
                    overrides=args.set, results=summary), indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
