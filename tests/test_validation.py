"""Validation experiment (experiments/validation.py): its independent numpy BEMT, its agreement
with hphjax's BEMT, and the committed results.

References: Leishman's closed-form annulus inflow (Principles of Helicopter Aerodynamics, 2nd
ed., eq. 3.59; thesis eq. 2.50) for the numpy solver in the small-angle limit; hphjax's BEMT
(`hphjax.model.aero.hover_loads`) at the same discretisation; the tip Reynolds numbers the thesis
states (sec. 3.4.2).
"""

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "experiments" / "results" / "validation" / "validation.json"
# exact-angle momentum balance vs the small-angle closed form: O(phi^2) ~ 1e-5 at 0.01 rad
SMALL_ANGLE_RTOL = 1e-3
# numpy (exact angles, drag in the momentum balance) vs hphjax (eq. 2.50: small angles, no
# drag) at 10 stations: measured 0.5 % in CT and 0.04 % in CP on the GETR and FSTR
CT_RTOL, CP_RTOL = 1e-2, 2e-3
# 200 annuli vs hphjax's 10 elements along the committed curves: measured <= 0.55 %
CURVE_CP_RTOL = 1.5e-2


def _validation():
    spec = importlib.util.spec_from_file_location("validation", ROOT / "experiments" /
                                                  "validation.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_numpy_bemt_reproduces_the_closed_form_inflow_at_small_angles():
    V = _validation()
    sigma, a, theta, n = 0.1, 2 * math.pi, 0.01, 50
    out = V.bemt_numpy(theta, sigma, V.LinearPolar(a, 0.0, 0.0, 10.0), 100.0, 0.1, 100.0, n)
    r = (np.arange(n) + 0.5) / n
    lam = sigma * a / 16 * (np.sqrt(1 + 32 * theta * r / (sigma * a)) - 1)  # eq. 3.59
    kg = V.kg_atlas_np(100.0)
    np.testing.assert_allclose(out["lambda"], kg * lam, rtol=SMALL_ANGLE_RTOL)
    # without drag and at kG ~ 1 the blade-element thrust equals the annulus momentum thrust
    np.testing.assert_allclose(out["CT"], np.sum(4 * (out["lambda"] / kg) ** 2 * r / n),
                               rtol=SMALL_ANGLE_RTOL)


@pytest.mark.parametrize("preset,rpm,zr", [("test_stand_getr", 82.0, 2.0),
                                           ("test_stand_fstr", 18.0, 0.1)])
def test_numpy_bemt_matches_hphjax_at_the_same_stations(preset, rpm, zr):
    from hphjax.vehicle import config

    V = _validation()
    v = config.load_vehicle(preset=preset)
    r, af = v.rotors[0], v.rotors[0].airfoil
    pitches = np.array([2.0, 5.0, 8.0])
    h = V.hphjax_sweep(v, pitches, rpm, zr)
    vt = 2 * math.pi * rpm / 60 * r.radius
    sigma = r.n_blades * r.chord / (math.pi * r.radius)
    pol = V.LinearPolar(af.cl_alpha, af.cd0, af.k, af.cl_max, af.cd90)
    rows = [V.bemt_numpy(math.radians(p), sigma, pol, vt, r.chord, zr, r.n_elements)
            for p in pitches]
    np.testing.assert_allclose([x["CT"] for x in rows], h["CT"], rtol=CT_RTOL)
    np.testing.assert_allclose([x["CP"] for x in rows], h["CP"], rtol=CP_RTOL)


def test_committed_validation_results_are_current_and_consistent():
    V = _validation()
    d = json.loads(RESULTS.read_text())
    assert set(d["cases"]) == set(V.CASES) and not d["smoke"]
    for name, c in d["cases"].items():
        if c["thesis_tip_reynolds"]:
            assert c["tip_reynolds"] == pytest.approx(c["thesis_tip_reynolds"], rel=5e-3), name
        for probe, row in c["cp_at_ct"].items():
            if row["hphjax"] is not None and row["numpy_bemt"] is not None:
                assert row["hphjax"] == pytest.approx(row["numpy_bemt"], rel=CURVE_CP_RTOL), \
                    (name, probe)
    # the numpy curves of one case recomputed from the script give the committed numbers
    c = d["cases"]["fstr_z01"]
    from hphjax.vehicle import config

    v = config.load_vehicle(preset=c["preset"])
    af = v.rotors[0].airfoil
    pol = V.LinearPolar(af.cl_alpha, af.cd0, af.k, af.cl_max, af.cd90)
    vt = 2 * math.pi * c["rpm"] / 60 * c["radius_m"]
    ct = [V.bemt_numpy(math.radians(p), c["solidity"], pol, vt, c["chord_m"], c["z_over_r"],
                       c["numpy_annuli"])["CT"] for p in c["pitch_deg"]]
    np.testing.assert_allclose(ct, c["curves"]["numpy_bemt"]["CT"], rtol=1e-10, atol=1e-14)
