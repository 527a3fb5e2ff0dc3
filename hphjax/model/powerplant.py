"""Powerplant: a PID speed loop on each hub joint (thesis appendix A.2, "force actuated joint"),
or (``powerplant.mode = "rider"``) a human on one crank driving every driven rotor.

PID mode (the default, the thesis mode). The drive torque
Q_drive = Kp e + Ki int(e) + Kd de/dt with e = Omega_cmd - Omega, in the rotor's spin sense,
optionally saturated at +-torque_limit (then the integrator is frozen while saturated:
conditional-integration anti-windup). The thesis's drive had unlimited
torque. Shaft power is P = Q_drive Omega.

Rider mode (`rider_step`): the pilot (`hphjax.model.pilot`, P1-P4) asks for a power inside the
rider's envelope, the rider turns it into a crank torque (`hphjax.model.rider`, R4-R6), and the
shaft torques Q_i are the constraint torques of the rigid transmission Omega_i = G_i w_c
(R7-R8), solved with the multibody equations every step; rotor speed is an outcome. The
constraint is linear in qvel with constant coefficients, so explicit Euler keeps it to round-
off. Each step also books the energy flows (midpoint-rule powers;
`hphjax.analysis.mission.energy_balance` closes the budget). Joint damping (Euler's implicit
damping) would break the exactness of the constraint solve: `rider_init` refuses it (the rigid-rotor
presets have none).
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, NamedTuple, Protocol, Self, TypeVar

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import numpy.typing as npt

from hphjax.model import pilot, rider
from hphjax.model._mjx import mjx
from hphjax.model._mjx import smooth as mjx_smooth  # solve_m (not re-exported by mjx)
from hphjax.model.integrate import integrate_qpos
from hphjax.model.loads import LoadsSimulator, external_loads
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.schema import Vehicle

if TYPE_CHECKING:
    from hphjax.model.aero.bemt import ElementProps
    from hphjax.model.design import Design
    from hphjax.model.model import Built
    from hphjax.model.pilot import PilotStatic
    from hphjax.model.rider import RiderState


class SimStateLike(Protocol):
    # `hphjax.model.rollout.SimState` (rollout imports this module: not importable here)
    @property
    def data(self) -> mjx.Data: ...

    @property
    def drive_peak(self) -> jax.Array: ...

    @property
    def inflow(self) -> jax.Array | None: ...

    @property
    def rider(self) -> RiderState | None: ...

    # the fields written here (a NamedTuple's _replace takes its field names only)
    def _replace(self, *, data: mjx.Data = ..., thrust: jax.Array = ...,
                 aero_torque: jax.Array = ..., drive: jax.Array = ...,
                 drive_peak: jax.Array = ..., inflow: jax.Array | None = ...,
                 rider: RiderState | None = ...) -> Self: ...


class SimulatorLike(LoadsSimulator, Protocol):
    # the members of `hphjax.model.rollout.Simulator` read here and by `hphjax.model.hover`
    # beside those of the load assembly (rollout imports both modules: not importable in
    # either)
    @property
    def built(self) -> Built: ...

    @property
    def gains(self) -> PIDGains: ...

    @property
    def pilot(self) -> PilotStatic | None: ...

    def model(self, design: Design) -> tuple[mjx.Model, ElementProps]: ...

    def init_state(self, mx: mjx.Model, design: Design) -> SimStateLike: ...

    def __hash__(self) -> int: ...  # a key of `hphjax.model.hover`'s cache of jitted trims


_StateT = TypeVar("_StateT", bound=SimStateLike)


@dataclasses.dataclass(frozen=True)
class PIDGains:
    kp: float
    ki: float
    kd: float
    torque_limit: float | None


class PIDState(NamedTuple):
    integral: jax.Array  # (nr,) rad
    prev_error: jax.Array  # (nr,) rad/s


def gains(v: Vehicle) -> PIDGains:
    pp = v.powerplant
    return PIDGains(kp=pp.kp, ki=pp.ki, kd=pp.kd, torque_limit=pp.torque_limit)


def init(omega_cmd: jax.Array) -> PIDState:
    """Initial controller state for rotors at rest: (nr,) arrays."""
    return PIDState(integral=jnp.zeros_like(omega_cmd), prev_error=omega_cmd)


def pid_torque(g: PIDGains, omega_cmd: jax.Array, omega: jax.Array, state: PIDState,
               dt: float) -> tuple[jax.Array, PIDState]:
    """Drive torque (nr,) N m in the spin sense, and the new controller state."""
    e = omega_cmd - omega
    integral = state.integral + e * dt
    q = g.kp * e + g.ki * integral + g.kd * (e - state.prev_error) / dt
    if g.torque_limit is not None:
        sat = jnp.abs(q) > g.torque_limit
        integral = jnp.where(sat, state.integral, integral)
        q = jnp.clip(q, -g.torque_limit, g.torque_limit)
    return q, PIDState(integral=integral, prev_error=e)


# --------------------------------------------------------------------------- rider mode


def pilot_static(v: Vehicle) -> pilot.PilotStatic | None:
    """The pilot's static structure in rider mode; None in PID mode."""
    if v.powerplant.mode != "rider":
        return None
    return pilot.PilotStatic(law=v.pilot.law,
                             delay_steps=int(round(v.pilot.reaction_delay / v.sim.dt)))


