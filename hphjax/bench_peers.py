"""The plain-MuJoCo-C peers of the MJX rollout: a numpy BEMT into ``xfrc_applied``.

What a user writes instead of hphjax, on the same vehicle and the same force model:

* `NumpyLoads`: a numpy port of the per-element BEMT (`hphjax.model.aero.bemt.element_forces`,
  inflow models ``local``, ``tiploss``, ``momentum``, ``uniform``; analytic airfoil), the
  loads of `hphjax.model.aero.forces.aero_loads` written the direct way, from MuJoCo's element
  site frames (element velocities from ``cvel`` at ``site_xpos``, forces along the site
  axes, torques about each body COM) where `aero_loads` maps per-body numbers through
  `hphjax.model.aero.forces.ElementMaps`: the tests compare the two, the smooth penalty ground
  (`hphjax.model.ground_contact.ground_loads`) and the PID speed loop
  (`hphjax.model.powerplant.pid_torque`). Every function broadcasts over leading batch axes:
  the same code serves one vehicle ((ne,) arrays) and a lockstep batch ((B, ne)).
* `naive_rollout`: one `mujoco.MjData`, a Python loop of ``mj_step1`` -> numpy loads ->
  ``xfrc_applied`` / ``ctrl`` -> ``mj_step2`` (the staged step of
  `hphjax.model.rollout.Simulator.step`: forces from the current positions and velocities).
* `lockstep_rollout`: B ``MjData`` stepped in lockstep, ONE vectorised numpy loads call
  per step for the whole batch (gather the kinematics of every vehicle, one call, scatter).
* `numba_lockstep_rollout`: the same lockstep with the whole loop compiled by numba (the
  optional ``bench`` extra): ``mj_step1`` / ``mj_step2`` of MuJoCo C called through
  ``ctypes`` in a ``prange`` over the vehicles, the loads (`NumbaLoads`: the numpy port's
  formulas per element, inflow ``local`` / ``tiploss`` / ``momentum``) in a ``prange`` over
  every (vehicle, element) pair, read from and written to the ``MjData`` arrays in place.
* `bare_rollout`: ``mujoco.rollout`` (multi-threaded C) of the same model with zero
  applied loads: not a peer (open loop, no aero: the BEMT feedback cannot be expressed in
  it) but the ceiling of plain-C stepping of this model.

Not ported (a one-line ``ValueError``): ``pitt_peters`` inflow, airfoil tables, rider mode,
the RK4 integrator (``mj_step2`` integrates with Euler only).
"""

from __future__ import annotations

import dataclasses
import math
import time

import mujoco
import numpy as np

from hphjax.model.aero import ground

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


def np_props(props) -> NpProps:
    """`hphjax.model.aero.bemt.ElementProps` (JAX, unbatched) -> `NpProps` (float64 numpy)."""
    if props.table is not None:
        raise ValueError("bench peers: airfoil tables are not ported to numpy (analytic "
                         "airfoil only)")
    def arr(name: str) -> np.ndarray:
        x = getattr(props, name)
        return np.zeros_like(np.asarray(props.r, np.float64)) if x is None else np.asarray(
            x, dtype=np.float64)
    return NpProps(**{f.name: arr(f.name) for f in dataclasses.fields(NpProps)})


def ground_factor(z_over_r: np.ndarray, opts) -> np.ndarray:
    """kG(z/R) of `hphjax.model.aero.ground.ground_factor` (its closed forms, evaluated in numpy:
    every model of the family, atlas | cheeseman_bennett (with ``ge_cb_floor``) | hayden |
    table | none); any shape."""
    return ground.ground_factor(np.asarray(z_over_r, dtype=np.float64), opts.ground_effect,
                                opts.ge_z_over_r or None, opts.ge_kg or None,
                                opts.ge_min_height_ratio, opts.ge_cb_floor, xp=np)


def _lambda_closed_form(sigma, cla, theta, r, F):
    """eq. 2.50 / 2.53 (theta: the pitch from zero lift, theta - alpha0)."""
    a = sigma * cla
    arg = np.maximum(1.0 + 32.0 * F * theta * r / a, 0.0)
    return a / (16.0 * F) * (np.sqrt(arg) - 1.0)


def _prandtl_f(n_blades, r, lam):
    f = 0.5 * n_blades * (1.0 - r) / np.maximum(np.abs(lam), 1e-6)
    return (2.0 / np.pi) * np.arccos(np.clip(np.exp(-f), 0.0, 1.0 - 1e-12))


def section_forces(p: NpProps, theta, UT, UR, UP, opts):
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


def _root_momentum(B, C):
    tiny = 1e-20
    pos = B > 0.0
    Bp = np.where(pos, B, 1.0)
    Sp = np.sqrt(np.maximum(Bp * Bp + C, 0.0) + tiny)
    up_pos = np.maximum(C, -Bp * Bp) / (Sp + Bp)
    up_neg = np.sqrt(np.maximum(B * B + C, 0.0) + tiny) - B
    return np.where(pos, up_pos, up_neg)


