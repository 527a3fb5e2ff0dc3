"""The benchmark suite at its full sizes (or tiny with --smoke), one JSON.

    python experiments/bench_suite.py --smoke            # everything tiny (CPU, minutes)
    python experiments/bench_suite.py                    # the full (GPU) sizes
    python experiments/bench_suite.py --map-size 128 --floquet-map-size 16 --out $OUT

Each part is one ``hphjax bench`` process (float32 and float64 need their own process, and
the CPU's host-device split happens before JAX starts), run under its own time limit so a
slow part cannot take the others with it; the parts' bench.json files are merged into
``OUT/bench_suite_<device>.json`` and their figures copied to ``FIGS/bench_<part>_<device>.png``.

Parts, in priority order (default sizes: the full ones):
  peers         MJX vs MuJoCo C (naive loop, lockstep, mujoco.rollout) at batch 64, float64
  map           a 256 x 256 Gamera map (65,536 designs x 50 s, identification), by stage
  rollout_f32   rollout throughput, float32, batch 1 .. 65536        (target >= 3e7 steps/s)
  map_floquet   a 64 x 64 map with the exact multipliers, by stage
  grad          the vmapped spectral-radius gradient vs forward, 64 cells
  rollout_f64   rollout throughput in float64
  scaling       cost vs elements per blade and simulated time (batch 1024)
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NO_GROUND = ["--map-set", "ground.enabled=false", "--map-set", "initial.roll_deg=5"]


def parts(a) -> dict[str, list[str]]:
    """Each part's ``hphjax bench`` arguments."""
    if a.smoke:
        tiny = ["--steps", "20", "--repeat", "1"]
        short = ["--map-set", "sim.duration=15", "--map-batch", "2"]
        return {
            "rollout_f32": ["--suite", "rollout", "--float32", "--batch", "1", "4", *tiny],
            "rollout_f64": ["--suite", "rollout", "--batch", "1", "4", *tiny],
            "peers": ["--suite", "peers", "--peer-batch", "4", "--check-steps", "20", *tiny],
            "map": ["--suite", "map", "--map-grid", "dihedral_deg=-5:5:2", *NO_GROUND, *short,
                    "--repeat", "1"],
            "map_floquet": ["--suite", "map", "--map-grid", "dihedral_deg=-5:5:2", *NO_GROUND,
                            *short, "--map-floquet", "--floquet-newton", "1", "--repeat", "1"],
            "grad": ["--suite", "grad", "--grad-cells", "2", "--floquet-newton", "1",
                     *NO_GROUND, "--repeat", "1"],
            "scaling": ["--suite", "scaling", "--batch", "2", "--elements", "5,10",
                        "--scale-steps", "20,40", "--scale-batch", "2", *tiny],
        }
    n, nf = a.map_size, a.floquet_map_size
    grid = [f"--map-grid=dihedral_deg=-5:5:{n}", f"--map-grid=carrier_z_m=-1:1:{n}"]
    fgrid = [f"--map-grid=dihedral_deg=-5:5:{nf}", f"--map-grid=carrier_z_m=-1:1:{nf}"]
    batches = [str(b) for b in a.batches]
    return {  # in priority order (a --deadline-s cuts the last ones)
        "peers": ["--suite", "peers", "--peer-batch", str(a.peer_batch)],
        "map": ["--suite", "map", *grid, *NO_GROUND, "--repeat", "1", "--id-forms",
                a.id_forms, *(["--no-end-to-end"] if a.map_no_end_to_end else [])],
        "rollout_f32": ["--suite", "rollout", "--float32", "--batch", *batches],
        "map_floquet": ["--suite", "map", *fgrid, *NO_GROUND, "--map-floquet",
                        "--repeat", "1", *([] if a.floquet_end_to_end else ["--no-end-to-end"])],
        "grad": ["--suite", "grad", "--grad-cells", str(a.grad_cells), *NO_GROUND,
                 "--repeat", "1"],
        "rollout_f64": ["--suite", "rollout", "--batch", *batches],
        "scaling": ["--suite", "scaling", "--batch", str(a.scale_batch), "--elements",
                    a.elements, "--scale-steps", a.scale_steps, "--scale-batch",
                    str(a.scale_batch), "--repeat", "1"],
    }


