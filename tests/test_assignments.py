"""``NAME=VALUE`` parsing (``hphjax.vehicle.assignments``) against hand-written values and
the one-line messages."""

from __future__ import annotations

import math

import pytest

from hphjax.vehicle.assignments import parse_like, parse_override, parse_range, split_assignment
from hphjax.vehicle.errors import ConfigError


def test_split_at_the_first_equals_sign():
    assert split_assignment(" a.b =c=d ", "--x", "A=B") == ("a.b", "c=d ")
    assert split_assignment("k=", "--x", "A=B") == ("k", "")
    for bad in ("nothing", "=5", "  =5"):
        with pytest.raises(ConfigError, match=rf"^--x {bad!r} is invalid: allowed A=B$"):
            split_assignment(bad, "--x", "A=B")


@pytest.mark.parametrize("text,parts,value", [
    ("rotors.0.pitch_deg=5.25", ["rotors", 0, "pitch_deg"], 5.25),
    ("sim.duration = 20", ["sim", "duration"], 20),
    ('aero.inflow="uniform"', ["aero", "inflow"], "uniform"),
    ("aero.inflow=uniform", ["aero", "inflow"], "uniform"),  # a bare word: that string
    ("rotors.all.n_elements=3", ["rotors", "all", "n_elements"], 3),
    ("ground.enabled=false", ["ground", "enabled"], False),
    ("rotors.1.position=[0.5, 0, 0]", ["rotors", 1, "position"], [0.5, 0, 0]),
])
def test_parse_override_by_hand(text, parts, value):
    assert parse_override(text) == (parts, value)


def test_parse_override_messages():
    with pytest.raises(ConfigError, match=r"^--set 'sim\.duration' is invalid: allowed "
                                          r"path=value, e.g\. sim\.duration=20$"):
        parse_override("sim.duration")
    with pytest.raises(ConfigError, match=r"^--set a: value nested too deeply$"):
        parse_override("a=" + "[" * 100000)


def test_parse_range_by_hand():
    assert parse_range("dihedral_deg=-10:10", "--bounds", "x=0:1") == ("dihedral_deg",
                                                                        (-10.0, 10.0))
    name, (lo, hi) = parse_range("h = 1e-3 : inf", "--bounds", "x=0:1")
    assert name == "h" and lo == 0.001 and hi == math.inf
    for bad in ("h=3", "h=a:1", "=0:1", "h"):
        with pytest.raises(ConfigError, match=rf"^--bounds {bad!r} is invalid: allowed "
                                              r"NAME=LOW:HIGH, e\.g\. x=0:1$"):
            parse_range(bad, "--bounds", "x=0:1")


@pytest.mark.parametrize("text,like,want", [
    ("TRUE", False, True), ("0", True, False), ("a, b,,c", ("x",), ("a", "b", "c")),
    ("orbit", "trim", "orbit"), ("0.05", 0.1, 0.05), ("8", 4, 8), ("3", None, 3),
])
def test_parse_like_by_hand(text, like, want):
    got = parse_like("f", text, like)
    assert got == want and type(got) is type(want)


@pytest.mark.parametrize("text,like,kind", [("x", 4, "an int"), ("1.5", None, "an int"),
                                            ("yes", False, "a bool"), ("x", 0.1, "a float")])
def test_parse_like_names_the_field_and_the_type(text, like, kind):
    with pytest.raises(ConfigError, match=rf"^f={text!r} is invalid: allowed {kind}$"):
        parse_like("f", text, like)
