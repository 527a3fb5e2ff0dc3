"""Vehicle descriptions: presets, ``base``/``overrides``, validation errors, traced design.

Structure and bookkeeping only (no long rollouts; the dynamics are in test_blades.py):
every preset builds; `design.apply` at the described values reproduces what MuJoCo compiled,
and a perturbed design equals the rebuilt MJCF, for every blade model and for blade-mounted
rotors; user errors give one line naming the field (also through the CLI, exit code 2).
"""

import dataclasses
import logging
import math
import re
from pathlib import Path

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from cli_run import run_cli

from hphjax.model import aero, design, geometry, model
from hphjax.vehicle import config, derived, schema
from hphjax.vehicle.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "experiments" / "configs"
# apply() recomputes mass properties with the same formulas in another order of operations
APPLY_TOL = 1e-12
MODEL_FIELDS = ("body_pos", "body_quat", "body_mass", "body_ipos", "body_inertia",
                "body_subtreemass", "jnt_stiffness")

HINGE = ['rotors.0.blade="hinge"', "rotors.0.hinge.stiffness=3000.0",
         "rotors.0.hinge.offset=0.04", "rotors.0.hinge.damping=2.0"]
ELASTIC = ['rotors.0.blade="elastic"', "rotors.0.n_elements=6", "rotors.0.elastic.ei_flap=1156.0",
           "rotors.0.elastic.lag=true", "rotors.0.elastic.ei_lag=[5e4, 4e4, 3e4, 2e4, 1e4, 5e3]",
           "rotors.0.elastic.feather=true", "rotors.0.elastic.feather_stiffness=800.0",
           "rotors.0.elastic.flap_damping=0.5"]
VARIANTS = {
    "gamera": ("gamera", []),
    "gamera_hinge": ("gamera", [s.replace("rotors.0", "rotors.all") for s in HINGE]),
    "stand_hinge": ("test_stand", HINGE),
    "stand_elastic": ("test_stand", ELASTIC),
    "coaxial": ("coaxial", []),
    "da_vinci_iii": ("da_vinci_iii", []),
    "da_vinci_iii_reported": ("da_vinci_iii_reported", []),
}


def _build(name):
    preset, sets = VARIANTS[name]
    v = config.load_vehicle(preset, overrides=sets)
    return v, model.build(v)


def _assert_model_close(mx, ref, tol=APPLY_TOL, fields=MODEL_FIELDS):
    for f in fields:
        np.testing.assert_allclose(np.asarray(getattr(mx, f)), np.asarray(getattr(ref, f)),
                                   rtol=tol, atol=tol, err_msg=f)


# --------------------------------------------------------------------------- presets


@pytest.mark.parametrize("preset", config.presets())
def test_every_preset_builds_and_default_design_is_the_compiled_model(preset):
    v = config.load_vehicle(preset)
    b = model.build(v)
    idx = b.index
    assert idx.n_elements == sum(r.n_blades * r.n_elements for r in v.rotors)
    assert len(idx.driven) == len(idx.actuator) == idx.n_rotors
    mx = design.apply(b.mjx_model, idx, design.default(v))
    _assert_model_close(mx, b.mjx_model)
    assert b.mj_model.nq == (0 if v.carrier.fixed else 7) + b.mj_model.njnt - (
        0 if v.carrier.fixed else 1)


def test_preset_variants_and_base_mechanism():
    getr = config.load_vehicle("test_stand_getr")
    assert (getr.rotors[0].radius, getr.rotors[0].chord, getr.powerplant.rpm) == (1.37, 0.27,
                                                                                   66.0)
    assert getr.initial.height / getr.rotors[0].radius == pytest.approx(2.0, rel=1e-3)
    assert getr.carrier.fixed  # inherited from test_stand through ``base``
    for name, zr in (("test_stand_fstr", 0.1), ("test_stand_fstr_z02", 0.2)):
        v = config.load_vehicle(name)
        assert v.powerplant.rpm == 18.0 and v.initial.height / v.rotors[0].radius == zr


