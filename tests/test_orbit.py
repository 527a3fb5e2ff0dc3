"""One orbit solver for every command: the hover trim, the periodic orbit from it, the same
multipliers through every path, and (regression tier) reverse-mode jax.grad of the
spectral radius through the implicit-function-theorem orbit against central differences.

On the ``shapes.TINY`` Gamera (the session fixture ``tiny`` shares its compiled programs);
the thesis-size trim height is pinned by the ``regression`` tier. The sweep's Floquet cells,
the gradient program's primal outputs and the tuner's orbits are checked against the same
``hphjax.floquet`` program where those paths run anyway (tests/test_identification.py
``test_sweep_floquet_cells``, tests/test_gradients.py's IFT gradient test,
tests/test_tune.py's CLI run).
"""

import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from shapes import TINY, cli_sets

import hphjax
from hphjax import cli, sweep
from hphjax.analysis import orbit, verdicts
from hphjax.model import hover, rollout
from hphjax.vehicle import config, errors

AGREE_TOL = 1e-10  # the same orbit to Newton's tolerance (1e-12) through every path
FD_RTOL = 1e-5  # central differences (h = 1e-4 x reference) of a converged orbit
# the thesis-size Gamera without ground contact (10 elements per blade)
FULL = ["ground.enabled=false", "sim.duration=6", "sim.dt=0.01", "sim.sample_dt=0.02"]


def _trim(tiny):
    """The free-height hover trim of the TINY Gamera, jit-compiled once."""
    sim = tiny.sim
    return tiny.jitted("hover.trim(sim, d, 'height')",
                       lambda: lambda d: hover.trim(sim, d, "height"))


@pytest.fixture(scope="module")
def ref(tiny):
    """The public API's Floquet result of the TINY baseline: every path must reproduce it."""
    return tiny.floquet(tiny.design)


def _abs(mu):
    return np.sort(np.abs(np.asarray(mu)))[::-1]


def test_the_reference_orbit_is_stable(ref):
    """The public API's orbit of the baseline: converged to Newton's tolerance, stable."""
    assert orbit.VERDICTS[int(ref.verdict)] == "stable" and float(ref.residual) < 1e-12


def test_trim_balances_forces_and_torques(tiny):
    """The free-height hover trim: no net vertical force, every hub's torques balanced and
    held by the PID integral, and the hover coefficients as their definitions."""
    sim = tiny.sim
    tr = _trim(tiny)(tiny.design)
    assert bool(tr.ok)
    assert abs(float(tr.vertical_force)) < 1e-9 * float(tr.weight)
    # torque balance: drive = aero torque, PID integral = Q / Ki, power = Q Omega
    np.testing.assert_allclose(tr.drive_torque, tr.aero_torque, rtol=1e-12)
    np.testing.assert_allclose(tr.pid_integral * sim.gains.ki, tr.drive_torque, rtol=1e-12)
    np.testing.assert_allclose(tr.power, tr.drive_torque * tr.omega, rtol=1e-12)
    # hover coefficients written out separately (Leishman eq. 2.21, 2.29, 2.44)
    R = float(sim.index.radius[0])
    A, tip = np.pi * R**2, float(tr.omega[0]) * R
    ct = float(tr.thrust[0]) / (1.225 * A * tip**2)
    cp = float(tr.aero_torque[0]) * float(tr.omega[0]) / (1.225 * A * tip**3)
    np.testing.assert_allclose([tr.ct[0], tr.cp[0], tr.fm[0]],
                               [ct, cp, ct**1.5 / (np.sqrt(2) * cp)], rtol=1e-12)


def test_trim_height_is_the_orbit_height(tiny):
    """The trimmed hub height (a static force balance) equals the height of the periodic
    orbit found by Newton from somewhere else: a settle from rest at 2 m, as the thesis."""
    sim, design = tiny.sim, tiny.design
    tr = _trim(tiny)(design)
    assert bool(tr.ok)
    start = design.replace(height=jnp.asarray(2.0))
    x0 = orbit.start_state(sim, start, "initial")
    fl = jax.jit(lambda d, x: orbit.floquet(sim, d, x0=x, settle_periods=30))(design, x0)
    assert float(fl.residual) < 1e-10
    assert abs(float(fl.orbit_state[2]) - float(tr.height)) < 1e-6
    assert abs(float(fl.hover_z) - float(tr.height)) < 1e-6


@pytest.mark.regression
def test_trim_height_is_the_thesis_value():
    """The thesis-size Gamera (10 elements per blade, no ground contact) trims at 3.686 m."""
    sim = hphjax.simulator("gamera", set=FULL)
    tr = jax.jit(lambda d: hphjax.trim(sim, d))(sim.default_design())
    assert bool(tr.ok) and abs(float(tr.height) - 3.686) < 1e-3


