"""NeuralFoil polar tables (`hphjax.vehicle.polars`) and the tabulated-airfoil BEMT path.

References: NeuralFoil itself (recomputed when installed, the version that built the tables),
NeuralFoil's values at off-grid points stored with each table (provenance in the JSON), and
the closed-form linear-lift, parabolic-drag BEMT (eq. 2.41, 2.44) for a table built from that
same polar.
"""

import dataclasses
import importlib.util
import math
import tomllib
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from hphjax.model import aero, model
from hphjax.vehicle import config, derived, errors, polars, schema

ROOT = Path(__file__).resolve().parents[1]
EXPECTED = {"e387", "naca0012", "dae11", "dae21", "dae31"}
# the stored values are NeuralFoil's, rounded to polars.DIGITS significant digits
STORED_RTOL = 10.0 ** (1 - polars.DIGITS)
# bilinear interpolation between grid points 0.25 deg and a factor 1.26 in Re apart: NeuralFoil
# moves by at most these between grid points over the stored samples (measured 0.010, 1.9 %)
INTERP_CL_ATOL = 0.015
INTERP_CD_RTOL = 0.03
# the linear-parabolic table is exact in Cl; Cd = cd0 + K Cl^2 interpolated linearly in alpha
# errs by K cl_alpha^2 dalpha^2 / 8 ~ 5e-8 (dalpha = 0.05 deg): 1e-5 relative on the power
TABLE_VS_CLOSED_RTOL = 1e-5


def test_stored_tables_have_provenance_and_the_config_shape():
    assert EXPECTED <= set(polars.names())
    for name in EXPECTED:
        t = polars.load(name)
        p = t["provenance"]
        assert p["neuralfoil"] and p["model_size"] and p["date"] and p["coordinates"]
        na, nre = len(t["alpha_deg"]), len(t["reynolds"])
        for key in ("cl", "cd", "confidence"):
            assert np.asarray(t[key]).shape == (nre, na), (name, key)
        assert np.all(np.diff(t["alpha_deg"]) > 0) and np.all(np.diff(t["reynolds"]) > 0)
        tab = config.airfoil_table(name)
        assert isinstance(tab, schema.AirfoilTable) and len(tab.cl) == nre


def test_interpolated_tables_match_neuralfoil_off_the_grid():
    """Stored NeuralFoil samples at off-grid (alpha, Re) vs the table's bilinear value."""
    for name in EXPECTED:
        t = polars.load(name)
        s = t["samples"]
        cl, cd = polars.interpolate(t, s["alpha_deg"], s["reynolds"])
        np.testing.assert_allclose(cl, s["cl"], atol=INTERP_CL_ATOL, rtol=0, err_msg=name)
        np.testing.assert_allclose(cd, s["cd"], rtol=INTERP_CD_RTOL, err_msg=name)


@pytest.mark.skipif(importlib.util.find_spec("neuralfoil") is None,
                    reason="neuralfoil not installed (pip install -e .[test])")