def test_base_resolves_relative_paths_and_rejects_cycles(tmp_path):
    (tmp_path / "a.toml").write_text('base = "b.toml"\nname = "a"\n')
    (tmp_path / "b.toml").write_text('base = "gamera"\noverrides = ["rotors.2.spin=1"]\n')
    v = config.load_vehicle(path=tmp_path / "a.toml", overrides=["sim.duration=3"])
    assert v.name == "a" and v.rotors[2].spin == 1 and v.sim.duration == 3.0
    (tmp_path / "c.toml").write_text('base = "d.toml"\n')
    (tmp_path / "d.toml").write_text('base = "c.toml"\n')
    with pytest.raises(ConfigError, match="circular"):
        config.load_vehicle(path=tmp_path / "c.toml")


def test_fixed_carrier_has_no_free_joint_and_height_comes_from_the_design():
    v, b = _build("stand_hinge")
    m, idx = b.mj_model, b.index
    assert not idx.carrier_free and m.jnt_type[0] == mujoco.mjtJoint.mjJNT_HINGE
    d = design.default(v)
    mx = design.apply(b.mjx_model, idx, d.replace(height=jnp.asarray(2.5),
                                                  attitude=jnp.array([0.1, 0.0, 0.0])))
    assert float(mx.body_pos[idx.carrier_body, 2]) == 2.5
    np.testing.assert_allclose(mx.body_quat[idx.carrier_body],
                               [math.cos(0.05), math.sin(0.05), 0.0, 0.0], atol=1e-15)
    qpos, qvel = design.initial_qpos_qvel(mx, idx, d)
    assert qpos.shape == (m.nq,) and np.all(np.asarray(qpos) == m.qpos0)


# --------------------------------------------------------------------------- traced design


@pytest.mark.parametrize("name", ["gamera_hinge", "stand_hinge", "stand_elastic",
                                  "da_vinci_iii"])
def test_perturbed_design_equals_rebuilt_mjcf(name):
    """Traced mass/inertia/stiffness scalings == the rebuilt model (all blade models)."""
    preset, sets = VARIANTS[name]
    v, b = _build(name)
    nr = v.n_rotors
    d = design.default(v)
    ms = d.mass_scale.at[0].set(1.1)
    js = d.inertia_scale.at[nr - 1].set(1.3)
    ks = d.stiffness_scale.at[0].set(0.7)
    mx = design.apply(b.mjx_model, b.index, d.replace(mass_scale=ms, inertia_scale=js,
                                                      stiffness_scale=ks))
    r0 = v.rotors[0]
    sets2 = [*sets, "rotors.0.mass_scale=1.1", f"rotors.{nr - 1}.inertia_scale=1.3"]
    if r0.blade == "hinge":
        sets2.append(f"rotors.0.hinge.stiffness={0.7 * r0.hinge.stiffness!r}")
    elif r0.blade == "elastic":  # the rebuilt model gets the scaled joint springs directly
        profiles = ("rotors.0.elastic.ei_flap", "rotors.0.elastic.ei_lag",
                    "rotors.0.elastic.gj")
        sets2 = [x for x in sets2 if not x.startswith(profiles)]
        for dof in ("flap", "lag", "feather"):
            if getattr(r0.elastic, dof):
                k = 0.7 * geometry.elastic_joint_stiffness(r0, dof)
                sets2.append(f"rotors.0.elastic.{dof}_stiffness={[float(x) for x in k]!r}")
    v2 = config.load_vehicle(preset, overrides=sets2)
    m2 = model.build(v2).mj_model
    _assert_model_close(mx, m2, tol=1e-10)
    assert float(mx.body_subtreemass[0]) > float(b.mjx_model.body_subtreemass[0]) + 0.01