def _b_matrix(sim: SimulatorLike, dtype: npt.DTypeLike) -> tuple[np.ndarray, np.ndarray]:
    """(driven rotor ids (nd,), B (nv, nd)): column i the spin sign on driven hub i's dof."""
    idx = sim.index
    drv = np.nonzero(idx.driven_mask())[0]
    b = np.zeros((sim.built.mj_model.nv, len(drv)))
    b[np.asarray(idx.hub_dof)[drv], np.arange(len(drv))] = np.asarray(idx.spin)[drv]
    return drv, b.astype(dtype)


def _height(sim: SimulatorLike, mx: mjx.Model, d: mjx.Data) -> jax.Array:
    if sim.index.carrier_free:
        return d.qpos[2]
    return mx.body_pos[sim.index.carrier_body, 2].astype(d.qpos.dtype)


def rider_init(sim: SimulatorLike, st: _StateT, design: Design) -> _StateT:
    """Rider state at t = 0: crank speed from the driven rotors' initial speeds (their mean
    over G_i; the hubs are then set to exactly G_i w_c), a full W', a zero power command."""
    mj = sim.built.mj_model
    if np.any(mj.dof_damping > 0) and not (mj.opt.disableflags
                                           & int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)):
        raise ConfigError("powerplant.mode='rider' is invalid: allowed only without joint "
                          "damping (hinge/elastic blade damping: Euler's implicit damping "
                          "would break the drivetrain constraint)")
    p = design.rider
    assert sim.pilot is not None, "rider mode: the simulator has a pilot"
    d = st.data
    idx = sim.index
    dt_ = d.qvel.dtype
    drv, _ = _b_matrix(sim, np.float64)
    spin = jnp.asarray(np.asarray(idx.spin)[drv], dt_)
    hub = np.asarray(idx.hub_dof)[drv]
    gear = p.gear[drv].astype(dt_)
    wc = jnp.mean(spin * d.qvel[hub] / gear)
    d = d.replace(qvel=d.qvel.at[hub].set(spin * gear * wc))
    z = jnp.zeros((), dt_)
    h0 = d.qpos[2] if idx.carrier_free else design.height.astype(dt_)
    rs = rider.RiderState(
        crank_omega=wc, wbal=p.wprime.astype(dt_), power_cmd=z, integral=z,
        delay=jnp.full((sim.pilot.delay_steps,), h0, dt_), power=z,
        power_env=rider.envelope(p, p.wprime).astype(dt_), torque=z, e_rider=z, e_loss=z,
        w_shaft=z, w_aero=z, w_ground=z)
    return st._replace(data=d, rider=rs)


