"""Smooth penalty ground contact, computed in JAX like the aero forces (differentiable).

MuJoCo's own contacts stay disabled in the flight model: MJX's constraint solver with
``opt.iterations > 1`` runs a ``while_loop``, which blocks reverse-mode gradients (the MJX
documentation, "Sharp bits"). Instead a smooth penalty force acts at a few body-fixed
contact points and enters ``xfrc_applied`` next to the BEMT loads.

Contact points (nc = 1 + nr [+ nr n_blades]):
  - the carrier COM ``xipos[carrier]`` (follows the traced ``carrier_z``),
  - each rotor hub (the hub joint's anchor on the carrier frame, ``xpos[rotor_i]``),
  - optionally each blade tip (`hphjax.model.model.Index` ``tip_body`` / ``tip_local``: the point
    r = R of the blade's outermost body, the hub for a rigid blade).
The COM and hub points act on the carrier body, the tips on the body that carries them.

Force law at a point p with velocity v (penetration d = ground_z - p_z, s = smoothing):

    S     = k s softplus(d / s)                                      smoothed spring
    D     = c d' sigmoid(d / s),   d' = -v_z                          gated damper
    N     = S eps softplus((1 + D / S) / eps),   eps = 0.1           no pulling (smooth max)
    F_t   = -mu N tanh(|v_t| / v_eps) v_t / |v_t|                    smooth Coulomb friction
    F     = (F_t, N);  torque about the body COM: (p - xipos[b]) x F

Deep in contact (d >> s) this is N = k d + c d' (a spring-damper gated by sigmoid(d/s)),
clamped smoothly at N >= 0 so that the damper never pulls the vehicle down when it lifts
off; N is proportional to S, so it vanishes out of contact (D / S stays bounded there:
sigmoid(x) / softplus(x) -> 1 as x -> -inf). A vehicle of weight W = m g resting level on n
points sinks d = W / (n k) for d >> s (the analytic value); the exact rest penetration of
the smoothed law is d = s ln(exp(S / (k s)) - 1) with S = W / (n eps softplus(1/eps))
(`rest_depth`; eps softplus(1/eps) = 1 + 4.5e-6). Out of contact the force decays like
k s exp(d / s): 2e-20 N at d = -0.25 m with s = 5 mm, so the thesis's flights, which start at
0.65 m and sink to about 0.40 m, do not touch.

Explicit Euler bounds (dt = sim.dt, m_pt = mass per point): k dt^2 / m_pt < 4 and
c dt / m_pt < 2 for the normal direction; near zero slip the friction is a viscous damper
mu N / v_eps, which needs mu g dt / v_eps < 2: ``slip_velocity`` defaults to
max(0.05 m/s, mu g dt) (Gamera at dt = 5 ms: 0.05 m/s, margin 4x).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.model import vec3
from hphjax.model._mjx import mjx
from hphjax.model.model import Index
from hphjax.vehicle.schema import Vehicle

CLAMP_EPS = 0.1  # eps of the no-pull smooth max N = S eps softplus((1 + D/S) / eps)
MIN_SLIP_VELOCITY = 0.05  # m/s, v_eps of the smooth Coulomb friction (lower bound)


@dataclasses.dataclass(frozen=True)
class GroundContact:
    """Static ground-contact parameters and contact points (hashable; numpy ids).

    Attributes:
      enabled: apply the ground force at all (``ground.enabled``).
      stiffness: N/m per point. damping: N s/m per point. friction: Coulomb mu.
      smoothing: m, softplus width s. ground_z: m, ground height. slip_velocity: m/s.
      ref_body: (nc,) body whose frame carries the point (``-1``: the carrier COM xipos).
      local: (nc, 3) point in that frame, m (unused for the COM point).
      force_body: (nc,) body the force acts on.
      names: (nc,) labels ("com", "hub0", ..., "tip0_1").
    """

    enabled: bool
    stiffness: float
    damping: float
    friction: float
    smoothing: float
    ground_z: float
    slip_velocity: float
    ref_body: tuple[int, ...]
    local: tuple[tuple[float, float, float], ...]
    force_body: tuple[int, ...]
    names: tuple[str, ...]
    carrier_body: int

    @property
    def n_points(self) -> int:
        return len(self.names)


def make(v: Vehicle, index: Index, blade_tips: bool | None = None) -> GroundContact:
    """Ground contact of a vehicle: parameters from ``[ground]``, points from the index.

    ``blade_tips`` (default: ``ground.blade_tips`` when the config has it, else False) adds
    one point per blade tip.
    """
    g = v.ground
    tips = bool(getattr(g, "blade_tips", False)) if blade_tips is None else blade_tips
    c = int(index.carrier_body)
    ref, local, force, names = [-1], [(0.0, 0.0, 0.0)], [c], ["com"]
    for i, b in enumerate(np.asarray(index.rotor_body)):
        ref.append(int(b))
        local.append((0.0, 0.0, 0.0))
        force.append(c)
        names.append(f"hub{i}")
    if tips:  # the model's blade tips (r = R on the blade's outermost body)
        if index.tip_body is None or index.tip_local is None or index.tip_rotor is None:
            raise ValueError("ground contact at the blade tips: the index has no blade tips "
                             "(built before blade models)")
        blade = np.zeros(index.n_rotors, dtype=int)
        for b, p, i in zip(index.tip_body, index.tip_local, index.tip_rotor):
            ref.append(int(b))
            local.append((float(p[0]), float(p[1]), float(p[2])))
            force.append(int(b))
            names.append(f"tip{int(i)}_{blade[i]}")
            blade[i] += 1
    slip = max(MIN_SLIP_VELOCITY, g.friction * v.env.g * v.sim.dt)
    return GroundContact(enabled=bool(g.enabled), stiffness=float(g.stiffness),
                         damping=float(g.damping), friction=float(g.friction),
                         smoothing=float(g.smoothing), ground_z=float(v.env.ground_z),
                         slip_velocity=float(slip), ref_body=tuple(ref), local=tuple(local),
                         force_body=tuple(force), names=tuple(names), carrier_body=c)


def contact_points(gc: GroundContact, d: mjx.Data) -> jax.Array:
    """World positions (nc, 3) of the contact points (after ``fwd_position``)."""
    ref = np.asarray(gc.ref_body)
    bid = np.where(ref < 0, gc.carrier_body, ref)
    local = jnp.asarray(np.asarray(gc.local, dtype=float), d.xpos.dtype)
    p = d.xpos[bid] + vec3.matvec(d.xmat[bid], local)
    return jnp.where(jnp.asarray(ref < 0)[:, None], d.xipos[gc.carrier_body][None], p)


def normal_force(gc: GroundContact, depth: jax.Array, depth_rate: jax.Array) -> jax.Array:
    """Smooth normal force (nc,) N >= 0 from penetration depth (nc,) m and its rate (nc,) m/s.

    N = S eps softplus((1 + D/S) / eps), S = k s softplus(d/s), D = c d' sigmoid(d/s).
    """
    k, c, s = gc.stiffness, gc.damping, gc.smoothing
    x = depth / s
    spring = k * s * jax.nn.softplus(x)
    # D / S = (c d' / (k s)) sigmoid(x) / softplus(x); the ratio -> 1 as x -> -inf, where
    # both underflow: evaluate it at a safe x there (double-where keeps gradients finite)
    deep_out = x < -30.0
    xs = jnp.where(deep_out, 0.0, x)
    ratio = jnp.where(deep_out, 1.0, jax.nn.sigmoid(xs) / jax.nn.softplus(xs))
    u = 1.0 + c * depth_rate / (k * s) * ratio
    return spring * CLAMP_EPS * jax.nn.softplus(u / CLAMP_EPS)


def friction_force(gc: GroundContact, normal: jax.Array, v_t: jax.Array) -> jax.Array:
    """Smooth Coulomb friction (nc, 3): -mu N tanh(|v_t|/v_eps) v_t/|v_t|; v_t (nc, 3), z = 0."""
    ve = gc.slip_velocity
    speed = jnp.sqrt(jnp.sum(v_t * v_t, axis=-1) + (1e-6 * ve) ** 2)  # smooth at v_t = 0
    return -(gc.friction * normal * jnp.tanh(speed / ve) / speed)[:, None] * v_t


def ground_loads(mx: mjx.Model, gc: GroundContact, d: mjx.Data) -> tuple[jax.Array, dict]:
    """Ground loads for the current state (after ``fwd_position`` and ``fwd_velocity``).

    Returns:
      xfrc: (nbody, 6) world-frame force and torque about each body COM ``xipos``.
      out: ``ground_force`` (nc, 3) N world-frame force at each point, ``ground_depth``
        (nc,) m penetration (positive below ground), ``ground_normal`` (nc,) N.
    """
    p = contact_points(gc, d)  # (nc, 3)
    vel_body = np.asarray(gc.force_body)  # the point moves with the body it pushes on
    root = np.asarray(mx.body_rootid)[vel_body]
    cvel = d.cvel[vel_body]  # [angular, linear at subtree_com[root]] (MJX convention)
    v = cvel[:, 3:] + vec3.cross(cvel[:, :3], p - d.subtree_com[root])
    depth = gc.ground_z - p[:, 2]
    n = normal_force(gc, depth, -v[:, 2])
    vt = v * jnp.asarray([1.0, 1.0, 0.0], v.dtype)
    f = friction_force(gc, n, vt) + n[:, None] * jnp.asarray([0.0, 0.0, 1.0], v.dtype)
    fb = np.asarray(gc.force_body)
    tau = vec3.cross(p - d.xipos[fb], f)
    xfrc = jnp.zeros((mx.nbody, 6), p.dtype).at[fb, :3].add(f).at[fb, 3:].add(tau)
    return xfrc, dict(ground_force=f, ground_depth=depth, ground_normal=n)


def rest_depth(gc: GroundContact, load_per_point: float) -> float:
    """Exact rest penetration (m) of the smoothed law under a static load W/n per point (N).

    Solves k s softplus(d/s) eps softplus(1/eps) = W/n for d (numpy; tests and reports).
    """
    k, s = gc.stiffness, gc.smoothing
    spring = load_per_point / (CLAMP_EPS * np.logaddexp(0.0, 1.0 / CLAMP_EPS))
    return float(s * np.log(np.expm1(spring / (k * s))))