def test_element_bodies_carry_element_masses():
    v, b = _build("stand_elastic")
    idx, m = b.index, b.mj_model
    assert len(set(idx.el_body)) == idx.n_elements  # one body per element
    np.testing.assert_allclose(m.body_mass[idx.el_body], idx.el_mass, rtol=1e-15)
    assert m.body_mass[idx.rotor_body[0]] == v.rotors[0].hub_mass
    # element COM half a bay outboard of the joint, along the span (x of the blade frame)
    dr = v.rotors[0].radius / v.rotors[0].n_elements
    np.testing.assert_allclose(m.body_ipos[idx.el_body], [[dr / 2, 0, 0]] * idx.n_elements,
                               atol=1e-12)


def test_elastic_joint_stiffness_lumps_the_beam():
    """Hencky bar chain: k = EI/dr inside, 2 EI/dr at the root, springs in series."""
    r = schema.Rotor(blade="elastic", n_elements=4, radius=4.0,
                     elastic=schema.Elastic(ei_flap=(100.0, 100.0, 50.0, 50.0)))
    k = geometry.elastic_joint_stiffness(r, "flap")
    np.testing.assert_allclose(k, [200.0, 100.0, 1.0 / (0.5 / 100 + 0.5 / 50), 50.0])


def test_hinge_and_elastic_joint_axes():
    """Positive flap lifts the tip; positive lag moves it against the rotation."""
    for sets, joint, moves in ((HINGE, "flap0_1", 2), (ELASTIC, "flap0_1_0", 2),
                               (ELASTIC, "lag0_1_0", "lag")):
        v = config.load_vehicle("test_stand", overrides=sets)
        b = model.build(v)
        m, idx = b.mj_model, b.index
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        tip_site = idx.el_site[2 * v.rotors[0].n_elements - 1]  # blade 1's tip element
        p0 = d.site_xpos[tip_site].copy()
        j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, joint)
        d.qpos[m.jnt_qposadr[j]] = 0.01
        mujoco.mj_forward(m, d)
        dp = d.site_xpos[tip_site] - p0
        if moves == 2:
            assert dp[2] > 0  # tip up
        else:
            travel = d.site_xmat[tip_site].reshape(3, 3)[:, 0]  # element x = direction of travel
            assert dp @ travel < 0


# --------------------------------------------------------------------------- tip rotors


def test_da_vinci_thesis_numbers():
    """Table 2.1: lambda_beta^2 = 20.77 (eq. 2.26) and Lock number 399 (eq. 2.34) from the
    compiled model's flap inertia; tip speed Omega R = 12.83 m/s; free main bearing."""
    v, b = _build("da_vinci_iii")
    m, idx = b.mj_model, b.index
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    M = np.zeros((m.nv, m.nv))
    mujoco.mj_fullM(m, d, M)
    i_beta = M[idx.flap_dof[0], idx.flap_dof[0]]  # blade + tip propeller about the hinge
    r = v.rotors[0]
    omega = 2 * math.pi * r.rpm / 60
    lam2 = 1 + r.hinge.stiffness / (i_beta * omega**2)
    gamma = v.env.rho * r.chord * r.airfoil.cl_alpha * r.radius**4 / i_beta
    assert lam2 == pytest.approx(20.77, rel=2e-3)
    assert gamma == pytest.approx(399.07, rel=2e-3)
    assert omega == pytest.approx(0.6283, rel=1e-4)
    assert omega * r.radius == pytest.approx(12.83, rel=1e-3)
    assert m.body_subtreemass[0] == pytest.approx(0.098 * math.pi * r.radius**2, rel=1e-3)
    assert list(idx.driven) == [False, True, True]
    assert list(idx.rotor_parent) == [-1, 0, 0]
    assert m.actuator_gear[idx.actuator[0], 0] == 0.0  # placeholder motor: no torque
    assert np.all(m.actuator_gear[idx.actuator[1:], 0] == 1.0)
    # each propeller hub sits at its blade's tip, axis along the blade's direction of travel
    for k in (1, 2):
        hub = idx.rotor_body[k]
        blade = m.body_parentid[hub]
        assert mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, blade) == f"blade0_{k - 1}"
        axis = d.xmat[hub].reshape(3, 3)[:, 2]
        radial = d.xpos[hub] - d.xpos[idx.rotor_body[0]]
        assert np.linalg.norm(radial) == pytest.approx(r.radius)
        np.testing.assert_allclose(axis, np.cross([0, 0, 1], radial / r.radius), atol=1e-12)