def test_stored_tables_reproduce_neuralfoil_at_grid_and_sample_points():
    import neuralfoil

    rng = np.random.default_rng(0)
    for name in EXPECTED:
        t = polars.load(name)
        if t["provenance"]["neuralfoil"] != neuralfoil.__version__:
            pytest.skip(f"tables built with neuralfoil {t['provenance']['neuralfoil']}, "
                        f"installed {neuralfoil.__version__}")
        i = rng.integers(0, len(t["reynolds"]), 6)
        j = rng.integers(0, len(t["alpha_deg"]), 6)
        a = np.asarray(t["alpha_deg"])[j]
        re = np.asarray(t["reynolds"])[i]
        got = polars.neuralfoil_coefficients(name, a, re, t["provenance"]["model_size"],
                                             t["provenance"]["n_crit"])
        np.testing.assert_allclose(np.asarray(t["cl"])[i, j], got["cl"], rtol=STORED_RTOL,
                                   atol=1e-9, err_msg=name)
        np.testing.assert_allclose(np.asarray(t["cd"])[i, j], got["cd"], rtol=STORED_RTOL,
                                   err_msg=name)
        s = t["samples"]
        got = polars.neuralfoil_coefficients(name, s["alpha_deg"], s["reynolds"],
                                             t["provenance"]["model_size"])
        np.testing.assert_allclose(s["cl"], got["cl"], rtol=1e-9, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(s["cd"], got["cd"], rtol=1e-9, err_msg=name)


def _loads(v, height_ratio):
    b = model.build(v)
    props = aero.element_props(v, b.index)
    omega = 2 * math.pi * v.powerplant.rpm / 60
    T, Q, P, diag = aero.hover_loads(props, aero.options(v), b.index,
                                     jnp.full(v.n_rotors, omega), height_ratio)
    return np.asarray(T), np.asarray(P), diag


@pytest.mark.parametrize("height_ratio", [2.0, 0.1])
def test_bemt_with_the_linear_parabolic_table_reproduces_the_closed_form(height_ratio):
    base = config.load_vehicle("test_stand",
                               overrides=["rotors.0.pitch_deg=[2,3,4,5,6,7,8,8.5,9,9.5]"])
    af = base.rotors[0].airfoil
    t = polars.linear_parabolic_table(af.cl_alpha, af.cd0, af.k)
    tab = schema.AirfoilTable(alpha_deg=tuple(t["alpha_deg"]), reynolds=tuple(t["reynolds"]),
                              cl=tuple(map(tuple, t["cl"])), cd=tuple(map(tuple, t["cd"])))
    v_tab = dataclasses.replace(base, rotors=(dataclasses.replace(
        base.rotors[0], airfoil=dataclasses.replace(af, table=tab)),))
    T0, P0, d0 = _loads(base, height_ratio)
    T1, P1, d1 = _loads(v_tab, height_ratio)
    assert not np.any(np.asarray(d0["stalled"])) and not np.any(np.asarray(d1["stalled"]))
    np.testing.assert_allclose(np.asarray(d1["cl"]), np.asarray(d0["cl"]), rtol=1e-12)
    np.testing.assert_allclose(T1, T0, rtol=TABLE_VS_CLOSED_RTOL)
    np.testing.assert_allclose(P1, P0, rtol=TABLE_VS_CLOSED_RTOL)


def test_named_polar_reaches_the_vehicle_and_the_example_config_is_the_stored_table():
    v = config.load_with_polar(preset="gamera", polar="e387")
    t = polars.load("e387")
    assert all(r.airfoil.table == config.airfoil_table("e387") for r in v.rotors)
    fit = polars.linear_fit(t, math.sqrt(t["reynolds"][0] * t["reynolds"][-1]))
    assert v.rotors[0].airfoil.cl_alpha == pytest.approx(fit["cl_alpha"], rel=1e-12)
    path = ROOT / "experiments" / "configs" / "gamera_e387.toml"
    raw = tomllib.loads(path.read_text())["rotor_template"]["airfoil"]["table"]
    for key in ("alpha_deg", "reynolds", "cl", "cd"):
        assert raw[key] == t[key], key
    vc = config.load_vehicle(path=path)
    assert vc.rotors[3].airfoil.table == config.airfoil_table("e387")
    # E387 is cambered: zero lift near -3.6 deg (NeuralFoil; UIUC wind-tunnel data: about -3 to
    # -4 deg), and Cl at 5 deg near 0.95 at Re 3e5
    f3 = polars.linear_fit(t, 3e5)
    assert -4.5 < f3["alpha0_deg"] < -3.0
    cl5, _ = polars.interpolate(t, np.array([5.0]), np.array([3e5]))
    assert 0.85 < cl5[0] < 1.05


# --------------------------------------------------------------------------- zero-lift angle


def _eq_2_50_numpy(v, height_ratio: float, alpha0_deg: float) -> tuple[float, float, np.ndarray]:
    """Thrust, power and lambda (ne,) of rotor 0 written out in numpy: eq. 2.50 at the pitch
    from zero lift theta - alpha0, kG (Atlas, eq. 2.55) on the inflow, alpha = theta - phi
    (2.39-2.40), Cl = a (alpha - alpha0) (2.41), Cd = cd0 + K Cl^2 (2.44), forces 2.42-2.48."""
    r = v.rotors[0]
    af = r.airfoil
    n, R, nb = r.n_elements, r.radius, r.n_blades
    x = np.asarray(derived.element_r(r))
    dr = (1.0 - r.root_cutout) * R / n
    theta = np.radians(np.broadcast_to(np.asarray(r.pitch_deg, float), (n,)))
    a0 = math.radians(alpha0_deg)
    sa = nb * r.chord / (math.pi * R) * af.cl_alpha  # sigma Cl_alpha
    lam = sa / 16.0 * (np.sqrt(1.0 + 32.0 * (theta - a0) * x / sa) - 1.0)  # (2.50)
    lam = lam / (1.0 + (0.25 / height_ratio) ** 2)  # kG (2.55), Atlas curve
    om = 2.0 * math.pi * v.powerplant.rpm / 60.0
    ut, up = om * x * R, lam * om * R
    phi = np.arctan2(up, ut)
    cl = af.cl_alpha * (theta - phi - a0)
    cd = af.cd0 + af.k * cl**2
    q = 0.5 * v.env.rho * (ut**2 + up**2) * r.chord * dr
    fz = q * (cl * np.cos(phi) - cd * np.sin(phi))
    fx = q * (cd * np.cos(phi) + cl * np.sin(phi))
    return nb * fz.sum(), nb * om * np.sum(fx * x * R), lam


@pytest.mark.parametrize("height_ratio", [2.0, 0.1])
def test_closed_form_inflow_of_a_shifted_linear_table_is_eq_2_50_at_theta_minus_alpha0(
        height_ratio):
    """A table Cl = a (alpha - alpha0) of a cambered section (alpha0 = -3.6 deg, E387's) with
    the airfoil's alpha0_deg: the hphjax eq. 2.50 BEMT equals eq. 2.50 written out in numpy
    at theta - alpha0, with the linear polar and with the table."""
    a0 = -3.6
    sets = ["rotors.0.pitch_deg=[-1,0,1,2,3,4,4.5,5,5.5,6]", f"rotors.0.airfoil.alpha0_deg={a0}"]
    base = config.load_vehicle("test_stand", overrides=sets)
    af = base.rotors[0].airfoil
    t = polars.linear_parabolic_table(af.cl_alpha, af.cd0, af.k, alpha0_deg=a0)
    tab = schema.AirfoilTable(alpha_deg=tuple(t["alpha_deg"]), reynolds=tuple(t["reynolds"]),
                              cl=tuple(map(tuple, t["cl"])), cd=tuple(map(tuple, t["cd"])))
    v_tab = dataclasses.replace(base, rotors=(dataclasses.replace(
        base.rotors[0], airfoil=dataclasses.replace(af, table=tab)),))
    T_np, P_np, lam_np = _eq_2_50_numpy(base, height_ratio, a0)
    assert T_np > 0 and P_np > 0
    for v, rtol in ((base, 1e-12), (v_tab, TABLE_VS_CLOSED_RTOL)):
        T, P, d = _loads(v, height_ratio)
        assert not np.any(np.asarray(d["stalled"]))
        np.testing.assert_allclose(np.asarray(d["lam"])[:10], lam_np, rtol=1e-12)
        np.testing.assert_allclose(T[0], T_np, rtol=rtol)
        np.testing.assert_allclose(P[0], P_np, rtol=rtol)
    # the symmetric-section closed form (alpha0 ignored) is far off: what the fix is about
    T_sym, _, _ = _eq_2_50_numpy(base, height_ratio, 0.0)
    assert abs(T_sym / T_np - 1.0) > 0.1


def _gamera_hover_power_oge(polar: str, inflow: str) -> float:
    """Gamera's OGE hover power (four rotors), W: polar_study.py's setup, one Gamera rotor on
    the test stand at 20 RPM carrying a quarter of Gamera's weight, the table's linear fit at
    0.75 of the tip Reynolds number; the collective from a 0.05 deg sweep, interpolated."""
    import jax

    rpm = 20.0
    g = config.load_vehicle("gamera")
    target = float(model.build(g).mj_model.body_mass.sum()) * g.env.g / g.n_rotors
    stand = config.load_vehicle("test_stand")
    r = stand.rotors[0]
    tip_re = 2 * math.pi * rpm / 60 * r.radius * r.chord / stand.env.nu
    v = config.load_with_polar(preset="test_stand", polar=polar, reynolds=0.75 * tip_re,
                       overrides=(f'aero.inflow="{inflow}"', f"powerplant.rpm={rpm}",
                                  'aero.ground_effect="none"'))
    b = model.build(v)
    props = aero.element_props(v, b.index)
    ne = props.r.shape[0]
    omega = jnp.full(v.n_rotors, 2 * math.pi * rpm / 60)

    @jax.jit
    @jax.vmap
    def loads(p):
        T, _, P, _ = aero.hover_loads(dataclasses.replace(props, pitch=jnp.full((ne,), p)),
                                      aero.options(v), b.index, omega, 2.0)
        return T[0], P[0]

    pitch = np.arange(-6.0, 8.0 + 1e-9, 0.05)
    T, P = (np.asarray(x) for x in loads(jnp.radians(jnp.asarray(pitch))))
    k = int(np.argmax(T)) + 1
    assert T[:k].min() <= target <= T[:k].max(), (polar, inflow)
    return float(np.interp(target, T[:k], P[:k])) * g.n_rotors


def test_e387_gamera_oge_hover_power_with_the_closed_form_inflow_is_positive_and_near_bemt():
    """Before the zero-lift angle entered eq. 2.50 this was -96 W (polar_study.json). The
    independent numpy BEMT of experiments/polar_study.py gives 492.3 W, hphjax's uniform inflow
    470.3 W. With the thesis's own symmetric polar eq. 2.50 and the numpy BEMT differ by 0.25 %
    (597.4 vs 598.9 W), with the symmetric NACA 0012 table by 2.2 % (478.9 vs 468.4 W): the
    closed form must land within 5 % of the numpy BEMT."""
    p = _gamera_hover_power_oge("e387", "local")
    assert p > 0
    assert p == pytest.approx(492.3, rel=0.05)


def test_polar_by_name_in_the_vehicle_config_is_the_stored_table():
    """``rotors.N.airfoil.polar``: the stored table with its fitted cl_alpha and alpha0_deg
    (`polars.airfoil_config`), the same table as experiments/configs/gamera_e387.toml."""
    v = config.load_vehicle("gamera", overrides=['rotors.all.airfoil.polar="e387"'])
    vc = config.load_vehicle(path=ROOT / "experiments" / "configs" / "gamera_e387.toml")
    ref = polars.airfoil_config("e387")
    for r, rc in zip(v.rotors, vc.rotors, strict=True):
        assert r.airfoil.table == rc.airfoil.table == config.airfoil_table("e387")
        assert r.airfoil.polar == "e387"
        assert r.airfoil.cl_alpha == ref["cl_alpha"]
        assert r.airfoil.alpha0_deg == ref["alpha0_deg"]
    assert -4.5 < v.rotors[0].airfoil.alpha0_deg < -3.0  # E387: cambered
    one = config.load_vehicle("gamera", overrides=['rotors.1.airfoil.polar="naca0012"'])
    assert one.rotors[1].airfoil.table == config.airfoil_table("naca0012")
    assert one.rotors[0].airfoil.table is None
    for bad in ('"e388"', "5"):
        with pytest.raises(errors.ConfigError) as err:
            config.load_vehicle("gamera", overrides=[f"rotors.0.airfoil.polar={bad}"])
        msg = str(err.value)
        assert "\n" not in msg and msg.startswith("rotors[0].airfoil.polar=")
        assert "is invalid: allowed one of " + ", ".join(polars.names()) in msg
