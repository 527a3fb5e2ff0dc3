"""Design gradients: parameter mapping, Floquet IFT gradients at two base designs vs central
differences of the public API's whole pipeline, repeated-mode handling, identification-path
gradients (forward vs reverse with checkpointing, vmap over base designs), elasticities.

On the ``shapes.TINY`` Gamera (the session fixture ``tiny``): orbits from the hover trim;
the identification path on the 6 s TINY records started at 5 deg roll. Design variants are
``Design.replace`` of the traced design, so one compiled program serves them all; the
Floquet gradient is the tuner's and the sensitivity report's program
(``floquet_grad_fn(sim, params, steps)(theta, base)``). The thesis-size baseline
multipliers are pinned by the ``regression`` tier.
"""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from shapes import TINY, cli_sets

from hphjax import cli
from hphjax.analysis import identification, orbit
from hphjax.model import rollout
from hphjax.optimize import gradients as G
from hphjax.vehicle import config

# the trim-start, gradient and values programs of ``fq`` (TINY, VARY) are test_tune.py's
# tuner programs: both files run on one pytest-xdist worker, this one first (conftest.py)
XDIST_GROUP = "floquet_gradient"
VARY = "dihedral_deg,pitch_scale"
# float64 central differences of a converged Floquet pipeline (h = 1e-4 x reference):
# truncation ~h^2 |f'''| and the orbit's 1e-12 residual; AD matched to ~1e-7 relative
FD_RTOL = 1e-5
# the thesis-size Gamera without ground contact (10 elements per blade, dt 10 ms)
FULL = ["ground.enabled=false", "sim.dt=0.01", "sim.sample_dt=0.05"]


def _floquet_values(fl) -> dict:
    """The gradient API's output dict of a public-API `FloquetResult`, as numpy."""
    return jax.tree.map(np.asarray, G.floquet_outputs(fl))


@pytest.fixture(scope="module")
def fq(tiny):
    """The IFT gradient at two base designs, the baseline and one with the carrier COM
    0.5 m below the hub plane (one compiled program: the base design is an argument)."""
    sim, base = tiny.sim, tiny.design
    low = base.replace(carrier_z=base.carrier_z - 0.5)
    params = G.parse_params(VARY, sim.vehicle)
    steps = orbit.period_steps(sim, base)
    grad = tiny.jitted(f"gradients.floquet_grad_fn(sim, {VARY}, {steps})",
                       lambda: G.floquet_grad_fn(sim, params, steps))
    th = G.get_values(base, params)
    # from each design's hover trim, as the default start, passed in: the program that
    # hphjax sensitivity and tune run (test_cli_sensitivity_report below shares it)
    start = G.trim_start_fn(sim, params)
    rows = [jax.tree.map(np.asarray, grad(th, d, start(th, d))[:2]) for d in (base, low)]
    return dict(sim=sim, designs=(base, low), params=params, th=th,
                outs=[r[0] for r in rows], jacs=[r[1] for r in rows],
                out=rows[0][0], jac=rows[0][1])


def test_parse_params_and_errors():
    ps = G.parse_params("dihedral_deg, carrier_z_m,pitch_scale.2,rpm", 4)
    assert [p.name for p in ps] == ["dihedral_deg", "carrier_z_m", "pitch_scale.2", "rpm"]
    assert [p.config_key() for p in ps] == ["rotors.all.dihedral_deg", "carrier.com_z",
                                            "rotors.2.pitch_scale", "powerplant.rpm"]
    for bad, msg in (("wingspan", "unknown"), ("carrier_z_m.1", "not a per-rotor"),
                     ("pitch_scale.7", "0..3"), ("dihedral_deg,dihedral_deg", "repeated"),
                     ("", "no design")):
        with pytest.raises(ValueError, match=msg):
            G.parse_params(bad, 4)
    with pytest.raises(ValueError, match="fixed period"):
        G.floquet_fn(None, G.parse_params("rpm", 4), 10)


