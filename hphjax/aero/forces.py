"""From the MJX state to BEMT forces applied at the element positions (``xfrc_applied``).

MJX facts used here (MJX documentation and source, mjx/_src/support.py):
- ``d.cvel[b]`` = [angular, linear] spatial velocity of body b, both in the world frame,
  the linear part referenced at ``d.subtree_com[rootid[b]]``. Point velocity:
  v(p) = cvel[3:] + cvel[:3] x (p - subtree_com[root]).
- ``d.xfrc_applied[b]`` = [force, torque] in the world frame, the torque about the body COM
  ``xipos``; a force F at p adds the torque (p - xipos) x F.
- An element's site is fixed in its body: world position xpos_b + M_b s and axes M_b L, with
  M_b = ``d.xmat[b]`` and (s, L) the placement the site was built with (``site_pos``,
  ``site_quat``; `hphjax.model.Index` ``el_local_pos``, ``el_local_mat``): MuJoCo's site
  kinematics, mj_kinematics. `element_frames` evaluates that from the body
  frames instead of reading ``d.site_xpos`` / ``d.site_xmat``: the same numbers to rounding
  (tests/test_aero.py), and the step no longer gathers (ne, 3, 3) site matrices: the CPU
  step 1.2-1.44x faster, side by side (README, Performance).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hphjax import vec3
from hphjax._mjx import mjx
from hphjax.aero.bemt import AeroOptions, ElementProps, element_forces
from hphjax.config import Vehicle
from hphjax.model import Index


def options(v: Vehicle) -> AeroOptions:
    """Static aero options of a vehicle."""
    a = v.aero
    return AeroOptions(inflow=a.inflow, iterations=a.iterations,
                       momentum_tip_loss=a.momentum_tip_loss, ground_effect=a.ground_effect,
                       ground_effect_mode=a.ground_effect_mode,
                       ge_z_over_r=tuple(a.ge_z_over_r), ge_kg=tuple(a.ge_kg),
                       ge_min_height_ratio=a.ge_min_height_ratio, ge_cb_floor=a.ge_cb_floor,
                       rho=v.env.rho, nu=v.env.nu)


def element_props(v: Vehicle, index: Index, pitch=None, dtype=None) -> ElementProps:
    """Per-element property arrays; ``pitch`` (ne,) overrides the described pitch (traced)."""
    def f(x):
        return (jnp.asarray(np.asarray(x, dtype=float), dtype=dtype))
    tables = {r.airfoil.table for r in v.rotors}
    if len(tables) > 1:
        raise ValueError("rotors[*].airfoil.table: all rotors must share one airfoil table")
    t = tables.pop()
    table = None if t is None else (f(t.alpha_deg), f(t.reynolds), f(t.cl), f(t.cd))
    rot = index.el_rotor
    return ElementProps(
        r=f(index.el_r), dr=f(index.el_dr), chord=f(index.chord),
        pitch=f(index.pitch) if pitch is None else pitch, cl_alpha=f(index.cl_alpha),
        cd0=f(index.cd0), k=f(index.k), cl_max=f(index.cl_max), cd90=f(index.cd90),
        radius=f(index.radius[rot]), n_blades=f(index.n_blades[rot]), table=table,
        alpha0=f(np.zeros_like(index.el_r) if index.alpha0 is None else index.alpha0))


def element_frames(index: Index, d: mjx.Data) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Each element's position and frame from its body's frame (after ``fwd_position``).

    Returns p (ne, 3) world position, M (ne, 3, 3) the body's axes in the world (columns)
    and L (ne, 3, 3) the element's axes in the body (``index.el_local_mat``, the placement
    its site was built with, like ``index.el_local_pos``): the element axes in the world
    are M L (= ``d.site_xmat`` of the element sites), p = ``d.site_xpos``.
    """
    bodies = index.el_body
    M = d.xmat[bodies]
    L = jnp.asarray(index.el_local_mat, M.dtype)
    return d.xpos[bodies] + vec3.matvec(M, jnp.asarray(index.el_local_pos, M.dtype)), M, L


