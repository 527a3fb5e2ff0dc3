"""Rotor and blade geometry from the vehicle description alone (numpy): the blade elements'
positions and frames, element and body mass properties (also on jax arrays, for
`hphjax.model.design.apply`), the joint springs of elastic blades, the bodies that carry each
blade and where each hub is mounted. `hphjax.model.model` builds the MJCF from these.
"""

from __future__ import annotations

import dataclasses
import math
from typing import overload

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.model.rotations import axis_angle_quat, quat_from_matrix
from hphjax.vehicle.derived import rotor_parent
from hphjax.vehicle.schema import Rotor, Scalars, Vehicle


def _per_el(value: Scalars, n: int) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(value, dtype=float))
    return np.broadcast_to(arr, (n,)).copy() if arr.size == 1 else arr.copy()


def arm_direction(pos: np.ndarray) -> np.ndarray:
    """Unit horizontal direction from the carrier axis to a hub; +x for a hub on the axis."""
    h = np.array([pos[0], pos[1], 0.0])
    n = np.linalg.norm(h)
    return h / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])


def dihedral_quat_np(arm: np.ndarray, dihedral: float) -> np.ndarray:
    """Hub orientation for a dihedral angle (rad): rotation about arm x z (outer edge up)."""
    axis = np.cross(arm, [0.0, 0.0, 1.0])
    axis = axis / np.linalg.norm(axis)
    return axis_angle_quat(axis, dihedral)


def element_box_inertia(mass: np.ndarray, chord: np.ndarray, span: np.ndarray) -> np.ndarray:
    """Principal inertia (chordwise, spanwise, normal axes) of a box c x dr x 0.12 c, (ne, 3)."""
    t = 0.12 * chord
    return np.stack([mass * (span**2 + t**2) / 12.0, mass * (chord**2 + t**2) / 12.0,
                     mass * (chord**2 + span**2) / 12.0], axis=-1)


@overload
def rotor_mass_properties(hub_mass: float, el_mass: np.ndarray, el_pos: np.ndarray,
                          el_mat: np.ndarray, el_inertia: np.ndarray,
                          ) -> tuple[float, np.ndarray, np.ndarray]: ...


@overload
def rotor_mass_properties(hub_mass: float | jax.Array, el_mass: jax.Array,
                          el_pos: jax.Array | np.ndarray, el_mat: jax.Array | np.ndarray,
                          el_inertia: jax.Array | np.ndarray,
                          ) -> tuple[jax.Array, jax.Array, jax.Array]: ...


def rotor_mass_properties(hub_mass: float | jax.Array, el_mass: jax.Array | np.ndarray,
                          el_pos: jax.Array | np.ndarray, el_mat: jax.Array | np.ndarray,
                          el_inertia: jax.Array | np.ndarray,
                          ) -> tuple[float | jax.Array | np.ndarray, jax.Array | np.ndarray,
                                     jax.Array | np.ndarray]:
    """Body mass, COM and inertia about the COM in the body frame (numpy or jax.numpy).

    Used for every body that carries elements or a hub: a rigid rotor (hub + all elements),
    a hub of hinged/elastic blades (hub only), a blade or element body (``hub_mass = 0``).

    Args:
      hub_mass: () kg. el_mass: (n,) kg. el_pos: (n, 3) m. el_mat: (n, 3, 3) element frames.
      el_inertia: (n, 3) principal element inertia in the element frame.
    Returns:
      mass (), com (3,), inertia tensor (3, 3) about the COM.
    """
    xp = np if isinstance(el_mass, np.ndarray) else jnp
    mass = hub_mass + el_mass.sum()
    com = (el_mass[:, None] * el_pos).sum(0) / mass
    d = el_pos - com
    own = xp.einsum("nij,nj,nkj->ik", el_mat, el_inertia, el_mat)
    pa = (el_mass[:, None, None] * ((d * d).sum(-1)[:, None, None] * xp.eye(3)
                                    - d[:, :, None] * d[:, None, :])).sum(0)
    hub = hub_mass * xp.eye(3) * 1e-3  # a small disc of 0.5 kg: negligible, kept positive
    return mass, com, own + pa + hub