def element_forces(p: NpProps, UT, UR, Vn, omega_r, z_over_r, rotor_onehot, opts):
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

        def up_of(F):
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

        def thrust(v_rotor):  # (..., nr) -> (..., nr)
            vi = kg_in * (v_rotor @ rotor_onehot.T)
            _, Fz = section_forces(p, theta, UT, UR, vi + Vn, opts)
            return Fz @ rotor_onehot

        def v_of(T):
            return np.sqrt(np.maximum(T, 1e-12) / (2.0 * opts.rho * a_rotor))

        v = v_of(thrust(np.zeros(UT.shape[:-1] + (rotor_onehot.shape[1],))))
        for _ in range(opts.iterations * 2):
            v = 0.5 * v + 0.5 * v_of(thrust(v))
        vi = kg * (v @ rotor_onehot.T)
    else:
        raise ValueError(f"bench peers: aero.inflow={opts.inflow!r} is not ported to numpy "
                         "(allowed local | tiploss | momentum | uniform)")
    return section_forces(p, theta, UT, UR, vi + Vn, opts)


def _softplus(x):
    return np.logaddexp(0.0, x)


def _sigmoid(x):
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

    def pid(self, qvel: np.ndarray, state):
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

    def __call__(self, kin: dict, state):
        xfrc = self.aero(kin)
        if self.gc.enabled:
            xfrc = xfrc + self.ground(kin)
        q, state = self.pid(kin["qvel"], state)
        ctrl = np.zeros(q.shape[:-1] + (self.nu,))
        ctrl[..., self.actuator] = self.spin * q
        return xfrc, ctrl, state


KIN_FIELDS = ("site_xpos", "site_xmat", "cvel", "subtree_com", "xipos", "xpos", "xmat", "qvel")


def gather(datas) -> dict:
    """Kinematics of one `mujoco.MjData` (arrays as they are) or a list (stacked, (B, ...))."""
    if isinstance(datas, mujoco.MjData):
        return {k: getattr(datas, k) for k in KIN_FIELDS}
    return {k: np.stack([getattr(d, k) for d in datas]) for k in KIN_FIELDS}


def check_supported(sim) -> None:
    """`ValueError` (one line) for what the numpy peers do not model."""
    v = sim.vehicle
    if sim.pilot is not None:
        raise ValueError("bench peers: powerplant.mode='rider' is not ported to numpy")
    if v.sim.integrator != "euler":
        raise ValueError("bench peers: sim.integrator='rk4' has no mj_step2 counterpart")
    if sim.opts.inflow == "pitt_peters":
        raise ValueError("bench peers: aero.inflow='pitt_peters' is not ported to numpy")


def numpy_loads(sim, design=None) -> NumpyLoads:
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


# --------------------------------------------------------------------------- initial states


def initial_states(sim, designs) -> tuple[np.ndarray, np.ndarray, tuple]:
    """(qpos (B, nq), qvel (B, nv), PID state ((B, nr), (B, nr))) of a batch of designs
    (a `Design` with a leading axis B on every leaf), exactly as the MJX rollout starts."""
    import jax

    from hphjax.model import design as design_lib

    def one(d):
        mx, _ = sim.model(d)
        st = sim.init_state(mx, d)
        return st.data.qpos, st.data.qvel, st.pid.integral, st.pid.prev_error

    qpos, qvel, integ, prev = jax.jit(jax.vmap(one))(designs)
    del design_lib
    return (np.asarray(qpos, float), np.asarray(qvel, float),
            (np.asarray(integ, float), np.asarray(prev, float)))


def _data(m, qpos, qvel):
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    return d


# --------------------------------------------------------------------------- peers


def naive_rollout(sim, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray, pid0,
                  n_steps: int, record: bool = False) -> dict:
    """One vehicle, Python loop: mj_step1 -> numpy loads -> xfrc_applied/ctrl -> mj_step2.

    Args: qpos0 (nq,), qvel0 (nv,), pid0 ((nr,), (nr,)). record: keep qpos per step.
    Returns: ``wall_s``, ``steps``, final ``qpos`` (nq,), ``qvel``; with ``record`` also
    ``qpos_steps`` (n_steps, nq) (the state after each step).
    """
    m = sim.built.mj_model
    d = _data(m, qpos0, qvel0)
    state = (np.array(pid0[0], float), np.array(pid0[1], float))
    rec = np.empty((n_steps, m.nq)) if record else None
    kin = gather(d)  # views into MjData: refreshed by every mj_step1
    t0 = time.perf_counter()
    for k in range(n_steps):
        mujoco.mj_step1(m, d)
        xfrc, ctrl, state = loads(kin, state)
        d.xfrc_applied[:] = xfrc
        d.ctrl[:] = ctrl
        mujoco.mj_step2(m, d)
        if record:
            rec[k] = d.qpos
    wall = time.perf_counter() - t0
    out = {"wall_s": wall, "steps": n_steps, "qpos": d.qpos.copy(), "qvel": d.qvel.copy()}
    if record:
        out["qpos_steps"] = rec
    return out


