"""The flown-vehicle presets and the flight-records study: each against an independent number.

- the presets' masses against the published empty and gross masses (the compiled model's
  total body mass, with the pilot on board);
- the hover power of a flown rotor out of ground effect against momentum theory with a
  figure of merit;
- the study's plumbing on a small shape (``--smoke``: three elements a blade, 4 s flights);
- in the regression tier, the full-size Atlas mission against the committed study.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import pytest

from hphjax import cli
from hphjax.analysis import performance
from hphjax.model import model, rider
from hphjax.vehicle import config

ROOT = Path(__file__).resolve().parents[1]
_SPEC = importlib.util.spec_from_file_location("flight_records",
                                               ROOT / "experiments/flight_records.py")
flight_records = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(flight_records)
RESULTS = ROOT / "experiments/results/flight_records/flight_records.json"

# published masses, kg: (empty, gross or None); pilot masses are the presets' own
PUBLISHED = {
    "atlas": (55.1, 130.1),  # 121.5 lb empty, 286.9 lb gross (americanhelicopter.museum)
    "gamera_ii": (32.2, None),  # 71 lb (gizmag 2012-06-15)
    "yuri_i": (38.0, None),  # ja.wikipedia YURI-I
    "da_vinci_iii_1989": (44.0, None),  # New Scientist 1989-12-23
}
MASS_TOL = 0.01  # the presets round the published pounds to 0.1 kg


@pytest.mark.parametrize("name", sorted(PUBLISHED))
def test_flown_presets_weigh_what_was_published(name):
    v = config.load_vehicle(preset=name)
    assert v.rider.mass is not None and v.rider.mass > 40
    assert v.record.flight_time is not None and v.record.source
    vb, summary = rider.on_board(v)
    total = float(model.build(vb).mj_model.body_mass.sum())
    empty, gross = PUBLISHED[name]
    assert total == pytest.approx(summary["gross_mass_kg"], rel=1e-12)
    assert total - v.rider.mass == pytest.approx(empty, rel=MASS_TOL)
    if gross is not None:
        assert total == pytest.approx(gross, rel=MASS_TOL)


KAPPA_MAX = 1.15  # induced-power factor over the ideal: uniform inflow is 1, real rotors 1.1-1.2


def test_atlas_rotor_hover_power_against_momentum_theory():
    """Out of ground effect the BEMT shaft power of one Atlas rotor at 9.7 RPM lies between
    the momentum ideal plus the least profile power, T^1.5 / sqrt(2 rho A) + P0(Cd0), and
    kappa times the ideal plus the largest, P0(Cd0 + K Cl_max^2) (Leishman, Principles of
    Helicopter Aerodynamics, eqs. 2.15 and 3.95: P = kappa P_ideal + P0, with
    P0 = rho/2 sum_j Nb c_j dr (Omega r_j)^3 Cd), the profile sums taken here over the
    preset's element chords."""
    v = config.load_vehicle(preset="atlas", overrides=['aero.ground_effect="none"'])
    hp = performance.hover_performance(v, rotor=0, rpm=9.7, height_ratio=2.0)
    r = v.rotors[0]
    rho, om = v.env.rho, 9.7 * 2 * math.pi / 60
    ideal = hp["thrust_N"] ** 1.5 / math.sqrt(2 * rho * math.pi * r.radius ** 2)
    x0, n = r.root_cutout, r.n_elements
    dr = (1 - x0) * r.radius / n
    s3 = sum(c * dr * (om * (x0 + (j + 0.5) * (1 - x0) / n) * r.radius) ** 3
             for j, c in enumerate(r.chord))
    af = r.airfoil
    cd0 = af.cd0 if isinstance(af.cd0, float) else max(af.cd0)
    k = af.k if isinstance(af.k, float) else max(af.k)
    p0_lo = 0.5 * rho * r.n_blades * s3 * cd0
    p0_hi = 0.5 * rho * r.n_blades * s3 * (cd0 + k * af.cl_max ** 2)
    assert ideal + p0_lo <= hp["power_W"] <= KAPPA_MAX * ideal + p0_hi
    assert hp["thrust_N"] > 100.0  # a lifting rotor, not a trivial zero


def test_flight_records_smoke(tmp_path):
    """The study end to end on a small shape: the rows, the ratios, the JSON and the figure."""
    res = flight_records.main(["--smoke", "--out", str(tmp_path)])
    rows = res["rows"]
    assert res["comparable_numbers"] >= 2
    for r in rows:
        if isinstance(r["ratio"], float):
            assert r["ratio"] == pytest.approx(r["predicted"] / r["record"])
    data = json.loads((tmp_path / "flight_records_smoke.json").read_text())
    assert data["vehicles"]["gamera_ii"]["flights"]["pilot_on_board"]["pilot_mass_kg"] == 61.2
    assert (tmp_path / "flight_records_smoke.png").stat().st_size > 20_000


@pytest.mark.regression
def test_atlas_mission_reproduces_the_committed_study(tmp_path, capsys):
    """``hphjax mission --preset atlas`` (70 s, full size) gives the study's verdict and
    margins (the study's mission flight is the same vehicle, pilot and target)."""
    ref = json.loads(RESULTS.read_text())["vehicles"]["atlas"]["flights"]["mission"]
    assert cli.main(["mission", "--preset", "atlas", "--json", "--out", str(tmp_path)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["passed"] == ref["passed"]
    for k in ("max_height", "flight_time", "drift_m", "margin_energy"):
        assert res[k] == pytest.approx(ref[k], rel=1e-6, abs=1e-9), k
