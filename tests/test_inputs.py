"""Hard inputs: every bad value gives one line naming the field and the allowed
range (`ConfigError`; exit code 2 through the CLI) before any compute, never a traceback.

In-process `config.load_vehicle` checks (cheap), a property test over every numeric field of the
vehicle description (validation + MuJoCo compile, no simulation), and a few subprocess CLI
runs whose errors come before JAX compiles anything.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import time
import types
import typing
from pathlib import Path

import mujoco
import pytest
from cli_run import run_cli
from hypothesis import HealthCheck, event, example, given, settings
from hypothesis import strategies as st

from hphjax import cli
from hphjax.io import results
from hphjax.model import model
from hphjax.vehicle import config, schema
from hphjax.vehicle.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
PRESET_DIR = ROOT / "hphjax" / "presets"  # the shipped presets, one TOML each


def _load_error(*sets: str, preset: str = "gamera") -> str:
    with pytest.raises(ConfigError) as err:
        config.load_vehicle(preset, overrides=list(sets))
    msg = str(err.value)
    assert "\n" not in msg
    return msg


# --------------------------------------------------------------------------- named cases


@pytest.mark.parametrize("override, pattern", [
    # Nonsense that used to be computed into NaN results
    ("powerplant.kp=inf", r"^powerplant\.kp=inf is invalid: allowed 0\.\.1e\+06 N m s/rad"),
    ("env.ground_z=nan", r"^env\.ground_z=nan is invalid: allowed -10000\.\.10000 m"),
    ("env.rho=inf", r"^env\.rho=inf is invalid: allowed 0 < x <= 100 kg/m\^3"),
    ("env.g=inf", r"^env\.g=inf is invalid: allowed 0\.\.100 m/s\^2"),
    ("rotors.0.hub_mass=inf", r"^rotors\[0\]\.hub_mass=inf is invalid: allowed 0\.001\.\.1000 kg"),
    ("ground.stiffness=1e308", r"^ground\.stiffness=1e\+308 is invalid: allowed 0\.\.1e\+09 N/m"),
    ("carrier.mass=1e308", r"^carrier\.mass=1e\+308 is invalid: allowed 0\.001\.\.10000 kg"),
    ("initial.velocity=[1e308, 0, 0]", r"^initial\.velocity=.* allowed three numbers "
                                       r"-100\.\.100 m/s"),
    # MuJoCo compile errors and a division by zero, now refused by validation
    ("rotors.all.radius=1e308", r"^rotors\[0\]\.radius=1e\+308 is invalid: allowed 0\.05\.\.50 m"),
    ("carrier.inertia=[1, 1, 10]", r"^carrier\.inertia=.*A \+ B >= C"),
    ("rotors.0.element_inertia=[1e-3, 1e-3, 1]", r"^rotors\[0\]\.element_inertia=.*A \+ B >= C"),
    ("rotors.0.airfoil.cl_alpha=0", r"^rotors\[0\]\.airfoil\.cl_alpha=0\.0 is invalid: allowed "
                                    r"0 < x <= 20 1/rad"),
    ("rotors.0.element_mass=1e-300", r"^rotors\[0\]\.element_mass=1e-300 is invalid: allowed "
                                     r"0\.0001\.\.1000 kg"),
    ("rotors.0.chord=1e-300", r"^rotors\[0\]\.chord=1e-300 is invalid: allowed 0\.001\.\.20 m"),
    # Sizes, refused before anything is allocated per element
    ("rotors.0.n_blades=100000000", r"^rotors\[0\]\.n_blades=100000000 is invalid: allowed an "
                                    r"integer 1\.\.16 \(each blade is a body"),
    ("rotors.0.n_elements=100000000", r"^rotors\[0\]\.n_elements=100000000 is invalid: allowed "
                                      r"an integer 1\.\.200 \("),
    # an integer beyond the float range
    ("carrier.mass=" + "1" * 400, r"^carrier\.mass=1{20}\.\.\. is invalid: allowed a number "
                                  r"below 1\.8e308"),
    # the zero-lift angle and the polar by name
    ("rotors.0.airfoil.alpha0_deg=-25", r"^rotors\[0\]\.airfoil\.alpha0_deg=-25\.0 is invalid: "
                                        r"allowed -20\.\.20 deg"),
    ("rotors.all.airfoil.alpha0_deg=nan", r"^rotors\[0\]\.airfoil\.alpha0_deg=nan is invalid"),
    ("rotors.0.airfoil.alpha0_deg=-9", r"^rotors\[0\]\.pitch_deg=5\.0 is invalid: allowed "
                                       r"\|pitch - alpha0 -9\.00 deg\| below the stall angle"),
    ('rotors.0.airfoil.polar="e388"', r"^rotors\[0\]\.airfoil\.polar='e388' is invalid: "
                                      r"allowed one of dae11, dae21, dae31, e387, naca0012"),
    # a table left incomplete
    ("rotors.0.airfoil.table.alpha_deg=[0, 1]", r"^rotors\[0\]\.airfoil\.table\.reynolds: "
                                                r"missing"),
    # The name is a label, never a path
    ('name="../../x"', r"^name='\.\./\.\./x' is invalid: allowed 1\.\.80 printable"),
    ('name="/tmp/x"', r"^name='/tmp/x' is invalid"),
    ('rotors.0.name="a$b"', r"^rotors\[0\]\.name='a\$b' is invalid"),
    ("sim.sample_dt=0.005", None),  # valid: 10000 samples
    ("sim.duration=3600", None),
])
def test_nonsense_is_refused_with_the_field_and_range(override, pattern):
    if pattern is None:
        config.load_vehicle("gamera", overrides=[override])
        return
    t0 = time.perf_counter()
    msg = _load_error(override)
    assert re.search(pattern, msg), msg
    assert time.perf_counter() - t0 < 5.0  # no per-element work for 1e8 elements


def test_the_vehicle_total_of_blade_elements_is_bounded():
    config.load_vehicle("gamera", overrides=["rotors.all.n_elements=200"])  # 4 x 2 x 200 = 1600
    msg = _load_error("rotors.all.n_blades=16", "rotors.all.n_elements=200")
    assert re.match(r"^rotors\[2\]\.n_elements=200 is invalid: allowed at most 6400 blade "
                    r"elements .*9600 up to rotor 2", msg), msg


def test_huge_integers_in_a_toml_file_fail_fast(tmp_path):
    """n_blades = 2^63 - 1 grew to 24 GB; n_elements = 1e8 took 486 s."""
    for key, value in (("n_blades", "9223372036854775807"), ("n_elements", "100000000")):
        f = tmp_path / f"{key}.toml"
        f.write_text(f'base = "gamera"\n[rotor_template]\n{key} = {value}\n')
        t0 = time.perf_counter()
        with pytest.raises(ConfigError, match=rf"rotors\[0\]\.{key}={value} is invalid: "
                                              r"allowed an integer 1\.\."):
            config.load_vehicle(path=f)
        assert time.perf_counter() - t0 < 5.0


@pytest.mark.parametrize("text, pattern", [
    ("rotors = 3", r"^rotors=3 is invalid: allowed an array of tables"),
    ('rotors = ["a"]', r"^rotors=\['a'\] is invalid: allowed an array of tables"),
    ("rotor_template = 3", r"^rotor_template=3 is invalid: allowed a table"),
    ("carrier = 3", r"^carrier=3 is invalid: allowed a table of fields"),
])
def test_wrong_shapes_in_a_toml_file_give_one_line(tmp_path, text, pattern):
    """``rotors = 3`` was a TypeError."""
    f = tmp_path / "bad.toml"
    f.write_text(f'base = "gamera"\n{text}\n')
    with pytest.raises(ConfigError) as err:
        config.load_vehicle(path=f)
    assert re.search(pattern, str(err.value)) and "\n" not in str(err.value), str(err.value)


def test_set_into_a_non_table_gives_one_line(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text('base = "gamera"\ncarrier = 3\n')
    with pytest.raises(ConfigError, match=r"^carrier=3 is invalid: allowed a table"):
        config.load_vehicle(path=f, overrides=["carrier.mass=20"])


@pytest.mark.parametrize("preset", ["../presets/gamera", "hphjax/presets/gamera.toml",
                                    "/etc/passwd", "gamera.toml", "./gamera"])
def test_preset_takes_names_only(preset):
    """--preset takes a shipped preset's name, never a path to a .toml: the refusal lists
    exactly the presets in hphjax/presets (sorted), and says to use --config for a file."""
    shipped = sorted(f.stem for f in PRESET_DIR.glob("*.toml"))
    assert "gamera" in shipped
    with pytest.raises(ConfigError) as err:
        config.load_vehicle(preset)
    m = re.fullmatch(r"preset=(.*) is invalid: allowed (.*) \(a file: use --config PATH\)",
                     str(err.value))
    assert m and m.group(1) == repr(preset), str(err.value)
    assert m.group(2).split(", ") == shipped
    with pytest.raises(ConfigError) as err:
        config.load_vehicle("nope")
    m = re.fullmatch(r"preset='nope' is invalid: allowed (.*)", str(err.value))
    assert m and m.group(1).split(", ") == shipped, str(err.value)
    assert "--config" not in str(err.value)


def test_floquet_needs_a_rotor_speed():
    """``--set powerplant.rpm=0 --floquet`` was an OverflowError (infinite period)."""
    v = config.load_vehicle("gamera", overrides=["powerplant.rpm=0"])  # valid for a simulation
    with pytest.raises(ConfigError, match=r"^powerplant\.rpm=0\.0 is invalid: allowed >= "
                                          r"0\.\d+ RPM for the Floquet analysis"):
        config.check_floquet(v)
    config.check_floquet(config.load_vehicle("gamera"))
    v = config.load_vehicle("gamera", overrides=["rotors.1.rpm=0.001"])
    with pytest.raises(ConfigError, match=r"^rotors\[1\]\.rpm=0\.001 is invalid"):
        config.check_floquet(v)


def test_mujoco_compile_errors_become_one_line():
    """The last guard behind validation: MuJoCo's compiler errors name the body and fields."""
    spec = mujoco.MjSpec()
    b = spec.worldbody.add_body(name="carrier")
    b.add_freejoint()
    b.explicitinertial = True
    b.mass = 1.0
    b.inertia = [1.0, 1.0, 10.0]
    with pytest.raises(ConfigError) as err:
        model.compile_spec(spec)
    msg = str(err.value)
    assert "\n" not in msg and "A + B >= C" in msg and "carrier.inertia" in msg, msg