def lockstep_rollout(sim, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray, pid0,
                     n_steps: int) -> dict:
    """B MjData in lockstep, ONE vectorised numpy loads call per step for the whole batch.

    Args: qpos0 (B, nq), qvel0 (B, nv), pid0 ((B, nr), (B, nr)).
    Returns: ``wall_s``, ``steps``, ``batch``, final ``qpos`` (B, nq), ``qvel`` (B, nv).
    """
    m = sim.built.mj_model
    datas = [_data(m, q, v) for q, v in zip(qpos0, qvel0)]
    state = (np.array(pid0[0], float), np.array(pid0[1], float))
    step1, step2 = mujoco.mj_step1, mujoco.mj_step2
    t0 = time.perf_counter()
    for _ in range(n_steps):
        for d in datas:
            step1(m, d)
        xfrc, ctrl, state = loads(gather(datas), state)
        for b, d in enumerate(datas):
            d.xfrc_applied[:] = xfrc[b]
            d.ctrl[:] = ctrl[b]
            step2(m, d)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "steps": n_steps, "batch": len(datas),
            "qpos": np.stack([d.qpos for d in datas]), "qvel": np.stack([d.qvel for d in datas])}


def bare_rollout(sim, qpos0: np.ndarray, qvel0: np.ndarray, n_steps: int,
                 nthread: int | None = None) -> dict | None:
    """``mujoco.rollout`` of B vehicles with zero controls and loads (no aero, open loop):
    the ceiling of plain-C stepping of the model, multi-threaded. None when unavailable.

    Args: qpos0 (B, nq), qvel0 (B, nv). nthread: threads (default: CPU count).
    Returns: ``wall_s`` (best of 2, the thread pool warmed up), ``steps``, ``batch``,
    ``nthread``.
    """
    try:
        from mujoco import rollout as mj_rollout
    except ImportError:  # pragma: no cover - old mujoco
        return None
    import os

    m = sim.built.mj_model
    B = qpos0.shape[0]
    nthread = nthread or os.cpu_count() or 1
    d = mujoco.MjData(m)
    size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.empty((B, size))
    for b in range(B):
        d.qpos[:], d.qvel[:] = qpos0[b], qvel0[b]
        mujoco.mj_getState(m, d, state0[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    best = math.inf
    with mj_rollout.Rollout(nthread=nthread) as r:
        for _ in range(2):
            t0 = time.perf_counter()
            r.rollout([m] * B, datas, state0, nstep=n_steps)
            best = min(best, time.perf_counter() - t0)
    return {"wall_s": best, "steps": n_steps, "batch": B, "nthread": nthread}


def lockstep_profile(sim, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray, pid0,
                     n_steps: int) -> dict:
    """Where the lockstep peer's time goes: seconds in ``mj_step1``, gathering the
    kinematics, the numpy loads call, writing the loads + ``mj_step2`` (same loop as
    `lockstep_rollout`, timed by part; the timers add ~1 us per part and step)."""
    m = sim.built.mj_model
    datas = [_data(m, q, v) for q, v in zip(qpos0, qvel0)]
    state = (np.array(pid0[0], float), np.array(pid0[1], float))
    t = dict(mj_step1=0.0, gather=0.0, numpy_loads=0.0, scatter_mj_step2=0.0)
    clock = time.perf_counter
    for _ in range(n_steps):
        t0 = clock()
        for d in datas:
            mujoco.mj_step1(m, d)
        t1 = clock()
        kin = gather(datas)
        t2 = clock()
        xfrc, ctrl, state = loads(kin, state)
        t3 = clock()
        for b, d in enumerate(datas):
            d.xfrc_applied[:] = xfrc[b]
            d.ctrl[:] = ctrl[b]
            mujoco.mj_step2(m, d)
        t4 = clock()
        t["mj_step1"] += t1 - t0
        t["gather"] += t2 - t1
        t["numpy_loads"] += t3 - t2
        t["scatter_mj_step2"] += t4 - t3
    total = sum(t.values())
    return {"steps": n_steps, "batch": len(datas), "seconds": t,
            "fraction": {k: v / total for k, v in t.items()}}


# --------------------------------------------------------------------------- numba peer

_INFLOW_CODES = {"local": 0, "tiploss": 1, "momentum": 2}
_KG_CODES = {"none": 0, "atlas": 1, "cheeseman_bennett": 2, "hayden": 3, "table": 4}


def _mujoco_library_path() -> str:
    """The ``libmujoco.so`` that the ``mujoco`` Python bindings load (same file, same copy)."""
    import glob
    import os

    d = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(d, "libmujoco.so*"))) + sorted(
        glob.glob(os.path.join(d, "libmujoco*.dylib")))
    if not found:
        raise RuntimeError(f"bench peers: no libmujoco shared library next to {d}")
    return found[0]


_KERNELS: dict = {}


