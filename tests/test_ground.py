"""Smooth penalty ground (hphjax.model.ground_contact): force law, rest penetration, friction,
gradients through contact against finite differences, and flights that stay above the
ground untouched by it (the ``shapes.TINY`` start from rest; the full-size thesis baseline
in the ``regression`` tier)."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from hphjax.model import ground_contact, model, rollout
from hphjax.model._mjx import mjx
from hphjax.vehicle import config

# The drop tests use a small Gamera (2 elements per blade: same 5 contact points, cheaper)
# with a sharp smoothing s = 0.5 mm, so that the rest penetration d = W / (n k) = 2.9 mm is
# 5.8 s deep and the softplus correction s ln(1 + exp(-d/s)) is 1.5e-6 m.
DROP = ["rotors.all.n_elements=2", "powerplant.rpm=0", "ground.smoothing=0.0005",
        "sim.sample_dt=0.05", "initial.height=0.1"]
# exact rest depth of the smoothed law (ground_contact.rest_depth) vs the simulated one after
# 3 s: the overdamped contact has settled to round-off
REST_TOL = 1e-9
# the analytic W / (n k) differs from the smoothed law's rest depth by s ln(1 + e^-x) / d
# (x = d / s = 5.8: 5.2e-4 relative) plus the no-pull clamp (4.5e-6)
ANALYTIC_TOL = 1e-3
# jax.grad vs central differences, float64. FD step 1e-7 (m, or mass scale): the impact time
# makes z(h) strongly nonlinear (truncation ~ h^2: 3e-7 relative at 1e-7, 3e-5 at 1e-6)
FD_STEP = 1e-7
GRAD_TOL = 1e-5
# a block sliding on the ground stops after v0^2 / (2 mu g); the smooth Coulomb law is viscous
# below v_eps = 0.05 m/s and the blades add a little aero drag: a 5 % band
SLIDE_TOL = 0.05
# out of contact the force decays like k s exp(d / s)
FAR_FORCE = 1e-12  # N at 0.25 m above ground


@functools.cache
def drop_sim(duration: float):
    v = config.load_vehicle("gamera", overrides=[*DROP, f"sim.duration={duration}"])
    sim = rollout.make_simulator(v)
    return sim, jax.jit(sim.rollout)


def weight(sim) -> float:
    return float(sim.built.mj_model.body_mass.sum() * sim.vehicle.env.g)


def test_contact_points_and_force_law():
    """Points: COM + 4 hubs; the force law term by term; nothing far above the ground."""
    sim, _ = drop_sim(3.0)
    gc = sim.ground
    assert gc.enabled and gc.n_points == 5 and gc.names[0] == "com"
    mx, _ = sim.model(sim.default_design())
    d = mjx.make_data(mx)

    @jax.jit
    def loads(z, vel):
        dd = d.replace(qpos=d.qpos.at[2].set(z), qvel=d.qvel.at[:3].set(vel))
        dd = mjx.fwd_velocity(mx, mjx.fwd_position(mx, dd))
        return ground_contact.ground_loads(mx, gc, dd), ground_contact.contact_points(gc, dd)

    (x, out), p = loads(0.25, jnp.zeros(3))
    assert np.abs(np.asarray(x)).max() < FAR_FORCE
    np.testing.assert_allclose(np.asarray(p[1:, :2]), sim.index.base_pos[:, :2], atol=1e-12)
    depth = 0.004
    (x, out), p = loads(-depth, jnp.array([0.3, 0.0, -0.1]))
    k, c, s = gc.stiffness, gc.damping, gc.smoothing
    xx = depth / s
    spring = k * s * math.log1p(math.exp(xx))
    gate = 1 / (1 + math.exp(-xx))
    u = 1 + c * 0.1 * gate / spring
    n_ref = spring * ground_contact.CLAMP_EPS * math.log1p(math.exp(u / ground_contact.CLAMP_EPS))
    np.testing.assert_allclose(np.asarray(out["ground_normal"]), n_ref, rtol=1e-12)
    f = np.asarray(out["ground_force"])
    fric = gc.friction * n_ref * math.tanh(0.3 / gc.slip_velocity)
    np.testing.assert_allclose(f[:, 0], -fric, rtol=1e-9)  # opposes the sliding velocity
    np.testing.assert_allclose(f[:, 1], 0.0, atol=1e-9)
    # all five points act on the carrier: total force and moment about the carrier COM
    cb = sim.index.carrier_body
    np.testing.assert_allclose(np.asarray(x[cb, :3]), f.sum(0), rtol=1e-12)
    arm = np.asarray(p) - np.asarray(p[0])
    np.testing.assert_allclose(np.asarray(x[cb, 3:]), np.cross(arm, f).sum(0), atol=1e-9)
    # optional blade tips: one more point per blade, at r = R from its hub
    gt = ground_contact.make(sim.vehicle, sim.index, blade_tips=True)
    assert gt.n_points == 5 + 8 and gt.names[-1] == "tip3_1"
    pt = np.asarray(jax.jit(ground_contact.contact_points, static_argnums=0)(
        gt, mjx.fwd_position(mx, d)))
    hubs = np.repeat(pt[1:5], 2, axis=0)
    np.testing.assert_allclose(np.linalg.norm(pt[5:] - hubs, axis=1), sim.index.radius[0],
                               rtol=1e-12)
    # lifting off fast: the damper would pull (k d - c v < 0); the clamp keeps N >= 0, small
    (_, out), _ = loads(-depth, jnp.array([0.0, 0.0, 2.0]))
    n_up = np.asarray(out["ground_normal"])
    assert np.all(n_up >= 0.0) and np.all(n_up < 1e-3 * spring)


def test_dropped_vehicle_rests_at_static_penetration():
    """Rotors off (omega_cmd = 0), dropped from 0.1 m: rest depth W / (n k) after 3 s."""
    sim, f = drop_sim(3.0)
    tr = f(sim.default_design())
    z = np.asarray(tr.pos[:, 2])
    assert np.all(np.isfinite(z)) and z.min() > -0.01  # no tunnelling through the ground
    gc = sim.ground
    w = weight(sim)
    exact = ground_contact.rest_depth(gc, w / gc.n_points)
    analytic = w / (gc.n_points * gc.stiffness)
    depth = -z[-1]
    print(f"rest depth {depth:.9e} m, exact {exact:.9e} (rel {abs(depth / exact - 1):.2e}), "
          f"analytic m g/(n k) {analytic:.9e} (rel {abs(depth / analytic - 1):.2e})")
    assert abs(depth / exact - 1) < REST_TOL
    assert abs(depth / analytic - 1) < ANALYTIC_TOL
    assert abs(float(tr.vel[-1, 2])) < 1e-8 and np.abs(np.asarray(tr.omega[-1])).max() < 1e-8
    # rest depth vs rotor mass: d depth / d mass_scale = g sum(m_el) / (n k) (analytic)
    h = 1e-4
    d0 = sim.default_design()
    zp, zm = (float(f(d0.replace(mass_scale=d0.mass_scale * (1 + e))).pos[-1, 2])
              for e in (h, -h))
    slope = -(zp - zm) / (2 * h)
    m_el = float(sim.index.el_mass.sum())
    g = sim.vehicle.env.g
    exact_slope = (ground_contact.rest_depth(gc, (w + g * m_el * h) / gc.n_points)
                   - ground_contact.rest_depth(gc, (w - g * m_el * h) / gc.n_points)) / (2 * h)
    print(f"d depth/d mass_scale {slope:.6e}, exact {exact_slope:.6e}, "
          f"analytic {g * m_el / (gc.n_points * gc.stiffness):.6e}")
    assert abs(slope / exact_slope - 1) < 1e-6
    # the smoothed spring's slope is k sigmoid(d/s): 1/sigmoid(5.8) - 1 = 3e-3 from k
    assert abs(slope / (g * m_el / (gc.n_points * gc.stiffness)) - 1) < 5e-3


def test_sliding_vehicle_stops_after_coulomb_distance():
    """Resting on the ground with 1 m/s sideways: stops after v0^2 / (2 mu g)."""
    sim, f = drop_sim(3.0)
    gc = sim.ground
    d0 = sim.default_design()
    rest = ground_contact.rest_depth(gc, weight(sim) / gc.n_points)
    tr = f(d0.replace(height=jnp.asarray(-rest), velocity=jnp.array([1.0, 0.0, 0.0])))
    x = np.asarray(tr.pos[:, 0])
    ref = 1.0 / (2 * gc.friction * sim.vehicle.env.g)
    print(f"sliding distance {x[-1]:.4f} m, Coulomb {ref:.4f} m")
    assert abs(float(tr.vel[-1, 0])) < 1e-3
    assert abs(x[-1] / ref - 1) < SLIDE_TOL


def test_grad_through_contact_matches_finite_differences():
    """d z(1 s) / d (initial height, rotor mass scale) through the impact and settling. z(1 s)
    is read from the 3 s drop (its sample at t = 1 s), so the central differences run on the
    drop tests' compiled rollout."""
    sim, f = drop_sim(3.0)
    d0 = sim.default_design()
    k1 = int(round(1.0 / sim.vehicle.sim.sample_dt))

    def design(p):
        return d0.replace(height=p[0], mass_scale=d0.mass_scale * p[1])

    p0 = jnp.array([0.1, 1.0])
    tr0 = f(design(p0))
    assert float(tr0.time[k1]) == pytest.approx(1.0, abs=1e-12)
    g = np.asarray(jax.jit(jax.grad(lambda p: sim.rollout(design(p)).pos[k1, 2]))(p0))
    fd = np.array([(float(f(design(p0.at[i].add(FD_STEP))).pos[k1, 2])
                    - float(f(design(p0.at[i].add(-FD_STEP))).pos[k1, 2])) / (2 * FD_STEP)
                   for i in range(2)])
    rel = np.abs(g - fd) / np.abs(fd)
    print(f"grad {g}, FD(h={FD_STEP:g}) {fd}, rel {rel}")
    assert np.all(np.isfinite(g)) and np.all(np.abs(g) > 0)
    assert np.all(rel < GRAD_TOL), rel


