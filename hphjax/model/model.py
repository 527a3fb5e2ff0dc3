"""Vehicle description -> MJCF (MjSpec) -> mujoco.MjModel -> mjx.Model, plus the static index.

Model structure (``blade = "rigid"``, the thesis's welded blades: one body per rotor):

    world
      carrier            free joint (none with ``carrier.fixed``: a test stand); carrier mass
                         and inertia; COM offset = design carrier_z
        rotor_i          hinge ``hub_i`` about its local +z (the rotor axis), motor ``drive_i``
          site e_i_b_j   one per blade element, at the element centre; frame
                         x = direction of travel of the element (leading edge),
                         z = rotor axis, y = z cross x

Hinged blades (``blade = "hinge"``, the thesis's "centre spring", appendix B.4):

        rotor_i          the hub: its own small mass (``hub_mass``), hinge ``hub_i``
          blade_i_b      at r = e R along blade b, axes (span, chord, normal) = the blade
                         frame (x = e_r, y = e_psi, z = rotor axis); hinge ``flap_i_b`` about
                         -y (positive flap = tip up) with stiffness K_beta and damping
            site e_i_b_j the element sites of that blade

Elastic blades (``blade = "elastic"``, appendix B.4: revolute spring-dampers between elements):

        rotor_i
          el_i_b_0       element 0, origin at its inboard edge r = x0 R, blade-frame axes;
                         joints flap_i_b_0 (-y), lag_i_b_0 (-spin z), feather_i_b_0 (spin x)
            el_i_b_1     origin dr further out along x, the next joints ...
              ...

A rotor mounted on another rotor's blade (``mount = "<rotor name>"``, a tip propeller) has
its hub body inside the body of that blade that holds r = mount_r R (the hub for a rigid
parent), its axis along the parent blade's direction of travel, so its thrust drives the
parent rotor; the parent's hub may then be undriven (``driven = false``).

Why rigid rotors are single bodies carrying element *sites*: a welded blade adds nothing to
the dynamics but costs MJX kinematics and COM work every step; one body per rotor keeps nbody
at 6 for the quadrotor. Sites give MuJoCo's own world position and frame of every element.
The force function (`hphjax.model.aero.forces`) never assumes rigidity: it reads each element's
body from the index (``el_body``), so hinged and elastic blades reuse it unchanged.

Mass properties of every rotor body (hub, blade or element body) are computed at build
(`hphjax.model.geometry.rotor_mass_properties`, with the element layout) from the element
masses and inertias (explicit ``inertial``; MuJoCo's geom inertia is off), and again
in JAX by `hphjax.model.design.apply` so that traced mass/inertia scalings update them exactly.
Undriven rotors keep a placeholder motor with gear 0 so that ``Index.actuator`` stays one
actuator per rotor; ``Index.driven`` says which ones act.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from hphjax.model._mjx import mjx
from hphjax.model.geometry import (
    _blade_bodies,
    _per_el,
    _rot_z,
    _rotor_elements,
    arm_direction,
    blade_element_mat,
    elastic_joint_stiffness,
    element_box_inertia,
    mount_pose,
    rotor_mass_properties,
)
from hphjax.model.rotations import euler_to_quat, quat_from_matrix
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import Rotor, Vehicle
from hphjax.vehicle.validation import validate


@dataclasses.dataclass(frozen=True)
class Index:
    """Static ids and per-element constants (numpy; changing them recompiles).

    Shapes: ``nr`` rotors, ``ne`` elements in all, ``nm`` bodies whose mass properties come
    from the elements (hubs, blades, element bodies), ``nj`` flap joints, ``nk`` blade
    joints with springs (flap, lag, feather), ``nt`` blade tips.
    """

    n_rotors: int
    carrier_body: int
    rotor_body: np.ndarray  # (nr,) body id of each hub (the body on the hinge with the motor)
    hub_qpos: np.ndarray  # (nr,) qpos address of each hub hinge
    hub_dof: np.ndarray  # (nr,) dof address of each hub hinge
    actuator: np.ndarray  # (nr,) actuator id of each drive (gear 0 where not driven)
    spin: np.ndarray  # (nr,) +1 / -1
    radius: np.ndarray  # (nr,) m
    n_blades: np.ndarray  # (nr,)
    arm_dir: np.ndarray  # (nr, 3) unit horizontal arm direction in the carrier frame
    base_pos: np.ndarray  # (nr, 3) hub positions in the parent frame (carrier or blade body)
    # per element
    el_body: np.ndarray  # (ne,) body the element belongs to
    el_site: np.ndarray  # (ne,) site id
    el_rotor: np.ndarray  # (ne,) rotor index
    el_r: np.ndarray  # (ne,) r/R of the element centre
    el_dr: np.ndarray  # (ne,) span of the element, m
    el_local_pos: np.ndarray  # (ne, 3) element centre in its body frame, m
    el_local_mat: np.ndarray  # (ne, 3, 3) element frame in its body frame (columns x, y, z)
    el_mass: np.ndarray  # (ne,) kg
    el_inertia: np.ndarray  # (ne, 3) principal inertia in the element frame, kg m^2
    hub_mass: np.ndarray  # (nr,) kg
    carrier_ipos: np.ndarray  # (3,) carrier COM in its frame
    # aero constants per element
    chord: np.ndarray  # (ne,) m
    pitch: np.ndarray  # (ne,) rad
    cl_alpha: np.ndarray  # (ne,) 1/rad
    cd0: np.ndarray  # (ne,)
    k: np.ndarray  # (ne,)
    cl_max: np.ndarray  # (ne,)
    cd90: np.ndarray  # (ne,)
    alpha0: np.ndarray | None = None  # (ne,) rad, zero-lift angle (airfoil.alpha0_deg); None: 0
    # blade models, powerplant and mounts (defaults = the rigid, all-driven, free-flying case)
    carrier_free: bool = True  # False: carrier welded to the world (test stand), nq has no
    #                            free joint; its pose is body_pos/body_quat of the carrier
    driven: np.ndarray | None = None  # (nr,) bool: the hub joint's motor acts
    rotor_parent: np.ndarray | None = None  # (nr,) rotor the hub is mounted on, -1: carrier
    rotor_quat0: np.ndarray | None = None  # (nr, 4) compiled hub orientation in its parent
    blade: tuple[str, ...] = ()  # (nr,) rigid | hinge | elastic
    mass_body: np.ndarray | None = None  # (nm,) bodies whose mass/inertia `design.apply` sets
    mass_body_hub: np.ndarray | None = None  # (nm,) hub mass (kg) carried by that body
    flap_qpos: np.ndarray | None = None  # (nj,) qpos address of every flap joint
    flap_dof: np.ndarray | None = None  # (nj,) dof address
    flap_rotor: np.ndarray | None = None  # (nj,) rotor index
    flap_blade: np.ndarray | None = None  # (nj,) blade index within the rotor
    flap_station: np.ndarray | None = None  # (nj,) joint number along the blade (hinge: 0)
    spring_jnt: np.ndarray | None = None  # (nk,) joint ids of the blade springs
    spring_rotor: np.ndarray | None = None  # (nk,) rotor index
    spring_stiffness: np.ndarray | None = None  # (nk,) described stiffness, N m/rad
    tip_body: np.ndarray | None = None  # (nt,) body carrying each blade tip (r = R)
    tip_local: np.ndarray | None = None  # (nt, 3) the tip point in that body's frame, m
    tip_rotor: np.ndarray | None = None  # (nt,) rotor index

    @property
    def n_elements(self) -> int:
        return len(self.el_body)

    def driven_mask(self) -> np.ndarray:
        """(nr,) bool: the rotors whose motor acts (all of them when ``driven`` is unset)."""
        if self.driven is None:
            return np.ones(self.n_rotors, bool)
        return np.asarray(self.driven, bool)


def build_spec(v: Vehicle) -> tuple[mujoco.MjSpec, dict]:
    """Build the MjSpec of a vehicle. Returns (spec, numpy element and body data for the index)."""
    v = validate(v)
    spec = mujoco.MjSpec()
    spec.modelname = v.name
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.option.timestep = v.sim.dt
    spec.option.gravity = [0.0, 0.0, -v.env.g]
    spec.option.integrator = (mujoco.mjtIntegrator.mjINT_EULER if v.sim.integrator == "euler"
                              else mujoco.mjtIntegrator.mjINT_RK4)
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    spec.stat.extent = 20.0
    spec.stat.center = [0.0, 0.0, 1.0]

    world = spec.worldbody
    world.add_light(pos=[0, 0, 40], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[30, 30, 0.1], rgba=[0.6, 0.7, 0.6, 1],
                   contype=0, conaffinity=0)

    mounts = [mount_pose(v, i) for i in range(v.n_rotors)]
    on_carrier = [i for i in range(v.n_rotors) if mounts[i][0] < 0]
    hub_pos = np.array([v.rotors[i].position for i in on_carrier], dtype=float)
    arm_len = float(np.mean(np.linalg.norm(hub_pos[:, :2], axis=1))) if len(on_carrier) else 0.0
    c = v.carrier
    if c.inertia is not None:
        c_inertia = list(c.inertia)
    else:
        L = max(arm_len, 1.0)
        c_inertia = [c.mass * L**2 / 6.0, c.mass * L**2 / 6.0, c.mass * L**2 / 3.0]
    ini = v.initial
    if c.fixed:
        quat = euler_to_quat(np.array([math.radians(ini.roll_deg), math.radians(ini.pitch_deg),
                                       math.radians(ini.yaw_deg)]))
        carrier = world.add_body(name="carrier", pos=[0, 0, ini.height], quat=quat.tolist())
        if abs(ini.height) > 1e-6:  # the stand's post (visual); MuJoCo: fromto > mjMINVAL
            world.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                           fromto=[0, 0, 0, 0, 0, ini.height], size=[0.08, 0, 0],
                           rgba=[0.4, 0.4, 0.4, 1], contype=0, conaffinity=0)
    else:
        carrier = world.add_body(name="carrier", pos=[0, 0, ini.height])
        carrier.add_freejoint(name="carrier_free")
    carrier.explicitinertial = True
    carrier.mass = c.mass
    carrier.ipos = [0.0, 0.0, c.com_z]
    carrier.inertia = c_inertia
    carrier.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.4, 0, 0],
                     pos=[0, 0, c.com_z], rgba=[0.9, 0.4, 0.1, 1], contype=0, conaffinity=0)

    bodies = {"carrier": carrier}
    per_rotor: dict[int, dict] = {}
    info = {"mass_groups": [], "flap": [], "springs": [], "tips": [], "mounts": mounts}
    order = on_carrier + [i for i in range(v.n_rotors) if mounts[i][0] >= 0]
    for i in order:
        r = v.rotors[i]
        _, pname, pos, quat = mounts[i]
        if pname == "carrier" and np.linalg.norm(pos[:2]) > 1e-6:  # MuJoCo: fromto > mjMINVAL
            carrier.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, 0, *pos],
                             size=[0.05, 0, 0], rgba=[0.3, 0.3, 0.3, 1], contype=0,
                             conaffinity=0)
        per_rotor[i] = _add_rotor(bodies[pname], bodies, i, r, pos, quat, info)
    for i, r in enumerate(v.rotors):
        spec.add_actuator(name=f"drive{i}", target=f"hub{i}",
                          trntype=mujoco.mjtTrn.mjTRN_JOINT,
                          gear=[1.0 if r.driven else 0.0, 0, 0, 0, 0, 0], ctrllimited=0)
    els = {k: [x for i in range(v.n_rotors) for x in per_rotor[i][k]] for k in per_rotor[0]}
    els.update(info)
    return spec, els


def _check_diagonal(itensor: np.ndarray, where: str) -> None:
    off = np.abs(itensor - np.diag(np.diag(itensor))).max()
    if off > 1e-9 * np.abs(itensor).max():
        raise ConfigError(f"{where}: inertia is not diagonal in the body frame (blades not "
                          "symmetric about the hub)")


def _set_inertial(body: mujoco.MjsBody, mass: float | np.ndarray, com: np.ndarray,
                  itensor: np.ndarray, where: str) -> None:
    _check_diagonal(itensor, where)
    body.explicitinertial = True
    body.mass = float(mass)
    body.ipos = np.asarray(com).tolist()
    body.inertia = np.diag(itensor).tolist()


def _add_rotor(parent: mujoco.MjsBody, bodies: dict, i: int, r: Rotor, pos: np.ndarray,
               quat: np.ndarray, info: dict) -> dict:
    """Add rotor ``i`` (hub, blades, element sites, blade joints) under ``parent``.

    Returns its per-element lists (element order: blade-major, root to tip).
    """
    n, nb, spin = r.n_elements, r.n_blades, r.spin
    name = f"rotor{i}"
    hub = parent.add_body(name=name, pos=np.asarray(pos).tolist(),
                          quat=np.asarray(quat).tolist())
    bodies[name] = hub
    hub.add_joint(name=f"hub{i}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    hub.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.15, 0.1, 0],
                 rgba=[0.2, 0.2, 0.8, 1], contype=0, conaffinity=0)
    epos, emat, er, dr = _rotor_elements(r, spin)  # hub frame
    ne = len(er)
    chord = np.tile(_per_el(r.chord, n), nb)
    mass = np.tile(_per_el(r.element_mass, n), nb)
    inertia = (np.tile(np.asarray(r.element_inertia, float), (ne, 1))
               if r.element_inertia is not None
               else element_box_inertia(mass, chord, np.full(ne, dr)))
    pitch = np.tile(np.radians(_per_el(r.pitch_deg, n)), nb)
    ms, js = mass * r.mass_scale, inertia * r.inertia_scale
    el_body = [name] * ne
    lpos, lmat = epos.copy(), emat.copy()
    site_parent = [hub] * ne
    blades = _blade_bodies(r, i)
    if r.blade == "rigid":
        m, com, itensor = rotor_mass_properties(r.hub_mass, ms, epos, emat, js)
        _set_inertial(hub, m, com, itensor, f"rotors[{i}]")
        info["mass_groups"].append((name, r.hub_mass))
        for b in range(nb):
            sl = slice(b * n, (b + 1) * n)
            root, tip = epos[sl][0], epos[sl][-1]
            half_span = float(np.linalg.norm(tip - root)) / 2 + 0.5 * dr
            hub.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, pos=(0.5 * (root + tip)).tolist(),
                         size=[float(np.mean(chord[sl])) / 2, half_span, 0.02],
                         quat=quat_from_matrix(emat[b * n]).tolist(),
                         rgba=[0.85, 0.85, 0.95, 0.8], contype=0, conaffinity=0)
            psi = 2.0 * math.pi * b / nb
            info["tips"].append((name, _rot_z(psi) @ np.array([r.radius, 0.0, 0.0]), i))
    else:
        bmat = blade_element_mat(spin)
        inboard = np.zeros(ne, bool)
        for b in range(nb):
            psi = 2.0 * math.pi * b / nb
            rz = _rot_z(psi)
            chain = blades[b]
            prev = hub
            for k, bb in enumerate(chain):
                if r.blade == "hinge":
                    bpos, bquat = rz @ np.array([bb.r0, 0.0, 0.0]), quat_from_matrix(rz)
                elif k == 0:
                    bpos, bquat = rz @ np.array([bb.r0, 0.0, 0.0]), quat_from_matrix(rz)
                else:
                    bpos, bquat = np.array([bb.r0 - chain[k - 1].r0, 0.0, 0.0]), np.array(
                        [1.0, 0.0, 0.0, 0.0])
                body = prev.add_body(name=bb.name, pos=bpos.tolist(), quat=bquat.tolist())
                bodies[bb.name] = body
                _add_blade_joints(body, r, i, b, k, info)
                prev = body
            for j in range(n):
                e = b * n + j
                rr = er[e] * r.radius
                if r.blade == "hinge":
                    if rr < chain[0].r0:
                        inboard[e] = True  # inboard of the hinge: stays on the hub
                        continue
                    bb = chain[0]
                else:
                    bb = chain[j]
                el_body[e] = bb.name
                site_parent[e] = bodies[bb.name]
                lpos[e] = np.array([rr - bb.r0, 0.0, 0.0])
                lmat[e] = bmat
            info["tips"].append((chain[-1].name, np.array([r.radius - chain[-1].r0, 0.0, 0.0]),
                                 i))
        sel = np.nonzero(inboard)[0]
        m, com, itensor = rotor_mass_properties(r.hub_mass, ms[sel], epos[sel], emat[sel],
                                                js[sel])
        _set_inertial(hub, m, com, itensor, f"rotors[{i}] hub")
        info["mass_groups"].append((name, r.hub_mass))
        for b in range(nb):
            for bb in blades[b]:
                sel = np.array([e for e in range(ne) if el_body[e] == bb.name], dtype=int)
                m, com, itensor = rotor_mass_properties(0.0, ms[sel], lpos[sel], lmat[sel],
                                                        js[sel])
                body = bodies[bb.name]
                _set_inertial(body, m, com, itensor, f"rotors[{i}] {bb.name}")
                info["mass_groups"].append((bb.name, 0.0))
                span = float(np.ptp(lpos[sel, 0])) + dr
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX,
                              pos=[float(lpos[sel, 0].mean()), 0.0, 0.0],
                              size=[span / 2, float(np.mean(chord[sel])) / 2, 0.02],
                              rgba=[0.85, 0.85, 0.95, 0.8], contype=0, conaffinity=0)
    for j in range(ne):
        site_parent[j].add_site(name=f"e{i}_{j // n}_{j % n}", pos=lpos[j].tolist(),
                                quat=quat_from_matrix(lmat[j]).tolist(), size=[0.05, 0, 0],
                                rgba=[1, 0.2, 0.2, 1])
    af = r.airfoil
    return {
        "rotor": [i] * ne, "r": list(er), "dr": [dr] * ne, "pos": list(lpos),
        "mat": list(lmat), "mass": list(mass), "inertia": list(inertia),
        "chord": list(chord), "pitch": list(pitch), "body": el_body,
        "cl_alpha": list(np.tile(_per_el(af.cl_alpha, n), nb)),
        "cd0": list(np.tile(_per_el(af.cd0, n), nb)),
        "k": list(np.tile(_per_el(af.k, n), nb)),
        "alpha0": list(np.radians(np.tile(_per_el(af.alpha0_deg, n), nb))),
        "cl_max": [af.cl_max] * ne, "cd90": [af.cd90] * ne,
    }


def _add_blade_joints(body: mujoco.MjsBody, r: Rotor, i: int, b: int, k: int, info: dict) -> None:
    """Spring-damper joints at the origin of blade body ``k`` of blade ``b`` of rotor ``i``."""
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    if r.blade == "hinge":
        jn = f"flap{i}_{b}"
        j = body.add_joint(name=jn, type=hinge, axis=[0, -1, 0])
        j.stiffness = [r.hinge.stiffness, 0.0, 0.0]
        j.damping = [r.hinge.damping, 0.0, 0.0]
        info["flap"].append((jn, i, b, 0))
        info["springs"].append((jn, i, r.hinge.stiffness))
        return
    el = r.elastic
    n = r.n_elements
    axes = {"flap": [0, -1, 0], "lag": [0, 0, -r.spin], "feather": [r.spin, 0, 0]}
    for dof in ("flap", "lag", "feather"):
        if not getattr(el, dof):
            continue
        kk = float(elastic_joint_stiffness(r, dof)[k])
        cc = float(_per_el(getattr(el, f"{dof}_damping"), n)[k])
        jn = f"{dof}{i}_{b}_{k}"
        j = body.add_joint(name=jn, type=hinge, axis=axes[dof])
        j.stiffness = [kk, 0.0, 0.0]
        j.damping = [cc, 0.0, 0.0]
        info["springs"].append((jn, i, kk))
        if dof == "flap":
            info["flap"].append((jn, i, b, k))


@dataclasses.dataclass(frozen=True)
class Built:
    """The products of `build`: MuJoCo model, MJX model, static index, the vehicle."""

    vehicle: Vehicle
    spec: mujoco.MjSpec
    mj_model: mujoco.MjModel
    mjx_model: mjx.Model
    index: Index


def compile_spec(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec.compile()``, MuJoCo's compiler errors as one-line `ConfigError`s.

    `validate` keeps masses, inertias and sizes in physical ranges, so this is a last guard
    (e.g. a body whose summed inertia MuJoCo still refuses).
    """
    try:
        return spec.compile()
    except ValueError as err:
        lines = [x.strip() for x in str(err).splitlines() if x.strip()]
        what = lines[0].removeprefix("Error:").strip() if lines else "compile error"
        where = next((x for x in lines[1:] if x.startswith("Element")), "")
        hint = {"rotor": "rotors[i] radius, chord, element_mass, element_inertia, hub_mass",
                "carrier": "carrier.mass, carrier.inertia"}
        body = where.split("'")[1] if where.count("'") >= 2 else ""
        fields = next((h for k, h in hint.items() if body.startswith(k)),
                      "masses and inertias")
        raise ConfigError(f"vehicle does not compile in MuJoCo ({what}"
                          f"{'; ' + where if where else ''}): check {fields}") from None