def _numba_kernels() -> dict:
    """The numba functions of the numba peer (compiled on first call; numba imported here).

    ``loads``: the loads of `NumpyLoads.__call__` for B vehicles, read straight from each
    ``MjData``'s arrays (typed lists of its views): one ``prange`` over every (vehicle,
    element) pair for the BEMT (``element``), one over the vehicles for the sums onto bodies,
    the ground points and the PID loop (``vehicle``). ``rollout_vehicles`` /
    ``rollout_elements``: ``n_steps`` lockstep steps with ``mj_step1`` / ``mj_step2`` of
    MuJoCo C called through ``ctypes`` and the same two functions, in one ``prange`` over
    the vehicles per step, or in three (vehicles, (vehicle, element) pairs, vehicles).
    """
    if _KERNELS:
        return _KERNELS
    import ctypes
    import os

    # OpenMP's default active wait spins each thread at a parallel region's end: on an
    # oversubscribed host a descheduled thread then stalls every region (one or three per
    # step), and 2 threads run slower than 1; passive waiting sleeps instead. Read by the
    # OpenMP runtime when numba first starts it; a value the user set is kept.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import numba

    lib = ctypes.CDLL(_mujoco_library_path())
    step1_c, step2_c = lib.mj_step1, lib.mj_step2
    for f in (step1_c, step2_c):  # (const mjModel*, mjData*): addresses as 64-bit integers
        f.argtypes = [ctypes.c_uint64, ctypes.c_uint64]
        f.restype = None
    njit = numba.njit(cache=False, fastmath=False, nogil=True)
    pjit = numba.njit(cache=False, fastmath=False, nogil=True, parallel=True)

    @njit
    def kg_of(zr, code, min_ratio, cb_floor, tz, tk):
        z = max(zr, min_ratio)
        if code == 1:
            return 1.0 / (1.0 + (0.25 / z) ** 2)
        if code == 2:
            return max(1.0 - (0.25 / z) ** 2, cb_floor)
        if code == 3:
            return min(1.0 / (0.9926 + 0.0379 * (2.0 / z) ** 2), 1.0)
        if code == 4:
            return np.interp(z, tz, tk)
        return 1.0

    @njit
    def lam_closed(sigma, cla, theta, r, F):
        a = sigma * cla
        arg = max(1.0 + 32.0 * F * theta * r / a, 0.0)
        return a / (16.0 * F) * (np.sqrt(arg) - 1.0)

    @njit
    def prandtl(nb, r, lam):
        f = 0.5 * nb * (1.0 - r) / max(abs(lam), 1e-6)
        return (2.0 / np.pi) * np.arccos(min(max(np.exp(-f), 0.0), 1.0 - 1e-12))

    @njit
    def root_momentum(B, C):
        tiny = 1e-20
        if B > 0.0:
            Sp = np.sqrt(max(B * B + C, 0.0) + tiny)
            return max(C, -B * B) / (Sp + B)
        return np.sqrt(max(B * B + C, 0.0) + tiny) - B

    @njit
    def section(theta, UT, UR, UP, chord, dr, cla, cd0, k, cl_max, cd90, alpha0, rho):
        U2 = UT * UT + UR * UR + UP * UP
        phi = np.arctan2(UP, UT)
        alpha = theta - phi
        if UT == 0.0 and UP == 0.0:
            c, s = 1.0, 0.0
        else:
            u_ip = np.sqrt(UT * UT + UP * UP)
            c, s = UT / u_ip, UP / u_ip
        q = 0.5 * rho * U2 * (chord * dr)
        a_zl = alpha - alpha0
        if UT > 0.0 and abs(a_zl) <= cl_max / cla:
            cl = cla * a_zl
            cd = cd0 + k * cl * cl
        else:
            cl = 0.0
            cd = cd0 + cd90 * (np.sin(theta) * c - np.cos(theta) * s) ** 2
        L, D = q * cl, q * cd
        return -D * c - L * s, -D * s + L * c

    @njit
    def softplus(x):  # numpy's logaddexp(0, x)
        if x == 0.0:
            return np.log(2.0)
        if x > 0.0:
            return x + np.log1p(np.exp(-x))
        return np.log1p(np.exp(x))

    @njit
    def sigmoid(x):
        return 0.5 * (1.0 + np.tanh(0.5 * x))

    @njit
    def element(sxp, sxm, cvel, scom, xipos, e, iprm, fprm, P, el, tz, tk, out):
        """out (6,) <- force and torque of element e of one vehicle (its MjData arrays)."""
        inflow, kgc, gem, iters, mtl = iprm[0], iprm[1], iprm[2], iprm[3], iprm[4]
        rho, gz, kg_min, cbf = fprm[0], fprm[1], fprm[2], fprm[3]
        st, bd, rt = el[0, e], el[1, e], el[2, e]
        p0, p1, p2 = sxp[st, 0], sxp[st, 1], sxp[st, 2]
        R = sxm[st]
        w0, w1, w2 = cvel[bd, 0], cvel[bd, 1], cvel[bd, 2]
        d0, d1, d2 = p0 - scom[rt, 0], p1 - scom[rt, 1], p2 - scom[rt, 2]
        v0 = cvel[bd, 3] + (w1 * d2 - w2 * d1)
        v1 = cvel[bd, 4] + (w2 * d0 - w0 * d2)
        v2 = cvel[bd, 5] + (w0 * d1 - w1 * d0)
        UT = R[0] * v0 + R[3] * v1 + R[6] * v2  # R^T v (R row-major 3 x 3)
        UR = R[1] * v0 + R[4] * v1 + R[7] * v2
        Vn = R[2] * v0 + R[5] * v1 + R[8] * v2
        radius = P[9, e]
        omega_r = el[3, e] * (w0 * R[2] + w1 * R[5] + w2 * R[8]) * radius
        kg = kg_of((p2 - gz) / radius, kgc, kg_min, cbf, tz, tk)
        r, chord, theta, cla, nb = P[0, e], P[2, e], P[3, e], P[4, e], P[10, e]
        theta_zl = theta - P[11, e]
        ge = 1.0 / (kg * kg) if gem == 1 else 1.0
        sigma = nb * chord / (np.pi * radius)
        if inflow == 2:  # momentum
            a = sigma * cla
            om = max(omega_r, 0.0)
            bb = a * om / (16.0 * 1.0 * ge)
            up = root_momentum(bb - 0.5 * Vn, 2.0 * bb * theta_zl * r * om)
            if mtl == 1:
                for _ in range(iters):
                    F = max(prandtl(nb, r, up / max(om, 1e-6)), 1e-6)
                    bb = a * om / (16.0 * F * ge)
                    up = root_momentum(bb - 0.5 * Vn, 2.0 * bb * theta_zl * r * om)
            vi = (up if gem == 1 else Vn + kg * (up - Vn)) - Vn
        else:  # local, tiploss
            lam = lam_closed(sigma, cla, theta_zl, r, ge)
            if inflow == 1:
                for _ in range(iters):
                    F = prandtl(nb, r, lam)
                    lam = lam_closed(sigma, cla, theta_zl, r, F * ge)
            lam = lam if gem == 1 else kg * lam
            vi = lam * omega_r
        Fx, Fz = section(theta, UT, UR, vi + Vn, chord, P[1, e], cla, P[5, e], P[6, e],
                         P[7, e], P[8, e], P[11, e], rho)
        F0 = R[0] * Fx + R[2] * Fz
        F1 = R[3] * Fx + R[5] * Fz
        F2 = R[6] * Fx + R[8] * Fz
        c0, c1, c2 = p0 - xipos[bd, 0], p1 - xipos[bd, 1], p2 - xipos[bd, 2]
        out[0], out[1], out[2] = F0, F1, F2
        out[3] = c1 * F2 - c2 * F1
        out[4] = c2 * F0 - c0 * F2
        out[5] = c0 * F1 - c1 * F0

    @njit
    def vehicle(fe, cvel, scom, xipos, xpos, xmat, qvel, iprm, fprm, el, gli, glf, gpar,
                pidi, pidf, pid_i, pid_p, ox, oc):
        """One vehicle's ox (nbody, 6) <- the element loads fe (ne, 6) summed onto their
        bodies + the smooth ground (`NumpyLoads.ground`); oc (nu,) <- the PID drive
        (`NumpyLoads.pid`), its state pid_i, pid_p (nr,) updated."""
        ne = fe.shape[0]
        nbody = ox.shape[0]
        ox[:, :] = 0.0
        for e in range(ne):
            for j in range(6):
                ox[el[1, e], j] += fe[e, j]
        if iprm[5] == 1:
            k, c, s = gpar[0], gpar[1], gpar[2]
            mu, ve, g_z = gpar[3], gpar[4], gpar[5]
            gx = np.zeros((nbody, 6))
            for j in range(gli.shape[1]):
                rb, com, fb, rt = gli[0, j], gli[1, j], gli[2, j], gli[3, j]
                if com == 1:
                    cb = iprm[6]
                    q0, q1, q2 = xipos[cb, 0], xipos[cb, 1], xipos[cb, 2]
                else:
                    M = xmat[rb]
                    a0, a1, a2 = glf[0, j], glf[1, j], glf[2, j]
                    q0 = xpos[rb, 0] + (M[0] * a0 + M[1] * a1 + M[2] * a2)
                    q1 = xpos[rb, 1] + (M[3] * a0 + M[4] * a1 + M[5] * a2)
                    q2 = xpos[rb, 2] + (M[6] * a0 + M[7] * a1 + M[8] * a2)
                w0, w1, w2 = cvel[fb, 0], cvel[fb, 1], cvel[fb, 2]
                d0, d1, d2 = q0 - scom[rt, 0], q1 - scom[rt, 1], q2 - scom[rt, 2]
                v0 = cvel[fb, 3] + (w1 * d2 - w2 * d1)
                v1 = cvel[fb, 4] + (w2 * d0 - w0 * d2)
                v2 = cvel[fb, 5] + (w0 * d1 - w1 * d0)
                x = (g_z - q2) / s
                spring = k * s * softplus(x)
                ratio = 1.0 if x < -30.0 else sigmoid(x) / softplus(x)
                u = 1.0 + c * (-v2) / (k * s) * ratio
                n = spring * 0.1 * softplus(u / 0.1)
                speed = np.sqrt(v0 * v0 + v1 * v1 + 0.0 * 0.0 + (1e-6 * ve) ** 2)
                t = mu * n * np.tanh(speed / ve) / speed
                f0, f1, f2 = -t * v0, -t * v1, -t * 0.0 + n
                e0, e1, e2 = q0 - xipos[fb, 0], q1 - xipos[fb, 1], q2 - xipos[fb, 2]
                gx[fb, 0] += f0
                gx[fb, 1] += f1
                gx[fb, 2] += f2
                gx[fb, 3] += e1 * f2 - e2 * f1
                gx[fb, 4] += e2 * f0 - e0 * f2
                gx[fb, 5] += e0 * f1 - e1 * f0
            for i in range(nbody):
                for j in range(6):
                    ox[i, j] += gx[i, j]
        oc[:] = 0.0
        for j in range(pid_i.shape[0]):
            omega = pidf[0, j] * qvel[pidi[0, j]]
            err = pidf[1, j] - omega
            i0 = pid_i[j]
            integ = i0 + err * fprm[8]
            tq = fprm[4] * err + fprm[5] * integ + fprm[6] * (err - pid_p[j]) / fprm[8]
            if iprm[7] == 1:
                if abs(tq) > fprm[7]:
                    integ = i0
                tq = min(max(tq, -fprm[7]), fprm[7])
            if pidi[2, j] == 0:
                tq = 0.0
            pid_i[j] = integ
            pid_p[j] = err
            oc[pidi[1, j]] = pidf[0, j] * tq

    @pjit
    def loads(sxp, sxm, cvel, scom, xipos, xpos, xmat, qvel, iprm, fprm, P, el, gli, glf,
              gpar, pidi, pidf, tz, tk, pid_i, pid_p, fe, out_x, out_c):
        """out_x (B, nbody, 6), out_c (B, nu) <- the loads of B vehicles (typed lists of
        their MjData arrays); pid_i, pid_p (B, nr) updated; fe (B, ne, 6) scratch.

        A ``prange`` over every (vehicle, element) pair (`element`), then one over the
        vehicles (`vehicle`). iprm: inflow code, kG code, ground-effect momentum mode
        (0/1), iterations, momentum tip loss (0/1), ground contact on (0/1), carrier body,
        torque limit on (0/1). fprm: rho, ground z, kG min ratio, CB floor, kp, ki, kd,
        torque limit, dt. P (12, ne): r, dr, chord, pitch, cl_alpha, cd0, k, cl_max, cd90,
        radius, n_blades, alpha0. el (4, ne) ints: site, body, root body, spin sign. Ground
        points: gli (4, nc) ints (reference body, COM flag, force body, root body), glf
        (3, nc) the point in the reference body's frame; gpar: stiffness, damping,
        smoothing, friction, slip velocity, ground z. PID: pidi (3, nr) ints (hub dof,
        actuator, driven), pidf (2, nr) (spin sign, commanded speed). tz, tk: the
        ``table`` kG curve.
        """
        B, ne = fe.shape[0], fe.shape[1]
        for i in numba.prange(B * ne):
            b, e = np.int64(i) // ne, np.int64(i) % ne
            element(sxp[b], sxm[b], cvel[b], scom[b], xipos[b], e, iprm, fprm, P, el, tz, tk,
                    fe[b, e])
        for bu in numba.prange(B):
            b = np.int64(bu)
            vehicle(fe[b], cvel[b], scom[b], xipos[b], xpos[b], xmat[b], qvel[b], iprm, fprm,
                    el, gli, glf, gpar, pidi, pidf, pid_i[b], pid_p[b], out_x[b], out_c[b])

    @pjit
    def rollout_vehicles(mptr, dptr, sxp, sxm, cvel, scom, xipos, xpos, xmat, qvel, xfrc,
                         ctrl, iprm, fprm, P, el, gli, glf, gpar, pidi, pidf, tz, tk, pid_i,
                         pid_p, fe, n_steps):
        """``n_steps`` lockstep steps of the B ``MjData`` at addresses ``dptr``, one
        ``prange`` over the vehicles per step: mj_step1, the vehicle's elements, its sums,
        ground and PID written into xfrc_applied / ctrl, mj_step2."""
        B, ne = fe.shape[0], fe.shape[1]
        for _ in range(n_steps):
            for bu in numba.prange(B):
                b = np.int64(bu)
                step1_c(mptr, dptr[b])
                s_, m_, c_, sc_, xi_ = sxp[b], sxm[b], cvel[b], scom[b], xipos[b]
                for e in range(ne):
                    element(s_, m_, c_, sc_, xi_, e, iprm, fprm, P, el, tz, tk, fe[b, e])
                vehicle(fe[b], c_, sc_, xi_, xpos[b], xmat[b], qvel[b], iprm, fprm, el, gli,
                        glf, gpar, pidi, pidf, pid_i[b], pid_p[b], xfrc[b], ctrl[b])
                step2_c(mptr, dptr[b])

    @pjit
    def rollout_elements(mptr, dptr, sxp, sxm, cvel, scom, xipos, xpos, xmat, qvel, xfrc,
                         ctrl, iprm, fprm, P, el, gli, glf, gpar, pidi, pidf, tz, tk, pid_i,
                         pid_p, fe, n_steps):
        """As `rollout_vehicles` with three ``prange`` per step: mj_step1 over the vehicles,
        the BEMT over every (vehicle, element) pair, sums + ground + PID + mj_step2 over
        the vehicles."""
        B, ne = fe.shape[0], fe.shape[1]
        for _ in range(n_steps):
            for bu in numba.prange(B):
                step1_c(mptr, dptr[np.int64(bu)])
            for i in numba.prange(B * ne):
                b, e = np.int64(i) // ne, np.int64(i) % ne
                element(sxp[b], sxm[b], cvel[b], scom[b], xipos[b], e, iprm, fprm, P, el, tz,
                        tk, fe[b, e])
            for bu in numba.prange(B):
                b = np.int64(bu)
                vehicle(fe[b], cvel[b], scom[b], xipos[b], xpos[b], xmat[b], qvel[b], iprm,
                        fprm, el, gli, glf, gpar, pidi, pidf, pid_i[b], pid_p[b], xfrc[b],
                        ctrl[b])
                step2_c(mptr, dptr[b])

    _KERNELS.update(loads=loads, rollout_vehicles=rollout_vehicles,
                    rollout_elements=rollout_elements)
    return _KERNELS