def test_heavier_gamera_trims_and_gets_a_verdict(tiny):
    """1 % heavier blades: from its trim the orbit and a verdict exist, and it hovers lower
    than the baseline trim (at its own trim height)."""
    heavy = tiny.design.replace(mass_scale=tiny.design.mass_scale * 1.01)
    fl = tiny.floquet(heavy)
    assert orbit.VERDICTS[int(fl.verdict)] in ("stable", "neutral", "unstable")
    assert float(fl.residual) < 1e-9
    trim = _trim(tiny)
    base, own = trim(tiny.design), trim(heavy)
    assert bool(base.ok) and bool(own.ok)
    assert float(fl.hover_z) < float(base.height)  # heavier: it hovers lower
    assert abs(float(fl.hover_z) - float(own.height)) < 1e-6


def test_collective_trim_for_a_target_height(tiny):
    """Free collective at a given 3.0 m; then the free-height trim of that collective must
    give 3.0 m back (two independent bracketings of the same equilibrium)."""
    sim, design = tiny.sim, tiny.design
    assert float(_trim(tiny)(design).height) > 3.0  # the design's own collective trims higher
    d3 = design.replace(height=jnp.asarray(3.0))
    tc = jax.jit(lambda d: hover.trim(sim, d, "collective"))(d3)
    # lower means more ground effect: less collective than the design's own (1.0)
    assert bool(tc.ok) and 0.8 < float(tc.value) < 1.0
    dt = hover.trimmed_design(sim, d3, tc)
    th = _trim(tiny)(dt)
    assert abs(float(th.height) - 3.0) < 1e-6


def test_no_hover_says_why(tmp_path, capsys):
    """Half the rotor speed cannot lift the vehicle at any height: one line with the best
    thrust/weight, the no-trim exit code (not bad input's 2); the JSON and figure are still
    written."""
    out = tmp_path / "trim"
    argv = ["trim", "--preset", "gamera", *cli_sets(), "--set", "powerplant.rpm=10",
            "--out", str(out)]
    assert cli.main(argv) == cli.EXIT_NO_TRIM == 4
    err = capsys.readouterr().err
    errors = [ln for ln in err.splitlines() if ln.startswith("hphjax: error")]
    assert len(errors) == 1 and "no hover trim: thrust/weight is at most" in errors[0]
    assert "Traceback" not in err
    res = json.loads((out / "trim.json").read_text())
    assert res["ok"] is False and 0.3 < res["best_thrust_to_weight"] < 1.0
    assert (out / "trim.png").is_file()


def test_simulation_started_on_trim_stays_on_the_orbit(tiny, ref):
    """initial.trim = true: 50 s without a spin-up transient stay within 1 mm of the
    orbit height (a start from rest drops far below it first)."""
    v = config.load_vehicle("gamera", overrides=[*TINY, "sim.duration=50", "initial.trim=true"])
    tr = hphjax.simulate(rollout.make_simulator(v))
    z_orbit = float(ref.orbit_state[2])
    assert np.abs(np.asarray(tr.pos[:, 2]) - z_orbit).max() < 1e-3
    assert np.abs(np.asarray(tr.omega) - 2 * np.pi / 3).max() < 1e-6  # 20 rpm throughout


def test_stability_command_gives_the_same_multipliers(ref, tmp_path, capsys):
    """hphjax stability (the CLI, in process) on the same vehicle: the same multipliers."""
    argv = ["stability", "--preset", "gamera", *cli_sets(), "--order", "2", "--t-start", "1",
            "--out", str(tmp_path / "stab"), "--json"]
    assert cli.main(argv) == 0
    st = json.loads(capsys.readouterr().out)["floquet"]
    listed = [r["abs_z"] for r in st["multipliers"] for _ in range(2 if r["pair"] else 1)]
    np.testing.assert_allclose(sorted(listed, reverse=True), _abs(ref.multipliers),
                               atol=AGREE_TOL)