def test_start_from_rest_does_not_touch_the_ground(tiny):
    """``shapes.TINY`` from rest at 0.65 m (it sinks during the spin-up, staying above 0.3 m):
    ground on == ground off, the contact force far above the ground being nothing."""
    off = tiny.jitted("sim.rollout(d)", lambda: tiny.sim.rollout)(tiny.design)
    sim = rollout.make_simulator(config.load_vehicle("gamera", overrides=[*tiny.sets,
                                                                          "ground.enabled=true"]))
    assert sim.ground.enabled
    on = jax.jit(sim.rollout)(sim.default_design())
    print(f"lowest height {float(off.pos[:, 2].min()):.4f} m")
    assert float(off.pos[:, 2].min()) > 0.3
    np.testing.assert_allclose(np.asarray(on.qpos), np.asarray(off.qpos), rtol=0, atol=1e-12)


@pytest.mark.regression
def test_thesis_baseline_does_not_touch_the_ground():
    """Gamera 5 s from 0.65 m (sinks to about 0.4 m): ground on == ground off."""
    trs = []
    for on in ("true", "false"):
        v = config.load_vehicle("gamera", overrides=["sim.duration=5.0", f"ground.enabled={on}"])
        sim = rollout.make_simulator(v)
        trs.append(jax.jit(sim.rollout)(sim.default_design()))
    on, off = trs
    assert float(off.pos[:, 2].min()) > 0.3
    np.testing.assert_allclose(np.asarray(on.qpos), np.asarray(off.qpos), rtol=0, atol=1e-12)


