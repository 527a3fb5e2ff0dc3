"""Design gradients on the real pipeline: AD against finite differences, and memory/time.

Three parts (``--parts``), each written to --out as JSON and a markdown table:

fd_floquet  Gamera (ground off, thesis), exact Floquet path: implicit-function gradients
            (`hphjax.optimize.gradients.floquet_grad_fn`) and jacfwd through the unrolled settle +
            Newton iterations against central differences of the whole Floquet pipeline
            (settle 40 periods from rest + 3 Newton steps), per parameter and step size,
            at the baseline and at the unstable all-rotor dihedral -5 deg.
fd_sysid    the identification path (simulate 50 s from rest -> N4SID order 3 on the
            samples after 5 s): jacfwd against central differences, with the thesis's
            channels (4 torques, 9 outputs) and with the excited channels only
            (`active_channels`), for the baseline and the thesis's 5 deg initial-roll case;
            with the singular values around the order and the log-gap order.
memory      one reverse-mode gradient (``jax.grad`` of the identified spectral radius with
            respect to 3 parameters) for rollouts of 1k, 5k, 10k steps with and without
            ``jax.checkpoint`` on the sample blocks, plus forward mode (jacfwd) and the
            Floquet gradient: XLA's compiled memory analysis (temporary buffers), compile
            and run time, and the process's peak RSS (each case in its own subprocess).

    python experiments/grad_memory.py --out runs/grad_memory [--smoke] [--parts ...]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

PARTS = ("fd_floquet", "fd_sysid", "scan", "memory")
FLOQUET_PARAMS = "dihedral_deg,carrier_z_m,pitch_scale,mass_scale,inertia_scale"
SYSID_PARAMS = "dihedral_deg,carrier_z_m,pitch_scale"
FD_STEPS = (1e-2, 1e-3, 1e-4, 1e-5)  # times each parameter's reference (1 deg, 1 m, 1)
BASE_SETS = ["ground.enabled=false"]


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="runs/grad_memory")
    p.add_argument("--parts", nargs="+", default=list(PARTS), choices=PARTS)
    p.add_argument("--lengths", nargs="+", type=int, default=[1000, 5000, 10000],
                   help="rollout lengths (steps) of the memory part")
    p.add_argument("--floquet-reverse", action="store_true",
                   help="memory: also compile jax.grad through the Floquet pipeline "
                        "(reverse over forward; slow to compile)")
    p.add_argument("--smoke", action="store_true", help="tiny sizes (a minute or two)")
    p.add_argument("--render", action="store_true",
                   help="only rewrite the markdown from the JSON files in --out")
    p.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = p.parse_args(argv)
    if a.smoke:
        a.lengths = [1000]
    return a


def _setup_jax():
    import jax

    jax.config.update("jax_enable_x64", True)
    cache = os.environ.get("HPHJAX_JAX_CACHE",
                           os.path.join(os.path.expanduser("~"), ".cache", "hphjax", "jax"))
    jax.config.update("jax_compilation_cache_dir", cache)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return jax


def _rel(ad, fd):
    """Relative error |ad - fd| / max(|ad|, |fd|) (0 when both are exactly 0)."""
    ad, fd = float(ad), float(fd)
    den = max(abs(ad), abs(fd))
    return 0.0 if den == 0.0 else abs(ad - fd) / den


def _pick(d: dict, key: str, idx: int | None):
    """Output ``key`` of a result dict, or its entry ``idx`` (one mode) when given."""
    a = np.asarray(d[key])
    return a if idx is None else a[idx]


def _cell(r, h):
    """A table cell: the relative error, or 'zero' when AD and FD are both below 1e-8 of
    the output's size (a derivative that vanishes by symmetry; FD then shows round-off)."""
    tol = 1e-8 * max(abs(r["value"]), 1.0)
    ad = r.get("ift", r.get("ad"))
    if max(abs(ad), abs(r[f"fd_{h:g}"])) < tol:
        return "zero"
    return f"{r[f'rel_{h:g}']:.1e}"


def _log(msg):
    sys.stderr.write(f"[grad_memory] {msg}\n")
    sys.stderr.flush()


# --------------------------------------------------------------------------- fd_floquet