@pytest.mark.regression
def test_grad_of_the_radius_matches_central_differences(tiny):
    """jax.grad through the public API (reverse mode over the IFT orbit), vmapped over two
    designs in one compile, at a non-baseline design (dihedral 2 deg, carrier 0.5 m below
    the hub plane) for the collective pitch, the blade mass and the dihedral.

    In the regression tier: reverse mode over the monodromy (a Jacobian of the period map)
    is a second-order program whose trace and compile take minutes even on TINY; the
    default tier checks the same implicit-function derivative in forward mode against
    central differences (tests/test_gradients.py)."""
    sim, design, fl = tiny.sim, tiny.design, tiny.floquet
    traces = []

    def radius(d):
        traces.append(1)
        return hphjax.floquet(sim, d).radius

    d1 = design.replace(dihedral=design.dihedral + np.deg2rad(2.0),
                        carrier_z=design.carrier_z - 0.5)
    d2 = d1.replace(dihedral=design.dihedral + np.deg2rad(3.0))
    both = jax.tree.map(lambda a, b: jnp.stack([a, b]), d1, d2)
    g = jax.jit(jax.vmap(jax.grad(radius)))(both)
    assert len(traces) == 1  # one trace, one compile for the batch
    g1 = jax.tree.map(lambda a: a[0], g)
    names = {"pitch_scale": ("pitch_scale", 1.0), "mass_scale": ("mass_scale", 1.0),
             "dihedral": ("dihedral", np.pi / 180)}
    for leaf, (_, scale) in names.items():
        h = 1e-4 * scale
        up = fl(d1.replace(**{leaf: getattr(d1, leaf) + h}))
        dn = fl(d1.replace(**{leaf: getattr(d1, leaf) - h}))
        fd = (float(up.radius) - float(dn.radius)) / (2 * h)
        ad = float(jnp.sum(getattr(g1, leaf)))  # every rotor together
        assert abs(ad - fd) <= FD_RTOL * abs(fd), (leaf, ad, fd)
        assert abs(fd) > 1e-4  # a real sensitivity, not a flat direction
    # the second design differs: the batch is not collapsed
    assert abs(float(jnp.sum(g.dihedral[1])) - float(jnp.sum(g1.dihedral))) > 1e-6


def test_floquet_verdict_rule_on_numpy_and_traced_radii():
    """`verdicts.floquet_code`, the rule the orbit solver applies inside its program and
    `linearize.verdict` on numpy multipliers: stable below 1 - NEUTRAL_TOL, unstable above
    1 + NEUTRAL_TOL, neutral between and for a NaN radius; the same codes for numpy and JAX
    (jit) inputs, and the stored words of the codes."""
    tol = orbit.NEUTRAL_TOL
    radii = [0.5, 1 - 2 * tol, 1 - 0.5 * tol, 1.0, 1 + 0.5 * tol, 1 + 2 * tol, 1.5, math.nan]
    expected = [0, 0, 1, 1, 1, 2, 2, 1]
    assert np.asarray(verdicts.floquet_code(np.asarray(radii), tol)).tolist() == expected
    traced = jax.jit(lambda r: verdicts.floquet_code(r, tol))(jnp.asarray(radii))
    assert np.asarray(traced).tolist() == expected
    assert verdicts.VERDICTS == ("stable", "neutral", "unstable", "no-trim")
    assert sweep.FLOQUET_VERDICT == {0: "stable", 1: "neutral", 2: "unstable", 3: "no-trim"}


def test_float32_is_refused_with_a_message(tiny):
    """A float32 design is refused before anything is traced, with a message saying why."""
    d32 = jax.tree.map(lambda a: a.astype(jnp.float32), tiny.design)
    with pytest.raises(errors.ConfigError, match="floquet needs float64"):
        hphjax.floquet(tiny.sim, d32)


def test_period_rule_commensurate_and_the_one_step_limit(tiny):
    """`orbit.commensurate` against integer ratios worked by hand; `period_steps` of the
    TINY Gamera is 2 pi / (2 x 20 rpm) = 1.5 s = 75 steps of 20 ms; its override and its
    period are checked against the one limit, `config.MAX_PERIOD_STEPS`, unless
    ``max_steps`` is passed, and the errors name the argument and the allowed range."""
    assert bool(orbit.commensurate(62.0, np.array([1.0, 62.0])))
    assert bool(orbit.commensurate(5.0, np.array([5.0, 2.5, 5.0 / 3.004])))  # 3.004 ~ 3
    assert not bool(orbit.commensurate(5.0, np.array([5.0, 2.0])))  # ratio 2.5
    assert not bool(orbit.commensurate(jnp.asarray(5.0), jnp.asarray([5.0, 5.0 / 3.05])))
    sim = tiny.sim
    assert orbit.period_steps(sim) == 75
    assert orbit.period_steps(sim, override=40) == 40
    lim = config.MAX_PERIOD_STEPS
    for bad in (0, lim + 1, 2.5):
        with pytest.raises(errors.ConfigError, match=rf"^override={bad} is invalid: allowed an "
                           rf"integer 1\.\.{lim} "):
            orbit.period_steps(sim, override=bad)
    assert orbit.period_steps(sim, override=lim + 1, max_steps=lim + 1) == lim + 1
    with pytest.raises(errors.ConfigError, match=r"one period is 75 steps .*allowed "
                       r"max_steps=50 \(an argument of period_steps"):
        orbit.period_steps(sim, max_steps=50)
    with pytest.raises(errors.ConfigError, match=rf"floquet\.steps={lim + 1} is invalid: "
                       rf"allowed None or an integer 1\.\.{lim}"):
        sweep.check_analysis(sweep.Analysis(floquet=sweep.FloquetOptions(steps=lim + 1)),
                             sim.vehicle)
