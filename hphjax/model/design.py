"""Design parameters: the traced values a sweep or a gradient varies.

`Design` is a pytree of jax arrays (the only thing `vmap` and `grad` touch). `apply` writes it
into the `mjx.Model` fields and the per-element aero inputs inside jit, so one compiled
rollout serves a whole grid. Structure (rotor count, elements per blade, ...) stays in the
static `hphjax.model.model.Index`; changing it rebuilds the model.

Note on derived model constants: MJX has no ``mj_setConst``; the fields MuJoCo derives at
compile time from masses and poses (``body_invweight0``, ``dof_invweight0``, ``dof_M0``,
``stat``) are only used by constraints and contacts, which the flight model does not use (the
smooth ground force of this package is computed in JAX and does not read them either), and
`put_model` sets them to fixed values.
``body_subtreemass`` is used by MJX's ``subtree_vel`` only; `apply` updates it anyway.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import numpy.typing as npt
from jax.typing import DTypeLike

from hphjax.model import rider as rider_lib
from hphjax.model._mjx import mjx
from hphjax.model.geometry import mount_pose, rotor_mass_properties
from hphjax.model.model import Index
from hphjax.model.rotations import axis_angle_quat, euler_to_quat
from hphjax.vehicle.derived import rotor_rpm
from hphjax.vehicle.schema import Vehicle
from hphjax.vehicle.units import rpm_to_rad_s


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Design:
    """Traced design values (SI, radians). Shapes: nr = number of rotors.

    Attributes:
      dihedral: (nr,) rad, disc tilt about the axis normal to the arm, + = outer edge up
        (carrier-mounted rotors; unused for a rotor mounted on a blade).
      rotor_pos: (nr, 3) m, hub positions in the carrier frame (for a rotor mounted on a
        blade: in the frame of the blade body that carries it).
      carrier_z: () m, carrier COM height relative to the hub plane.
      pitch_scale: (nr,) multiplies every element pitch of a rotor (collective).
      mass_scale: (nr,) multiplies every element mass of a rotor.
      inertia_scale: (nr,) multiplies every element's own inertia of a rotor.
      omega_cmd: (nr,) rad/s commanded rotor speed (undriven rotors: nominal, unused).
      height: () m, initial hub-plane height above ground (a fixed carrier: the stand's
        height, written into the carrier's body_pos).
      attitude: (3,) rad, initial roll, pitch, yaw (z-y-x Euler angles) (a fixed carrier:
        the stand's attitude).
      velocity: (3,) m/s, initial carrier velocity in the world frame (unused if fixed).
      rates: (3,) rad/s, initial body rates (p, q, r) in the carrier frame (unused if fixed).
      omega0: (nr,) rad/s initial rotor speeds (None: 0, from rest).
      stiffness_scale: (nr,) multiplies the stiffness of every blade spring of a rotor
        (hinge K_beta, elastic joints; None: 1).
      rider: `hphjax.model.rider.RiderParams`, the rider, drivetrain and pilot values of
        ``powerplant.mode = "rider"`` (None: the PID speed drive, the thesis mode).
    """

    dihedral: jax.Array
    rotor_pos: jax.Array
    carrier_z: jax.Array
    pitch_scale: jax.Array
    mass_scale: jax.Array
    inertia_scale: jax.Array
    omega_cmd: jax.Array
    height: jax.Array
    attitude: jax.Array
    velocity: jax.Array
    rates: jax.Array
    omega0: jax.Array | None = None
    stiffness_scale: jax.Array | None = None
    pid_integral0: jax.Array | None = None
    rider: typing.Any = None  # hphjax.model.rider.RiderParams | None

    def replace(self, **kw: typing.Any) -> Design:
        return dataclasses.replace(self, **kw)


def default(v: Vehicle, dtype: DTypeLike | None = None) -> Design:
    """The design values written in the vehicle description."""
    def f(x: npt.ArrayLike) -> jax.Array:
        return (jnp.asarray(np.asarray(x, dtype=float), dtype=dtype))
    ini = v.initial
    omega = [rpm_to_rad_s(rotor_rpm(v, i)) for i in range(v.n_rotors)]
    return Design(
        dihedral=f([math.radians(r.dihedral_deg) for r in v.rotors]),
        rotor_pos=f([mount_pose(v, i)[2] for i in range(v.n_rotors)]),
        carrier_z=f(v.carrier.com_z),
        pitch_scale=f([r.pitch_scale for r in v.rotors]),
        mass_scale=f([r.mass_scale for r in v.rotors]),
        inertia_scale=f([r.inertia_scale for r in v.rotors]),
        omega_cmd=f(omega),
        height=f(ini.height),
        attitude=f([math.radians(ini.roll_deg), math.radians(ini.pitch_deg),
                    math.radians(ini.yaw_deg)]),
        velocity=f(ini.velocity),
        rates=f(ini.rates),
        omega0=f([ini.rotor_speed_fraction * w for w in omega]),
        stiffness_scale=f([1.0] * v.n_rotors),
        rider=_rider_default(v, dtype),
    )


def _rider_default(v: Vehicle, dtype: DTypeLike | None) -> rider_lib.RiderParams | None:
    if v.powerplant.mode != "rider":
        return None
    return rider_lib.default_params(v, dtype)


def apply(mx: mjx.Model, index: Index, design: Design) -> mjx.Model:
    """Write the design into the model: hub poses, mass properties, carrier COM and pose,
    blade spring stiffness.

    Mass properties are recomputed for every body in ``index.mass_body`` (a rigid rotor's
    hub with all its elements; the hub, blade and element bodies of hinged/elastic blades)
    from the element masses times ``mass_scale`` and the element inertias times
    ``inertia_scale`` of the element's rotor; ``body_subtreemass`` is re-summed over the
    tree. Rotors mounted on a blade keep their compiled orientation (no dihedral).
    """
    dt = mx.body_pos.dtype
    arm = jnp.asarray(index.arm_dir, dt)
    axis = jnp.cross(arm, jnp.array([0.0, 0.0, 1.0], arm.dtype))
    axis = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
    quat = axis_angle_quat(axis, design.dihedral)
    rb = index.rotor_body
    parent = (np.full(index.n_rotors, -1) if index.rotor_parent is None
              else np.asarray(index.rotor_parent))
    if np.any(parent >= 0):
        quat = jnp.where(jnp.asarray(parent >= 0)[:, None],
                         jnp.asarray(index.rotor_quat0, dt), quat)
    body_pos = mx.body_pos.at[rb].set(design.rotor_pos)
    body_quat = mx.body_quat.at[rb].set(quat)
    if index.mass_body is None:  # an Index built before blade models: rigid rotors only
        groups = [(int(b), float(index.hub_mass[i])) for i, b in enumerate(rb)]
    else:
        assert index.mass_body_hub is not None, "an Index with mass_body has mass_body_hub"
        groups = [(int(b), float(h)) for b, h in zip(index.mass_body, index.mass_body_hub)]
    ids, masses, ipos, inertia = [], [], [], []
    for b, hub_mass in groups:
        sel = np.nonzero(index.el_body == b)[0]
        rot = index.el_rotor[sel]
        m, com, itensor = rotor_mass_properties(
            jnp.asarray(hub_mass),
            jnp.asarray(index.el_mass[sel]) * design.mass_scale[rot],
            jnp.asarray(index.el_local_pos[sel]), jnp.asarray(index.el_local_mat[sel]),
            jnp.asarray(index.el_inertia[sel]) * design.inertia_scale[rot][:, None])
        ids.append(b)
        masses.append(m)
        ipos.append(com)
        inertia.append(jnp.diagonal(itensor))
    bids = np.asarray(ids)
    body_mass = mx.body_mass.at[bids].set(jnp.stack(masses))
    body_ipos = mx.body_ipos.at[bids].set(jnp.stack(ipos))
    body_inertia = mx.body_inertia.at[bids].set(jnp.stack(inertia))
    c = index.carrier_body
    body_ipos = body_ipos.at[c, 2].set(design.carrier_z)
    if not index.carrier_free:
        zero = 0.0 * design.height
        body_pos = body_pos.at[c].set(jnp.stack([zero, zero, design.height]))
        body_quat = body_quat.at[c].set(euler_to_quat(design.attitude))
    subtree = jnp.asarray(_subtree_matrix(np.asarray(mx.body_parentid)), dt) @ body_mass
    out = dict(body_pos=body_pos, body_quat=body_quat, body_mass=body_mass,
               body_ipos=body_ipos, body_inertia=body_inertia, body_subtreemass=subtree)
    if design.stiffness_scale is not None and index.spring_jnt is not None \
            and len(index.spring_jnt):
        k = jnp.asarray(index.spring_stiffness, dt) * design.stiffness_scale[index.spring_rotor]
        out["jnt_stiffness"] = mx.jnt_stiffness.at[index.spring_jnt].set(k)
    return mx.replace(**out)


def put_model(m: mujoco.MjModel, index: Index, device: jax.Device | None = None) -> mjx.Model:
    """The MJX model a simulator's programs read: ``m`` on ``device`` with every value that
    depends only on the design set to a fixed one, so that vehicles which differ only in
    design values (a dihedral, a carrier height, element mass or inertia scales, the
    initial height) compile to the same program and share the compilation cache.

    The fixed values are never read: `apply` writes the hub poses, the mass properties of
    ``index.mass_body``, the carrier COM height and the subtree masses before any use, and
    `initial_qpos_qvel` writes a free carrier's position and orientation (MuJoCo's
    kinematics take a free body's pose from ``qpos``, not from ``body_pos``/``body_quat`` or
    ``qpos0``; its spring reference ``qpos_spring`` is multiplied by its zero stiffness).
    ``actuator_acc0`` is read by muscle actuators only; it is fixed where no actuator is a
    muscle. The MuJoCo C model ``m`` itself is left as compiled.
    """
    mc = copy.copy(m)
    one = np.array([1.0, 0.0, 0.0, 0.0])
    rb = np.asarray(index.rotor_body)
    mc.body_pos[rb] = 0.0
    mc.body_quat[rb] = one
    bids = rb if index.mass_body is None else np.asarray(index.mass_body)
    mc.body_mass[bids] = 1.0
    mc.body_ipos[bids] = 0.0
    mc.body_inertia[bids] = 1.0
    mc.body_subtreemass[:] = 0.0
    c = index.carrier_body
    mc.body_ipos[c, 2] = 0.0
    mc.body_pos[c] = 0.0
    mc.body_quat[c] = one
    free = np.nonzero(mc.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]
    if index.carrier_free and len(free) == 1 and mc.jnt_stiffness[free[0]] == 0.0:
        a = int(mc.jnt_qposadr[free[0]])
        mc.qpos0[a:a + 7] = np.concatenate([np.zeros(3), one])
        mc.qpos_spring[a:a + 7] = mc.qpos0[a:a + 7]
    muscle = (np.any(mc.actuator_gaintype == mujoco.mjtGain.mjGAIN_MUSCLE)
              or np.any(mc.actuator_biastype == mujoco.mjtBias.mjBIAS_MUSCLE))
    if not muscle:
        mc.actuator_acc0[:] = 1.0
    # what mj_setConst derives from the hub poses and masses at qpos0 and the flight model
    # never reads: the inertias and sizes behind the constraint solver's scales (MJX reads
    # none of dof_M0 and stat), the inverse weights of constraint rows (where there are
    # none), the visual geoms' offsets and the lights (drawing uses the C model)
    mc.dof_M0[:] = 1.0
    mc.stat.meaninertia = mc.stat.meanmass = mc.stat.meansize = 1.0
    mc.geom_pos[(mc.geom_contype == 0) & (mc.geom_conaffinity == 0)] = 0.0
    mc.light_pos0[:] = mc.light_poscom0[:] = 0.0
    if _constraint_free(mc):
        mc.body_invweight0[:] = 1.0
        mc.dof_invweight0[:] = 1.0
    return mjx.put_model(mc, device=device, impl="jax")


def _constraint_free(m: mujoco.MjModel) -> bool:
    """True when MuJoCo makes no constraint rows for ``m``: contacts disabled (the flight
    model's ground force is this package's own), no equality, no joint or tendon limits, no
    friction loss."""
    no_contact = bool(m.opt.disableflags & (int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
                                            | int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)))
    return (no_contact and m.neq == 0 and not np.any(m.jnt_limited)
            and not np.any(m.dof_frictionloss > 0) and not np.any(m.tendon_limited)
            and not np.any(m.tendon_frictionloss > 0))


def _subtree_matrix(parent: np.ndarray) -> np.ndarray:
    """(nbody, nbody) 0/1 matrix A with A[a, b] = 1 if a is b or an ancestor of b."""
    n = len(parent)
    A = np.eye(n)
    for b in range(1, n):
        a = parent[b]
        while True:
            A[a, b] = 1.0
            if a == 0:
                break
            a = parent[a]
    return A


def element_pitch(index: Index, design: Design) -> jax.Array:
    """Per-element pitch (ne,) rad with each rotor's collective scaling."""
    return jnp.asarray(index.pitch) * design.pitch_scale[index.el_rotor]


def initial_qpos_qvel(mx: mjx.Model, index: Index, design: Design) -> tuple[jax.Array, jax.Array]:
    """Initial generalized state (nq,), (nv,): carrier at the design height and attitude (a
    free carrier; a fixed one is posed by `apply`), every blade joint at its spring
    reference, hubs at rest or at ``design.omega0``."""
    qpos = mx.qpos0.astype(design.height.dtype)
    qvel = jnp.zeros(mx.nv, design.height.dtype)
    if index.carrier_free:
        qpos = qpos.at[:3].set(jnp.stack([0.0 * design.height, 0.0 * design.height,
                                          design.height]))
        qpos = qpos.at[3:7].set(euler_to_quat(design.attitude))
        qvel = qvel.at[:3].set(design.velocity).at[3:6].set(design.rates)
    if design.omega0 is not None:
        spin = jnp.asarray(index.spin, qvel.dtype)
        qvel = qvel.at[index.hub_dof].set(spin * design.omega0.astype(qvel.dtype))
    return qpos, qvel
