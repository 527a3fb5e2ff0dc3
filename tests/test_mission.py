"""Rider, pilot and mission check: each against an independent calculation.

The coupled flights use the Gamera with ``shapes.TINY``'s blades (3 elements per blade, the
same blade mass) on the ground at the preset's dt = 5 ms: the explicit contact damper needs
c dt / m_point < 2 (`hphjax.vehicle.schema.Ground`), i.e. dt < 7.5 ms here, so TINY's 20 ms would
bounce off the ground. The PID path is checked on ``shapes.TINY`` itself."""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import tempfile
import types
from pathlib import Path

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapes import TINY, cli_sets

import hphjax.cli.mission
from hphjax import cli
from hphjax.analysis import mission
from hphjax.model import model, pilot, rider, rollout
from hphjax.vehicle import config, errors

DUR = 4.0  # s: spin-up, settling onto the ground, liftoff, climb
BLADES = [s for s in TINY if s.startswith("rotors.")]  # TINY's 3 elements per blade


@pytest.fixture(scope="module")
def rider_run():
    v = config.load_vehicle(preset="gamera", overrides=[*BLADES, f"sim.duration={DUR}",
                                                        'powerplant.mode="rider"'])
    sim = rollout.make_simulator(v)
    d = sim.default_design()
    run = jax.jit(sim.rollout)
    return v, sim, d, run, run(d)


# --------------------------------------------------------------------------- rider model


def test_power_human_is_the_published_fit():
    # AeroSandbox power_human at 60 s returns its coefficient a; Wilson's 6 s values
    for k, p60 in (("healthy_men", 373.153360), ("first_class", 502.332185),
                   ("world_class", 869.963370)):
        assert float(rider.power_human(60.0, k)) == pytest.approx(p60, rel=1e-12)
    m = 10.0 / 60
    lg = math.log10(m)
    a, b0, b1, b2 = rider.POWER_HUMAN["first_class"]
    assert float(rider.power_human(10.0)) == pytest.approx(a * m ** (b0 + b1 * lg + b2 * lg ** 2))
    assert float(rider.power_human(6.0, "first_class")) == pytest.approx(1006, abs=1)


@pytest.mark.parametrize("dataset", rider.DATASETS)
def test_cp_fit_exact_at_60s_and_close_elsewhere(dataset):
    cp, wp = rider.fit_cp_model(dataset)
    assert cp + wp / 60 == pytest.approx(float(rider.power_human(60.0, dataset)), rel=1e-12)
    assert 0 < cp < float(rider.power_human(60.0, dataset)) and wp > 0
    assert rider.cp_fit_error(dataset) < 0.18
    cp2, wp2 = rider.fit_cp_model(dataset, p60=700.0)
    assert cp2 + wp2 / 60 == pytest.approx(700.0)


def _params(**kw):
    v = config.load_vehicle(preset="gamera", overrides=['powerplant.mode="rider"'])
    return rider.default_params(v).replace(**kw)


def test_constant_effort_lasts_as_the_power_duration_curve_says():
    """All-out at a constant demand P: the envelope (R4) with the W' balance (R3) lets it last
    T = W'/(P - CP) (R2) (within the reserve), within the fit error of Wilson's curve."""
    p = _params()
    dt = 0.01
    for demand in (600.0, 800.0):
        w, t = p.wprime, 0.0
        while float(rider.envelope(p, w)) >= demand - 1e-9:
            w = rider.update_wbal(p, w, jnp.minimum(demand, rider.envelope(p, w)), dt)
            t += dt
        t_cp = float(p.wprime / (demand - p.cp))
        # the gate of (R4) closes at W_bal = w_r (P - CP) / (P_peak - CP)
        w_end = rider.RESERVE_FRACTION * p.wprime * (demand - p.cp) / (p.peak_power - p.cp)
        assert t == pytest.approx(float((p.wprime - w_end) / (demand - p.cp)), abs=2 * dt)
        p_curve = float(rider.power_human(t_cp))
        assert demand == pytest.approx(p_curve, rel=0.08)
    # exhausted: CP; a full balance: the peak power
    assert float(rider.envelope(p, 0.0)) == pytest.approx(float(p.cp))
    assert float(rider.envelope(p, p.wprime)) == pytest.approx(float(p.peak_power))