@pytest.mark.parametrize("preset", ["da_vinci_iii", "da_vinci_iii_reported"])
def test_da_vinci_trim_from_the_force_function(preset):
    """At the nominal speed and hub height: main thrust = weight within 2 %, and the two tip
    propellers' thrust at the blade tip balances the main rotor's drag torque within 5 %."""
    v, b = _build(preset)
    idx = b.index
    props = aero.element_props(v, idx)
    opts = aero.options(v)
    main, prop = v.rotors[0], v.rotors[1]
    om = np.array([2 * math.pi * derived.rotor_rpm(v, i) / 60 for i in range(v.n_rotors)])
    T, Q, _, _ = aero.hover_loads(props, opts, idx, jnp.asarray(om),
                                  v.initial.height / main.radius)
    Vt = om[0] * main.radius
    Tp, _, _, diag = aero.hover_loads(props, opts, idx, jnp.asarray(om), 10.0, climb=Vt)
    weight = b.mj_model.body_subtreemass[0] * v.env.g
    assert float(T[0]) == pytest.approx(weight, rel=0.02)
    assert 2 * float(Tp[1]) * main.radius * prop.mount_r == pytest.approx(float(Q[0]), rel=0.05)
    alpha = np.degrees(np.asarray(diag["alpha"]))[idx.el_rotor == 1]
    np.testing.assert_allclose(alpha, 3.0, atol=0.3)  # the propellers' design angle of attack


def test_pitch_check_uses_the_effective_angle_at_the_design_point():
    dv = config.load_dict(preset="da_vinci_iii")
    prop = dv["rotors"][1]
    assert max(prop["pitch_deg"]) > 60  # passes: the angle of attack is 3 deg
    # the same propeller hovering (no axial inflow) is stalled: the error names the pitch
    bad = config.apply_overrides(dv, ["rotors.1.design_axial_velocity=0.0"])
    with pytest.raises(ConfigError, match=r"rotors\[1\]\.pitch_deg=62\.52.*stall"):
        config.vehicle_from_dict(bad)
    bad = config.apply_overrides(dv, ["rotors.1.pitch_deg=85.0"])
    with pytest.raises(ConfigError, match=r"rotors\[1\]\.pitch_deg\[0\]=85.*effective angle"):
        config.vehicle_from_dict(bad)
    with pytest.raises(ConfigError, match=r"rotors\[0\]\.pitch_deg=13"):
        config.load_vehicle("gamera", overrides=["rotors.0.pitch_deg=13.0"])  # hover: as before


# --------------------------------------------------------------------------- errors


@pytest.mark.parametrize("sets, field", [
    (['rotors.1.mount="nowhere"'], r"rotors\[1\]\.mount="),
    (["rotors.1.mount_blade=2"], r"rotors\[1\]\.mount_blade=2"),
    (["rotors.1.dihedral_deg=3.0"], r"rotors\[1\]\.dihedral_deg"),
    (['rotors.0.blade="flexible"'], r"rotors\[0\]\.blade='flexible'"),
    (["rotors.0.hinge.offset=1.2"], r"rotors\[0\]\.hinge\.offset"),
])
def test_mount_and_blade_errors_name_the_field(sets, field):
    with pytest.raises(ConfigError, match=field):
        config.load_vehicle("da_vinci_iii", overrides=sets)