def _rotor_elements(r: Rotor, spin: int,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Element centres (hub frame), frames, r/R, span, for all blades of rotor ``r``."""
    n, nb, radius = r.n_elements, r.n_blades, r.radius
    x0 = r.root_cutout
    dr_frac = (1.0 - x0) / n
    r_frac = x0 + (np.arange(n) + 0.5) * dr_frac
    pos, mats, rr = [], [], []
    for b in range(nb):
        psi = 2.0 * math.pi * b / nb
        e_r = np.array([math.cos(psi), math.sin(psi), 0.0])
        e_psi = np.array([-math.sin(psi), math.cos(psi), 0.0])
        x = spin * e_psi
        z = np.array([0.0, 0.0, 1.0])
        y = np.cross(z, x)
        mat = np.stack([x, y, z], axis=1)
        for j in range(n):
            pos.append(e_r * r_frac[j] * radius)
            mats.append(mat)
            rr.append(r_frac[j])
    return np.array(pos), np.array(mats), np.array(rr), dr_frac * radius


def _rot_z(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def blade_element_mat(spin: int) -> np.ndarray:
    """Element frame in blade axes (x = span, y = e_psi, z = rotor axis), (3, 3) columns.

    x_el = spin e_psi (direction of travel), z_el = rotor axis, y_el = z x x = -spin span.
    """
    x = np.array([0.0, float(spin), 0.0])
    z = np.array([0.0, 0.0, 1.0])
    return np.stack([x, np.cross(z, x), z], axis=1)


def elastic_joint_stiffness(r: Rotor, dof: str) -> np.ndarray:
    """Spring of each of the N joints of one elastic blade for ``dof``, N m/rad, (N,).

    Given per joint (``elastic.<dof>_stiffness``), or lumped from the per-element section
    stiffness (EI for flap/lag, GJ for feather) of a discretised Euler-Bernoulli beam
    (Hencky bar chain): joint j between element centres j-1 and j holds the compliance of the
    two half bays, 1/k_j = dr/(2 EI_{j-1}) + dr/(2 EI_j) (k = EI/dr for a uniform beam);
    the root joint holds half a bay, k_0 = 2 EI_0 / dr.
    """
    n = r.n_elements
    el = r.elastic
    given = getattr(el, f"{dof}_stiffness")
    if given is not None:
        return _per_el(given, n)
    prof = {"flap": el.ei_flap, "lag": el.ei_lag, "feather": el.gj}[dof]
    assert prof is not None, f"elastic.{dof}: a joint or a section stiffness (validated)"
    ei = _per_el(prof, n)
    dr = (1.0 - r.root_cutout) * r.radius / n
    half = dr / (2.0 * ei)  # compliance of half an element bay, rad/(N m)
    comp = half.copy()
    comp[1:] += half[:-1]
    return 1.0 / comp


@dataclasses.dataclass(frozen=True)
class _BladeBody:
    """A body that carries (part of) a blade: name, radial origin (m), axes in blade axes."""

    name: str
    r0: float  # distance of the body origin from the rotor axis, m
    to_body: np.ndarray  # (3, 3) blade-axes vector -> body-frame vector (rigid hub: R_z(psi))


def _blade_bodies(r: Rotor, i: int) -> list[list[_BladeBody]]:
    """Per blade, the bodies that carry it, inboard to outboard (from the config alone)."""
    nb = r.n_blades
    out = []
    for b in range(nb):
        psi = 2.0 * math.pi * b / nb
        if r.blade == "rigid":
            out.append([_BladeBody(f"rotor{i}", 0.0, _rot_z(psi))])
        elif r.blade == "hinge":
            out.append([_BladeBody(f"blade{i}_{b}", r.hinge.offset * r.radius, np.eye(3))])
        else:
            dr = (1.0 - r.root_cutout) * r.radius / r.n_elements
            out.append([_BladeBody(f"el{i}_{b}_{j}", r.root_cutout * r.radius + j * dr,
                                   np.eye(3)) for j in range(r.n_elements)])
    return out


def mount_pose(v: Vehicle, i: int) -> tuple[int, str, np.ndarray, np.ndarray]:
    """Where rotor ``i``'s hub sits: (parent rotor or -1, parent body name, pos (3,), quat (4,)).

    Carrier-mounted: ``position`` in the carrier frame and the dihedral orientation. Mounted
    on a blade: at r = mount_r R_parent on blade ``mount_blade``, in the frame of the body
    that holds that radius; hub axes x = the parent blade's span, z = its direction of travel
    (spin_parent e_psi), y = z x x.
    """
    r = v.rotors[i]
    k = rotor_parent(v, i)
    if k < 0:
        pos = np.asarray(r.position, dtype=float)
        quat = dihedral_quat_np(arm_direction(pos), math.radians(r.dihedral_deg))
        return -1, "carrier", pos, quat
    parent = v.rotors[k]
    bodies = _blade_bodies(parent, k)[r.mount_blade]
    rm = r.mount_r * parent.radius
    body = ([bb for bb in bodies if bb.r0 <= rm + 1e-12] or bodies[:1])[-1]
    z = np.array([0.0, float(parent.spin), 0.0])
    x = np.array([1.0, 0.0, 0.0])
    mat_blade = np.stack([x, np.cross(z, x), z], axis=1)  # hub axes in blade axes
    pos = body.to_body @ np.array([rm - body.r0, 0.0, 0.0])
    quat = quat_from_matrix(body.to_body @ mat_blade)
    return k, body.name, pos, quat