def test_set_values_matches_config_overrides():
    """theta written into a Design == the Design of the vehicle with the TOML overrides."""
    v = config.load_vehicle("gamera")
    sim = rollout.make_simulator(v)
    params = G.parse_params("dihedral_deg,carrier_z_m,pitch_scale.1,mass_scale,roll_deg,"
                            "height_m,rpm", v.n_rotors)
    theta = np.array([-3.5, -0.4, 1.07, 1.1, 4.0, 1.5, 21.0])
    d1 = G.set_values(sim.default_design(), params, jnp.asarray(theta))
    v2 = config.load_vehicle("gamera", overrides=G.config_overrides(params, theta))
    d2 = rollout.make_simulator(v2).default_design()
    for leaf in ("dihedral", "carrier_z", "pitch_scale", "mass_scale", "attitude", "height",
                 "omega_cmd", "omega0"):
        np.testing.assert_allclose(getattr(d1, leaf), getattr(d2, leaf), rtol=1e-12,
                                   atol=1e-12, err_msg=leaf)
    np.testing.assert_allclose(G.get_values(d1, params), theta, rtol=1e-12)


@pytest.mark.regression
def test_orbit_converged_baseline_values():
    """The thesis-size baseline on the tuner's value path: the attitude pair just inside
    the circle (0.9594 at dt 10 ms, the value of linearize.floquet), then heave 0.944
    (thesis ch. 4: "just inside"), and the period-mean thrust balancing the weight."""
    sim = rollout.make_simulator(config.load_vehicle("gamera", overrides=FULL))
    base = sim.default_design()
    params = G.parse_params(VARY, sim.vehicle)
    val = jax.jit(G.floquet_fn(sim, params, orbit.period_steps(sim, base)))
    out = jax.tree.map(np.asarray, val(G.get_values(base, params), base)[0])
    assert float(out["residual"]) < 1e-9
    a = out["abs_z"]
    assert abs(a[0] - 0.95939) < 1e-4 and abs(a[0] - a[1]) < 1e-8 * a[0]
    assert abs(a[2] - 0.94404) < 1e-4
    assert abs(float(out["thrust"]) - float(out["weight"])) < 1e-6 * float(out["weight"])


def test_orbit_converged_baseline_values_tiny(tiny, fq):
    """The gradient path's primal outputs at the TINY baseline: a converged orbit whose
    multipliers are the public API's (hphjax.floquet of the same design), the attitude pair
    repeated and just inside the circle, the next cluster below it, and the period-mean
    thrust balancing the weight."""
    out = fq["out"]
    ref = _floquet_values(tiny.floquet(tiny.design))
    assert float(out["residual"]) < 1e-9
    a, r = out["abs_z"], ref["abs_z"]
    starts = G.cluster_starts(a)
    assert starts[:2] == [0, 2]  # a repeated leading pair, then the next mode
    assert 0.9 < a[0] < 1.0 and abs(a[0] - r[0]) < 1e-4 and abs(a[0] - a[1]) < 1e-8 * a[0]
    assert a[2] < a[0] and abs(a[2] - r[2]) < 1e-4
    assert abs(float(out["thrust"]) - float(out["weight"])) < 1e-6 * float(out["weight"])


