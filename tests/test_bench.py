"""The benchmark suite's peers and CLI: the numpy BEMT equals the JAX force function, the
MuJoCo C peer reproduces the MJX trajectory, ``hphjax bench`` writes valid JSON.

No timing assertions: speed is measured by ``hphjax bench``, never by tests. The vehicle is
``shapes.TINY`` with the ground on (`BENCH`), the same in the tests and the CLI run, so that
the C-peer check's compiled rollout serves both.
"""

import dataclasses
import json
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from shapes import TINY, cli_sets

from hphjax import cli
from hphjax.model import aero, rollout
from hphjax.model._mjx import mjx
from hphjax.model.aero import bemt
from hphjax.vehicle import config
from hphjax_bench import op_profile, peers, peers_c, peers_numba, peers_numpy, timing

# numpy vs XLA on the same float64 formulas: operation order and libm (arctan2, exp, sqrt,
# arccos) differ by a few ulp, so element forces agree to ~1e-15 relative; 1e-12 of the
# largest force leaves three decades of margin and would catch any modelling difference
# (a wrong sign, a missing kG, one iteration less of a fixed point: >= 1e-4)
FORCE_RTOL = 1e-12
BENCH = [*TINY, "ground.enabled=true"]  # the loads with the ground, as the preset has them
PEER_STEPS = 50  # 1 s of TINY's 20 ms steps: spin-up and drop


@pytest.fixture(scope="module")
def sim():
    return rollout.make_simulator(config.load_vehicle("gamera", overrides=BENCH))


def _kinematics(ne, seed=0):
    """Element kinematics covering attached, stalled and reversed flow, climb and descent."""
    rng = np.random.default_rng(seed)
    UT = rng.uniform(-3.0, 15.0, ne)  # m/s, some reversed (UT < 0)
    UR = rng.uniform(-1.0, 1.0, ne)
    Vn = rng.uniform(-2.0, 2.0, ne)  # climb and descent
    omega_r = rng.uniform(5.0, 15.0, ne)
    z_over_r = rng.uniform(0.01, 3.0, ne)  # below the kG floor too
    return UT, UR, Vn, omega_r, z_over_r


@pytest.mark.parametrize("inflow", ["local", "tiploss", "momentum", "uniform"])
@pytest.mark.parametrize("mode", ["scale_inflow", "momentum"])
def test_numpy_bemt_matches_jax_element_by_element(sim, inflow, mode):
    opts = dataclasses.replace(sim.opts, inflow=inflow, ground_effect_mode=mode,
                               momentum_tip_loss=inflow == "momentum")
    idx = sim.index
    props = aero.element_props(sim.vehicle, idx)
    ne = len(idx.el_site)
    kin = _kinematics(ne)
    Fx, Fz, _ = bemt.element_forces(props, props.pitch, *(jnp.asarray(k) for k in kin),
                                    idx.el_rotor, idx.n_rotors, opts)
    onehot = np.eye(idx.n_rotors)[idx.el_rotor]
    fx, fz = peers_numpy.element_forces(peers_numpy.np_props(props), *kin, onehot, opts)
    scale = max(np.abs(np.asarray(Fx)).max(), np.abs(np.asarray(Fz)).max())
    np.testing.assert_allclose(fx, np.asarray(Fx), rtol=0, atol=FORCE_RTOL * scale)
    np.testing.assert_allclose(fz, np.asarray(Fz), rtol=0, atol=FORCE_RTOL * scale)
    # batched (B, ne) broadcasting, as the lockstep peer calls it: row b == one vehicle
    kin2 = [np.stack([k, k[::-1]]) for k in kin]
    fx2, _ = peers_numpy.element_forces(peers_numpy.np_props(props), *kin2, onehot, opts)
    np.testing.assert_allclose(fx2[0], fx, rtol=0, atol=FORCE_RTOL * scale)