@pytest.mark.parametrize("preset, sets", [
    ("gamera", ()),  # rigid blades: the tips on the hub bodies
    ("coaxial", ('rotors.0.blade="hinge"',)),  # hinged: on the blade bodies
    ("test_stand", ('rotors.0.blade="elastic"', "rotors.0.elastic.ei_flap=50.0")),  # chains
])
def test_blade_tip_contact_points_follow_the_outermost_element(preset, sets, random_pose):
    """The blade-tip contact points (the model's ``tip_body`` / ``tip_local``) at a random
    pose (tilted, rotors turned, hinges and chain joints deflected) == the tip built here from
    MuJoCo C's mj_kinematics of the outermost element site of each blade: (1 - r) R further
    along the blade, which in the element frame is -spin y (y = z x x = -spin e_r)."""
    v = config.load_vehicle(preset, overrides=list(sets))
    b = model.build(v)
    m, idx = b.mj_model, b.index
    gc = ground_contact.make(v, idx, blade_tips=True)
    d = random_pose(m, 5)
    mujoco.mj_kinematics(m, d)
    want, bodies = [], []
    for i, rot in enumerate(v.rotors):
        sel = np.nonzero(idx.el_rotor == i)[0]
        n = rot.n_elements
        for blade in range(rot.n_blades):
            j = int(sel[blade * n + n - 1])  # outermost element of the blade
            s = int(idx.el_site[j])
            out = (1.0 - float(idx.el_r[j])) * float(idx.radius[i])
            want.append(d.site_xpos[s] + d.site_xmat[s].reshape(3, 3)
                        @ np.array([0.0, -float(idx.spin[i]) * out, 0.0]))
            bodies.append(int(m.site_bodyid[s]))
    p = np.asarray(jax.jit(ground_contact.contact_points, static_argnums=0)(
        gc, mjx.put_data(m, d)))
    nt = len(want)
    assert gc.n_points == 1 + idx.n_rotors + nt and gc.names[-1].startswith("tip")
    np.testing.assert_allclose(p[-nt:], np.array(want), rtol=0, atol=1e-12)
    assert list(gc.force_body[-nt:]) == bodies  # each pushes on the body its element is on
    on_hub = [bb == int(idx.rotor_body[0]) for bb in bodies[:v.rotors[0].n_blades]]
    assert all(on_hub) if not sets else not any(on_hub)  # rotor 0: rigid / hinged / elastic