@pytest.mark.parametrize("row", [0, 1])
def test_ift_gradient_matches_central_differences(tiny, fq, row):
    """IFT gradients of the radius (a repeated pair), the second mode cluster, power and
    hover height against central differences of the public API's whole pipeline
    (hphjax.floquet: the orbit from the hover trim + Newton), for each base design."""
    ref = np.array([p.ref for p in fq["params"]])
    base = fq["designs"][row]
    out, jac = fq["outs"][row], fq["jacs"][row]

    def f(t):
        return _floquet_values(tiny.floquet(G.set_values(base, fq["params"], t)))

    np.testing.assert_allclose(f(fq["th"])["abs_z"], out["abs_z"], rtol=1e-9, atol=1e-12)
    fd = G.central_fd(f, np.asarray(fq["th"]), 1e-4 * ref)
    heave = G.cluster_starts(np.asarray(out["abs_z"]))[1]
    for key, idx in (("radius", None), ("smooth_radius", None), ("abs_z", heave),
                     ("power", None), ("hover_z", None)):
        ad = np.asarray(jac[key]) if idx is None else np.asarray(jac[key])[idx]
        num = np.asarray(fd[key]) if idx is None else np.asarray(fd[key])[idx]
        scale = max(np.abs(num).max(), 1e-3)
        np.testing.assert_allclose(ad, num, atol=FD_RTOL * scale, err_msg=key)
    # the comparison is not of zeros: the radius moves with both parameters, the second
    # cluster with the collective (the symmetric dihedral leaves it unchanged)
    assert np.all(np.abs(np.asarray(fd["radius"])) > 1e-3)
    assert abs(np.asarray(fd["abs_z"])[heave, 1]) > 1e-3
    # physics sanity: more collective lifts the hover and costs power
    assert np.asarray(jac["hover_z"])[1] > 1.0 and np.asarray(jac["power"])[1] > 100.0


def test_lower_carrier_changes_the_attitude_modes(fq):
    """The two base designs give different multipliers (the base argument is used, not the
    simulator's default design)."""
    a0, a1 = (np.asarray(o["abs_z"]) for o in fq["outs"])
    assert abs(a0[0] - a1[0]) > 1e-4


def test_repeated_pair_gets_the_cluster_mean(fq):
    """The roll/pitch pair is repeated: eigvals' own rule splits its derivative in a
    basis-dependent way; the cluster mean (what `_radius_outputs` returns) is the FD one."""
    jac = np.asarray(fq["jac"]["abs_z"])
    np.testing.assert_allclose(jac[0], jac[1], rtol=1e-12)
    # the raw rule: derivative of |eig| along the monodromy's own tangent, unaveraged
    M = jnp.asarray(fq["out"]["monodromy"])
    dM = jnp.asarray(fq["jac"]["monodromy"][..., 0])
    _, dz = jax.jvp(lambda A: jnp.sort(jnp.abs(jnp.linalg.eigvals(A)))[::-1], (M,), (dM,))
    dz = np.asarray(dz)
    assert abs(dz[0] + dz[1] - 2 * jac[0, 0]) < 1e-8 * abs(jac[0, 0])  # the trace is exact


# --------------------------------------------------------------------------- sysid path


def test_cli_sensitivity_report(fq, tmp_path, capsys):
    """hphjax sensitivity on TINY (the gradient program of ``fq``, from the hover trim): its
    files, the output rows, and the gradients equal to ``fq``'s at the baseline."""
    out = tmp_path / "sens"
    argv = ["sensitivity", "--preset", "gamera", *cli_sets(TINY), "--vary", VARY,
            "--settle-periods", "0", "--modes", "3", "--out", str(out), "--json"]
    assert cli.main(argv) == 0
    res = json.loads(capsys.readouterr().out)
    for f in ("sensitivity.json", "sensitivity.md", "sensitivity.csv", "tornado.png"):
        assert (out / f).is_file(), f
    names = [r["output"] for r in res["rows"]]
    assert names[-4:] == ["spectral radius", "thrust (N)", "shaft power (W)",
                          "hover height (m)"]
    power = res["rows"][names.index("shaft power (W)")]
    assert power["elasticity"]["pitch_scale"] > 0.5  # power ~ pitch: d ln P / d ln p ~ 0.9
    assert "per 1 deg" in (out / "sensitivity.md").read_text()  # dihedral at 0
    # the CLI's numbers are the gradient path's at the same design
    radius = res["rows"][names.index("spectral radius")]
    np.testing.assert_allclose(radius["value"], float(fq["out"]["radius"]), rtol=1e-12)
    np.testing.assert_allclose([radius["gradient"][p.name] for p in fq["params"]],
                               np.asarray(fq["jac"]["radius"]), rtol=1e-9, atol=1e-12)


