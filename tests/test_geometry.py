"""Blade geometry by radial stations and laws: `hphjax.vehicle.schema.Geometry`.

References, each independent of `hphjax.vehicle.blade_geometry.resolve_geometry`:
- the per-element form of the same blade, computed here from the laws at the element centres
  (a tapered, twisted rotor by stations, by laws and per element gives the same loads);
- SciPy's PchipInterpolator and CubicSpline(bc_type="natural") for the interpolants;
- the BEMT itself: the target-Cl twist gives that Cl at every element, the ideal twist a
  uniform inflow (Leishman, Principles of Helicopter Aerodynamics, 2nd ed., eq. 3.66);
- the Da Vinci III tip-propeller pitch list (preset, computed by hand for alpha = 3 deg);
- Richardson extrapolation over the element count (`hphjax.analysis.verification`): order ~2 of the
  midpoint rule the elements are.
All loads of all rotors come from one `hover_loads` call on one vehicle (one compile).
"""

from __future__ import annotations

import math
import re

import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hphjax.analysis.verification import richardson
from hphjax.model import aero, model
from hphjax.vehicle import config, interpolation, schema
from hphjax.vehicle.errors import ConfigError

X0, C_ROOT, TAPER, TH75, TWIST = 0.15, 0.2, 0.5, 7.0, -8.0  # the test blade
RPM, R = 200.0, 1.0
ROUND_OFF = 1e-13  # relative: the same floating-point operations up to ordering


def _centres(n: int) -> np.ndarray:
    return X0 + (np.arange(n) + 0.5) * (1 - X0) / n


def _chord(x):  # linear taper, written out: root chord at x0, C_ROOT * TAPER at the tip
    return C_ROOT + (C_ROOT * TAPER - C_ROOT) * (x - X0) / (1 - X0)


def _pitch(x):  # linear twist about 0.75 R
    return TH75 + TWIST * (x - 0.75)