@pytest.mark.parametrize("ground_effect", ["cheeseman_bennett", "hayden", "table"])
@pytest.mark.parametrize("inflow", ["local", "momentum"])
def test_numpy_bemt_matches_jax_for_the_ground_effect_family_and_camber(sim, ground_effect,
                                                                         inflow):
    """The whole kG family (`hphjax.model.aero.ground`: Cheeseman-Bennett on and off its floor,
    Hayden, a user table; z/R 0.01..3) and a cambered section (alpha0 = -3.6 deg, the closed
    forms at theta - alpha0) in the numpy port == the JAX force function."""
    opts = dataclasses.replace(sim.opts, inflow=inflow, ground_effect=ground_effect,
                               ge_cb_floor=0.2, ge_z_over_r=(0.1, 0.5, 2.0),
                               ge_kg=(0.2, 0.7, 1.0))
    idx = sim.index
    props = aero.element_props(sim.vehicle, idx)
    props = dataclasses.replace(props, alpha0=jnp.full_like(props.r, np.radians(-3.6)))
    kin = _kinematics(len(idx.el_site), seed=2)
    kg = np.asarray(aero.ground_factor(jnp.asarray(kin[4]), ground_effect, opts.ge_z_over_r,
                                       opts.ge_kg, opts.ge_min_height_ratio, 0.2))
    # the same closed forms (one home) in numpy and XLA: equal to a few ulp
    np.testing.assert_allclose(peers_numpy.ground_factor(kin[4], opts), kg, rtol=1e-14, atol=0)
    if ground_effect == "cheeseman_bennett":
        assert np.any(kg == 0.2) and np.any(kg > 0.2)  # on and off the floor
    Fx, Fz, _ = bemt.element_forces(props, props.pitch, *(jnp.asarray(k) for k in kin),
                                    idx.el_rotor, idx.n_rotors, opts)
    onehot = np.eye(idx.n_rotors)[idx.el_rotor]
    fx, fz = peers_numpy.element_forces(peers_numpy.np_props(props), *kin, onehot, opts)
    scale = max(np.abs(np.asarray(Fx)).max(), np.abs(np.asarray(Fz)).max())
    np.testing.assert_allclose(fx, np.asarray(Fx), rtol=0, atol=FORCE_RTOL * scale)
    np.testing.assert_allclose(fz, np.asarray(Fz), rtol=0, atol=FORCE_RTOL * scale)


@pytest.fixture(scope="module")
def sim_cb():
    """Gamera with the Cheeseman-Bennett curve (floor 0.2) and a cambered E387-like section."""
    v = config.load_vehicle("gamera", overrides=[*BENCH, 'aero.ground_effect="cheeseman_bennett"',
                                                 "aero.ge_cb_floor=0.2",
                                                 "rotors.all.airfoil.alpha0_deg=-3.6"])
    return rollout.make_simulator(v)


def _pressed_state(sim, seed=1):
    """A spinning, tilted, moving state pressed 2 mm into the ground, after ``mj_step1``:
    (the JAX model, element props, design, initial rollout state, the `mujoco.MjData`)."""
    design = sim.default_design()
    mx, props = sim.model(design)
    st = sim.init_state(mx, design)
    m = sim.built.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(st.data.qpos)
    d.qpos[2] = -0.002
    d.qpos[3:7] = np.array([0.999, 0.03, -0.02, 0.01]) / np.linalg.norm([0.999, 0.03, -0.02,
                                                                          0.01])
    rng = np.random.default_rng(seed)
    d.qvel[:] = rng.normal(0.0, 0.2, m.nv)
    d.qvel[sim.index.hub_dof] = sim.index.spin * 2.0  # rad/s, spinning
    mujoco.mj_step1(m, d)
    return mx, props, design, st, d


def _jax_loads(sim, mx, props, design, st, d):
    xj, cj, _, out, _ = jax.jit(lambda dx: sim.loads(mx, props, design, st, dx))(
        mjx.put_data(sim.built.mj_model, d))
    assert float(np.max(np.asarray(out["ground_normal"]))) > 1.0  # the ground pushes
    return np.asarray(xj), np.asarray(cj)


@pytest.mark.parametrize("which", ["sim", "sim_cb"])
def test_numpy_loads_match_jax_loads_with_ground(request, which):
    """xfrc_applied (aero + ground) and ctrl of the numpy loads == Simulator.loads at a
    spinning, tilted, moving state pressed 2 mm into the ground (Atlas kG, and
    Cheeseman-Bennett at its floor with a cambered section)."""
    sim = request.getfixturevalue(which)
    mx, props, design, st, d = _pressed_state(sim)
    loads = peers_numpy.numpy_loads(sim)
    pid = (np.asarray(st.pid.integral), np.asarray(st.pid.prev_error))
    xfrc, ctrl, _ = loads(peers_numpy.gather(d), pid)
    xj, cj = _jax_loads(sim, mx, props, design, st, d)
    scale = np.abs(xj).max()
    np.testing.assert_allclose(xfrc, xj, rtol=0, atol=FORCE_RTOL * scale)
    np.testing.assert_allclose(ctrl, cj, rtol=1e-13, atol=1e-10)


