"""Every experiment script imports, parses its arguments and offers a --smoke mode.

Running every --smoke end to end costs several minutes of JAX compiles each on 2 CPU cores,
more than the suite's budget; this catches the common rot (an import or API that moved).
"""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "experiments").glob("*.py"))


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_experiment_has_a_smoke_mode_and_imports(script):
    r = subprocess.run([sys.executable, str(script), "--help"], capture_output=True,
                       text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "--smoke" in r.stdout
    # the library names the script imports lazily (inside functions) resolve too
    import importlib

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
        import json

        d = json.loads((tmp_path / FAST_SMOKE[script]).read_text())
        assert d["smoke"] is True and d["cases"]


@pytest.mark.slow  # a sweep compile (thesis rollout + designed experiment), ~2 min cold
def test_identification_study_smoke_and_its_exc_overrides(tmp_path):
    """experiments/identification_study.py --smoke end to end (its figure once failed on the
    smoke's missing exact values), an --exc override reaching the stored Analysis, and a bad
    --exc refused in one line with exit code 2 before any compute."""
    import json

    script = str(ROOT / "experiments" / "identification_study.py")
    r = subprocess.run([sys.executable, script, "--smoke", "--exc", "exc_seed=3", "--out",
                        str(tmp_path)], capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    st = json.loads((tmp_path / "identification.json").read_text())["studies"]
    row = st["gamera_dihedral"]
    assert row["analysis"]["exc_seed"] == 3 and row["n_cells"] == 2
    assert len(row["values"]["sigma_xid"]) == 2 and (tmp_path / "gamera_dihedral.png").exists()
    for bad, field in (("foo=1", "'foo=1'"), ("exc_records=x", "exc_records='x'"),
                       ("exc_records=1", "exc_records=1")):
        r = subprocess.run([sys.executable, script, "--exc", bad, "--out", str(tmp_path)],
                           capture_output=True, text=True, timeout=300, cwd=ROOT)
        lines = [ln for ln in r.stderr.splitlines() if "--exc" in ln]
        assert r.returncode == 2 and len(lines) == 1 and field in lines[0], r.stderr[-2000:]


@pytest.mark.slow  # one compile of the designed experiment and the identification, ~1.5 min
def test_identification_study_direct_map_against_the_committed_exact_values(tmp_path):
    """The direct (sweep-free) path on a 2-D study: every 8th point of each axis of the
    committed map2d (exact exponents from its Floquet sweep) is flown with the designed
    experiment and identified; the identified exponents must match those exact ones
    (an independent computation: the monodromy of the hover orbit) and keep the grid."""
    import json

    import numpy as np

    exact = ROOT / "experiments" / "results" / "identification" / "identification.json"
    script = str(ROOT / "experiments" / "identification_study.py")
    r = subprocess.run([sys.executable, script, "--direct", "--studies", "map2d", "--every",
                        "8", "--exact", str(exact), "--out", str(tmp_path)],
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
    assert row["analysis"]["exc_records"] == 8 and (tmp_path / "map2d.png").exists()