def test_torque_cadence_limit():
    p = _params()
    wm = float(p.cadence_max)
    assert float(rider.torque_limit(p, 0.0)) == pytest.approx(float(p.torque0))
    assert float(rider.torque_limit(p, wm)) == 0.0
    # P = tau w peaks at w_max / 2 with tau0 w_max / 4 (R5)
    w = np.linspace(0, wm, 1001)
    pw = np.asarray(rider.torque_limit(p, w)) * w
    assert w[np.argmax(pw)] == pytest.approx(wm / 2, abs=wm / 500)
    assert pw.max() == pytest.approx(float(p.peak_power), rel=1e-6)
    # below the limit the rider delivers the target power exactly; at zero cadence tau0
    assert float(rider.crank_torque(p, 9.0, 300.0)) * 9.0 == pytest.approx(300.0)
    assert float(rider.crank_torque(p, 0.0, 300.0)) == pytest.approx(float(p.torque0))


def test_constraint_torques_solve_the_kkt_system():
    """(R7)-(R8) against the augmented (KKT) system solved in numpy: unknowns qacc, a_c and
    the multipliers Q with M qacc - B Q = f, I_c a_c + G.Q = eta tau, B^T qacc - G a_c = 0."""
    rng = np.random.default_rng(0)
    nv, nd = 7, 3
    a = rng.normal(size=(nv, nv))
    m = a @ a.T + nv * np.eye(nv)
    b = np.zeros((nv, nd))
    b[[2, 4, 6], range(nd)] = [1, -1, 1]
    f = rng.normal(size=nv)
    g = np.array([0.2, 0.25, 0.3])
    p = _params(crank_inertia=jnp.asarray(0.7), efficiency=jnp.asarray(0.9))
    tau = 55.0
    q, acc = rider.constraint_torques(jnp.asarray(np.linalg.solve(m, b)), jnp.asarray(b),
                                      jnp.asarray(np.linalg.solve(m, f)), jnp.asarray(g),
                                      jnp.asarray(tau), p)
    k = np.zeros((nv + 1 + nd, nv + 1 + nd))
    k[:nv, :nv], k[:nv, nv + 1:] = m, -b
    k[nv, nv], k[nv, nv + 1:] = 0.7, g
    k[nv + 1:, :nv], k[nv + 1:, nv] = b.T, -g
    sol = np.linalg.solve(k, np.concatenate([f, [0.9 * tau], np.zeros(nd)]))
    np.testing.assert_allclose(np.asarray(q), sol[nv + 1:], rtol=1e-10)
    assert float(acc) == pytest.approx(sol[nv], rel=1e-10)


# --------------------------------------------------------------------------- pilot


def test_pilot_rate_limit_profile_and_delay():
    p = _params(rate_limit=jnp.asarray(100.0), climb_power=jnp.asarray(900.0),
                climb_time=jnp.asarray(1.0), hold_power=jnp.asarray(400.0))
    ps = pilot.PilotStatic(law="profile")
    cmd, integ, dt = jnp.asarray(0.0), jnp.asarray(0.0), 0.1
    seen = []
    for k in range(30):
        ps_, cmd, integ = pilot.power_command(p, ps, jnp.asarray(k * dt), jnp.asarray(0.0),
                                              cmd, integ, jnp.asarray(700.0), dt)
        seen.append(float(ps_))
    # ramps at 100 W/s = 10 W per step until t = 1 s, then back down; never above 700 W
    np.testing.assert_allclose(seen[:10], 10.0 * np.arange(1, 11), atol=1e-9)
    assert seen[10] == pytest.approx(seen[9] + (10.0 if seen[9] < 400 else -10.0))
    assert max(seen) <= 700.0
    # delay line: what is seen now is the height nd steps ago
    line = jnp.zeros(3)
    out = []
    for k in range(1, 8):
        h, line = pilot.push_delay(line, jnp.asarray(float(k)))
        out.append(float(h))
    assert out == [0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0]