def build(v: Vehicle) -> Built:
    """Vehicle -> (MjSpec, MjModel, mjx.Model with impl='jax', Index)."""
    spec, els = build_spec(v)
    m = compile_spec(spec)
    ne = len(els["r"])

    def oid(kind: mujoco.mjtObj, name: str) -> int:
        k = mujoco.mj_name2id(m, kind, name)
        if k < 0:
            raise KeyError(f"{name} not in the compiled model")
        return k

    body_id = {}

    def bid(name: str) -> int:
        if name not in body_id:
            body_id[name] = oid(mujoco.mjtObj.mjOBJ_BODY, name)
        return body_id[name]

    site_ids = np.array([
        oid(mujoco.mjtObj.mjOBJ_SITE, f"e{i}_{j // r.n_elements}_{j % r.n_elements}")
        for i, r in enumerate(v.rotors) for j in range(r.n_blades * r.n_elements)])
    rotor_body = np.array([bid(f"rotor{i}") for i in range(v.n_rotors)])
    hub_jnt = np.array([oid(mujoco.mjtObj.mjOBJ_JOINT, f"hub{i}") for i in range(v.n_rotors)])
    act = np.array([oid(mujoco.mjtObj.mjOBJ_ACTUATOR, f"drive{i}") for i in range(v.n_rotors)])
    mounts = els["mounts"]
    hub_pos = np.array([mt[2] for mt in mounts], dtype=float)
    flap_j = np.array([oid(mujoco.mjtObj.mjOBJ_JOINT, f[0]) for f in els["flap"]], dtype=int)
    spring_j = np.array([oid(mujoco.mjtObj.mjOBJ_JOINT, f[0]) for f in els["springs"]],
                        dtype=int)
    el_body = site_ids * 0 + m.site_bodyid[site_ids]
    assert all(el_body[j] == bid(els["body"][j]) for j in range(ne))
    index = Index(
        n_rotors=v.n_rotors,
        carrier_body=bid("carrier"),
        rotor_body=rotor_body,
        hub_qpos=m.jnt_qposadr[hub_jnt].copy(),
        hub_dof=m.jnt_dofadr[hub_jnt].copy(),
        actuator=act,
        spin=np.array([r.spin for r in v.rotors], dtype=float),
        radius=np.array([r.radius for r in v.rotors], dtype=float),
        n_blades=np.array([r.n_blades for r in v.rotors], dtype=float),
        arm_dir=np.array([arm_direction(p) if mt[0] < 0 else np.array([1.0, 0.0, 0.0])
                          for p, mt in zip(hub_pos, mounts)]),
        base_pos=hub_pos,
        el_body=el_body,
        el_site=site_ids,
        el_rotor=np.array(els["rotor"], dtype=int),
        el_r=np.array(els["r"]),
        el_dr=np.array(els["dr"]),
        el_local_pos=np.array(els["pos"]).reshape(ne, 3),
        el_local_mat=np.array(els["mat"]).reshape(ne, 3, 3),
        el_mass=np.array(els["mass"]),
        el_inertia=np.array(els["inertia"]).reshape(ne, 3),
        hub_mass=np.array([r.hub_mass for r in v.rotors], dtype=float),
        carrier_ipos=np.array([0.0, 0.0, v.carrier.com_z]),
        chord=np.array(els["chord"]),
        pitch=np.array(els["pitch"]),
        cl_alpha=np.array(els["cl_alpha"]),
        cd0=np.array(els["cd0"]),
        k=np.array(els["k"]),
        cl_max=np.array(els["cl_max"]),
        cd90=np.array(els["cd90"]),
        alpha0=np.array(els["alpha0"]),
        carrier_free=not v.carrier.fixed,
        driven=np.array([r.driven for r in v.rotors], dtype=bool),
        rotor_parent=np.array([mt[0] for mt in mounts], dtype=int),
        rotor_quat0=m.body_quat[rotor_body].copy(),
        blade=tuple(r.blade for r in v.rotors),
        mass_body=np.array([bid(g[0]) for g in els["mass_groups"]], dtype=int),
        mass_body_hub=np.array([g[1] for g in els["mass_groups"]], dtype=float),
        flap_qpos=m.jnt_qposadr[flap_j].copy() if len(flap_j) else np.zeros(0, int),
        flap_dof=m.jnt_dofadr[flap_j].copy() if len(flap_j) else np.zeros(0, int),
        flap_rotor=np.array([f[1] for f in els["flap"]], dtype=int),
        flap_blade=np.array([f[2] for f in els["flap"]], dtype=int),
        flap_station=np.array([f[3] for f in els["flap"]], dtype=int),
        spring_jnt=spring_j,
        spring_rotor=np.array([f[1] for f in els["springs"]], dtype=int),
        spring_stiffness=np.array([f[2] for f in els["springs"]], dtype=float),
        tip_body=np.array([bid(t[0]) for t in els["tips"]], dtype=int),
        tip_local=np.array([t[1] for t in els["tips"]], dtype=float).reshape(-1, 3),
        tip_rotor=np.array([t[2] for t in els["tips"]], dtype=int),
    )
    mx = mjx.put_model(m, impl="jax")
    return Built(vehicle=v, spec=spec, mj_model=m, mjx_model=mx, index=index)


def to_xml(v: Vehicle) -> str:
    """MJCF text of the vehicle, loadable in MuJoCo's own viewer (``python -m mujoco.viewer``)."""
    spec, _ = build_spec(v)
    compile_spec(spec)
    return spec.to_xml()