@pytest.fixture(scope="module")
def sy(tiny):
    """The identification path from 5 deg initial roll: channels that carry signal, and
    the forward-mode value and Jacobian (one compiled program for every base design)."""
    sim = tiny.sim
    base = tiny.design.replace(attitude=tiny.design.attitude.at[0].set(np.deg2rad(5.0)))
    params = G.parse_params("pitch_scale,carrier_z_m", sim.vehicle)
    kw = dict(spinup_s=0.5, block_rows=4)
    tr = tiny.jitted("sim.rollout(d)", lambda: sim.rollout)(base)
    win = G.sysid_window(sim, sim.n_steps, sim.sample_every, 0.5)
    ins, outs = identification.active_channels(*identification.thesis_io(tr, win))
    kw.update(inputs=ins, outputs=outs)
    f = G.sysid_fn(sim, params, **kw)
    one = jax.jit(lambda t, b: G.value_and_jacfwd(lambda s: f(s, b), t))
    th = G.get_values(base, params)
    return dict(sim=sim, base=base, params=params, kw=kw, th=th, ins=ins, outs=outs,
                one=one, at_base=one(th, base))


def test_active_channels_drop_roundoff_and_duplicates(sy):
    # roll 5 deg about x: the y-z plane motion is excited, x/pitch/yaw are round-off;
    # the torques come in equal pairs
    assert [identification.OUTPUT_NAMES[j] for j in sy["outs"]] == ["v", "w", "y", "z", "p"]
    assert len(sy["ins"]) == 2


def test_sysid_reverse_with_checkpoint_equals_forward_and_fd(sy):
    """jax.grad (reverse, checkpointed sample blocks) == jacfwd; power matches FD."""
    sim, base, params, kw = sy["sim"], sy["base"], sy["params"], sy["kw"]
    f = G.sysid_fn(sim, params, **kw)
    g_ck = jax.jit(jax.grad(lambda t: f(t, base)["smooth_radius"]))(sy["th"])
    one = sy["one"]
    out, jac = sy["at_base"]
    np.testing.assert_allclose(g_ck, jac["smooth_radius"], rtol=1e-7)
    assert np.all(np.abs(np.asarray(jac["smooth_radius"])) > 1e-6)  # not a flat direction
    assert np.all(np.isfinite(np.asarray(jac["abs_z"])))
    assert 0.5 < float(out["radius"]) < 1.2
    # power on the identification path is the tail mean of a smooth rollout: matches FD
    fd = G.central_fd(lambda t: one(t, base)[0], np.asarray(sy["th"]), 1e-5)
    np.testing.assert_allclose(jac["power"], fd["power"], rtol=1e-5)
    assert np.all(np.abs(np.asarray(fd["power"])) > 1e-3)  # both parameters move the power


def test_sysid_vmap_over_base_designs(sy):
    sim, base, params, kw = sy["sim"], sy["base"], sy["params"], sy["kw"]
    f = G.sysid_fn(sim, params, **kw)
    b2 = base.replace(mass_scale=base.mass_scale * 1.02)
    bases = jax.tree.map(lambda a, b: jnp.stack([a, b]), base, b2)
    vj = jax.jit(jax.vmap(lambda t, b: G.value_and_jacfwd(lambda s: f(s, b), t),
                          in_axes=(None, 0)))
    out, jac = vj(sy["th"], bases)
    for k, b in enumerate((base, b2)):
        o1, j1 = sy["one"](sy["th"], b)
        np.testing.assert_allclose(jac["power"][k], j1["power"], rtol=1e-9)
        np.testing.assert_allclose(out["radius"][k], o1["radius"], rtol=1e-9)
    assert abs(float(out["power"][1] - out["power"][0])) > 1e-3


def test_elasticities_normalisation():
    ps = G.parse_params("dihedral_deg,pitch_scale", 4)
    E, ref = G.elasticities(np.array([2.0]), np.array([[0.5, 4.0]]), np.array([0.0, 1.5]),
                            ps)
    np.testing.assert_allclose(ref, [1.0, 1.5])  # 1 deg reference step at dihedral 0
    np.testing.assert_allclose(E, [[0.25, 3.0]])