def test_hold_pilot_pi_law_and_anti_windup():
    p = _params(rate_limit=jnp.asarray(1e9), kp=jnp.asarray(100.0), ki=jnp.asarray(10.0),
                feedforward=jnp.asarray(300.0), target_height=jnp.asarray(3.0))
    ps = pilot.PilotStatic(law="hold", delay_steps=0)
    # error 1 m, integral 2 m s: 300 + 100 + 20 = 420 W, inside a 1000 W envelope
    out, _, integ = pilot.power_command(p, ps, 0.0, jnp.asarray(2.0), jnp.asarray(0.0),
                                        jnp.asarray(2.0), jnp.asarray(1000.0), 0.1)
    assert float(out) == pytest.approx(420.0) and float(integ) == pytest.approx(2.1)
    # demand above the envelope with a positive error: clipped, integral frozen
    out, _, integ = pilot.power_command(p, ps, 0.0, jnp.asarray(0.0), jnp.asarray(0.0),
                                        jnp.asarray(2.0), jnp.asarray(500.0), 0.1)
    assert float(out) == pytest.approx(500.0) and float(integ) == pytest.approx(2.0)


# --------------------------------------------------------------------------- the coupled flight


def test_rotors_turn_at_gear_times_crank_speed(rider_run):
    v, sim, d, run, tr = rider_run
    g = np.asarray(d.rider.gear)
    wc = np.asarray(tr.rider["crank_omega"])
    np.testing.assert_allclose(np.asarray(tr.omega), wc[:, None] * g[None, :],
                               rtol=1e-10, atol=1e-12)
    assert wc[-1] > 5.0  # the rider spun the rotors up from rest
    assert np.all(np.asarray(tr.rider["power"]) <= np.asarray(tr.rider["power_env"]) * 1.01)


def test_energy_bookkeeping(rider_run):
    """Rider energy = drivetrain losses + work on the air + ground dissipation + change of
    kinetic and potential energy (+ crank KE), each term computed on its own. The crank side
    closes to round-off; the body side to the first-order integrator's precision (halving dt
    halves the residual)."""
    v, sim, d, run, tr = rider_run
    eb = mission.energy_balance(sim, d, tr)
    e_in = eb["e_rider"][-1]
    assert e_in > 2000.0
    assert np.max(np.abs(eb["residual_crank"])) < 1e-9 * e_in
    res5 = np.max(np.abs(eb["residual"]))
    assert res5 < 2e-3 * e_in
    # each term is sizeable (a vacuous balance would pass too)
    for k in ("e_loss", "w_air", "w_ground_diss", "d_ke", "d_pe"):
        assert abs(eb[k][-1]) > 50.0, k
    np.testing.assert_allclose(eb["e_loss"], (1 - float(d.rider.efficiency)) * eb["e_rider"],
                               rtol=1e-12)
    # dt / 2 over the first 2 s
    v2 = config.load_vehicle(preset="gamera", overrides=[*BLADES, "sim.duration=2", "sim.dt=0.0025",
                                                         'powerplant.mode="rider"'])
    sim2 = rollout.make_simulator(v2)
    tr2 = jax.jit(sim2.rollout)(d)
    eb2 = mission.energy_balance(sim2, d, tr2)
    k = int(round(2.0 / 0.05))
    r1 = np.max(np.abs(eb["residual"][:k + 1]))
    r2 = np.max(np.abs(eb2["residual"]))
    assert r2 == pytest.approx(r1 / 2, rel=0.1)


