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
