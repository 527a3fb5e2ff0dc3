"""The numpy loads of the plain-MuJoCo-C peers: a numpy BEMT into ``xfrc_applied``.

What a user writes instead of hphjax, on the same vehicle and the same force model:
`NumpyLoads` (build with `numpy_loads`) is a numpy port of the per-element BEMT
(`hphjax.model.aero.bemt.element_forces`, inflow models ``local``, ``tiploss``,
``momentum``, ``uniform``; analytic airfoil), the loads of
`hphjax.model.aero.forces.aero_loads` written the direct way, from MuJoCo's element site
frames (element velocities from ``cvel`` at ``site_xpos``, forces along the site axes,
torques about each body COM) where `aero_loads` maps per-body numbers through
`hphjax.model.aero.forces.ElementMaps`: the tests compare the two, the smooth penalty ground
(`hphjax.model.ground_contact.ground_loads`) and the PID speed loop
(`hphjax.model.powerplant.pid_torque`). Every function broadcasts over leading batch axes:
the same code serves one vehicle ((ne,) arrays) and a lockstep batch ((B, ne)).
`gather` reads the kinematics the loads take from one ``MjData`` or a list of them.

Not ported (a one-line ``ValueError``, `check_supported`): ``pitt_peters`` inflow, airfoil
tables, rider mode, the RK4 integrator (``mj_step2`` integrates with Euler only).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from hphjax.model.aero import ground

if TYPE_CHECKING:
    from collections.abc import Sequence

    from hphjax.model.aero.bemt import AeroOptions, ElementProps
    from hphjax.model.design import Design
    from hphjax.model.rollout import Simulator

# --------------------------------------------------------------------------- BEMT (numpy)


@dataclasses.dataclass(frozen=True)
class NpProps:
    """Per-element blade properties as numpy arrays, all (ne,) (see `ElementProps`)."""

    r: np.ndarray
    dr: np.ndarray
    chord: np.ndarray
    pitch: np.ndarray
    cl_alpha: np.ndarray
    cd0: np.ndarray
    k: np.ndarray
    cl_max: np.ndarray
    cd90: np.ndarray
    radius: np.ndarray
    n_blades: np.ndarray
    alpha0: np.ndarray  # rad, zero-lift angle


def np_props(props: ElementProps) -> NpProps:
    """`hphjax.model.aero.bemt.ElementProps` (JAX, unbatched) -> `NpProps` (float64 numpy)."""
    if props.table is not None:
        raise ValueError("bench peers: airfoil tables are not ported to numpy (analytic "
                         "airfoil only)")
    def arr(name: str) -> np.ndarray:
        x = getattr(props, name)
        return np.zeros_like(np.asarray(props.r, np.float64)) if x is None else np.asarray(
            x, dtype=np.float64)
    return NpProps(**{f.name: arr(f.name) for f in dataclasses.fields(NpProps)})


def ground_factor(z_over_r: np.ndarray, opts: AeroOptions) -> np.ndarray:
    """kG(z/R) of `hphjax.model.aero.ground.ground_factor` (its closed forms, evaluated in numpy:
    every model of the family, atlas | cheeseman_bennett (with ``ge_cb_floor``) | hayden |
    table | none); any shape."""
    return ground.ground_factor(np.asarray(z_over_r, dtype=np.float64), opts.ground_effect,
                                opts.ge_z_over_r or None, opts.ge_kg or None,
                                opts.ge_min_height_ratio, opts.ge_cb_floor, xp=np)


def _lambda_closed_form(sigma: np.ndarray, cla: np.ndarray, theta: np.ndarray, r: np.ndarray,
                        F: np.ndarray) -> np.ndarray:
    """eq. 2.50 / 2.53 (theta: the pitch from zero lift, theta - alpha0)."""
    a = sigma * cla
    arg = np.maximum(1.0 + 32.0 * F * theta * r / a, 0.0)
    return a / (16.0 * F) * (np.sqrt(arg) - 1.0)


def _prandtl_f(n_blades: np.ndarray, r: np.ndarray, lam: np.ndarray) -> np.ndarray:
    f = 0.5 * n_blades * (1.0 - r) / np.maximum(np.abs(lam), 1e-6)
    return (2.0 / np.pi) * np.arccos(np.clip(np.exp(-f), 0.0, 1.0 - 1e-12))


def section_forces(p: NpProps, theta: np.ndarray, UT: np.ndarray, UR: np.ndarray,
                   UP: np.ndarray, opts: AeroOptions) -> tuple[np.ndarray, np.ndarray]:
    """(Fx, Fz) in the element frame (..., ne), as `hphjax.model.aero.bemt.section_forces`."""
    U2 = UT * UT + UR * UR + UP * UP
    phi = np.arctan2(UP, UT)  # 0 at UT = UP = 0, as the JAX safe branch
    alpha = theta - phi
    still = (UT == 0.0) & (UP == 0.0)  # cos, sin phi as the direction of (UT, UP)
    u_ip = np.sqrt(np.where(still, 1.0, UT * UT + UP * UP))
    c, s = np.where(still, 1.0, UT / u_ip), np.where(still, 0.0, UP / u_ip)
    q = 0.5 * opts.rho * U2 * (p.chord * p.dr)
    a_zl = alpha - p.alpha0  # from zero lift (eq. 2.41)
    attached = (UT > 0.0) & (np.abs(a_zl) <= p.cl_max / p.cl_alpha)
    cl_att = p.cl_alpha * a_zl
    cd_att = p.cd0 + p.k * cl_att * cl_att
    cd_stall = p.cd0 + p.cd90 * (np.sin(theta) * c - np.cos(theta) * s) ** 2
    cl = np.where(attached, cl_att, 0.0)
    cd = np.where(attached, cd_att, cd_stall)
    L, D = q * cl, q * cd
    return -D * c - L * s, -D * s + L * c


def _root_momentum(B: np.ndarray, C: np.ndarray) -> np.ndarray:
    tiny = 1e-20
    pos = B > 0.0
    Bp = np.where(pos, B, 1.0)
    Sp = np.sqrt(np.maximum(Bp * Bp + C, 0.0) + tiny)
    up_pos = np.maximum(C, -Bp * Bp) / (Sp + Bp)
    up_neg = np.sqrt(np.maximum(B * B + C, 0.0) + tiny) - B
    return np.where(pos, up_pos, up_neg)


def element_forces(p: NpProps, UT: np.ndarray, UR: np.ndarray, Vn: np.ndarray,
                   omega_r: np.ndarray, z_over_r: np.ndarray, rotor_onehot: np.ndarray,
                   opts: AeroOptions) -> tuple[np.ndarray, np.ndarray]:
    """BEMT forces (Fx, Fz) (..., ne) N in element frames: `hphjax.model.aero.bemt.element_forces`.

    Args: UT, UR, Vn, omega_r, z_over_r (..., ne); rotor_onehot (ne, nr) float (the segment
    sums of the ``uniform`` model); opts the `AeroOptions`.
    """
    kg = ground_factor(z_over_r, opts)
    theta = p.pitch
    theta_zl = theta - p.alpha0  # the closed forms' pitch, from zero lift
    momentum = opts.ground_effect_mode == "momentum"
    if opts.inflow in ("local", "tiploss"):
        sigma = p.n_blades * p.chord / (np.pi * p.radius)
        ge = 1.0 / kg**2 if momentum else np.ones_like(kg)
        lam = _lambda_closed_form(sigma, p.cl_alpha, theta_zl, p.r, ge)
        if opts.inflow == "tiploss":
            for _ in range(opts.iterations):
                F = _prandtl_f(p.n_blades, p.r, lam)
                lam = _lambda_closed_form(sigma, p.cl_alpha, theta_zl, p.r, F * ge)
        lam = lam if momentum else kg * lam
        vi = lam * omega_r
    elif opts.inflow == "momentum":
        sigma = p.n_blades * p.chord / (np.pi * p.radius)
        a = sigma * p.cl_alpha
        om = np.maximum(omega_r, 0.0)
        ge = 1.0 / kg**2 if momentum else np.ones_like(kg)

        def up_of(F: np.ndarray) -> np.ndarray:
            b = a * om / (16.0 * F * ge)
            return _root_momentum(b - 0.5 * Vn, 2.0 * b * theta_zl * p.r * om)

        up = up_of(np.ones_like(Vn))
        if opts.momentum_tip_loss:
            for _ in range(opts.iterations):
                F = _prandtl_f(p.n_blades, p.r, up / np.maximum(om, 1e-6))
                up = up_of(np.maximum(F, 1e-6))
        vi = (up if momentum else Vn + kg * (up - Vn)) - Vn
    elif opts.inflow == "uniform":
        area = np.pi * p.radius**2
        a_rotor = np.max(rotor_onehot * area[:, None], axis=0)  # (nr,)
        kg_in = kg if momentum else np.ones_like(kg)

        def thrust(v_rotor: np.ndarray) -> np.ndarray:  # (..., nr) -> (..., nr)
            vi = kg_in * (v_rotor @ rotor_onehot.T)
            _, Fz = section_forces(p, theta, UT, UR, vi + Vn, opts)
            return Fz @ rotor_onehot

        def v_of(T: np.ndarray) -> np.ndarray:
            return np.sqrt(np.maximum(T, 1e-12) / (2.0 * opts.rho * a_rotor))

        v = v_of(thrust(np.zeros(UT.shape[:-1] + (rotor_onehot.shape[1],))))
        for _ in range(opts.iterations * 2):
            v = 0.5 * v + 0.5 * v_of(thrust(v))
        vi = kg * (v @ rotor_onehot.T)
    else:
        raise ValueError(f"bench peers: aero.inflow={opts.inflow!r} is not ported to numpy "
                         "(allowed local | tiploss | momentum | uniform)")
    return section_forces(p, theta, UT, UR, vi + Vn, opts)


def _softplus(x: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, x)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


# --------------------------------------------------------------------------- loads


@dataclasses.dataclass(frozen=True, eq=False)
class NumpyLoads:
    """The applied loads of `hphjax.model.rollout.Simulator.loads` in numpy, batch-broadcasting.

    Build with `numpy_loads`. ``__call__(kin, pid)`` takes the gathered kinematics (a dict
    of arrays with an optional leading batch axis B, see `gather`) and the PID state
    ``(integral, prev_error)`` (B, nr), and returns ``(xfrc (B, nbody, 6), ctrl (B, nu),
    new PID state)``.
    """

    props: NpProps
    opts: object  # AeroOptions
    sites: np.ndarray  # (ne,)
    el_body: np.ndarray  # (ne,)
    el_root: np.ndarray  # (ne,) root body of each element body
    el_spin: np.ndarray  # (ne,)
    onehot: np.ndarray  # (ne, nr)
    scatter_el: np.ndarray  # (nbody, ne)
    nbody: int
    nu: int
    ground_z: float
    hub_dof: np.ndarray
    actuator: np.ndarray
    spin: np.ndarray
    driven: np.ndarray
    gains: object  # PIDGains
    omega_cmd: np.ndarray  # (nr,)
    dt: float
    gc: object  # GroundContact
    g_bid: np.ndarray  # (nc,) body whose frame carries the point
    g_com: np.ndarray
    g_local: np.ndarray  # (nc, 3)
    g_root: np.ndarray
    g_body: np.ndarray  # (nc,)
    scatter_g: np.ndarray  # (nbody, nc)

    def aero(self, kin: dict) -> np.ndarray:
        """xfrc (..., nbody, 6) of the BEMT loads (`hphjax.model.aero.forces.aero_loads`)."""
        p = kin["site_xpos"][..., self.sites, :]  # (..., ne, 3)
        R = kin["site_xmat"][..., self.sites, :].reshape(p.shape[:-1] + (3, 3))
        cvel = kin["cvel"][..., self.el_body, :]
        w = cvel[..., :3]
        v = cvel[..., 3:] + np.cross(w, p - kin["subtree_com"][..., self.el_root, :])
        vl = np.einsum("...ji,...j->...i", R, v)
        axis = R[..., :, 2]
        omega_r = self.el_spin * np.sum(w * axis, axis=-1) * self.props.radius
        z_over_r = (p[..., 2] - self.ground_z) / self.props.radius
        Fx, Fz = element_forces(self.props, vl[..., 0], vl[..., 1], vl[..., 2], omega_r,
                                z_over_r, self.onehot, self.opts)
        F = R[..., :, 0] * Fx[..., None] + R[..., :, 2] * Fz[..., None]
        tau = np.cross(p - kin["xipos"][..., self.el_body, :], F)
        return np.concatenate([self.scatter_el @ F, self.scatter_el @ tau], axis=-1)

    def ground(self, kin: dict) -> np.ndarray:
        """xfrc (..., nbody, 6) of the smooth ground
        (`hphjax.model.ground_contact.ground_loads`)."""
        gc = self.gc
        xmat = kin["xmat"].reshape(kin["xmat"].shape[:-1] + (3, 3))
        pt = kin["xpos"][..., self.g_bid, :] + np.einsum(
            "...nij,nj->...ni", xmat[..., self.g_bid, :, :], self.g_local)
        pt = np.where(self.g_com[:, None], kin["xipos"][..., [gc.carrier_body], :], pt)
        cvel = kin["cvel"][..., self.g_body, :]
        v = cvel[..., 3:] + np.cross(cvel[..., :3], pt - kin["subtree_com"][..., self.g_root, :])
        depth = gc.ground_z - pt[..., 2]
        k, c, s = gc.stiffness, gc.damping, gc.smoothing
        x = depth / s
        spring = k * s * _softplus(x)
        deep_out = x < -30.0
        xs = np.where(deep_out, 0.0, x)
        ratio = np.where(deep_out, 1.0, _sigmoid(xs) / _softplus(xs))
        u = 1.0 + c * (-v[..., 2]) / (k * s) * ratio
        n = spring * 0.1 * _softplus(u / 0.1)
        vt = v * np.array([1.0, 1.0, 0.0])
        ve = gc.slip_velocity
        speed = np.sqrt(np.sum(vt * vt, axis=-1) + (1e-6 * ve) ** 2)
        f = -(gc.friction * n * np.tanh(speed / ve) / speed)[..., None] * vt
        f = f + n[..., None] * np.array([0.0, 0.0, 1.0])
        tau = np.cross(pt - kin["xipos"][..., self.g_body, :], f)
        return np.concatenate([self.scatter_g @ f, self.scatter_g @ tau], axis=-1)

    def pid(self, qvel: np.ndarray, state: tuple[np.ndarray, np.ndarray]
            ) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
        """Drive torque (..., nr) and new (integral, prev_error): `powerplant.pid_torque`."""
        g = self.gains
        integral0, prev = state
        omega = self.spin * qvel[..., self.hub_dof]
        e = self.omega_cmd - omega
        integral = integral0 + e * self.dt
        q = g.kp * e + g.ki * integral + g.kd * (e - prev) / self.dt
        if g.torque_limit is not None:
            sat = np.abs(q) > g.torque_limit
            integral = np.where(sat, integral0, integral)
            q = np.clip(q, -g.torque_limit, g.torque_limit)
        q = np.where(self.driven, q, 0.0)
        return q, (integral, e)

    def __call__(self, kin: dict, state: tuple[np.ndarray, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray]]:
        xfrc = self.aero(kin)
        if self.gc.enabled:
            xfrc = xfrc + self.ground(kin)
        q, state = self.pid(kin["qvel"], state)
        ctrl = np.zeros(q.shape[:-1] + (self.nu,))
        ctrl[..., self.actuator] = self.spin * q
        return xfrc, ctrl, state


KIN_FIELDS = ("site_xpos", "site_xmat", "cvel", "subtree_com", "xipos", "xpos", "xmat", "qvel")


def gather(datas: mujoco.MjData | Sequence[mujoco.MjData]) -> dict:
    """Kinematics of one `mujoco.MjData` (arrays as they are) or a list (stacked, (B, ...))."""
    if isinstance(datas, mujoco.MjData):
        return {k: getattr(datas, k) for k in KIN_FIELDS}
    return {k: np.stack([getattr(d, k) for d in datas]) for k in KIN_FIELDS}


def check_supported(sim: Simulator) -> None:
    """`ValueError` (one line) for what the numpy peers do not model."""
    v = sim.vehicle
    if sim.pilot is not None:
        raise ValueError("bench peers: powerplant.mode='rider' is not ported to numpy")
    if v.sim.integrator != "euler":
        raise ValueError("bench peers: sim.integrator='rk4' has no mj_step2 counterpart")
    if sim.opts.inflow == "pitt_peters":
        raise ValueError("bench peers: aero.inflow='pitt_peters' is not ported to numpy")


def numpy_loads(sim: Simulator, design: Design | None = None) -> NumpyLoads:
    """The numpy loads of a `hphjax.model.rollout.Simulator` at a design (default the vehicle's).

    The element properties (static geometry, pitch) are evaluated once by the JAX
    `Simulator.model`; everything computed per step is numpy.
    """
    check_supported(sim)
    design = sim.default_design() if design is None else design
    mx, props = sim.model(design)
    idx = sim.index
    m = sim.built.mj_model
    p = np_props(props)
    ne, nr = len(idx.el_site), idx.n_rotors
    onehot = np.zeros((ne, nr))
    onehot[np.arange(ne), idx.el_rotor] = 1.0
    sc = np.zeros((m.nbody, ne))
    sc[idx.el_body, np.arange(ne)] = 1.0
    gc = sim.ground
    ref = np.asarray(gc.ref_body)
    g_body = np.asarray(gc.force_body)
    scg = np.zeros((m.nbody, len(ref)))
    scg[g_body, np.arange(len(ref))] = 1.0
    return NumpyLoads(
        props=p, opts=sim.opts, sites=np.asarray(idx.el_site), el_body=np.asarray(idx.el_body),
        el_root=np.asarray(m.body_rootid)[idx.el_body],
        el_spin=np.asarray(idx.spin, float)[idx.el_rotor], onehot=onehot, scatter_el=sc,
        nbody=m.nbody, nu=m.nu, ground_z=float(sim.vehicle.env.ground_z),
        hub_dof=np.asarray(idx.hub_dof), actuator=np.asarray(idx.actuator),
        spin=np.asarray(idx.spin, float), driven=idx.driven_mask(), gains=sim.gains,
        omega_cmd=np.asarray(design.omega_cmd, float), dt=float(sim.dt), gc=gc,
        g_bid=np.where(ref < 0, gc.carrier_body, ref),
        g_com=ref < 0, g_local=np.asarray(gc.local, float),
        g_root=np.asarray(m.body_rootid)[g_body], g_body=g_body, scatter_g=scg)