def test_pid_mode_has_no_rider_state_and_is_unchanged(tiny):
    """PID (the default) carries no rider state and gives the thesis's first-step torque
    (Kp + Ki dt) Omega_cmd; the rider/pilot sections do not enter the PID path (bit-identical)."""
    v = tiny.sim.vehicle
    assert v.powerplant.mode == "pid" and v.sim.dt == 0.02
    sim, d = tiny.sim, tiny.design
    assert d.rider is None and sim.pilot is None
    assert sim.init_state(*[sim.model(d)[0], d]).rider is None
    tr = tiny.jitted("sim.rollout(d)", lambda: sim.rollout)(d)
    assert tr.rider is None and not any(k.startswith("rider") for k in tr.to_numpy())
    om = 20 * 2 * math.pi / 60
    assert float(tr.torque_peak[1, 0]) == pytest.approx((600.0 + 300.0 * 0.02) * om, rel=1e-12)
    v2 = config.load_vehicle(preset="gamera", overrides=[*tiny.sets, "rider.power_60s=900",
                                                         'pilot.law="profile"'])
    sim2 = rollout.make_simulator(v2)
    tr2 = jax.jit(sim2.rollout)(sim2.default_design())
    for a, b in zip(jax.tree.leaves(tr), jax.tree.leaves(tr2)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


# --------------------------------------------------------------------------- mission check


def _synthetic(h, x, y, dt=0.5, rider_e=None):
    s = len(h)
    pos = np.stack([x, y, h], 1)
    return types.SimpleNamespace(
        time=jnp.arange(s) * dt, pos=jnp.asarray(pos), euler=jnp.zeros((s, 3)),
        finite=jnp.ones(s, bool), power=jnp.full((s, 1), 100.0),
        rider=None if rider_e is None else {"e_rider": jnp.asarray(rider_e)})


def test_mission_figures_against_hand_counts():
    dt = 0.5
    t = np.arange(0, 70.5, dt)
    h = np.where(t < 2, 0.0, np.minimum(3.2, 0.4 * (t - 2)))  # lifts off at t = 2 s
    h[t > 66] = 0.0  # lands
    x = 0.08 * t
    y = -0.02 * t
    m = mission.evaluate(_synthetic(h, x, y, dt), mission.PrizeRules())
    aloft = h > 0.05
    assert float(m["max_height"]) == pytest.approx(3.2)
    assert float(m["time_above"]) == pytest.approx(np.sum(h >= 3.0) * dt)
    assert float(m["flight_time"]) == pytest.approx(np.sum(aloft) * dt)  # one flight
    assert float(m["box_excursion"]) == pytest.approx(0.08 * 70.0)
    assert float(m["max_excursion"]) == pytest.approx(math.hypot(0.08, 0.02) * 70.0)
    assert bool(m["left_box"]) and not bool(m["passed"])
    assert float(m["margin_box"]) == pytest.approx(5.0 - 5.6)
    assert float(m["margin_duration"]) == pytest.approx(np.sum(aloft) * dt - 60.0)
    # inside the box: passes; the smooth margin agrees in sign
    m2 = mission.evaluate(_synthetic(h, 0.5 * x, 0.0 * y, dt), mission.PrizeRules())
    assert bool(m2["passed"]) and float(m2["smooth_margin"]) > 0
    assert float(m["smooth_margin"]) < 0
    # two hops: the flight time is the longest one, the time aloft both
    h3 = h.copy()
    h3[(t > 30) & (t < 31)] = 0.0
    m3 = mission.evaluate(_synthetic(h3, 0 * x, 0 * y, dt), mission.PrizeRules())
    a3 = h3 > 0.05
    runs, cur = [], 0
    for f in a3:
        cur = cur + 1 if f else 0
        runs.append(cur)
    assert float(m3["time_aloft"]) == pytest.approx(np.sum(a3) * dt)
    assert float(m3["flight_time"]) == pytest.approx(max(runs) * dt)
    assert float(m3["flight_time"]) < float(m3["time_aloft"]) - 20


def test_cockpit_point_and_energy_criterion():
    # rolled 90 deg: the point c below the hub moves sideways by c
    p = mission.cockpit_point(jnp.zeros((1, 3)), jnp.asarray([[math.pi / 2, 0, 0]]), 2.0)
    np.testing.assert_allclose(np.asarray(p[0]), [0.0, 2.0, 0.0], atol=1e-12)
    pr = _params()
    t = np.arange(0, 70.5, 0.5)
    budget = float(pr.cp) * 70.0 + float(pr.wprime)
    e = np.linspace(0, budget * 1.01, len(t))
    m = mission.evaluate(_synthetic(np.full(len(t), 3.5), 0 * t, 0 * t, 0.5, e),
                         mission.PrizeRules(), pr)
    assert float(m["energy_budget"]) == pytest.approx(budget)
    assert not bool(m["pass_energy"]) and bool(m["pass_height"])


def test_mission_vmaps_and_differentiates():
    """The mission figures of merit under jit(vmap) (two flights, one compiled program) and
    jit(grad) of the smooth margin."""
    t = np.arange(0, 70.5, 0.5)
    hs = jnp.stack([jnp.full(len(t), 2.5), jnp.full(len(t), 3.5)])

    def f(h):
        s = len(t)
        tr = types.SimpleNamespace(time=jnp.asarray(t), pos=jnp.stack(
            [jnp.zeros(s), jnp.zeros(s), h], 1), euler=jnp.zeros((s, 3)),
            finite=jnp.ones(s, bool), power=jnp.zeros((s, 1)), rider=None)
        return mission.evaluate(tr)
    m = jax.jit(jax.vmap(f))(hs)
    assert list(np.asarray(m["passed"])) == [False, True]
    g = jax.jit(jax.grad(lambda h: f(h)["smooth_margin"]))(hs[0])
    assert np.all(np.isfinite(np.asarray(g))) and float(jnp.sum(g)) > 0


# --------------------------------------------------------------------------- config and CLI


@pytest.mark.parametrize("sets, field", [
    (['powerplant.mode="electric"'], "powerplant.mode"),
    (["rider.efficiency=1.5"], "rider.efficiency"),
    (['rider.dataset="pros"'], "rider.dataset"),
    (['pilot.law="autopilot"'], "pilot.law"),
    (["pilot.reaction_delay=-1"], "pilot.reaction_delay"),
    (['powerplant.mode="rider"', 'sim.integrator="rk4"'], "sim.integrator"),
])
def test_config_errors_name_the_field(sets, field):
    with pytest.raises(errors.ConfigError) as err:
        config.load_vehicle(preset="gamera", overrides=sets)
    assert str(err.value).startswith(field) and "\n" not in str(err.value)


def test_cli_mission(tmp_path, capsys, rider_run):
    """``hphjax mission`` of the fixture's vehicle (the same compiled rollout: an explicit
    zero pilot mass leaves the carrier as configured): its JSON verdict is `mission.evaluate`
    of the fixture's flight."""
    rc = cli.main(["mission", "--preset", "gamera", "--duration", str(DUR), *cli_sets(BLADES),
                   "--pilot-mass", "0", "--json", "--out", str(tmp_path)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    v, sim, d, run, tr = rider_run
    ref = mission.to_python(mission.evaluate(tr, mission.PrizeRules(), d.rider, 0.0))
    assert res["max_height"] == pytest.approx(ref["max_height"], rel=1e-9)
    assert res["passed"] is False and res["drive"] == "rider"
    assert abs(res["energy_balance_J"]["residual"]) < 1e-2 * res["energy_balance_J"]["e_rider"]
    assert (tmp_path / "mission.png").stat().st_size > 10_000
    assert (tmp_path / "trajectory.npz").is_file()
    assert res["pilot_on_board"]["pilot_mass_kg"] == 0.0
    bad = tmp_path / "bad.toml"
    bad.write_text("[engine]\npower = 3\n")
    assert cli.main(["mission", "--preset", "gamera", "--rider", str(bad), "--pilot-mass", "0",
                     "--out", str(tmp_path)]) == 2


def test_mission_needs_the_pilot_on_board(tmp_path, capsys):
    """The thesis's Gamera states no pilot: one line naming the field and the flag, exit 2,
    nothing written."""
    out = tmp_path / "never"
    assert cli.main(["mission", "--preset", "gamera", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "rider.mass" in err and "--pilot-mass" in err
    assert not out.exists()
    with pytest.raises(errors.ConfigError, match="rider.mass"):
        rider.on_board(config.load_vehicle(preset="gamera"))


@pytest.mark.parametrize("argv, flag", [
    (["--find-power", "--tol", "0"], "--tol"), (["--find-power", "--tol", "-1"], "--tol"),
    (["--find-power", "--tol", "nan"], "--tol"),
    (["--find-power", "--power-range", "500", "100"], "--power-range"),
    (["--find-power", "--power-range", "nan", "100"], "--power-range"),
    (["--pilot-mass", "-3"], "--pilot-mass"), (["--pilot-mass", "inf"], "--pilot-mass"),
])
def test_mission_flags_refused_before_compute(tmp_path, capsys, argv, flag):
    out = tmp_path / "never"
    rc = cli.main(["mission", "--preset", "gamera", "--pilot-mass", "50", *argv, "--out",
                   str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith(f"hphjax: error: {flag}=") and "\n" not in err
    assert not out.exists()


@pytest.mark.parametrize("argv, flag", [(["--tol", "5"], "--tol=5"),
                                        (["--power-range", "300", "900"], "--power-range=300 900")])
def test_bisection_flags_without_find_power_are_refused(tmp_path, capsys, argv, flag):
    assert cli.main(["mission", "--preset", "gamera", "--pilot-mass", "50", *argv, "--out",
                     str(tmp_path / "never")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"hphjax: error: {flag} has no effect here: allowed with --find-power"


class _Validated(Exception):
    """Raised where ``hphjax mission`` would start JAX: every check passed."""


MISSION_FLAGS = ["--pilot-mass", "--tol", "--power-range", "--prize-height", "--prize-duration",
                 "--box", "--cockpit-below-hub", "--duration", "--find-power", "--out",
                 "--drive"]
NUMBERS = st.one_of(st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1", "2.5", "1e308", "",
                                     "0x10", "60", "3000", "5000"]),
                    st.floats(-1e4, 1e4).map(repr))


@st.composite
def _mission_argv(draw):
    argv = ["mission", "--preset", draw(st.sampled_from(["gamera", "gamera_ii", "atlas"]))]
    for flag in draw(st.lists(st.sampled_from(MISSION_FLAGS), max_size=4, unique=True)):
        if flag == "--find-power":
            argv.append(flag)
        elif flag == "--power-range":
            argv += [flag, draw(NUMBERS), draw(NUMBERS)]
        elif flag == "--out":
            argv += [flag, draw(st.sampled_from(["", "o", "FILE", "FILE/x", "o/sub"]))]
        elif flag == "--drive":
            argv += [flag, draw(st.sampled_from(["rider", "pid", "config", "bogus", ""]))]
        else:
            argv += [flag, draw(NUMBERS)]
    return argv


def test_mission_flags_run_or_refused_in_one_line(monkeypatch):
    """Random mission flag values (hypothesis, 30 examples, stopped where JAX would start):
    exit 2 with one error line and nothing written, or every check passed."""
    def stop(*a, **k):
        raise _Validated
    monkeypatch.setattr(hphjax.cli.mission, "setup_jax", stop)

    @settings(max_examples=30, deadline=None, database=None)
    @given(argv=_mission_argv())
    def check(argv):
        with tempfile.TemporaryDirectory() as tmp:
            folder = Path(tmp)
            (folder / "FILE").write_text("keep")
            before = sorted(folder.rglob("*"))
            cwd = os.getcwd()
            os.chdir(folder)
            err = io.StringIO()
            try:
                with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                    try:
                        rc = cli.main(argv)
                    except SystemExit as e:  # argparse refused the text
                        rc = e.code
                    except _Validated:
                        return
            finally:
                os.chdir(cwd)
            text = err.getvalue()
            assert rc == 2 and "Traceback" not in text, (argv, rc, text)
            lines = [x for x in text.splitlines() if not x.startswith("[hphjax]")]
            assert len(lines) == 1 and lines[0].startswith("hphjax: error: "), (argv, text)
            assert sorted(folder.rglob("*")) == before, argv
    check()


def test_mission_refuses_a_bad_out_before_simulating(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert cli.main(["mission", "--preset", "gamera", "--pilot-mass", "50", "--out",
                     str(f)]) == 2
    assert "--out=" in capsys.readouterr().err


def test_on_board_is_one_rigid_body_with_the_rider():
    """The carrier with its rider (eqs. R9-R10) against MuJoCo's own composite of two bodies:
    a frame body and a rider body welded to it, compiled by MuJoCo; the free joint's mass
    matrix at the frame origin (mass, first moment, rotational diagonal) is compared."""
    v = config.load_vehicle(preset="gamera", overrides=[
        "rider.mass=70", "rider.position=[0.0, 0.0, -0.6]", "rider.inertia=[9.0, 8.0, 3.0]",
        "rider.cg_offset=[0.0, 0.0]", "carrier.inertia=[300.0, 310.0, 600.0]"])
    vb, summary = rider.on_board(v)

    def fullm(bodies):
        spec = mujoco.MjSpec()
        parent = spec.worldbody.add_body(name="b0", pos=[0, 0, 1])
        parent.add_freejoint()
        for i, (m, ipos, inertia) in enumerate(bodies):
            b = parent if i == 0 else parent.add_body(name=f"b{i}", pos=ipos)
            b.explicitinertial = True
            b.mass, b.inertia = m, inertia
            b.ipos = ipos if i == 0 else [0, 0, 0]
        mm = spec.compile()
        d = mujoco.MjData(mm)
        mujoco.mj_forward(mm, d)
        full = np.zeros((mm.nv, mm.nv))
        mujoco.mj_fullM(mm, d, full)
        return full
    two = fullm([(22.2, [0, 0, 0.0], [300.0, 310.0, 600.0]), (70.0, [0, 0, -0.6], [9, 8, 3])])
    one = fullm([(vb.carrier.mass, [0, 0, vb.carrier.com_z], list(vb.carrier.inertia))])
    np.testing.assert_allclose(np.diag(one), np.diag(two), rtol=1e-12)
    np.testing.assert_allclose(one[:3, 3:], two[:3, 3:], atol=1e-9)
    assert vb.carrier.mass == pytest.approx(92.2) and summary["pilot_mass_kg"] == 70.0
    # the default inertia: a uniform 0.50 x 0.45 x 1.20 m box
    assert rider.rider_inertia(12.0) == pytest.approx(
        ((0.45 ** 2 + 1.2 ** 2), (0.5 ** 2 + 1.2 ** 2), (0.5 ** 2 + 0.45 ** 2)))


def test_on_board_moves_the_com_by_the_cg_offset():
    """A horizontal offset: the hubs move by -G_xy, so the whole vehicle's COM (MuJoCo's, of
    the compiled model) sits off the hubs' centroid by the mass-weighted offset computed here
    from the parts; the compiled total mass is the summary's gross mass."""
    v = config.load_vehicle(preset="gamera",
                            overrides=["rider.mass=60", "rider.cg_offset=[0.04, 0.1]"])
    vb, summary = rider.on_board(v)
    mj = model.build(vb).mj_model
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    hubs = np.array([r.position for r in vb.rotors])
    com = d.subtree_com[0] - (d.xpos[1] + hubs.mean(axis=0))
    parts = summary["gross_mass_kg"] - 60.0  # frame and rotors, centred on the hubs in plan
    expect_xy = 60.0 * np.array([0.04, 0.1]) / (parts + 60.0)
    np.testing.assert_allclose(com[:2], expect_xy, rtol=1e-9)
    assert float(mj.body_mass.sum()) == pytest.approx(summary["gross_mass_kg"], rel=1e-12)


def test_a_flight_with_the_pilot_off_centre_drifts(tmp_path, capsys):
    """Gamera II (TINY's three elements a blade, its 1.5 kg blades) with its pilot 10 cm off
    the centre line: the flight drifts toward the heavy side (the weight's moment about the
    hubs' centroid rolls the thrust that way), reported as drift_m beside the preset's record
    (the ratio is prediction / record)."""
    sets = ["rotors.all.n_elements=3", "rotors.all.element_mass=0.5",
            "rider.cg_offset=[0.0, 0.1]"]
    rc = cli.main(["mission", "--preset", "gamera_ii", "--duration", str(DUR), *cli_sets(sets),
                   "--json", "--out", str(tmp_path)])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    assert res["pilot_on_board"]["pilot_mass_kg"] == pytest.approx(61.2)
    assert res["max_height"] > 0.3  # it flew
    arr = np.load(tmp_path / "trajectory.npz")
    p = arr["cockpit_point"]
    dy, dx = p[-1, 1] - p[0, 1], p[-1, 0] - p[0, 0]
    assert dy > 1e-3 and abs(dx) < 0.1 * dy
    assert res["drift_m"] == pytest.approx(res["max_excursion"]) and res["drift_m"] >= dy
    cmp = res["record_comparison"]["flight_time_s"]
    assert cmp["record"] == 49.9 and cmp["ratio"] == pytest.approx(res["flight_time"] / 49.9)
    assert "49.9" in res["versus_record"]


def test_rider_mode_refuses_joint_damping():
    v = config.load_vehicle(preset="gamera", overrides=[
        'powerplant.mode="rider"', 'rotors.all.blade="hinge"', "rotors.all.hinge.damping=50",
        "rotors.all.hinge.stiffness=1000"])
    sim = rollout.make_simulator(v)
    d = sim.default_design()
    with pytest.raises(errors.ConfigError, match="joint damping"):
        sim.init_state(sim.model(d)[0], d)


def test_gradient_through_the_rider_matches_finite_differences(rider_run):
    """d/d(P60, pitch_scale) of (final height + 1e-4 rider energy) through the coupled flight
    (rider envelope, constraint torques, ground) against central differences."""
    v, sim, d, run, tr = rider_run

    def design(x):
        return mission.with_power(d, x[0]).replace(
            pitch_scale=jnp.full_like(d.pitch_scale, x[1]))

    def out(t):
        return t.pos[-1, 2] + 1e-4 * t.rider["e_rider"][-1]
    x0 = np.array([480.0, 1.0])
    g = np.asarray(jax.jit(jax.grad(lambda x: out(sim.rollout(design(x)))))(jnp.asarray(x0)))
    for i, h in ((0, 0.5), (1, 1e-4)):
        e = np.zeros(2)
        e[i] = h
        fd = (float(out(run(design(jnp.asarray(x0 + e)))))
              - float(out(run(design(jnp.asarray(x0 - e)))))) / (2 * h)
        assert g[i] == pytest.approx(fd, rel=1e-4), i
    assert g[0] > 0 and g[1] > 0  # more power, more collective: higher at 4 s