@pytest.mark.parametrize("which", ["sim", "sim_cb"])
def test_numba_loads_match_jax_loads_with_ground(request, which):
    """The numba peer's loads (read from the MjData arrays in place, two vehicles in one
    call) == Simulator.loads of each, as the numpy loads are: xfrc_applied to 1e-12 of the
    largest load, ctrl and the PID state to round-off."""
    pytest.importorskip("numba")
    sim = request.getfixturevalue(which)
    states = [_pressed_state(sim, seed) for seed in (1, 2)]
    nl = peers_numba.numba_loads(peers_numpy.numpy_loads(sim))
    st = states[0][3]
    pid = tuple(np.stack([np.asarray(x)] * 2) for x in (st.pid.integral, st.pid.prev_error))
    xfrc, ctrl, (integ, prev) = peers_numba.numba_loads_call(nl, [s[4] for s in states], pid)
    _, _, pid_np = peers_numpy.numpy_loads(sim)(peers_numpy.gather([s[4] for s in states]), pid)
    for b, (mx, props, design, st, d) in enumerate(states):
        xj, cj = _jax_loads(sim, mx, props, design, st, d)
        scale = np.abs(xj).max()
        np.testing.assert_allclose(xfrc[b], xj, rtol=0, atol=FORCE_RTOL * scale)
        np.testing.assert_allclose(ctrl[b], cj, rtol=1e-13, atol=1e-10)
    np.testing.assert_allclose(integ, pid_np[0], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(prev, pid_np[1], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("layout", ["vehicles", "elements"])
def test_numba_lockstep_reproduces_mjx_trajectory(sim, layout):
    """`PEER_STEPS` steps of the numba lockstep peer (MuJoCo C through ctypes inside the
    compiled loop), in both layouts, end where the MJX rollout ends, two designs, within
    `peers.PEER_TOL`."""
    pytest.importorskip("numba")
    designs = timing.batch_designs(sim, 2)
    q0, v0, pid0 = peers_c.initial_states(sim, designs)
    r = peers_numba.numba_lockstep_rollout(sim, peers_numpy.numpy_loads(sim), q0, v0, pid0,
                                           PEER_STEPS, layout=layout)
    f = jax.jit(jax.vmap(lambda d: sim.rollout(d, n_steps=PEER_STEPS, sample_every=1,
                                               checkpoint=False).qpos))
    qj = np.asarray(f(designs))
    assert np.abs(qj[:, -1, :3] - qj[:, 0, :3]).max() > 0.01  # it moved
    assert np.abs(r["qpos"] - qj[:, -1]).max() < peers.PEER_TOL


def test_c_peer_reproduces_mjx_trajectory(sim):
    """`PEER_STEPS` steps (1 s of spin-up and drop) of the naive and lockstep C peers == the
    MJX rollout within `peers.PEER_TOL` (reasoned there), every step, two designs."""
    c = peers.check_c_peer(sim, steps=PEER_STEPS, batch=2)
    print(c)
    assert c["moved"] > 0.01  # the vehicle moved: the comparison means something
    assert c["max_abs_qpos_diff"] < peers.PEER_TOL, c
    assert c["lockstep_max_abs_diff"] < peers.PEER_TOL, c
    assert c["ok"]


def test_step_profile_attributes_the_step_to_its_functions(sim):
    """The op profile of a 2-vehicle, 20-step rollout, every op listed: every counted op ran
    once per step, once per recorded sample or once per rollout (no control-flow event
    holding others), the element
    BEMT is found in the ops it was fused into, and the shares add up. Nothing here depends
    on which ops the timings rank first (that is the CPU's and XLA's fusion's business)."""
    steps = 20
    p = op_profile.step_profile(sim, batch=2, steps=steps, top=None)
    assert p["steps"] == steps and p["run_s"] > 0 and p["traced_run_s"] > 0
    samples = steps // sim.sample_every
    assert samples > 1  # the three counts below are distinct
    for o in p["ops"]:
        # the step's ops, the record loop's (one per sample) or the once-per-rollout set-up
        assert o["calls"] in (1, samples, steps), o
        assert not o["name"].startswith(("while", "conditional", "call")), o
    assert sum(o["calls"] == steps for o in p["ops"]) >= 8
    srcs = {s for o in p["ops"] for s in o["sources"]}
    assert "hphjax/model/aero/bemt.py:section_forces" in srcs, srcs
    assert "hphjax/model/aero/forces.py:element_kinematics" in srcs, srcs
    assert "hphjax/model/aero/forces.py" in p["by_file"]
    assert abs(sum(p["by_file"].values()) - 1.0) < 1e-9
    assert abs(sum(o["share"] for o in p["ops"]) - 1.0) < 1e-9  # every op: all of the time
    # the top-k view is a prefix of the full list, by time
    top = sorted(p["ops"], key=lambda o: -o["us_per_vehicle_step"])
    assert [o["us_per_vehicle_step"] for o in p["ops"]] == [
        o["us_per_vehicle_step"] for o in top]
    # ops on at most every core at once: their summed time fits in the traced wall x cores
    n_cores = os.cpu_count() or 1
    assert p["op_us_per_vehicle_step"] * 2 * steps * 1e-6 <= p["traced_run_s"] * n_cores


HLO_TINY = """HloModule m

FileNames
1 "/site/hphjax/model/aero/forces.py"

FunctionNames
1 "element_kinematics"

FileLocations
1 {file_name_id=1 function_name_id=1 line=1 end_line=1 column=1 end_column=2}

StackFrames
1 {file_location_id=1}

ENTRY %main (p: f64[3]) -> f64[] {
  %p = f64[3]{0} parameter(0)
  %neg.1 = f64[3]{0} negate(%p), metadata={op_name="jit(f)/while/body/neg" stack_frame_id=1}
  ROOT %dot.9 = f64[] dot(%neg.1, %p), lhs_contracting_dims={0}, rhs_contracting_dims={0}
}
"""


def test_hlo_sources_reads_frames_and_falls_back_to_operands():
    """A hand-written module: the negate's stack frame names its function; the dot, which
    (like the dots XLA's CPU passes make) carries no metadata, gets its operands' sources;
    the parameter has none."""
    src = op_profile._hlo_sources(HLO_TINY)
    assert src["neg.1"] == {"sources": ["hphjax/model/aero/forces.py:element_kinematics"],
                            "scope": "neg", "sources_from": "self"}
    assert src["dot.9"]["sources"] == ["hphjax/model/aero/forces.py:element_kinematics"]
    assert src["dot.9"]["sources_from"] == "operands"
    assert src["p"]["sources"] == [] and src["p"]["sources_from"] == "none"


def _strict_json(path):
    def bad(x):
        raise ValueError(f"non-finite number {x} in {path}")
    return json.loads(path.read_text(), parse_constant=bad)


def test_cli_suite_tiny_writes_valid_json(tmp_path, capsys):
    """A small ``hphjax bench`` of `BENCH` (its C-peer check over `PEER_STEPS` steps is the
    program of `test_c_peer_reproduces_mjx_trajectory`)."""
    out = tmp_path / "b"
    rc = cli.main(["bench", "--preset", "gamera", *cli_sets(BENCH),
                   "--suite", "rollout,peers,scaling", "--batch", "2", "--steps", "20",
                   "--repeat", "1", "--peer-batch", "2", "--check-steps", str(PEER_STEPS),
                   "--json", "--out", str(out)])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    res = _strict_json(out / "bench.json")
    assert res["suites"] == ["rollout", "peers", "scaling"]
    assert res["device"] == printed["device"] and res["device_info"]["device_kind"]
    assert [r["batch"] for r in res["table"]] == [2]  # today's bench table
    for r in res["table"]:
        assert r["compile_s"] > 0 and r["run_s"] > 0 and r["steps"] == 20
    pe = res["peers"]
    assert pe["check"]["ok"]
    assert {r["peer"] for r in pe["rows"]} >= {"mjx", "c_naive_numpy", "c_lockstep_numpy"}
    assert set(pe["ratios"]) >= {"mjx_over_c_naive_numpy", "mjx_over_c_lockstep_numpy"}
    assert pe["final_pos_mjx_vs_lockstep"] < peers.PEER_TOL
    assert res["scaling"]["batch_curve"]["rows"]
    for f in ("bench_peers.png", "bench_scaling.png"):
        assert (out / f).stat().st_size > 1000


def test_cli_bad_suite_one_line(capsys):
    rc = cli.main(["bench", "--suite", "rollout,fast"])
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(err) == 1 and "--suite='rollout,fast' is invalid" in err[0], err