@dataclasses.dataclass(frozen=True, eq=False)
class NumbaLoads:
    """The loads of a `NumpyLoads` as the flat arrays the numba kernels take (see
    `_numba_kernels`): same vehicle, same formulas, evaluated per element in compiled
    code. Build with `numba_loads`; call with `numba_loads_call` or step with
    `numba_lockstep_rollout`."""

    iprm: np.ndarray  # (8,) int64
    fprm: np.ndarray  # (9,) float64
    P: np.ndarray  # (12, ne)
    el: np.ndarray  # (4, ne) int64
    gli: np.ndarray  # (4, nc) int64
    glf: np.ndarray  # (3, nc)
    gpar: np.ndarray  # (6,)
    pidi: np.ndarray  # (3, nr) int64
    pidf: np.ndarray  # (2, nr)
    tz: np.ndarray  # the table kG curve's z/R (length >= 1)
    tk: np.ndarray
    nbody: int
    nu: int


def numba_loads(loads: NumpyLoads) -> NumbaLoads:
    """`NumbaLoads` of the numpy loads (inflow ``local``, ``tiploss`` or ``momentum``; every
    kG curve; the ground and the PID loop as `NumpyLoads`)."""
    o = loads.opts
    if o.inflow not in _INFLOW_CODES:
        raise ValueError(f"bench peers: aero.inflow={o.inflow!r} is not ported to numba "
                         f"(allowed {' | '.join(_INFLOW_CODES)})")
    if o.ground_effect not in _KG_CODES:
        raise ValueError(f"bench peers: aero.ground_effect={o.ground_effect!r} is invalid")
    p, gc, g = loads.props, loads.gc, loads.gains
    table = o.ground_effect == "table"
    iprm = np.array([_INFLOW_CODES[o.inflow], _KG_CODES[o.ground_effect],
                     int(o.ground_effect_mode == "momentum"), int(o.iterations),
                     int(bool(o.momentum_tip_loss)), int(bool(gc.enabled)),
                     int(gc.carrier_body), int(g.torque_limit is not None)], np.int64)
    fprm = np.array([o.rho, loads.ground_z, o.ge_min_height_ratio, o.ge_cb_floor, g.kp, g.ki,
                     g.kd, 0.0 if g.torque_limit is None else g.torque_limit, loads.dt],
                    np.float64)
    P = np.stack([p.r, p.dr, p.chord, p.pitch, p.cl_alpha, p.cd0, p.k, p.cl_max, p.cd90,
                  p.radius, p.n_blades, p.alpha0]).astype(np.float64)
    el = np.stack([loads.sites, loads.el_body, loads.el_root,
                   np.asarray(loads.el_spin).round()]).astype(np.int64)
    if not np.array_equal(el[3], loads.el_spin):
        raise ValueError("bench peers: element spin signs other than +-1")
    gli = np.stack([loads.g_bid, loads.g_com.astype(np.int64), loads.g_body,
                    loads.g_root]).astype(np.int64)
    glf = np.ascontiguousarray(np.asarray(loads.g_local, np.float64).T.reshape(3, -1))
    gpar = np.array([gc.stiffness, gc.damping, gc.smoothing, gc.friction, gc.slip_velocity,
                     gc.ground_z], np.float64)
    pidi = np.stack([loads.hub_dof, loads.actuator, loads.driven.astype(np.int64)]
                    ).astype(np.int64)
    pidf = np.stack([loads.spin, loads.omega_cmd]).astype(np.float64)
    tz = np.asarray(o.ge_z_over_r if table else (0.0,), np.float64)
    tk = np.asarray(o.ge_kg if table else (1.0,), np.float64)
    return NumbaLoads(iprm=iprm, fprm=fprm, P=np.ascontiguousarray(P), el=el, gli=gli,
                      glf=glf, gpar=gpar, pidi=pidi, pidf=pidf, tz=tz, tk=tk,
                      nbody=int(loads.nbody), nu=int(loads.nu))