def rider_step(sim: SimulatorLike, mx: mjx.Model, props: ElementProps, design: Design,
               st: _StateT) -> _StateT:
    """One time step with the human powerplant (see the module docstring). Returns SimState."""
    idx = sim.index
    p = design.rider
    rs = st.rider
    assert rs is not None and sim.pilot is not None, "rider mode: a rider state and a pilot"
    dt = sim.dt
    d = mjx.fwd_position(mx, st.data)
    d = mjx.fwd_velocity(mx, d)
    # the aero and ground loads kept apart for the energy accounts
    xa, xg, out = external_loads(sim, mx, props, st.inflow, d)
    if xg is None:
        xg = jnp.zeros_like(xa)
    inflow = out.get("inflow_state", st.inflow)
    # pilot (P1-P4) and rider torque (R4-R6)
    h_seen, delay = pilot.push_delay(rs.delay, _height(sim, mx, d))
    p_env = rider.envelope(p, rs.wbal)
    p_star, cmd, integ = pilot.power_command(p, sim.pilot, d.time, h_seen, rs.power_cmd,
                                             rs.integral, p_env, dt)
    tau = rider.crank_torque(p, rs.crank_omega, p_star)
    # shaft torques of the rigid transmission (R7-R8)
    drv, b_np = _b_matrix(sim, np.dtype(d.qvel.dtype))
    b = jnp.asarray(b_np)
    xfrc = xa + xg
    d0 = d.replace(xfrc_applied=xfrc, ctrl=jnp.zeros(mx.nu, d.qvel.dtype))
    d0 = mjx.fwd_acceleration(mx, mjx.fwd_actuation(mx, d0))
    minv_b = jax.vmap(lambda x: mjx_smooth.solve_m(mx, d0, x), in_axes=1, out_axes=1)(b)
    gear = p.gear[drv].astype(d.qvel.dtype)
    qd, acc = rider.constraint_torques(minv_b, b, d0.qacc_smooth, gear, tau, p)
    q = jnp.zeros(idx.n_rotors, d.qvel.dtype).at[drv].set(qd)
    spin = jnp.asarray(idx.spin, d.qvel.dtype)
    ctrl = jnp.zeros(mx.nu, d.qvel.dtype).at[idx.actuator].set(spin * q)
    d = d.replace(xfrc_applied=xfrc, ctrl=ctrl)
    d = mjx.fwd_acceleration(mx, mjx.fwd_actuation(mx, d))
    d = d.replace(qacc=d.qacc_smooth)
    v0, qpos0 = d.qvel, d.qpos
    d = mjx.euler(mx, d)
    d = d.replace(qpos=integrate_qpos(sim.built.mj_model, qpos0, d.qvel, dt))
    # energy accounts: midpoint-rule powers over the step
    w0 = rs.crank_omega
    w1 = w0 + dt * acc
    vm = 0.5 * (v0 + d.qvel)
    wm = 0.5 * (w0 + w1)
    qa = mjx.xfrc_accumulate(mx, d0.replace(xfrc_applied=xa))
    qg = mjx.xfrc_accumulate(mx, d0.replace(xfrc_applied=xg))
    p_rider = tau * wm
    hub = jnp.asarray(idx.hub_dof)
    rs = rider.RiderState(
        crank_omega=w1, wbal=rider.update_wbal(p, rs.wbal, p_rider, dt), power_cmd=cmd,
        integral=integ, delay=delay, power=p_rider, power_env=p_env, torque=tau,
        e_rider=rs.e_rider + dt * p_rider,
        e_loss=rs.e_loss + dt * (1.0 - p.efficiency) * p_rider,
        w_shaft=rs.w_shaft + dt * jnp.sum(q * spin * vm[hub]),
        w_aero=rs.w_aero + dt * (qa @ vm), w_ground=rs.w_ground + dt * (qg @ vm))
    if inflow is None:
        inflow = jnp.zeros_like(q)
    return st._replace(data=d, thrust=out["thrust"], aero_torque=out["aero_torque"], drive=q,
                       drive_peak=jnp.maximum(st.drive_peak, jnp.abs(q)), inflow=inflow,
                       rider=rs)


def rider_observe(st: SimStateLike) -> dict[str, jax.Array]:
    """Sampled rider outputs (scalars per sample): crank speed rad/s, rider power / command /
    envelope W, W' balance J, crank torque N m, energy accounts J (`rider.RiderState`)."""
    rs = st.rider
    assert rs is not None, "rider mode: the state has a rider"
    return dict(crank_omega=rs.crank_omega, power=rs.power, power_cmd=rs.power_cmd,
                power_env=rs.power_env, wbal=rs.wbal, torque=rs.torque, e_rider=rs.e_rider,
                e_loss=rs.e_loss, w_shaft=rs.w_shaft, w_aero=rs.w_aero, w_ground=rs.w_ground)
