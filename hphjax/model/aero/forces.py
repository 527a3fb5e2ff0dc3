"""From the MJX state to BEMT forces applied at the element positions (``xfrc_applied``).

MJX facts used here (MJX documentation and source, mjx/_src/support.py):
- ``d.cvel[b]`` = [angular, linear] spatial velocity of body b, both in the world frame,
  the linear part referenced at ``d.subtree_com[rootid[b]]``. Point velocity:
  v(p) = cvel[3:] + cvel[:3] x (p - subtree_com[root]).
- ``d.xfrc_applied[b]`` = [force, torque] in the world frame, the torque about the body COM
  ``xipos``; a force F at p adds the torque (p - xipos) x F.
- An element's site is fixed in its body: world position xpos_b + M_b s and axes M_b L, with
  M_b = ``d.xmat[b]`` and (s, L) the placement the site was built with (``site_pos``,
  ``site_quat``; `hphjax.model.model.Index` ``el_local_pos``, ``el_local_mat``): MuJoCo's site
  kinematics, mj_kinematics. Designs never move the sites within their bodies, so
  everything per element is a fixed linear map of a few numbers per body (`ElementMaps`):
  the element-frame velocities, spin rate and height from each element body's velocity and
  frame, and the body forces and moments from the element forces (Fx, Fz). The step computes
  those per-body numbers, applies the two maps as matrix products and rotates once per body;
  no body state is gathered per element (README, Performance: 1.2-1.44x for reading the body
  frames instead of the site frames, then 1.33-1.36x for the maps, side by side).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt
from jax.typing import ArrayLike, DTypeLike

from hphjax.model import vec3
from hphjax.model._mjx import mjx
from hphjax.model.aero.bemt import AeroOptions, ElementProps, element_forces
from hphjax.model.model import Index
from hphjax.vehicle.schema import Vehicle


def options(v: Vehicle) -> AeroOptions:
    """Static aero options of a vehicle."""
    a = v.aero
    return AeroOptions(inflow=a.inflow, iterations=a.iterations,
                       momentum_tip_loss=a.momentum_tip_loss, ground_effect=a.ground_effect,
                       ground_effect_mode=a.ground_effect_mode,
                       ge_z_over_r=tuple(a.ge_z_over_r), ge_kg=tuple(a.ge_kg),
                       ge_min_height_ratio=a.ge_min_height_ratio, ge_cb_floor=a.ge_cb_floor,
                       rho=v.env.rho, nu=v.env.nu)


def element_props(v: Vehicle, index: Index, pitch: jax.Array | None = None,
                  dtype: DTypeLike | None = None) -> ElementProps:
    """Per-element property arrays; ``pitch`` (ne,) overrides the described pitch (traced)."""
    def f(x: npt.ArrayLike) -> jax.Array:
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


@dataclasses.dataclass(frozen=True)
class ElementMaps:
    """The static linear maps between element bodies and elements (numpy, from the Index).

    Attributes:
      bodies: (nb,) the bodies that carry elements (sorted); body_rotor: (nb,) their rotors.
      kinematics: per body b, (10, 5 * n_b): its state q_b = [u_b, w_b, z_b, m_b] (the
        body-frame velocity of the body origin (3), the body-frame angular velocity (3), the
        world height of the origin (1), the world z row of the body's axes (3)) -> for each of
        its n_b elements [v_l (3), w_l,z, p_z] (rows of 5 x n_b): the element-frame velocity
        of the element centre v_l = L^T (u_b + w_b x s) = L^T u_b + ([s]x L)^T w_b, its spin
        about its z axis w_l,z = L[:, 2] . w_b and its height p_z = z_b + m_b . s. One block
        per body, not one (nb * 10, 5 * ne) matrix of which each element uses one body's rows:
        the step's largest op at 13 %, 4x the work (Gamera); blocks: 1.03-1.08x side by side.
      order: (ne,) the elements in block order (None: already in order).
      loads: (2 * ne, nb * 6): the element forces [Fx; Fz] (along the element x and z axes)
        -> per body [sum F, sum s x F] in the body frame (F = L[:, 0] Fx + L[:, 2] Fz).
    """

    bodies: np.ndarray
    body_rotor: np.ndarray
    kinematics: tuple[np.ndarray, ...]
    order: np.ndarray | None
    loads: np.ndarray


def element_maps(index: Index) -> ElementMaps:
    """`ElementMaps` of a model's elements (numpy; cheap, evaluated when a step is traced)."""
    bodies, k = np.unique(np.asarray(index.el_body), return_inverse=True)
    nb, ne = len(bodies), len(k)
    j = np.arange(ne)
    s = np.asarray(index.el_local_pos, float)  # (ne, 3)
    L = np.asarray(index.el_local_mat, float)  # (ne, 3, 3), columns: element axes in the body
    skew = np.zeros((ne, 3, 3))  # [s]x, [s]x w = s x w
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -s[:, 2], s[:, 1], -s[:, 0]
    skew -= np.swapaxes(skew, 1, 2)
    K = np.zeros((nb, 10, 5, ne))  # [body, state, output, element]
    K[k, 0:3, 0:3, j] = L  # v_l += L^T u_b
    K[k, 3:6, 0:3, j] = skew @ L  # v_l += L^T (w_b x s) = ([s]x L)^T w_b
    K[k, 3:6, 3, j] = L[:, :, 2]
    K[k, 6, 4, j] = 1.0
    K[k, 7:10, 4, j] = s
    G = np.zeros((2, ne, nb, 6))  # [Fx | Fz, element, body, (F, s x F)]
    for c, col in ((0, 0), (1, 2)):
        G[c, j, k, 0:3] = L[:, :, col]
        G[c, j, k, 3:6] = np.cross(s, L[:, :, col])
    rot = np.zeros(nb, dtype=int)
    rot[k] = np.asarray(index.el_rotor)
    sel = [np.nonzero(k == b)[0] for b in range(nb)]
    order = np.concatenate(sel)
    return ElementMaps(bodies=bodies, body_rotor=rot,
                       kinematics=tuple(K[b][:, :, e].reshape(10, -1) for b, e in enumerate(sel)),
                       order=None if np.array_equal(order, j) else order,
                       loads=G.reshape(2 * ne, nb * 6))


def _map(x: jax.Array, A: np.ndarray) -> jax.Array:
    """x @ A with a static matrix A, at full precision in float32 too (no TF32 on GPUs)."""
    return jnp.dot(x, jnp.asarray(A, x.dtype), precision=jax.lax.Precision.HIGHEST)


def element_kinematics(mx: mjx.Model, index: Index, d: mjx.Data,
                       maps: ElementMaps | None = None) -> tuple[jax.Array, ...]:
    """Every element's velocity in its own frame, spin and height (after ``fwd_velocity``).

    Returns (v_l (ne, 3) m/s: the element-frame velocity of the element centre (x chord,
    z the element's axis); w_z (ne,) rad/s: the angular velocity about the element's z axis;
    p_z (ne,) m: the world height of the centre) and, for `aero_loads`, the element bodies'
    frames M (nb, 3, 3) and positions (nb, 3). The same numbers as MuJoCo C's site
    kinematics and ``mj_objectVelocity`` of the element sites (tests/test_aero.py).
    """
    maps = element_maps(index) if maps is None else maps
    b = maps.bodies
    M, x = d.xmat[b], d.xpos[b]
    cv = d.cvel[b]  # [angular, linear at subtree_com[root]], world frame
    w = cv[:, :3]
    u = vec3.tmatvec(M, cv[:, 3:] + vec3.cross(w, x - d.subtree_com[np.asarray(mx.body_rootid)[b]]))
    q = jnp.concatenate([u, vec3.tmatvec(M, w), x[:, 2:3], M[:, 2, :]], -1)  # (nb, 10)
    e = jnp.concatenate([_map(q[i], K).reshape(5, -1) for i, K in enumerate(maps.kinematics)],
                        -1)  # (5, ne) in block order
    if maps.order is not None:
        e = e[:, np.argsort(maps.order)]
    return e[:3].T, e[3], e[4], M, x


def aero_loads(mx: mjx.Model, index: Index, props: ElementProps, opts: AeroOptions,
               d: mjx.Data, ground_z: float = 0.0) -> tuple[jax.Array, dict[str, jax.Array]]:
    """BEMT loads for the current state (after ``fwd_position`` and ``fwd_velocity``).

    Returns:
      xfrc: (nbody, 6) world-frame force and torque about each body COM.
      out: dict with per-rotor ``thrust`` (nr,) N along the hub axis, ``aero_torque`` (nr,) N m
        (the drag torque the drive must overcome, positive against the spin), and per-element
        diagnostics (ne,).
    """
    maps = element_maps(index)
    vl, wz, pz, M, x = element_kinematics(mx, index, d, maps)
    spin = jnp.asarray(index.spin[index.el_rotor], vl.dtype)
    Fx, Fz, diag = element_forces(props, props.pitch, vl[:, 0], vl[:, 1], vl[:, 2],
                                  spin * wz * props.radius, (pz - ground_z) / props.radius,
                                  index.el_rotor, index.n_rotors, opts)
    y = _map(jnp.concatenate([Fx, Fz]), maps.loads).reshape(-1, 6)  # per body, body frame
    F, S = y[:, :3], y[:, 3:]  # sum F, sum s x F
    b = maps.bodies
    tau = S - vec3.cross(vec3.tmatvec(M, d.xipos[b] - x), F)  # about the body COM xipos
    xfrc = jnp.zeros((mx.nbody, 6), vl.dtype).at[b].set(
        jnp.concatenate([vec3.matvec(M, F), vec3.matvec(M, tau)], -1))
    hub = index.rotor_body[maps.body_rotor]
    h = vec3.tmatvec(M, d.xmat[hub][:, :, 2])  # each rotor's hub axis in its element bodies
    nr = index.n_rotors
    thrust = jax.ops.segment_sum(vec3.dot(F, h), maps.body_rotor, num_segments=nr)
    moment = vec3.dot(S + vec3.cross(vec3.tmatvec(M, x - d.xpos[hub]), F), h)  # about the hub
    aero_torque = -jnp.asarray(index.spin, vl.dtype) * jax.ops.segment_sum(
        moment, maps.body_rotor, num_segments=nr)
    return xfrc, dict(thrust=thrust, aero_torque=aero_torque, **diag)


def hover_loads(props: ElementProps, opts: AeroOptions, index: Index, omega: ArrayLike,
                height_ratio: ArrayLike, climb: float | jax.Array = 0.0,
                ) -> tuple[jax.Array, jax.Array, jax.Array, dict[str, jax.Array]]:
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
