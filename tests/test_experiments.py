"""Every experiment script imports, parses its arguments and offers a --smoke mode.

Running every --smoke end to end costs several minutes of JAX compiles each on 2 CPU cores,
more than the suite's budget; this catches the common rot (an import or API that moved).
"""

import importlib
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hphjax import sweep

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "experiments").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_experiment_has_a_smoke_mode_and_imports(script):
    r = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "--smoke" in r.stdout
    # the library names the script imports lazily (inside functions) resolve too
    for line in script.read_text().splitlines():
        line = line.strip()
        if not (line.startswith("from hphjax") and " import " in line):
            continue
        mod, names = line[5:].split(" import ", 1)
        m = importlib.import_module(mod.strip())
        for name in names.split("#")[0].split(","):
            name = name.strip().split(" as ")[0].strip("() ")
            if name:
                assert hasattr(m, name) or importlib.util.find_spec(
                    f"{m.__name__}.{name}") is not None, (script.name, line)


# experiments whose --smoke runs in seconds on 2 CPU cores: run end to end, so that their
# numbers, not just their imports, cannot rot (the rest cost minutes of JAX compiles each)
FAST_SMOKE = {"validation.py": "validation.json", "report.py": None}


@pytest.mark.parametrize("script", sorted(FAST_SMOKE))
def test_fast_experiments_run_their_smoke_mode(script, tmp_path):
    args = [sys.executable, str(ROOT / "experiments" / script), "--smoke"]
    if FAST_SMOKE[script]:
        args += ["--out", str(tmp_path)]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    if FAST_SMOKE[script]:
        d = json.loads((tmp_path / FAST_SMOKE[script]).read_text())
        assert d["smoke"] is True and d["cases"]


IDENTIFICATION_STUDY = ROOT / "experiments" / "identification_study.py"
BAD_EXC = (("foo=1", "'foo=1'"), ("excitation.records=x", "excitation.records='x'"),
           ("excitation.records=1", "excitation.records=1"))


def _bad_exc_refused_in_one_line(tmp_path):
    """A bad --exc: exit code 2 and one stderr line naming it, before any compute."""
    for bad, field in BAD_EXC:
        r = subprocess.run([sys.executable, str(IDENTIFICATION_STUDY), "--exc", bad, "--out",
                            str(tmp_path)], capture_output=True, text=True, timeout=300,
                           cwd=ROOT)
        lines = [ln for ln in r.stderr.splitlines() if "--exc" in ln]
        assert r.returncode == 2 and len(lines) == 1 and field in lines[0], r.stderr[-2000:]


def test_identification_study_smoke_pieces_without_the_sweep(tmp_path, monkeypatch):
    """What experiments/identification_study.py --smoke checks, short of its sweep (run end
    to end in the regression tier): main() merges an --exc override into the studies'
    designed experiment (the Analysis the sweep stores) on the smoke's 2-cell grid and writes
    the report; the figure draws 2 cells with no exact values (the smoke has none: the figure
    once failed on them); a bad --exc is refused in one line with exit code 2."""
    spec = importlib.util.spec_from_file_location("identification_study", IDENTIFICATION_STUDY)
    ids = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(ids)  # a fresh copy: main() edits its STUDIES table
    grids = {}

    def run_study(name, args, out):  # the sweep's place: run_study's grid and Analysis
        st = ids.STUDIES[name]
        grids[name] = sweep.make_grid([f"{p}={lo}:{hi}:{args.n}" for p, lo, hi in st["axes"]])
        return {"n_cells": grids[name].n_cells,
                "analysis": ids.analysis(st, args.smoke).to_dict(),
                "metrics": {}, "noise": {"metrics": {}}}

    monkeypatch.setattr(ids, "run_study", run_study)
    assert ids.main(["--smoke", "--exc", "excitation.seed=3", "--host-devices", "1", "--out",
                     str(tmp_path)]) == 0
    st = json.loads((tmp_path / "identification.json").read_text())["studies"]
    row = st["gamera_dihedral"]
    assert list(st) == ["gamera_dihedral"]
    assert row["analysis"]["excitation"]["seed"] == 3 and row["n_cells"] == 2
    x = np.asarray(grids["gamera_dihedral"].cell_values())[:, 0]
    assert x.shape == (2,) and x[0] < x[1]  # the smoke's dihedral -5 and 5 deg
    sigma = np.array([-0.02, 0.01])
    a = {"coord:dihedral_deg": x, "sigma_fl": np.full(2, np.nan), "sigma_xid": sigma,
         "sigma_lo_xid": sigma - 0.005, "sigma_hi_xid": sigma + 0.005,
         "sigma_id": sigma + 0.002}
    path = ids.figure("gamera_dihedral", ids.STUDIES["gamera_dihedral"], a,
                      {"sigma_xid": sigma + 0.001}, tmp_path / "gamera_dihedral.png")
    assert path.stat().st_size > 10_000
    _bad_exc_refused_in_one_line(tmp_path)


@pytest.mark.regression
def test_identification_study_smoke_and_its_exc_overrides(tmp_path):
    """experiments/identification_study.py --smoke end to end (its figure once failed on the
    smoke's missing exact values), an --exc override reaching the stored Analysis, and a bad
    --exc refused in one line with exit code 2 before any compute."""
    r = subprocess.run([sys.executable, str(IDENTIFICATION_STUDY), "--smoke", "--exc",
                        "excitation.seed=3", "--out", str(tmp_path)], capture_output=True,
                       text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    st = json.loads((tmp_path / "identification.json").read_text())["studies"]
    row = st["gamera_dihedral"]
    assert row["analysis"]["excitation"]["seed"] == 3 and row["n_cells"] == 2
    assert len(row["values"]["sigma_xid"]) == 2 and (tmp_path / "gamera_dihedral.png").exists()
    _bad_exc_refused_in_one_line(tmp_path)


@pytest.mark.regression
def test_identification_study_direct_map_against_the_committed_exact_values(tmp_path):
    """The direct (sweep-free) path on a 2-D study: every 8th point of each axis of the
    committed map2d (exact exponents from its Floquet sweep) is flown with the designed
    experiment and identified; the identified exponents must match those exact ones
    (an independent computation: the monodromy of the hover orbit) and keep the grid."""
    exact = ROOT / "experiments" / "results" / "identification" / "identification.json"
    r = subprocess.run([sys.executable, str(IDENTIFICATION_STUDY), "--direct", "--studies",
                        "map2d", "--every", "8", "--exact", str(exact), "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    row = json.loads((tmp_path / "identification.json").read_text())["studies"]["map2d"]
    ref = json.loads(exact.read_text())["studies"]["map2d"]["values"]
    val = row["values"]
    assert row["n_cells"] == 4 and np.shape(val["sigma_xid"]) == (2, 2)
    for axis in ("coord:dihedral_deg", "coord:carrier_z_m"):
        assert val[axis] == ref[axis][::8]
    sfl = np.asarray(ref["sigma_fl"])[::8, ::8]
    sx = np.asarray(val["sigma_xid"])
    assert np.all(np.abs(sx - sfl) <= np.maximum(0.1 * np.abs(sfl), 0.005)), (sx, sfl)
    assert np.array_equal(np.asarray(val["verdict_xid"]), np.where(sfl > 0, 2, 0))
    assert row["analysis"]["excitation"]["records"] == 8 and (tmp_path / "map2d.png").exists()