def fd_floquet(args) -> dict:
    jax = _setup_jax()

    from hphjax.analysis import orbit
    from hphjax.model import rollout
    from hphjax.optimize import gradients as G
    from hphjax.vehicle import config

    sets = BASE_SETS + (["sim.dt=0.01"] if args.smoke else [])
    cases = {"baseline": [], "dihedral_-5": ["rotors.all.dihedral_deg=-5"]}
    v = config.load_vehicle("gamera", overrides=sets)
    sim = rollout.make_simulator(v)
    params = G.parse_params(FLOQUET_PARAMS, v)
    base0 = sim.default_design()
    steps = orbit.period_steps(sim, base0)
    fval = G.floquet_fn(sim, params, steps)
    val = jax.jit(fval)
    grad = jax.jit(G.floquet_grad_fn(sim, params, steps))
    # reverse mode (jax.grad) through the same IFT orbit: a second, independent derivative
    rev = jax.jit(jax.grad(lambda t, b: fval(t, b)[0]["radius"]))
    result = {"sets": sets, "orbit_start": "trim", "newton_iters": 8, "steps": steps,
              "params": [p.name for p in params], "fd_steps_rel": list(FD_STEPS), "cases": {}}
    for case, extra in cases.items():
        vc = config.load_vehicle("gamera", overrides=sets + extra)
        base = rollout.make_simulator(vc).default_design()
        th = G.get_values(base, params)

        def timed(fn, *a):
            jax.block_until_ready(fn(*a))  # compile (or cache) + warm-up
            t0 = time.perf_counter()
            r = jax.block_until_ready(fn(*a))
            return r, time.perf_counter() - t0

        (out, jac, _), t_grad = timed(grad, th, base)
        g_rev, t_unr = timed(rev, th, base)
        jac_u = {"radius": g_rev}
        _, t_val = timed(val, th, base)
        _log(f"{case}: forward grad {t_grad:.1f} s, reverse {t_unr:.1f} s, value {t_val:.1f} s")
        ref = np.array([p.ref for p in params])
        fds = {h: G.central_fd(lambda t, b=base: val(t, b)[0], np.asarray(th), h * ref)
               for h in FD_STEPS}
        starts = G.cluster_starts(np.asarray(out["abs_z"]))
        outputs = {"radius": ("radius", None), "mode2": ("abs_z", starts[1]),
                   "mode3": ("abs_z", starts[2]), "smooth_radius": ("smooth_radius", None),
                   "power": ("power", None), "hover_z": ("hover_z", None)}
        rows = []
        for oname, (key, idx) in outputs.items():
            for k, p in enumerate(params):
                ad = float(_pick(jac, key, idx)[k])
                row = {"output": oname, "param": p.name, "value": float(_pick(out, key, idx)),
                       "ift": ad}
                if oname == "radius":
                    row.update(reverse=float(jac_u["radius"][k]),
                               rel_reverse_vs_forward=_rel(jac_u["radius"][k], ad))
                for h in FD_STEPS:
                    row[f"fd_{h:g}"] = float(_pick(fds[h], key, idx)[k])
                    row[f"rel_{h:g}"] = _rel(ad, _pick(fds[h], key, idx)[k])
                rows.append(row)
        result["cases"][case] = {"residual": float(out["residual"]),
                                 "abs_z": np.asarray(out["abs_z"])[:6].tolist(),
                                 "seconds": {"grad": t_grad, "reverse": t_unr,
                                             "value": t_val},
                                 "rows": rows}
    return result