def aero_loads(mx: mjx.Model, index: Index, props: ElementProps, opts: AeroOptions,
               d: mjx.Data, ground_z: float = 0.0):
    """BEMT loads for the current state (after ``fwd_position`` and ``fwd_velocity``).

    Returns:
      xfrc: (nbody, 6) world-frame force and torque about each body COM.
      out: dict with per-rotor ``thrust`` (nr,) N along the hub axis, ``aero_torque`` (nr,) N m
        (the drag torque the drive must overcome, positive against the spin), and per-element
        diagnostics (ne,).
    """
    bodies = index.el_body
    p, M, L = element_frames(index, d)  # (ne, 3), element axes in the world = M L
    root = np.asarray(mx.body_rootid)[bodies]
    cvel = d.cvel[bodies]
    w = cvel[:, :3]
    v = cvel[:, 3:] + vec3.cross(w, p - d.subtree_com[root])
    vl = vec3.tmatvec(L, vec3.tmatvec(M, v))  # element-frame velocity (M L)^T v
    chord_dir = vec3.matvec(M, L[:, :, 0])  # element x axis in the world
    axis = vec3.matvec(M, L[:, :, 2])  # element z axis (the rotor axis for a rigid blade)
    spin = jnp.asarray(index.spin[index.el_rotor], p.dtype)
    omega_r = spin * vec3.dot(w, axis) * props.radius
    z_over_r = (p[:, 2] - ground_z) / props.radius
    Fx, Fz, diag = element_forces(props, props.pitch, vl[:, 0], vl[:, 1], vl[:, 2], omega_r,
                                  z_over_r, index.el_rotor, index.n_rotors, opts)
    F = chord_dir * Fx[:, None] + axis * Fz[:, None]  # world-frame element forces
    tau = vec3.cross(p - d.xipos[bodies], F)
    xfrc = jnp.zeros((mx.nbody, 6), p.dtype)
    xfrc = xfrc.at[bodies, :3].add(F).at[bodies, 3:].add(tau)
    hub = index.rotor_body[index.el_rotor]
    hub_axis = d.xmat[index.rotor_body][:, :, 2]  # (nr, 3)
    nr = index.n_rotors
    thrust = jax.ops.segment_sum(vec3.dot(F, hub_axis[index.el_rotor]), index.el_rotor,
                                 num_segments=nr)
    moment = vec3.dot(vec3.cross(p - d.xpos[hub], F), hub_axis[index.el_rotor])
    aero_torque = -jnp.asarray(index.spin, p.dtype) * jax.ops.segment_sum(
        moment, index.el_rotor, num_segments=nr)
    return xfrc, dict(thrust=thrust, aero_torque=aero_torque, **diag)


def hover_loads(props: ElementProps, opts: AeroOptions, index: Index, omega, height_ratio,
                climb=0.0):
    """Loads of isolated rotors in axial flight from the force function alone (no MJX).

    Args:
      omega: (nr,) rotor speed, rad/s. height_ratio: hub height / R (scalar or (nr,)).
      climb: axial climb velocity, m/s.
    Returns:
      thrust (nr,) N, torque (nr,) N m, power (nr,) W and element diagnostics.
    """
    rot = index.el_rotor
    om = jnp.asarray(omega)[rot] * jnp.ones_like(props.r)
    r_dim = props.r * props.radius
    UT = om * r_dim
    zr = jnp.broadcast_to(jnp.asarray(height_ratio), (index.n_rotors,))[rot]
    Fx, Fz, diag = element_forces(props, props.pitch, UT, jnp.zeros_like(UT),
                                  jnp.full_like(UT, climb), om * props.radius, zr, rot,
                                  index.n_rotors, opts)
    nr = index.n_rotors
    thrust = jax.ops.segment_sum(Fz, rot, num_segments=nr)
    torque = jax.ops.segment_sum(-Fx * r_dim, rot, num_segments=nr)
    return thrust, torque, torque * jnp.asarray(omega), diag
