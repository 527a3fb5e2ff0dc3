"""Write + read cost of a sweep's store: the zarr store against the .npz chunk store it
replaced, side by side in one run, on synthetic cell values (no physics, nothing compiled).

Both stores get the same n x n factorial grid, the same fields (a default sweep's: about
twenty scalars per cell, the identified eigenvalues and 100-sample thumbnails) and the same
chunk size. Write: every chunk as a sweep writes it, then (npz) the assembly into
results.npz / (zarr) the run's attributes and consolidated metadata. Read: ``sweep.load``
(numpy arrays) and, for zarr, ``hphjax.load_sweep`` (the xarray.Dataset). The .npz store is
the module at ``--baseline`` (a git revision), loaded from git as it was.

Writes ``store_cost.json`` into --out (each timing the best of --repeats runs).

    python experiments/store_cost.py --n 256 --out experiments/results/store_cost
    python experiments/store_cost.py --smoke --out /tmp/store_cost
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
log = logging.getLogger("store_cost")

SCALARS = ["rho_id", "sigma_id", "steady_thrust_N", "steady_power_W", "steady_height_m",
           "min_height_m", "max_height_m", "max_drift_m", "final_drift_m", "final_speed_m_s",
           "max_attitude_deg", "max_rate_rad_s", "peak_torque_Nm", "steady_rpm",
           "box_exit_time_s"]
FLAGS = ["finite", "runaway", "left_box", "below_ground", "identified", "stable_id"]


def fields(thumbs: int) -> dict[str, dict]:
    f = {k: {"shape": [], "dtype": "float64"} for k in SCALARS}
    f.update({k: {"shape": [], "dtype": "bool"} for k in FLAGS})
    f["status"] = {"shape": [], "dtype": "int8"}
    f["eig_id"] = {"shape": [3], "dtype": "complex128"}
    f["thumb_pos"] = {"shape": [thumbs, 3], "dtype": "float64"}
    f["thumb_euler"] = {"shape": [thumbs, 3], "dtype": "float64"}
    return f


def manifest(n: int, chunk_size: int, thumbs: int, fmt: str) -> dict:
    from hphjax import sweep
    from hphjax.analysis.verdicts import FLOQUET_VERDICT, STATUS

    grid = sweep.make_grid([f"dihedral_deg=-5:5:{n}", f"carrier_z_m=-1:1:{n}"])
    m = {"format": fmt, "grid": grid.to_dict(), "vehicle": {"name": "synthetic"},
         "analysis": {}, "batch": 2, "chunk_size": chunk_size, "n_cells": grid.n_cells,
         "n_chunks": -(-grid.n_cells // chunk_size), "dtype": "float64",
         "fields": fields(thumbs), "status_codes": {str(k): s for k, s in STATUS.items()},
         "floquet_verdict_codes": {str(k): s for k, s in FLOQUET_VERDICT.items()},
         "floquet_steps": 0, "dt_sample": 0.04,
         "thumb_time": list(np.arange(thumbs) * 0.5), "identification": {},
         "versions": {}, "git_revision": None, "run": {}}
    return m


def chunk_values(m: dict, k: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    cs, n = m["chunk_size"], m["n_cells"]
    c = min(cs, n - k * cs)
    out = {}
    for name, spec in m["fields"].items():
        shape, dt = (c, *spec["shape"]), np.dtype(spec["dtype"])
        if dt.kind == "c":
            out[name] = rng.normal(size=shape) + 1j * rng.normal(size=shape)
        elif dt.kind == "b":
            out[name] = rng.normal(size=shape) > 0
        elif dt.kind == "i":
            out[name] = rng.integers(0, 4, size=shape).astype(dt)
        else:
            out[name] = rng.normal(size=shape)
    return out


def baseline_module(rev: str):
    """The .npz chunk store at git revision ``rev`` as a module."""
    text = subprocess.run(["git", "show", f"{rev}:hphjax/sweep/store.py"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout
    path = Path(tempfile.mkdtemp()) / "store_npz.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("store_npz", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["store_npz"] = mod  # (its dataclasses look their module up)
    spec.loader.exec_module(mod)
    return mod


def write_npz(old, out: Path, m: dict, seed: int) -> None:
    from hphjax.io.results import dumps

    rng = np.random.default_rng(seed)
    (out / "chunks").mkdir(parents=True)
    m = {**m, "store_hash": old.store_hash(m)}
    old.create_exclusive(out / "manifest.json", dumps(m).encode())
    for k in range(m["n_chunks"]):
        res = chunk_values(m, k, rng)
        lo = k * m["chunk_size"]
        res["cell_index"] = np.arange(lo, lo + len(res["status"]))
        res[old.STORE_HASH] = np.array(m["store_hash"])
        old._atomic_write_npz(old.chunk_path(out, k), res)
    old.assemble(out, timing={"device": "cpu"})


def write_zarr(out: Path, m: dict, seed: int) -> None:
    from hphjax import sweep
    from hphjax.io.results import dumps
    from hphjax.sweep import store

    rng = np.random.default_rng(seed)
    (out / "chunks").mkdir(parents=True)
    m = {**m, "store_hash": store.store_hash(m)}
    store.create_exclusive(out / store.MANIFEST, dumps(
        {"zarr_format": 3, "node_type": "group", "attributes": store.group_attrs(m)}).encode())
    arrays = store.ensure_arrays(out, m)
    for k in range(m["n_chunks"]):
        store.write_chunk(out, k, m, arrays, chunk_values(m, k, rng), m["store_hash"])
    sweep.finish(out, {"device": "cpu"})


def disk(out: Path) -> tuple[int, int]:
    files = [p for p in out.rglob("*") if p.is_file()]
    return sum(p.stat().st_size for p in files), len(files)


def best(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def parse(argv=None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="experiments/results/store_cost")
    p.add_argument("--n", type=int, default=256, help="points per axis (n x n cells)")
    p.add_argument("--chunk", type=int, default=1024, help="cells per chunk")
    p.add_argument("--thumbs", type=int, default=100, help="thumbnail samples per cell")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--baseline", default="main", help="git revision of the .npz store")
    p.add_argument("--smoke", action="store_true", help="a 16 x 16 grid, once")
    return p.parse_args(argv)


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="[store_cost] %(message)s")
    a = parse(argv)
    if a.smoke:
        a.n, a.chunk, a.repeats = 16, 64, 1
    from hphjax import sweep
    from hphjax.sweep import store

    old = baseline_module(a.baseline)
    rev = subprocess.run(["git", "rev-parse", "--short", a.baseline], cwd=ROOT,
                         capture_output=True, text=True).stdout.strip()
    work = Path(tempfile.mkdtemp(prefix="store_cost."))
    rows = {}
    try:
        for kind in ("npz", "zarr"):
            m = manifest(a.n, a.chunk, a.thumbs, old.FORMAT if kind == "npz" else store.FORMAT)
            d = work / kind

            def write(d=d, kind=kind, m=m):
                shutil.rmtree(d, ignore_errors=True)
                (write_npz(old, d, m, 0) if kind == "npz" else write_zarr(d, m, 0))

            w = best(write, a.repeats)
            r = best(lambda d=d, kind=kind: (old.load(d) if kind == "npz" else sweep.load(d)),
                     a.repeats)
            row = {"write_s": w, "read_s": r}
            if kind == "zarr":
                row["read_dataset_s"] = best(lambda d=d: sweep.load_sweep(d), a.repeats)
            row["disk_bytes"], row["files"] = disk(d)
            rows[kind] = row
            log.info("%s: write %.2f s, read %.2f s, %.1f MB in %d files", kind, w, r,
                     row["disk_bytes"] / 1e6, row["files"])
        a_old, a_new = old.load(work / "npz").arrays, sweep.load(work / "zarr").arrays
        same = all(np.array_equal(a_old[k], a_new[k], equal_nan=True) for k in a_new)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    ratio = {k: rows["zarr"][k] / rows["npz"][k] for k in ("write_s", "read_s", "disk_bytes")}
    doc = {"smoke": a.smoke, "n_cells": a.n * a.n, "grid": [a.n, a.n], "chunk_size": a.chunk,
           "thumb_samples": a.thumbs, "repeats": a.repeats, "baseline_revision": rev,
           "same_arrays": bool(same), "npz": rows["npz"], "zarr": rows["zarr"],
           "ratio_zarr_over_npz": ratio, "cell_bytes": store.cell_store_bytes(fields(a.thumbs)),
           "cpu": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
           "python": sys.version.split()[0]}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "store_cost.json").write_text(json.dumps(doc, indent=2) + "\n")
    log.info("zarr / npz: write %.2fx, read %.2fx, disk %.2fx (same arrays: %s)",
             ratio["write_s"], ratio["read_s"], ratio["disk_bytes"], same)
    return 0


if __name__ == "__main__":
    sys.exit(main())