@pytest.mark.parametrize("sets, field", [
    (['rotors.0.blade="elastic"'], r"rotors\[0\]\.elastic\.flap_stiffness=None.*exactly one"),
    (['rotors.0.blade="elastic"', "rotors.0.elastic.ei_flap=100.0",
      "rotors.0.elastic.flap_stiffness=5.0"], r"rotors\[0\]\.elastic\.flap_stiffness=5\.0"),
    (['rotors.0.blade="elastic"', "rotors.0.elastic.ei_flap=[1.0, 2.0]"],
     r"rotors\[0\]\.elastic\.ei_flap=\[1\.0, 2\.0\].*n_elements=10"),
    (["rotors.0.elastic.flap_damping=-1.0"], r"rotors\[0\]\.elastic\.flap_damping=-1\.0"),
    (["rotors.0.hinge.stiffness=-3.0"], r"rotors\[0\]\.hinge\.stiffness=-3\.0"),
])
def test_blade_errors_name_the_field(sets, field):
    with pytest.raises(ConfigError, match=field):
        config.load_vehicle("test_stand", overrides=sets)


BAD_TOML = {
    "typo": ('base = "gamera"\n[rotor_template]\npitchdeg = 5.0\n', r"pitchdeg: unknown key"),
    "negative_stiffness": ('base = "test_stand"\noverrides = ["rotors.0.blade=\\"hinge\\""]\n'
                           '[[rotors]]\n[rotors.hinge]\nstiffness = -5.0\n',
                           r"rotors\[0\]\.hinge\.stiffness=-5\.0 is invalid"),
    "list_length": ('base = "gamera"\n[rotor_template]\nchord = [1.0, 1.0, 0.9]\n',
                    r"rotors\[0\]\.chord=\[1\.0, 1\.0, 0\.9\].*n_elements=10"),
}