_VIEW_FIELDS = ("site_xpos", "site_xmat", "cvel", "subtree_com", "xipos", "xpos", "xmat",
                "qvel", "xfrc_applied", "ctrl")


def _views(datas) -> tuple:
    """numba typed lists of each ``MjData``'s arrays (views: no copy; the kernels read the
    kinematics from, and write ``xfrc_applied`` / ``ctrl`` into, MuJoCo's own memory)."""
    from numba.typed import List

    out = []
    for f in _VIEW_FIELDS:
        lst = List()
        for d in datas:
            lst.append(getattr(d, f))
        out.append(lst)
    return tuple(out)


def _args(nl: NumbaLoads) -> tuple:
    return (nl.iprm, nl.fprm, nl.P, nl.el, nl.gli, nl.glf, nl.gpar, nl.pidi, nl.pidf, nl.tz,
            nl.tk)


def numba_loads_call(nl: NumbaLoads, datas, pid) -> tuple[np.ndarray, np.ndarray, tuple]:
    """The loads of B ``MjData`` (each after ``mj_step1``) by the numba kernel.

    Args: datas: list of B `mujoco.MjData`; pid ((B, nr), (B, nr)).
    Returns: (xfrc (B, nbody, 6), ctrl (B, nu), new PID state), as `NumpyLoads.__call__`.
    """
    k = _numba_kernels()
    v = _views(datas)
    B = len(datas)
    pid_i, pid_p = (np.array(x, np.float64, copy=True) for x in pid)
    out_x, out_c = np.zeros((B, nl.nbody, 6)), np.zeros((B, nl.nu))
    fe = np.zeros((B, nl.P.shape[1], 6))
    k["loads"](*v[:8], *_args(nl), pid_i, pid_p, fe, out_x, out_c)
    return out_x, out_c, (pid_i, pid_p)