# --------------------------------------------------------------------------- strict JSON


def _strict_loads(text: str):
    def refuse(token):
        raise AssertionError(f"bare {token} in JSON")

    return json.loads(text, parse_constant=refuse)


def test_json_has_no_bare_nan_or_infinity(tmp_path, capsys):
    import numpy as np

    obj = {"a": float("nan"), "b": np.array([1.0, np.inf, -np.inf]), "c": complex(np.nan, 2),
           "d": np.float32("nan"), "e": [np.int64(3), (1.5, float("inf"))],
           "f": np.array([1 + 2j, complex(0, np.nan)])}
    want = {"a": None, "b": [1.0, None, None], "c": {"re": None, "im": 2.0}, "d": None,
            "e": [3, [1.5, None]], "f": [{"re": 1.0, "im": 2.0}, {"re": 0.0, "im": None}]}
    assert _strict_loads(results.dumps(obj)) == want
    cli._print(obj, True)  # what every --json prints
    assert _strict_loads(capsys.readouterr().out) == want
    results.save(tmp_path / "x", {"y": np.array([np.nan])}, {"meta": obj})  # the sidecar
    meta = _strict_loads((tmp_path / "x.json").read_text())
    assert meta["meta"] == want and meta["arrays"] == {"y": [1]}


# --------------------------------------------------------------------------- output folders