def _rotor(k: int, n: int, **kw) -> dict:
    return {"name": f"r{k}", "position": [3.0 * (k % 5), 3.0 * (k // 5), 0.0], "radius": R,
            "n_elements": n, "root_cutout": X0, "element_mass": 0.01, "hub_mass": 0.1,
            "rpm": RPM, **kw}


LAWS = {"root_chord": C_ROOT, "taper_ratio": TAPER, "pitch_75_deg": TH75, "twist_deg": TWIST}
XS = [X0, 0.4, 0.7, 1.0]
STATIONS = {"r": XS, "chord": [float(_chord(x)) for x in XS],
            "pitch_deg": [float(_pitch(x)) for x in XS]}
LADDER = (10, 20, 40, 80)


def _vehicle() -> schema.Vehicle:
    x10 = _centres(10)
    rotors = [
        _rotor(0, 10, chord=[float(c) for c in _chord(x10)],
               pitch_deg=[float(p) for p in _pitch(x10)]),          # per element
        _rotor(1, 10, geometry=STATIONS),                            # stations, linear
        _rotor(2, 10, geometry={**STATIONS, "interpolation": "pchip"}),
        _rotor(3, 10, geometry={**STATIONS, "interpolation": "spline"}),
        _rotor(4, 10, geometry=LAWS),                                # laws
        *[_rotor(5 + i, n, geometry=LAWS) for i, n in enumerate(LADDER[1:])],
        _rotor(8, 12, geometry={"root_chord": C_ROOT, "taper_ratio": TAPER,
                                "target_cl": 0.6}),
        _rotor(9, 12, root_cutout=0.2, chord=0.15, geometry={"pitch_tip_deg": 4.0}),
    ]
    return config.vehicle_from_dict({
        "name": "geometry_test", "rotors": rotors, "carrier": {"fixed": True},
        "ground": {"enabled": False}, "aero": {"inflow": "local", "ground_effect": "none"},
        "initial": {"height": 10.0}})


@pytest.fixture(scope="module")
def loads():
    v = _vehicle()
    idx = model.build(v).index
    props = aero.element_props(v, idx)
    om = jnp.full(v.n_rotors, RPM * 2 * math.pi / 60)
    T, Q, P, diag = aero.hover_loads(props, aero.options(v), idx, om, 100.0)
    return v, idx, np.asarray(T), np.asarray(P), {k: np.asarray(x) for k, x in diag.items()}


def test_stations_laws_and_per_element_give_the_same_loads(loads):
    """Must show: a tapered, twisted rotor described by stations (linear, pchip
    and natural-spline interpolation of the linear laws are exact), by laws and per element
    gives the same thrust and power to round-off."""
    v, _, T, P, _ = loads
    x10 = _centres(10)
    for k in (1, 2, 3, 4):
        np.testing.assert_allclose(v.rotors[k].chord, _chord(x10), rtol=ROUND_OFF, atol=0)
        np.testing.assert_allclose(v.rotors[k].pitch_deg, _pitch(x10), rtol=ROUND_OFF, atol=0)
        assert T[k] == pytest.approx(T[0], rel=ROUND_OFF) and P[k] == pytest.approx(
            P[0], rel=ROUND_OFF), k
    assert T[0] > 5.0 and P[0] > 0  # a loaded rotor (7.75 N), not a trivial zero


def test_element_count_converges_at_the_midpoint_rule_order(loads):
    """Thrust and power of the law rotor for N = 10, 20, 40, 80 (ratio 2): apparent order
    near 2 (element loads at the element centres: the midpoint rule), GCI of the finest
    pair below 0.1 %, and the extrapolated thrust within the GCI band of N = 80."""
    _, _, T, P, _ = loads
    for q in (T, P):
        seq = [q[4], q[5], q[6], q[7]]
        res = richardson(seq, 2.0)
        assert 1.7 < res.order < 2.3 and not res.oscillatory, res
        assert res.gci_fine < 1e-3, res
        assert abs(res.extrapolated - seq[-1]) <= res.gci_fine * abs(seq[-1]), res
        assert 0.9 < res.asymptotic < 1.1, res  # in the asymptotic range


def test_target_cl_twist_gives_the_target_at_every_element(loads):
    v, idx, _, _, diag = loads
    sel = np.asarray(idx.el_rotor) == 8
    np.testing.assert_allclose(diag["cl"][sel], 0.6, rtol=1e-10)
    # the twist is large at the root (inflow angle) and falls outboard
    assert list(v.rotors[8].pitch_deg) == sorted(v.rotors[8].pitch_deg, reverse=True)


def test_target_cl_twist_of_a_cambered_section_includes_its_zero_lift_angle():
    """(G4) with airfoil.alpha0_deg = -3.6 deg: theta = target_cl / cl_alpha + alpha0 + phi,
    phi from eq. 2.50 at theta - alpha0; the section Cl = cl_alpha (alpha - alpha0) (2.41) then
    equals the target at every element, and the pitch is alpha0 below the symmetric one's."""
    geo = {"root_chord": C_ROOT, "taper_ratio": TAPER, "target_cl": 0.6}
    rot = [_rotor(0, 12, geometry=geo), _rotor(1, 12, geometry=geo,
                                               airfoil={"alpha0_deg": -3.6})]
    v = config.vehicle_from_dict({
        "name": "camber_test", "rotors": rot, "carrier": {"fixed": True},
        "ground": {"enabled": False}, "aero": {"inflow": "local", "ground_effect": "none"},
        "initial": {"height": 10.0}})
    idx = model.build(v).index
    om = jnp.full(v.n_rotors, RPM * 2 * math.pi / 60)
    _, _, _, diag = aero.hover_loads(aero.element_props(v, idx), aero.options(v), idx, om, 100.0)
    np.testing.assert_allclose(np.asarray(diag["cl"]), 0.6, rtol=1e-10)
    np.testing.assert_allclose(np.asarray(v.rotors[1].pitch_deg) + 3.6,
                               v.rotors[0].pitch_deg, rtol=1e-12)


def test_ideal_twist_gives_uniform_inflow(loads):
    """theta = theta_tip / x with constant chord: lambda(x) of eq. 2.50 is the same at every
    element (sqrt(1 + 32 theta_tip / (sigma a)) does not depend on x)."""
    v, idx, _, _, diag = loads
    sel = np.asarray(idx.el_rotor) == 9
    lam = diag["lam"][sel]
    np.testing.assert_allclose(lam, lam[0], rtol=1e-12)
    sa = 2 * 0.15 / (math.pi * R) * 6.45
    want = sa / 16 * (math.sqrt(1 + 32 * math.radians(4.0) / sa) - 1)  # 2.50, written out
    assert lam[0] == pytest.approx(want, rel=1e-12)


def test_target_cl_reproduces_the_da_vinci_propeller_twist():
    """The preset's tip propellers were twisted by hand for alpha = 3 deg at the design point
    (2-decimal pitch list); target_cl = Cl_alpha * 3 deg reproduces it."""
    ref = config.load_vehicle("da_vinci_iii").rotors[1].pitch_deg
    cl = 6.45 * math.radians(3.0)
    v = config.load_vehicle("da_vinci_iii", overrides=[
        "rotors.1.pitch_deg=5.0", f"rotors.1.geometry={{target_cl={cl!r}}}"])
    np.testing.assert_allclose(v.rotors[1].pitch_deg, ref, atol=0.006)


def test_interpolants_match_scipy():
    from scipy.interpolate import CubicSpline, PchipInterpolator

    rng = np.random.default_rng(0)
    for m in (2, 3, 5, 9):
        xs = np.sort(rng.uniform(0, 1, m))
        xs[0], xs[-1] = 0.0, 1.0
        ys = rng.normal(size=m)
        x = np.linspace(0, 1, 57)
        np.testing.assert_allclose(interpolation.pchip_interpolate(xs, ys, x),
                                   PchipInterpolator(xs, ys)(x), rtol=1e-12, atol=1e-12)
        if m >= 3:
            np.testing.assert_allclose(interpolation.natural_spline_interpolate(xs, ys, x),
                                       CubicSpline(xs, ys, bc_type="natural")(x), rtol=1e-12,
                                       atol=1e-12)


def test_round_trip_and_a_free_element_count():
    v = _vehicle()
    assert config.vehicle_from_dict(config.to_dict(v)) == v  # idempotent resolution
    again = config.vehicle_from_dict(config.apply_overrides(config.to_dict(v),
                                                            ["rotors.4.n_elements=33"]))
    np.testing.assert_allclose(again.rotors[4].chord, _chord(_centres(33)), rtol=ROUND_OFF)


@pytest.mark.parametrize("geometry, pattern", [
    ("{r=[0.1, 1.0], chord=[1.0, 0.5]}", r"^rotors\[0\]\.geometry\.r=.*from r/R <= "
                                         r"root_cutout=0 to 1"),
    ("{r=[0.0, 1.0]}", r"^rotors\[0\]\.geometry\.r=.*at least one of geometry\.chord"),
    ("{r=[0.0, 0.5, 1.0], chord=[1.0, 0.5]}", r"^rotors\[0\]\.geometry\.chord=.*as many "
                                              r"values as rotors\[0\]\.geometry\.r \(3"),
    ("{r=[0.0, 1.0], chord=[1.0, -0.5]}", r"^rotors\[0\]\.geometry\.chord=.*0\.001\.\.20 m"),
    ("{r=[0.0, 1.0], chord=[1.0, 0.5], root_chord=1.0}",
     r"^rotors\[0\]\.geometry\.root_chord=1\.0 is invalid: allowed unset while"),
    ("{taper_ratio=0.5}", r"^rotors\[0\]\.geometry\.taper_ratio=0\.5 .*root_chord"),
    ("{twist_deg=-8.0}", r"^rotors\[0\]\.geometry\.twist_deg=-8\.0 .*pitch_75_deg"),
    ("{pitch_tip_deg=4.0, target_cl=0.5}", r"^rotors\[0\]\.geometry\.target_cl=0\.5 .*unset "
                                           r"while rotors\[0\]\.geometry\.pitch_tip_deg"),
    ('{r=[0.0, 1.0], chord=[1.0, 0.5], interpolation="cubic"}',
     r"^rotors\[0\]\.geometry\.interpolation='cubic' .*linear \| pchip \| spline"),
    # beyond cl_max = 1.4: the effective angle at the design inflow is checked
    ("{target_cl=1.6}", r"^rotors\[0\]\.pitch_deg\[0\]=.*effective angle of attack\) below "
                        r"the stall angle"),
])
def test_bad_geometry_is_one_line_naming_the_field(geometry, pattern):
    with pytest.raises(ConfigError) as err:
        config.load_vehicle("gamera", overrides=[f"rotors.0.geometry={geometry}"])
    msg = str(err.value)
    assert "\n" not in msg and re.search(pattern, msg), msg


@settings(max_examples=150, deadline=None, database=None)
@given(xs=st.lists(st.floats(0.0, 1.0), min_size=0, max_size=6, unique=True),
       ys=st.lists(st.floats(-1.0, 30.0, allow_nan=False), min_size=2, max_size=6),
       method=st.sampled_from(["linear", "pchip", "spline"]), n=st.integers(1, 40))
def test_any_station_table_resolves_inside_its_range_or_is_refused(xs, ys, method, n):
    """Random stations: refused with a one-line error naming a geometry or chord field, or
    resolved; linear and pchip never leave the range of the station values (pchip is
    monotone: Fritsch & Carlson 1980)."""
    xs = sorted(xs)
    g = f'{{r={xs!r}, chord={ys!r}, interpolation="{method}"}}'
    try:
        v = config.load_vehicle("test_stand", overrides=[f"rotors.0.geometry={g}",
                                                         f"rotors.0.n_elements={n}"])
    except ConfigError as err:
        msg = str(err)
        assert "\n" not in msg and msg.startswith(("rotors[0].geometry.", "rotors[0].chord",
                                                   "rotors[0].pitch_deg")), msg
        return
    c = np.asarray(v.rotors[0].chord)
    assert c.shape == (n,) and np.all(np.isfinite(c))
    if method != "spline":
        assert c.min() >= min(ys) - 1e-12 and c.max() <= max(ys) + 1e-12