@pytest.mark.parametrize("case", sorted(BAD_TOML))
def test_bad_toml_gives_one_line_naming_the_field(tmp_path, case):
    text, pattern = BAD_TOML[case]
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=pattern) as err:
        config.load_vehicle(path=path)
    assert "\n" not in str(err.value)
    proc = run_cli("simulate", "--config", str(path), "--out", str(tmp_path / "out"),
                   timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("hphjax: error: "), proc.stderr
    assert "Traceback" not in proc.stderr
    assert re.search(pattern, lines[0]), lines[0]


# --------------------------------------------------------------------------- thesis cases


CASE_CHANGES = {
    "baseline": {},
    "inertia_plus10": {"rotors.0.inertia_scale": 1.1},
    "mass_plus10": {"rotors.0.mass_scale": 1.1},
    "collective_plus5": {"rotors.0.pitch_scale": 1.05},
    "roll5": {"initial.roll_deg": 5.0},
    "lateral_velocity": {"initial.velocity": (0.0, 0.1, 0.0)},
}


@pytest.mark.parametrize("case", sorted(CASE_CHANGES))
def test_thesis_case_files_change_one_thing(case):
    base = config.to_dict(config.load_vehicle("gamera", overrides=["ground.enabled=false"]))
    v = config.to_dict(config.load_vehicle(path=CASES / f"{case}.toml"))
    diffs = {}
    for key in ("rotors", "initial"):
        if key == "rotors":
            for i, (a, b) in enumerate(zip(v["rotors"], base["rotors"])):
                diffs.update({f"rotors.{i}.{k}": a[k] for k in a if a[k] != b[k]})
        else:
            diffs.update({f"initial.{k}": v[key][k] for k in v[key] if v[key][k] != base[key][k]})
    want = {k: list(x) if isinstance(x, tuple) else x for k, x in CASE_CHANGES[case].items()}
    assert diffs == want
    assert v["ground"]["enabled"] is False  # thesis reproductions set it explicitly


def test_thesis_case_runs_end_to_end_through_the_cli(tmp_path):
    proc = run_cli("simulate", "--config", str(CASES / "mass_plus10.toml"), "--out",
                   str(tmp_path), "--duration", "0.5", "--json", timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "trajectory.npz").is_file()
    tr = np.load(tmp_path / "trajectory.npz")
    assert np.all(np.isfinite(tr["pos"])) and tr["pos"].shape == (11, 3)


def test_index_keeps_generic_arrays_for_the_force_function():
    """el_body/el_site/el_rotor/rotor_body are consistent for every blade model."""
    for name in ("gamera", "stand_hinge", "stand_elastic", "da_vinci_iii"):
        v, b = _build(name)
        m, idx = b.mj_model, b.index
        np.testing.assert_array_equal(m.site_bodyid[idx.el_site], idx.el_body)
        hub_joint = m.jnt_bodyid[[m.dof_jntid[k] for k in idx.hub_dof]]
        np.testing.assert_array_equal(hub_joint, idx.rotor_body)
        for j, b_el in enumerate(idx.el_body):  # every element body descends from its hub
            a = b_el
            while a != idx.rotor_body[idx.el_rotor[j]]:
                a = m.body_parentid[a]
                assert a != 0
        assert dataclasses.is_dataclass(idx) and len(idx.tip_body) == sum(
            r.n_blades for r in v.rotors)


# --------------------------------------------------------------------------- small things


def test_viscosity_dynamic_or_kinematic_not_both():
    """nu = mu / rho (eq. V1); giving both is refused unless they agree."""
    mu = 1.81e-5  # Pa s, air at 15 C
    v = config.load_vehicle("gamera", overrides=[f"env.dynamic_viscosity={mu}", "env.rho=1.2"])
    assert v.env.nu == pytest.approx(mu / 1.2, rel=1e-15)
    assert config.vehicle_from_dict(config.to_dict(v)) == v  # the resolved pair agrees
    with pytest.raises(ConfigError, match=r"^env\.dynamic_viscosity=1\.81e-05 is invalid: "
                                          r"allowed unset while env\.nu=1e-05"):
        config.load_vehicle("gamera", overrides=[f"env.dynamic_viscosity={mu}", "env.nu=1e-5"])
    with pytest.raises(ConfigError, match=r"^env\.dynamic_viscosity=-1\.0 is invalid"):
        config.load_vehicle("gamera", overrides=["env.dynamic_viscosity=-1.0"])
    assert config.load_vehicle("gamera").env.nu == 1.5236e-5  # the kinematic default, unchanged


def test_overlapping_discs_refused_unless_allowed(caplog):
    """Rotor discs overlapping in plan (hub distance < R_i + R_j) are refused in one line;
    aero.allow_overlap = true accepts them with a warning (no rotor-rotor interference) on
    the validation module's logger."""
    # Gamera's neighbours are 13.788 m apart: R = 6.9 makes 13.8 > 13.788
    with pytest.raises(ConfigError, match=r"^rotors\[1\]\.position=\(-6\.894, 6\.894, 0\.0\) "
                                          r"is invalid: allowed a hub at least R0 \+ R1 = 13\.8 m "
                                          r"in plan from rotors\[0\]'s .*no rotor-rotor "
                                          r"interference; aero\.allow_overlap = true"):
        config.load_vehicle("gamera", overrides=["rotors.all.radius=6.9"])
    config.load_vehicle("gamera", overrides=["rotors.all.radius=6.89"])  # 13.78 < 13.788: fine
    caplog.clear()
    config.load_vehicle("gamera", overrides=["rotors.all.radius=6.9", "aero.allow_overlap=true"])
    warned = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING
              and r.name == "hphjax.vehicle.validation"]
    assert len(warned) == 4  # each neighbouring pair of the square, once
    assert all("discs overlap in plan" in w and "no rotor-rotor interference" in w
               for w in warned)
    # the coaxial preset (one axis) opts in explicitly; refused without the flag
    assert config.load_vehicle("coaxial").aero.allow_overlap is True
    with pytest.raises(ConfigError, match=r"^rotors\[1\]\.position=.*hub distance|"
                                          r"^rotors\[1\]\.position=\(0\.0, 0\.0, -1\.0\)"):
        config.load_vehicle("coaxial", overrides=["aero.allow_overlap=false"])
    # tip propellers (mounted on a blade) are not carrier discs: Da Vinci III loads as before
    assert not config.load_vehicle("da_vinci_iii").aero.allow_overlap