def test_out_folder_is_checked_before_any_compute(tmp_path):
    f = tmp_path / "a_file"
    f.write_text("keep")
    with pytest.raises(ConfigError, match=r"^--out='.*a_file' is invalid: allowed a folder"):
        results.check_out_dir(f)
    with pytest.raises(ConfigError, match=r"^--out='.*a_file/sub' is invalid: allowed a "
                                          r"writable folder"):
        results.check_out_dir(f / "sub")
    # read-only even for root: a folder under /sys cannot be created
    if Path("/sys").is_dir():
        with pytest.raises(ConfigError, match=r"^--results-dir='/sys/hphjax-test/out' is "
                                              r"invalid: allowed a writable folder"):
            results.check_out_dir("/sys/hphjax-test/out", "--results-dir")
    assert f.read_text() == "keep"
    ok = results.check_out_dir(tmp_path / "new" / "deeper")
    assert ok.is_dir() and list(ok.iterdir()) == []  # the probe file is gone


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(ConfigError, match=r"allowed a writable folder \(Permission"):
            results.check_out_dir(ro)
    finally:
        ro.chmod(0o755)


# --------------------------------------------------------------------------- property test


def _numeric_fields(cls: type, prefix: str) -> list[tuple[str, typing.Any]]:
    """(override path, annotated type) of every numeric leaf of dataclass ``cls``."""
    out = []
    for f in dataclasses.fields(cls):
        tp = typing.get_type_hints(cls)[f.name]
        args = typing.get_args(tp) if typing.get_origin(tp) in (
            typing.Union, types.UnionType) else (tp,)
        path = f"{prefix}{f.name}"
        sub = [a for a in args if dataclasses.is_dataclass(a)]
        if sub:
            out += _numeric_fields(sub[0], path + ".")
            continue
        flat = set()
        for a in args:
            flat |= set(typing.get_args(a)) if typing.get_origin(a) is tuple else {a}
        if flat & {int, float}:
            out.append((path, tp))
    return out