NUMBA_LAYOUTS = ("vehicles", "elements")


def numba_lockstep_rollout(sim, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray, pid0,
                           n_steps: int, nl: NumbaLoads | None = None, layout: str = "vehicles",
                           threads: int | None = None) -> dict:
    """B MjData in lockstep, the whole loop compiled with numba, ``mj_step1`` / ``mj_step2``
    of MuJoCo C called through ``ctypes`` and the loads of `numba_loads_call` (the same
    element and vehicle functions), reading and writing the MjData arrays in place.
    ``layout="vehicles"``: one ``prange`` over the vehicles per step (each thread steps its
    vehicles whole); ``"elements"``: three per step (mj_step1 over the vehicles, the BEMT
    over every (vehicle, element) pair, sums + ground + PID + mj_step2 over the vehicles).
    The kernels are compiled (and run once on copies) before the clock starts.

    Args: qpos0 (B, nq), qvel0 (B, nv), pid0 ((B, nr), (B, nr)); nl: the `NumbaLoads`
    (default ``numba_loads(loads)``); threads: numba threads (default: numba's, one per
    core), restored after.
    Returns: ``wall_s``, ``steps``, ``batch``, ``threads`` (numba's), ``compile_s`` (the
    first call, compile and one step, 0-ish once compiled), final ``qpos`` (B, nq),
    ``qvel`` (B, nv).
    """
    import numba

    k = _numba_kernels()
    nl = numba_loads(loads) if nl is None else nl
    m = sim.built.mj_model
    B = qpos0.shape[0]

    def setup():
        datas = [_data(m, q, v) for q, v in zip(qpos0, qvel0)]
        ptr = np.array([d._address for d in datas], np.uint64)
        pid = tuple(np.array(x, np.float64, copy=True) for x in pid0)
        return datas, ptr, _views(datas), pid

    if layout not in NUMBA_LAYOUTS:
        raise ValueError(f"layout={layout!r} is invalid: allowed {' | '.join(NUMBA_LAYOUTS)}")
    kern = k[f"rollout_{layout}"]

    def go(datas, ptr, v, pid, n):
        kern(np.uint64(m._address), ptr, *v, *_args(nl), pid[0], pid[1],
             np.zeros((B, nl.P.shape[1], 6)), n)

    before = numba.get_num_threads()
    numba.set_num_threads(before if threads is None else int(threads))
    try:
        used = numba.get_num_threads()
        t0 = time.perf_counter()
        go(*setup(), 1)  # compile (first call in the process) and one step on copies
        compile_s = time.perf_counter() - t0
        datas, ptr, v, pid = setup()
        t0 = time.perf_counter()
        go(datas, ptr, v, pid, n_steps)
        wall = time.perf_counter() - t0
    finally:
        numba.set_num_threads(before)
    return {"wall_s": wall, "steps": n_steps, "batch": B, "threads": used, "layout": layout,
            "compile_s": compile_s,
            "qpos": np.stack([d.qpos for d in datas]), "qvel": np.stack([d.qvel for d in datas])}
