"""Rollout: MJX against MuJoCo C, torque/power and force balances, grid path, dt convergence."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from shapes import TINY

from hphjax.model import rollout
from hphjax.model._mjx import mjx
from hphjax.vehicle import config

# Same MJCF, same applied forces, float64: MJX and C differ only by floating-point order of
# operations, amplified by the (unstable-ish) free-flight dynamics over 1000 steps.
MJX_VS_C_TOL = 1e-8
# Newton's second law on the whole vehicle and on each rotor, evaluated with finite
# differences of 50 ms samples of a smooth response: a small discretisation error remains.
BALANCE_TOL = 5e-3


@pytest.fixture(scope="session")
def short_sim():
    v = config.load_vehicle("gamera", overrides=["sim.duration=5.0", "sim.sample_dt=0.05"])
    sim = rollout.make_simulator(v)
    return sim, jax.jit(sim.rollout)


def test_mjx_matches_mujoco_c(short_sim):
    """1000 steps: MJX's staged step == mj_step1 + (same loads) + mj_step2 in C."""
    sim, _ = short_sim
    design = sim.default_design()
    mx, props = sim.model(design)
    st = sim.init_state(mx, design)

    @jax.jit
    def loads(st, dx):
        xfrc, ctrl, pid, out, q = sim.loads(mx, props, design, st, dx)
        return xfrc, ctrl, pid, q

    step = jax.jit(lambda s: sim.step(mx, props, design, s))
    m = sim.built.mj_model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(st.data.qpos)
    d.qvel[:] = np.asarray(st.data.qvel)
    c_state = st
    n = 1000
    qpos_c, qpos_j = [], []
    for _ in range(n):
        mujoco.mj_step1(m, d)
        dx = mjx.put_data(m, d)
        xfrc, ctrl, pid, q = loads(c_state, dx)
        c_state = c_state._replace(pid=pid, drive=q)
        d.xfrc_applied[:] = np.asarray(xfrc)
        d.ctrl[:] = np.asarray(ctrl)
        mujoco.mj_step2(m, d)
        qpos_c.append(d.qpos.copy())
    s = st
    for _ in range(n):
        s = step(s)
        qpos_j.append(np.asarray(s.data.qpos))
    qpos_c, qpos_j = np.array(qpos_c), np.array(qpos_j)
    err = np.abs(qpos_c - qpos_j).max()
    assert np.isfinite(qpos_j).all()
    # the rotors must have spun up and the vehicle moved for the comparison to mean anything
    assert abs(qpos_c[-1, 2] - qpos_c[0, 2]) > 0.05 and np.abs(d.qvel[6:]).min() > 1.5
    print(f"max |qpos_mjx - qpos_c| = {err:.3e}")
    assert err < MJX_VS_C_TOL, f"max |qpos_mjx - qpos_c| = {err:.3e}"


def test_torque_and_vertical_balance(short_sim):
    """Drive torque - aero torque = I_zz dOmega/dt per rotor; sum T - M g = M dw/dt."""
    sim, f = short_sim
    tr = f(sim.default_design()).to_numpy()
    m = sim.built.mj_model
    t = tr["time"]
    k = slice(60, None)  # after the spin-up transient (3 s of 5)
    # rotor spin inertia about the hub axis (hub frame is principal: body_inertia[:, 2])
    izz = m.body_inertia[sim.index.rotor_body, 2]
    domega = np.gradient(tr["omega"], t, axis=0)
    resid = tr["torque"][k] - tr["aero_torque"][k] - izz * domega[k]
    assert np.abs(resid).max() < BALANCE_TOL * np.abs(tr["aero_torque"][k]).max()
    # at steady speed the drive supplies the aero torque and power = Q Omega
    np.testing.assert_allclose(tr["torque"][-1], tr["aero_torque"][-1], rtol=BALANCE_TOL)
    np.testing.assert_allclose(tr["power"], tr["torque"] * tr["omega"], rtol=1e-12)
    # vertical force balance of the whole vehicle (level hover, rotor axes vertical)
    mass = m.body_mass.sum()
    dw = np.gradient(tr["vel"][:, 2], t)
    lhs = tr["thrust"][k].sum(1) - mass * 9.81
    assert np.abs(lhs - mass * dw[k]).max() < BALANCE_TOL * mass * 9.81