VEHICLE_FIELDS = [(p, t) for p, t in _numeric_fields(schema.Vehicle, "")
                  if not p.startswith("rotors")]
ROTOR_FIELDS = _numeric_fields(schema.Rotor, "")
FIELDS = VEHICLE_FIELDS + [(f"rotors.{k}.{p}", t) for p, t in ROTOR_FIELDS
                           for k in ("0", "all")]
# a value may be refused under a field it feeds (rotor fields: of any rotor, since a tip
# propeller's design inflow is its parent's blade speed; "/x": vehicle-level field x):
# pitch_deg * pitch_scale against the stall angle cl_max / cl_alpha at the design inflow
# (solidity, speed, radius, mount_r); the tip speed (rpm x radius) below the speed of sound;
# sim.dt <= sample_dt <= duration; per-element lists sized by n_elements; blades x elements
# against the vehicle total; mount_r outboard of the parent's hinge; the pedalling cadence
# below its maximum; a partial airfoil table
PER_ELEMENT = ("chord", "pitch_deg", "element_mass", "airfoil.cl_alpha", "airfoil.cd0",
               "airfoil.k", "airfoil.alpha0_deg", "elastic.ei_flap", "elastic.ei_lag", "elastic.gj",
               "elastic.flap_stiffness", "elastic.lag_stiffness", "elastic.feather_stiffness",
               "elastic.flap_damping", "elastic.lag_damping", "elastic.feather_damping")
ROTOR = r"rotors\[\d+\]\."
DEPENDENT = {
    "pitch_scale": ("pitch_deg",), "airfoil.cl_max": ("pitch_deg",),
    "airfoil.cl_alpha": ("pitch_deg",), "design_axial_velocity": ("pitch_deg",),
    # the stall check is on the angle from zero lift, |pitch - alpha0| (eq. 2.41)
    "airfoil.alpha0_deg": ("pitch_deg",),
    "rpm": ("pitch_deg",), "radius": ("pitch_deg", "rpm", "/powerplant.rpm", "position"),
    "chord": ("pitch_deg",),
    "mount_r": ("pitch_deg",), "hinge.offset": ("mount_r",),
    "n_elements": (*PER_ELEMENT, "hinge.offset"),
    "n_blades": ("n_elements", "mount_blade", "pitch_deg"),
    "root_cutout": ("hinge.offset", "pitch_deg"),
    "powerplant.rpm": ("rotors.pitch_deg", "rotors.rpm"),
    "sim.dt": ("sim.duration", "sim.sample_dt"), "sim.duration": ("sim.sample_dt",),
    # the duration must hold whole samples, and a sample whole steps
    "sim.sample_dt": ("sim.duration", "sim.dt"),
    "rider.cadence_max_rpm": ("rider.cadence_rpm",),
    # blade geometry: laws resolved onto the per-element chord and pitch, which
    # are then checked as if given per element (the stall check at the design inflow)
    "geometry.root_chord": ("chord", "pitch_deg"), "geometry.taper_ratio": ("chord", "pitch_deg"),
    "geometry.pitch_75_deg": ("pitch_deg",), "geometry.twist_deg": ("pitch_deg",),
    "geometry.pitch_tip_deg": ("pitch_deg",), "geometry.target_cl": ("pitch_deg",),
}


def _toml(x) -> str:
    if isinstance(x, float):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) \
            else repr(x)
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, list):
        return "[" + ", ".join(_toml(y) for y in x) + "]"
    return str(x)


SPECIAL = [math.nan, math.inf, -math.inf, 1e308, -1e308, 0.0, -0.0, -1.0, 1e-300, 5e-324,
           1e30, 0, -1, 1, 2, 10**18, -10**18, 10**30]
scalar = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-1e4, 1e4), st.integers(-10**6, 10**6))
wrong = st.sampled_from(['"text"', "true", "{ a = 1 }", "[]", '["a", "b"]', "[[1.0]]"])
values = st.one_of(
    scalar.map(_toml), wrong,
    st.lists(scalar, min_size=1, max_size=12).map(_toml),
    st.lists(st.floats(-2.0, 2.0), min_size=3, max_size=3).map(_toml))