def device_tag(kind: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", kind.lower()).strip("_") or "cpu"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--smoke", action="store_true", help="everything tiny (a CPU check)")
    p.add_argument("--only", default="", help="comma-separated parts (default all)")
    p.add_argument("--out", default=str(ROOT / "experiments" / "results"),
                   help="folder of bench_suite_<device>.json and the parts' folders")
    p.add_argument("--figs", default=str(ROOT / "docs" / "img"), help="figure folder")
    p.add_argument("--map-size", type=int, default=256, help="cells per map axis (full size: 256)")
    p.add_argument("--floquet-map-size", type=int, default=64,
                   help="cells per axis of the exact map (full size: 64)")
    p.add_argument("--floquet-end-to-end", action="store_true",
                   help="map_floquet: also the sweep's own evaluate (doubles its time)")
    p.add_argument("--map-no-end-to-end", action="store_true",
                   help="map: the stages only, without the sweep's own evaluate (which runs "
                        "the map twice more; time the user's command with `hphjax sweep`)")
    p.add_argument("--grad-cells", type=int, default=64)
    p.add_argument("--peer-batch", type=int, default=64)
    p.add_argument("--scale-batch", type=int, default=1024)
    p.add_argument("--batches", type=int, nargs="+",
                   default=[1, 64, 1024, 8192, 32768, 65536])
    p.add_argument("--id-forms", default="vmap,map",
                   help="identification batching compared in the map part")
    p.add_argument("--elements", default="5,10,20,40", help="scaling: elements per blade")
    p.add_argument("--scale-steps", default="500,1000,2000,4000", help="scaling: steps")
    p.add_argument("--part-timeout", type=float, default=600.0, help="s per part")
    p.add_argument("--deadline-s", type=float, default=None,
                   help="s for the whole run: each part gets what is left (the merged JSON "
                        "is rewritten after every part, so a cut run keeps its numbers)")
    p.add_argument("--sharded", action="store_true",
                   help="shard over every device (CPU: the host devices, one per core)")
    a = p.parse_args(argv)
    todo = parts(a)
    if a.only:
        keep = [s.strip() for s in a.only.split(",") if s.strip()]
        bad = [k for k in keep if k not in todo]
        if bad:
            p.error(f"--only {bad[0]!r}: allowed {','.join(todo)}")
        todo = {k: todo[k] for k in keep}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="bench_suite_", dir=out))
    merged: dict = {"smoke": a.smoke, "argv": sys.argv[1:], "parts": {}}
    env = {**os.environ, "OPENBLAS_NUM_THREADS": os.environ.get("OPENBLAS_NUM_THREADS", "1")}
    t_start = time.perf_counter()
    figs = Path(a.figs)
    figs.mkdir(parents=True, exist_ok=True)

    def write() -> Path:
        kinds = [e["result"]["device_info"]["device_kind"]
                 for e in merged["parts"].values() if "result" in e]
        tag = device_tag(kinds[0] if kinds else "unknown") + ("_smoke" if a.smoke else "")
        merged["device"] = kinds[0] if kinds else None
        for name, e in merged["parts"].items():
            if "figures" in e:
                continue
            for f in (e.get("result") or {}).get("files", [])[1:]:
                dst = figs / f"{Path(f).stem}_{name}_{tag}.png"
                shutil.copyfile(f, dst)
                rel = dst.resolve().relative_to(ROOT) if dst.resolve().is_relative_to(ROOT) \
                    else dst
                e.setdefault("figures", []).append(str(rel))
        path = out / f"bench_suite_{tag}.json"
        from hphjax.io.results import write_json

        write_json(path, merged)
        return path

    path = None
    for name, args in todo.items():
        limit = a.part_timeout
        if a.deadline_s is not None:
            limit = min(limit, a.deadline_s - (time.perf_counter() - t_start))
            if limit < 20:
                merged["parts"][name] = {"rc": "skipped (deadline)"}
                continue
        d = work / name
        cmd = [sys.executable, "-m", "hphjax.cli", "bench", "--preset", "gamera", *args,
               *(["--sharded"] if a.sharded else []), "--json", "--out", str(d)]
        sys.stderr.write(f"[bench_suite] {name}: {' '.join(cmd[2:])}\n")
        t0 = time.perf_counter()
        try:
            r = subprocess.run(cmd, env=env, timeout=limit, cwd=ROOT,
                               stdout=subprocess.DEVNULL)
            rc = r.returncode
        except subprocess.TimeoutExpired:
            rc = "timeout"
        wall = time.perf_counter() - t0
        entry: dict = {"command": " ".join(["hphjax", *cmd[3:]]), "rc": rc, "wall_s": wall}
        if (d / "bench.json").exists():
            entry["result"] = json.loads((d / "bench.json").read_text())
        merged["parts"][name] = entry
        sys.stderr.write(f"[bench_suite] {name}: rc {rc}, {wall:.0f} s\n")
        path = write()
    path = write()
    shutil.rmtree(work, ignore_errors=True)
    sys.stderr.write(f"[bench_suite] wrote {path}\n")
    return 0 if all(e["rc"] == 0 for e in merged["parts"].values()) else 1


if __name__ == "__main__":
    raise SystemExit(main())