def fd_floquet_md(res: dict) -> str:
    hs = res["fd_steps_rel"]
    lines = []
    for case, c in res["cases"].items():
        lines.append(f"\n### Floquet path, {case} (orbit residual {c['residual']:.1e}; "
                     f"forward grad {c['seconds']['grad']:.1f} s, reverse (radius) "
                     f"{c['seconds']['reverse']:.1f} s, one value {c['seconds']['value']:.1f}"
                     " s)\n")
        lines.append("| output | param | IFT d/dp (forward) | reverse vs forward rel. | "
                     + " | ".join(f"rel. err FD h={h:g}" for h in hs) + " |")
        lines.append("|" + "---|" * (4 + len(hs)))
        for r in c["rows"]:
            lines.append(f"| {r['output']} | {r['param']} | {r['ift']:+.6e} | "
                         + (f"{r['rel_reverse_vs_forward']:.1e} | " if "reverse" in r
                            else "- | ")
                         + " | ".join(_cell(r, h) for h in hs) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- fd_sysid


def fd_sysid(args) -> dict:
    jax = _setup_jax()

    from hphjax.analysis import identification, sysid
    from hphjax.model import rollout
    from hphjax.optimize import gradients as G
    from hphjax.vehicle import config

    dur = 10.0 if args.smoke else 50.0
    spin = 2.0 if args.smoke else 5.0
    sets = BASE_SETS + [f"sim.duration={dur}"]
    cases = {"baseline": [], "roll5": ["initial.roll_deg=5.0"]}
    result = {"sets": sets, "spinup_s": spin, "order": 3, "params": SYSID_PARAMS.split(","),
              "fd_steps_rel": list(FD_STEPS), "cases": {}}
    for case, extra in cases.items():
        v = config.load_vehicle("gamera", overrides=sets + extra)
        sim = rollout.make_simulator(v)
        params = G.parse_params(SYSID_PARAMS, v)
        base = sim.default_design()
        th = G.get_values(base, params)
        tr = jax.jit(sim.rollout)(base)
        win = G.sysid_window(sim, sim.n_steps, sim.sample_every, spin)
        u, y = identification.thesis_io(tr)
        ins, outs = identification.active_channels(*identification.thesis_io(tr, win))
        for chan, kw in (("thesis", {}), ("active", {"inputs": ins, "outputs": outs})):
            f = G.sysid_fn(sim, params, spinup_s=spin, **kw)
            val = jax.jit(lambda t, f=f, b=base: f(t, b))
            vj = jax.jit(lambda t, f=f, b=base: G.value_and_jacfwd(lambda s: f(s, b), t))
            jax.block_until_ready(vj(th))
            t0 = time.perf_counter()
            out, jac = jax.block_until_ready(vj(th))
            t_jac = time.perf_counter() - t0
            uu = np.asarray(u)[:, list(ins)] if kw else np.asarray(u)
            yy = np.asarray(y)[:, list(outs)] if kw else np.asarray(y)
            try:
                auto = sysid.select_order(uu, yy, window=win, max_order=6)
            except ValueError as err:
                auto = f"failed: {err}"
            sv = np.asarray(out["singular_values"])
            ref = np.array([p.ref for p in params])
            fds = {h: G.central_fd(val, np.asarray(th), h * ref) for h in FD_STEPS}
            rows = []
            for oname, key, idx in (("radius", "radius", None), ("z2", "abs_z", 1),
                                    ("z3", "abs_z", 2), ("power", "power", None)):
                for k, p in enumerate(params):
                    ad = float(_pick(jac, key, idx)[k])
                    row = {"output": oname, "param": p.name, "value": float(_pick(out, key, idx)),
                           "ad": ad}
                    for h in FD_STEPS:
                        row[f"fd_{h:g}"] = float(_pick(fds[h], key, idx)[k])
                        row[f"rel_{h:g}"] = _rel(ad, _pick(fds[h], key, idx)[k])
                    rows.append(row)
            key = f"{case}/{chan}"
            result["cases"][key] = {
                "inputs": list(ins) if kw else list(range(u.shape[1])),
                "outputs": [identification.OUTPUT_NAMES[j] for j in (outs if kw else range(9))],
                "abs_z": np.asarray(out["abs_z"]).tolist(),
                "singular_values": sv[:6].tolist(), "s4_over_s3": float(sv[3] / sv[2]),
                "s3_over_s1": float(sv[2] / sv[0]),
                "min_rel_gap_first4": float(np.min(-np.diff(sv[:4]) / sv[:3])),
                "log_gap_order": auto, "seconds_jacfwd": t_jac, "rows": rows}
            _log(f"{key}: |z| {np.round(out['abs_z'], 5)}, auto order {auto}, "
                 f"jacfwd {t_jac:.1f} s")
    return result


def fd_sysid_md(res: dict) -> str:
    hs = res["fd_steps_rel"]
    lines = []
    for key, c in res["cases"].items():
        sv = ", ".join(f"{s:.3g}" for s in c["singular_values"][:5])
        lines.append(f"\n### sysid path, {key}: inputs {c['inputs']}, outputs "
                     f"{','.join(c['outputs'])}; |z| = {np.round(c['abs_z'], 5).tolist()}; "
                     f"singular values {sv}; log-gap order {c['log_gap_order']}\n")
        lines.append("| output | param | AD d/dp | " + " | ".join(f"FD h={h:g}" for h in hs)
                     + " | " + " | ".join(f"rel h={h:g}" for h in hs) + " |")
        lines.append("|" + "---|" * (3 + 2 * len(hs)))
        for r in c["rows"]:
            lines.append(f"| {r['output']} | {r['param']} | {r['ad']:+.4e} | "
                         + " | ".join(f"{r[f'fd_{h:g}']:+.4e}" for h in hs) + " | "
                         + " | ".join(_cell(r, h) for h in hs) + " |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- scan


def scan(args) -> dict:
    """Outputs of the identification path on a fine 1-D scan of the dihedral around the
    baseline / roll-5 design: is the disagreement with FD roughness (kinks, jumps) or
    a smooth but fast-varying function?"""
    jax = _setup_jax()
    import jax.numpy as jnp

    from hphjax.analysis import identification
    from hphjax.model import rollout
    from hphjax.optimize import gradients as G
    from hphjax.vehicle import config

    dur = 10.0 if args.smoke else 50.0
    n = 9 if args.smoke else 41
    res = {"cases": {}}
    for case, extra in (("roll5", ["initial.roll_deg=5.0"]), ("baseline", [])):
        v = config.load_vehicle("gamera", overrides=BASE_SETS + [f"sim.duration={dur}"] + extra)
        sim = rollout.make_simulator(v)
        base = sim.default_design()
        params = G.parse_params("dihedral_deg", v)
        tr = jax.jit(sim.rollout)(base)
        spin = 2.0 if args.smoke else 5.0
        win = G.sysid_window(sim, sim.n_steps, sim.sample_every, spin)
        ins, outs = identification.active_channels(*identification.thesis_io(tr, win))
        f = G.sysid_fn(sim, params, spinup_s=spin, inputs=ins, outputs=outs)
        vj = jax.jit(lambda t, f=f, b=base: G.value_and_jacfwd(lambda s: f(s, b), t))
        rows = {}
        for half in (1e-2, 1e-4):
            ds = np.linspace(-half, half, n)
            vals = [jax.tree.map(np.asarray, vj(jnp.asarray([d]))) for d in ds]
            rows[f"{half:g}"] = {
                "delta_deg": ds.tolist(),
                "radius": [float(o[0]["radius"]) for o in vals],
                "power": [float(o[0]["power"]) for o in vals],
                "d_radius": [float(o[1]["radius"][0]) for o in vals],
                "d_power": [float(o[1]["power"][0]) for o in vals]}
        res["cases"][case] = rows
        _log(f"scan {case} done")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(2, 4, figsize=(16, 6.5))
        for i, (case, rows) in enumerate(res["cases"].items()):
            for j, (half, r) in enumerate(rows.items()):
                for k, key in enumerate(("radius", "power")):
                    a = ax[i, 2 * j + k]
                    d = np.asarray(r["delta_deg"])
                    a.plot(d, r[key], ".-", label="value")
                    a2 = a.twinx()
                    a2.plot(d, r[f"d_{key}"], "r.", ms=3, label="AD slope")
                    a.set_title(f"{case}: {key}, dihedral +-{half} deg", fontsize=9)
                    a.set_xlabel("dihedral (deg)")
        fig.tight_layout()
        fig.savefig(Path(args.out) / "scan_sysid.png", dpi=100)
        plt.close(fig)
    except Exception as err:  # plotting is a convenience
        _log(f"plot failed: {err}")
    return res


def scan_md(res: dict) -> str:
    lines = ["| case | half width (deg) | radius range | power range (W) | AD d radius/d "
             "dihedral range | AD d power range |", "|---|---|---|---|---|---|"]
    for case, rows in res["cases"].items():
        for half, r in rows.items():
            lines.append(f"| {case} | {half} | {min(r['radius']):.6f}..{max(r['radius']):.6f}"
                         f" | {min(r['power']):.3f}..{max(r['power']):.3f} | "
                         f"{min(r['d_radius']):+.3g}..{max(r['d_radius']):+.3g} | "
                         f"{min(r['d_power']):+.3g}..{max(r['d_power']):+.3g} |")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- memory


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def child(cfg: dict) -> dict:
    """One memory/time measurement in this (fresh) process."""
    rss0 = _rss_mb()
    jax = _setup_jax()
    import jax.numpy as jnp

    from hphjax.analysis import orbit
    from hphjax.model import rollout
    from hphjax.optimize import gradients as G
    from hphjax.vehicle import config

    sets = BASE_SETS + cfg.get("sets", [])
    v = config.load_vehicle("gamera", overrides=sets)
    sim = rollout.make_simulator(v)
    base = sim.default_design()
    params = G.parse_params(SYSID_PARAMS, v)
    th = G.get_values(base, params)
    kind = cfg["kind"]
    if kind in ("sysid_rev", "sysid_fwd"):
        kw = dict(n_steps=cfg["n_steps"], sample_every=5, spinup_s=0.5, block_rows=4,
                  checkpoint=cfg.get("checkpoint", True))
        f = G.sysid_fn(sim, params, **kw)
        if kind == "sysid_rev":
            fn = jax.grad(lambda t: f(t, base)["radius"])
        else:
            fn = jax.jacfwd(lambda t: f(t, base)["radius"])
    elif kind == "floquet_ift":
        steps = orbit.period_steps(sim, base)
        g = G.floquet_grad_fn(sim, params, steps)
        fn = lambda t: g(t, base)[1]["radius"]  # noqa: E731
    elif kind == "floquet_rev":
        steps = orbit.period_steps(sim, base)
        g = G.floquet_fn(sim, params, steps)
        fn = jax.grad(lambda t: g(t, base)[0]["radius"])
    else:
        raise ValueError(kind)
    rss_build = _rss_mb()
    mem = G.compiled_memory(fn, th)
    compiled = mem.pop("compiled")
    rss_compile = _rss_mb()
    times = []
    for _ in range(cfg.get("repeats", 2)):
        t0 = time.perf_counter()
        g_val = jax.block_until_ready(compiled(th))
        times.append(time.perf_counter() - t0)
    return {**cfg, **mem, "run_s": min(times), "run_s_all": times,
            "grad": np.asarray(g_val).tolist(), "rss_start_mb": rss0,
            "rss_after_build_mb": rss_build, "rss_after_compile_mb": rss_compile,
            "rss_peak_mb": _rss_mb(), "jnp": str(jnp.zeros(1).dtype)}


def memory(args) -> dict:
    cfgs = []
    for n in args.lengths:
        for ck in (True, False):
            cfgs.append({"kind": "sysid_rev", "n_steps": n, "checkpoint": ck})
        cfgs.append({"kind": "sysid_fwd", "n_steps": n, "checkpoint": True})
    fl_sets = ["sim.dt=0.01"] if args.smoke else []
    cfgs.append({"kind": "floquet_ift", "n_steps": None, "sets": fl_sets, "repeats": 1})
    if args.floquet_reverse:
        cfgs.append({"kind": "floquet_rev", "n_steps": None, "sets": fl_sets, "repeats": 1})
    rows = []
    for cfg in cfgs:
        _log(f"memory: {cfg}")
        try:
            proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(cfg)],
                                  capture_output=True, text=True, timeout=1800)
            line = [ln for ln in proc.stdout.splitlines() if ln.startswith("{")]
            row = json.loads(line[-1]) if line else {**cfg, "error": proc.stderr[-2000:]}
        except subprocess.TimeoutExpired:
            row = {**cfg, "error": "timeout"}
        keys = ("temp_size_in_bytes", "compile_s", "run_s", "rss_peak_mb", "error")
        _log(f"  -> {({k: row.get(k) for k in keys})}")
        rows.append(row)
    return {"rows": rows}