def _finite_tree(x) -> bool:
    if isinstance(x, float):
        return math.isfinite(x)
    if isinstance(x, dict):
        return all(_finite_tree(v) for v in x.values())
    if isinstance(x, list | tuple):
        return all(_finite_tree(v) for v in x)
    return True


def _names_field(msg: str, path: str) -> bool:
    """``msg`` is "<field>=<value> is invalid: allowed ..." (or "<field>: missing (allowed
    ...)") for the overridden field or one it feeds (`DEPENDENT`)."""
    parts = path.split(".")
    is_rotor = parts[0] == "rotors"
    rel = ".".join(parts[2:]) if is_rotor else path
    alts = []
    for name in (rel, *DEPENDENT.get(rel, ())):
        if name.startswith("/"):  # a vehicle-level field fed by a rotor field
            alts.append(re.escape(name[1:]))
        elif name.startswith("rotors."):
            alts.append(ROTOR + re.escape(name[len("rotors."):]))
        else:
            alts.append((ROTOR if is_rotor else "") + re.escape(name))
    if rel.startswith("airfoil.table."):
        alts.append(ROTOR + r"airfoil\.table\.\w+")
    pat = rf"^(?:{'|'.join(alts)})(?:\[\d+\])*(?:=.* is invalid: allowed |: missing )"
    return re.match(pat, msg) is not None