def test_vmap_grid_compiles_once_and_matches_loop(short_sim):
    """16 dihedral values: one compile for the vmapped rollout, equal to 16 separate runs."""
    sim, f = short_sim
    base = sim.default_design()
    dih = jnp.linspace(-5.0, 5.0, 16) * jnp.pi / 180
    grid = jax.vmap(lambda a: base.replace(dihedral=jnp.full(4, a),
                                           attitude=jnp.array([0.087, 0.0, 0.0])))(dih)
    fv = jax.jit(jax.vmap(sim.rollout))
    out = fv(grid)
    out2 = fv(jax.tree.map(lambda x: x * 1.0, grid))  # new values, same shapes: no recompile
    assert fv._cache_size() == 1
    for i in range(16):
        single = f(jax.tree.map(lambda x, i=i: x[i], grid))
        np.testing.assert_allclose(out.pos[i], single.pos, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(out.euler[i], single.euler, rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(out.pos, out2.pos)
    # dihedral matters: the responses differ across the grid
    assert np.ptp(np.asarray(out.pos[:, -1, 1])) > 1e-3


def test_default_design_reproduces_compiled_model(short_sim):
    """design.apply and the initial state at the described values write what MuJoCo
    compiled from the MJCF, into the simulator's model whose design-written values are fixed
    (`design.put_model`): the free carrier's pose is its joint's qpos0."""
    sim, _ = short_sim
    from hphjax.model import design as design_lib

    m, d = sim.built.mj_model, sim.default_design()
    mx = design_lib.apply(sim.built.mjx_model, sim.index, d)
    c = sim.index.carrier_body
    assert sim.index.carrier_free
    for name in ("body_pos", "body_quat", "body_mass", "body_ipos", "body_inertia",
                 "body_subtreemass"):
        keep = np.arange(m.nbody) != c if name in ("body_pos", "body_quat") else slice(None)
        np.testing.assert_allclose(np.asarray(getattr(mx, name))[keep],
                                   getattr(m, name)[keep], atol=1e-12, err_msg=name)
    qpos, _ = design_lib.initial_qpos_qvel(mx, sim.index, d)
    np.testing.assert_allclose(np.asarray(qpos), m.qpos0, atol=1e-12)
    np.testing.assert_allclose(m.qpos0[:7], [*m.body_pos[c], *m.body_quat[c]], atol=1e-12)


@pytest.mark.regression
def test_timestep_convergence():
    """Halving dt changes the thesis-size 50 s baseline's final height by < 1 %."""
    heights = []
    for dt in (0.005, 0.0025):
        v = config.load_vehicle("gamera", overrides=[f"sim.dt={dt}", "sim.sample_dt=0.05"])
        sim = rollout.make_simulator(v)
        tr = jax.jit(sim.rollout)(sim.default_design())
        heights.append(float(tr.pos[-1, 2]))
    rel = abs(heights[0] - heights[1]) / abs(heights[1])
    assert heights[1] > 2.0  # it climbed
    assert rel < 0.01, f"final heights {heights}, relative change {rel:.3e}"


def test_perturbed_mass_moves_com_and_rotor_mass(short_sim):
    """A traced element-mass scaling gives the same model as the rebuilt MJCF."""
    sim, _ = short_sim
    from hphjax.model import design as design_lib
    from hphjax.model import model

    d = sim.default_design()
    d = d.replace(mass_scale=d.mass_scale.at[0].set(1.1), inertia_scale=d.inertia_scale.at[1]
                  .set(1.3))
    mx = design_lib.apply(sim.built.mjx_model, sim.index, d)
    v2 = config.load_vehicle("gamera", overrides=["rotors.0.mass_scale=1.1",
                                                  "rotors.1.inertia_scale=1.3"])
    m2 = model.build(dataclasses.replace(v2, sim=sim.vehicle.sim)).mj_model
    for name in ("body_mass", "body_inertia", "body_ipos"):
        np.testing.assert_allclose(getattr(mx, name), getattr(m2, name), rtol=1e-12,
                                   atol=1e-12, err_msg=name)


# design values given in the vehicle description, each away from TINY's: every one that
# MuJoCo compiles into the model (hub poses, mass properties, the carrier's COM and its
# free joint's reference); a PID gain (not a design parameter) is the control that must
# change the program
DESIGN_VALUE_SETS = ["rotors.all.dihedral_deg=-2", "carrier.com_z=-0.3",
                     "rotors.all.mass_scale=1.05", "rotors.all.inertia_scale=1.3",
                     "initial.height=5"]


def test_design_values_in_the_description_do_not_change_the_program():
    """Vehicles that differ only in design values lower to the same program text (the
    values reach it as the traced `Design`), so they share one compilation; a structural
    value (a PID gain) gives another program. The MJX model the programs close over is
    equal leaf for leaf, so that no program (a Newton loop closes over all of it) sees
    the compiled hub poses or masses, e.g. MuJoCo's inertias at qpos0."""
    def make(sets):
        return rollout.make_simulator(config.load_vehicle("gamera", overrides=[*TINY, *sets]))

    def text(sim):
        f = jax.jit(lambda d: sim.rollout(d, n_steps=4, sample_every=2))
        return f.lower(sim.default_design()).as_text()

    base = make([])
    ref, leaves = text(base), jax.tree.leaves(base.built.mjx_model)
    for s in DESIGN_VALUE_SETS:
        sim = make([s])
        assert text(sim) == ref, s
        for a, b in zip(jax.tree.leaves(sim.built.mjx_model), leaves, strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=s)
    assert text(make(["powerplant.kp=2"])) != ref