def memory_md(res: dict) -> str:
    lines = ["| case | steps | checkpoint | XLA temp (MB) | compile (s) | one gradient (s) "
             "| peak RSS (MB) |", "|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        if "error" in r:
            lines.append(f"| {r['kind']} | {r.get('n_steps')} | {r.get('checkpoint')} | "
                         f"error: {str(r['error'])[-80:]!r} | | | |")
            continue
        lines.append(f"| {r['kind']} | {r.get('n_steps') or 'period 300'} | "
                     f"{r.get('checkpoint', '-')} | {r['temp_size_in_bytes'] / 1e6:.1f} | "
                     f"{r['compile_s']:.1f} | {r['run_s']:.2f} | {r['rss_peak_mb']:.0f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    args = parse(argv)
    if args.child is not None:
        print(json.dumps(child(json.loads(args.child))))
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    md = ["# Design gradients: AD vs finite differences, memory and time\n"]
    for part in args.parts:
        t0 = time.perf_counter()
        if args.render:
            res = json.loads((out / f"{part}.json").read_text())
        else:
            res = {"fd_floquet": fd_floquet, "fd_sysid": fd_sysid, "scan": scan,
                   "memory": memory}[part](args)
        if not args.render:
            res["seconds"] = time.perf_counter() - t0
            res["smoke"] = args.smoke
            from hphjax.io.results import write_json

            write_json(out / f"{part}.json", res)
        text = {"fd_floquet": fd_floquet_md, "fd_sysid": fd_sysid_md, "scan": scan_md,
                "memory": memory_md}[part](res)
        md.append(f"\n## {part}\n{text}")
        (out / "grad_memory.md").write_text("".join(md))
        print(text, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