# the property tests draw the same examples on every run (derandomize: a failure
# reproduces, CI is deterministic); the @example lines pin the cases earlier draws found
@settings(max_examples=300, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(preset=st.sampled_from(["gamera", "gamera", "da_vinci_iii", "coaxial"]),
       field=st.sampled_from(FIELDS), value=values)
# CI found it: a one-element list for a per-element airfoil field reached an index [j]
@example(preset="gamera", field=("rotors.0.airfoil.cl_alpha", float), value="[1e-300]")
@example(preset="gamera", field=("rotors.0.airfoil.cl_alpha", float), value="[6.0]")
@example(preset="gamera", field=("rotors.0.airfoil.alpha0_deg", float), value="-10.0")
@example(preset="da_vinci_iii", field=("rotors.all.airfoil.alpha0_deg", float), value="-3.5")
def test_any_value_of_any_numeric_field_is_validated_or_refused_by_name(preset, field, value):
    """Random values (NaN, inf, huge, negative, zero, wrong type, wrong length) into every
    numeric field of gamera (or of the hinged, tip-propeller-driven Da Vinci III, or the
    coaxial): either the vehicle validates with finite values and MuJoCo compiles it,
    or a one-line ConfigError names the field (or the field it feeds) and the allowed range.
    Never another exception."""
    path, _ = field
    text = f"{path}={value}"
    try:
        v = config.load_vehicle(preset, overrides=[text])
    except ConfigError as err:
        msg = str(err)
        assert "\n" not in msg and _names_field(msg, path), (text, msg)
        event("refused")
        return
    event("accepted")
    assert _finite_tree(config.to_dict(v)), text
    spec, _ = model.build_spec(v)
    model.compile_spec(spec)  # must compile: validation let it through


def _field(path: str) -> tuple:
    """The (path, type) entry of `FIELDS` for ``path``."""
    return next(f for f in FIELDS if f[0] == path)


EXTREME = st.sampled_from([1e-9, 1e-6, 1e-4, 1e-3, 0.01, 0.05, 0.1, 0.5, 0.999, 1, 2, 16, 200,
                           1e3, 1e4, 1e5, 1e6, 1e9, 1e12, -1e-3, -0.5, -45.0])
MASS_SIZE = [(p, t) for p, t in FIELDS if p.split(".")[-1] in (
    "radius", "chord", "element_mass", "hub_mass", "n_elements", "n_blades", "root_cutout",
    "mass_scale", "inertia_scale", "element_inertia", "mass", "inertia", "com_z", "position",
    "offset", "stiffness", "ei_flap", "flap_stiffness", "dt", "duration", "sample_dt",
    "height")]


@settings(max_examples=150, deadline=None, database=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(preset=st.sampled_from(["gamera", "da_vinci_iii", "test_stand"]),
       blade=st.sampled_from(["rigid", "hinge", "elastic"]),
       sets=st.lists(st.tuples(st.sampled_from(MASS_SIZE), EXTREME), min_size=2, max_size=5))
@example(preset="gamera", blade="rigid",  # a sample period that does not divide the duration
         sets=[(_field("carrier.mass"), 0.001), (_field("sim.sample_dt"), 16)])
@example(preset="gamera", blade="rigid",  # a sample period that is no whole number of steps
         sets=[(_field("carrier.mass"), 0.001), (_field("sim.sample_dt"), 0.999)])
def test_extreme_combinations_of_sizes_and_masses_compile_or_are_refused(preset, blade, sets):
    """Several masses, sizes and stiffnesses at once near their bounds, for every blade model:
    what validation accepts MuJoCo compiles (mjMINVAL, A + B >= C), or the ConfigError names
    one of the fields set (or one they feed)."""
    lines = [f'rotors.0.blade="{blade}"', "rotors.0.elastic.flap_stiffness=500.0"]
    for (path, tp), x in sets:
        vec = typing.get_origin(tp) is tuple and len(typing.get_args(tp)) == 3
        vec = vec or path.endswith(("inertia", "position"))
        lines.append(f"{path}={_toml([float(abs(x))] * 3 if vec else x)}")
    try:
        v = config.load_vehicle(preset, overrides=lines)
    except ConfigError as err:
        msg = str(err)
        paths = [p for (p, _), _ in sets] + ["rotors.0.blade", "rotors.0.elastic.flap_stiffness",
                                             "rotors.0.hinge.offset"]
        assert "\n" not in msg and any(_names_field(msg, p) for p in paths), (lines, msg)
        event("refused")
        return
    event("accepted")
    assert _finite_tree(config.to_dict(v)), lines
    spec, _ = model.build_spec(v)
    model.compile_spec(spec)


def test_the_property_test_sees_every_section():
    sections = {p.split(".")[0] for p, _ in FIELDS}
    assert {"carrier", "powerplant", "aero", "env", "ground", "initial", "sim",
            "rotors"} <= sections
    rotor = {p.split(".", 2)[2] for p, _ in FIELDS if p.startswith("rotors.0.")}
    assert {"radius", "n_blades", "n_elements", "chord", "hub_mass", "airfoil.cl_alpha",
            "hinge.stiffness", "elastic.ei_flap", "element_inertia", "position"} <= rotor
    assert len(FIELDS) > 80


# --------------------------------------------------------------------------- CLI (subprocess)


def _cli(*argv: str, cwd: Path, env: dict | None = None, timeout: float = 120):
    return run_cli(*argv, cwd=cwd, env=env, timeout=timeout)


def _one_line_exit_2(r, *needles: str) -> str:
    err = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr[-2000:])
    assert "Traceback" not in r.stderr, r.stderr[-2000:]
    line = err[-1]
    assert line.startswith("hphjax: error: "), r.stderr
    assert not [x for x in err[:-1] if not x.startswith("[hphjax]")], r.stderr
    for n in needles:
        assert n in line, line
    return line


@pytest.mark.parametrize("argv, needles", [
    (["simulate", "--set", "env.rho=inf"], ["env.rho=inf", "kg/m^3"]),
    (["simulate", "--preset", "../hphjax/presets/gamera.toml"], ["use --config"]),
    (["stability", "--t-start", "100"], ["--t-start=100.0", "sim.duration=50.0"]),
    (["stability", "--t-start", "nan"], ["--t-start=nan"]),
    (["stability", "--set", "powerplant.rpm=0"], ["powerplant.rpm=0.0", "Floquet"]),
    (["performance", "--climb", "nan"], ["climb=nan", "-50..50 m/s", "--climb"]),
    (["render", "--width", "0"], ["--width=0", "16..1280"]),
    (["render", "--set", 'name="../../escape"'], ["name='../../escape'"]),
    (["tune", "--vary", "dihedral_deg", "--lr", "nan"], ["--lr=nan"]),
    (["sensitivity", "--set", "powerplant.rpm=0"], ["powerplant.rpm=0.0", "Floquet"]),
])
def test_cli_bad_inputs_exit_2_before_compute(argv, needles, tmp_path, capsys, monkeypatch):
    """In-process: one line, exit 2, nothing simulated (no "compiling"/"simulating")."""
    monkeypatch.chdir(tmp_path)
    try:
        rc = cli.main([*argv, "--out", str(tmp_path / "out")] if argv[0] != "performance"
                      else argv)
    except SystemExit as e:  # argparse-level errors
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [x for x in err.splitlines() if not x.startswith("[hphjax]")]
    assert len(lines) == 1 and lines[0].startswith("hphjax: error: "), err
    assert all(n in lines[0] for n in needles), lines[0]
    assert "compiling" not in err and "simulating" not in err, err
    assert not (tmp_path / "escape").exists() and not (tmp_path.parent / "escape").exists()


@pytest.mark.parametrize("argv, needle", [
    (["--vary", "wingspan"], "--vary: unknown design parameter 'wingspan'"),
    (["--vary", ""], "--vary: no design parameters given"),
    (["--vary", "dihedral_deg,,pitch_scale"], "an empty entry between commas"),
    (["--vary", "dihedral_deg,dihedral_deg"], "design parameters repeated"),
    (["--vary", "pitch_scale.4"], "'pitch_scale.4': rotor index must be 0..3"),
    (["--vary", "carrier_z_m.0"], "carrier_z_m is not a per-rotor parameter"),
    (["--vary", "rpm"], "--vary: rpm: the Floquet path needs a fixed period"),
    (["--vary", "dihedral_deg", "--bounds", "dihedral_deg=nan:1"], "low nan must be below"),
    (["--vary", "dihedral_deg", "--bounds", "dihedral_deg=50:60"], "do not meet its allowed"),
    (["--vary", "dihedral_deg", "--bounds", "=0:1"], "allowed NAME=LOW:HIGH"),
    (["--vary", "dihedral_deg", "--bounds", "dihedral_deg=0:1", "--bounds",
      "dihedral_deg=0:2"], "one --bounds per parameter"),
    (["--vary", "dihedral_deg", "--bounds", "pitch_scale=0:1"], "not in --vary"),
])
def test_tune_vary_and_bounds_are_checked_before_jax(argv, needle, tmp_path, capsys,
                                                      monkeypatch):
    """``tune --vary`` / ``--bounds``: names, rotor indices, repeats, the Floquet path's
    fixed period and the bounds, each one line and exit 2 before JAX is set up (so before
    any model is built or compiled) and before ``--out`` is created."""
    import hphjax.cli.tune

    def started(*args, **kwargs):
        raise AssertionError("JAX set up before --vary was checked")

    monkeypatch.setattr(hphjax.cli.tune, "setup_jax", started)
    out = tmp_path / "out"
    assert cli.main(["tune", "--preset", "gamera", "--set", "ground.enabled=false", *argv,
                     "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("hphjax: error: ") and needle in err, err
    assert not out.exists()


def test_cli_bad_inputs_in_the_real_process(tmp_path):
    """The real process: exit 2, one stderr line, no traceback, before JAX compiles."""
    bad = tmp_path / "bad.toml"
    bad.write_text('base = "gamera"\nrotors = 3\n')
    for argv, needles in ((["simulate", "--set", "rotors.0.n_blades=100000000"],
                           ["rotors[0].n_blades", "1..16"]),
                          (["simulate", "--config", str(bad)], ["rotors=3", "array of tables"])):
        r = _cli(*argv, cwd=tmp_path)
        _one_line_exit_2(r, *needles)
        assert "compiling" not in r.stderr, (argv, r.stderr)


def test_cli_out_that_is_a_file_is_refused_before_simulating(tmp_path):
    """``simulate --out FILE`` raised FileExistsError after the simulation."""
    f = tmp_path / "taken"
    f.write_text("keep")
    r = _cli("simulate", "--out", str(f), cwd=tmp_path)
    _one_line_exit_2(r, "--out=", "allowed a folder")
    assert "compiling" not in r.stderr and f.read_text() == "keep"
    r = _cli("stability", "--out", "/sys/hphjax-test", cwd=tmp_path)
    _one_line_exit_2(r, "--out='/sys/hphjax-test'", "writable folder")
    assert "simulating" not in r.stderr


@pytest.mark.parametrize("gl", ["glfw", "osmesa"])
def test_cli_render_gl_failures_are_one_line(tmp_path, gl):
    """MUJOCO_GL=glfw raised mujoco.FatalError, osmesa a RenderUnavailable traceback.
    Where the backend does work (a display, libosmesa6) the picture is written instead."""
    env = {"MUJOCO_GL": gl}
    if gl == "glfw":
        env["DISPLAY"] = ""
    r = _cli("render", "--out", str(tmp_path / "r"), "--width", "64", "--height", "48",
             cwd=tmp_path, env=env)
    if r.returncode == 0:
        assert (tmp_path / "r" / "vehicle.png").is_file()
        return
    _one_line_exit_2(r, f"MUJOCO_GL='{gl}'", "allowed MUJOCO_GL=egl")


def test_cli_output_paths_in_process(tmp_path, capsys):
    """export-mjcf --out DIR / unwritable, performance --out FILE: one line, exit 2."""
    f = tmp_path / "file"
    f.write_text("keep")
    cases = [(["export-mjcf", "--out", str(tmp_path)], "allowed a writable file path"),
             (["export-mjcf", "--out", str(f / "x.xml")], "allowed a writable file path"),
             (["performance", "--out", str(f)], "allowed a folder (this is a file)")]
    for argv, needle in cases:
        assert cli.main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("hphjax: error: --out=") and needle in err[0]
    assert f.read_text() == "keep"


def test_tip_speed_stays_below_the_speed_of_sound():
    msg = _load_error("powerplant.rpm=2000")
    assert re.match(r"^powerplant\.rpm=2000\.0 is invalid: allowed <= 503\.9 RPM for "
                    r"rotors\[0\]\.radius=6\.5 m: a tip speed", msg), msg
    msg = _load_error("rotors.2.rpm=600")
    assert msg.startswith("rotors[2].rpm=600.0 is invalid: allowed <= 503.9 RPM"), msg
    config.load_vehicle("gamera", overrides=["powerplant.rpm=500"])
    from hphjax.analysis import performance

    with pytest.raises(ConfigError, match=r"^rpm=600\.0 is invalid: allowed 0 < rpm <= "
                                          r"503\.9 \(a tip speed"):
        performance.hover_performance(config.load_vehicle("gamera"), rpm=600.0)


def test_an_invalid_mujoco_gl_is_one_line(monkeypatch, capsys):
    """``import mujoco`` raises on an unknown MUJOCO_GL: refused before anything imports it."""
    monkeypatch.setenv("MUJOCO_GL", "bogus")
    assert cli.main(["render"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["hphjax: error: MUJOCO_GL='bogus' is invalid: allowed egl | osmesa | glfw "
                   "(offscreen rendering backends), or unset"]


def test_a_config_that_is_not_toml_text_is_one_line(tmp_path):
    f = tmp_path / "binary.toml"
    f.write_bytes(b"\xff\xfe\x00 not utf-8 \x89PNG")
    with pytest.raises(ConfigError, match=r"^config='.*binary\.toml' is invalid: allowed a "
                                          r"UTF-8 TOML text file$"):
        config.load_vehicle(path=f)
    with pytest.raises(ConfigError, match=r"allowed an existing TOML file"):
        config.load_vehicle(path=tmp_path)
    deep = tmp_path / "deep.toml"
    deep.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError, match=r"allowed TOML nested less than \d+ levels deep"):
        config.load_vehicle(path=deep)
    with pytest.raises(ConfigError, match=r"^--set sim\.dt: value nested too deeply$"):
        config.load_vehicle("gamera", overrides=["sim.dt=" + "[" * 5000 + "]" * 5000])


def _numeric_flags(command: str) -> list[tuple[str, type]]:
    sub = next(a for a in cli.build_parser()._actions if a.dest == "command")
    p = sub.choices[command]
    return [(a.option_strings[-1], a.type) for a in p._actions if a.option_strings and (
        a.type in (int, float) or getattr(a.type, "__name__", "") == "_optional_float")]


FLAG_CHECKS = {"render": ("hphjax.cli.render", "_check_args"),
               "tune": ("hphjax.cli.tune", "_check_flags"),
               "sensitivity": ("hphjax.cli.tune", "_check_flags")}
FLAG_VALUES = st.one_of(st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e308", "1e9",
                                         "100000", "none"]),
                        st.integers(-10**6, 10**6).map(str),
                        st.floats(-1e4, 1e4).map(repr))


@settings(max_examples=200, deadline=None, database=None, derandomize=True)
@given(command=st.sampled_from(sorted(FLAG_CHECKS)), data=st.data())
def test_numeric_flags_are_range_checked_by_name(command, data):
    """Random values for the numeric flags of render / tune / sensitivity: the flag check
    (run before any compute) accepts finite in-range values or names the flag."""
    import importlib

    flag, _ = data.draw(st.sampled_from(_numeric_flags(command)))
    value = data.draw(FLAG_VALUES)
    argv = [command, f"{flag}={value}"] + (["--vary", "dihedral_deg"] if command == "tune"
                                           else [])
    try:
        args = cli.build_parser().parse_args(argv)
    except SystemExit:
        return  # argparse refused the text itself (one line, exit 2: `_Parser.error`)
    mod, name = FLAG_CHECKS[command]
    try:
        getattr(importlib.import_module(mod), name)(args)
    except ConfigError as err:
        assert str(err).startswith(f"{flag}=") and "allowed" in str(err), (argv, str(err))
        return
    x = getattr(args, flag.lstrip("-").replace("-", "_"))
    assert x is None or math.isfinite(x), argv
