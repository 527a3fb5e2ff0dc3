"""The step map and the jit-compiled rollout (``lax.scan``) with output decimation.

One step, assembled from MJX's stages so that the aero forces and the controller see the
current state (like MuJoCo C's ``mj_step1`` / ``mj_step2``):

    fwd_position -> fwd_velocity -> BEMT loads + ground + PID -> fwd_actuation
    -> fwd_acceleration -> qacc = qacc_smooth (no constraints in the flight model) -> Euler

The ground is a smooth penalty force computed in JAX (`hphjax.model.ground_contact`), added to
``xfrc_applied`` with the aero loads (``ground.enabled``). With ``aero.inflow =
"pitt_peters"`` the rotors' dynamic-inflow state (`hphjax.model.aero.inflow_dynamic`) is carried
in `SimState.inflow` and advanced once per step after the loads.

Everything is a pure function of (model, design, state); `Simulator` only bundles the static
pieces (index, options, shapes) and the compiled functions.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.typing import DTypeLike

from hphjax.model import aero, ground_contact, pilot, powerplant, rider
from hphjax.model import design as design_lib
from hphjax.model import hover as trim_lib
from hphjax.model._mjx import mjx
from hphjax.model.aero.bemt import AeroOptions, ElementProps
from hphjax.model.design import Design
from hphjax.model.integrate import integrate_qpos
from hphjax.model.loads import external_loads
from hphjax.model.model import Built, Index, build
from hphjax.model.rotations import quat_to_euler
from hphjax.vehicle.schema import Vehicle


class SimState(NamedTuple):
    data: mjx.Data
    pid: powerplant.PIDState
    thrust: jax.Array  # (nr,) N, last aero evaluation
    aero_torque: jax.Array  # (nr,) N m
    drive: jax.Array  # (nr,) N m, drive torque in the spin sense
    drive_peak: jax.Array  # (nr,) N m, max |drive| since the last sample
    # (nr,) m/s dynamic-inflow state (pitt_peters; zeros and unused otherwise); None = zeros
    inflow: jax.Array | None = None
    # powerplant.mode = "rider": crank, W' balance, pilot and energy accounts; None = PID
    rider: rider.RiderState | None = None


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trajectory:
    """Sampled time response; S samples (t = 0 included). Labelled by field name.

    time (S,) s; pos (S, 3) m carrier frame origin in world; vel (S, 3) m/s world;
    euler (S, 3) rad roll, pitch, yaw; rates (S, 3) rad/s body p, q, r; omega (S, nr) rad/s
    rotor speeds; torque (S, nr) N m drive torque; thrust (S, nr) N; aero_torque (S, nr) N m;
    power (S, nr) W shaft power; torque_peak (S, nr) N m largest |drive torque| of the
    steps since the previous sample; qpos (S, nq); qvel (S, nv); finite (S,) bool;
    rider: None (PID drive) or, with ``powerplant.mode = "rider"``, a dict of (S,) arrays
    (`hphjax.model.powerplant.rider_observe`; ``to_numpy`` names them ``rider_<key>``).
    """

    time: jax.Array
    pos: jax.Array
    vel: jax.Array
    euler: jax.Array
    rates: jax.Array
    omega: jax.Array
    torque: jax.Array
    thrust: jax.Array
    aero_torque: jax.Array
    power: jax.Array
    torque_peak: jax.Array
    qpos: jax.Array
    qvel: jax.Array
    finite: jax.Array
    rider: dict[str, jax.Array] | None = None

    def to_numpy(self) -> dict[str, np.ndarray]:
        out = {f.name: np.asarray(getattr(self, f.name)) for f in dataclasses.fields(self)
               if f.name != "rider"}
        for k, val in (self.rider or {}).items():
            out[f"rider_{k}"] = np.asarray(val)
        return out


@dataclasses.dataclass(frozen=True, eq=False)
class Simulator:
    """Static pieces of a vehicle's simulation and its pure functions.

    Build with `make_simulator`. ``rollout(design)`` is pure and jit/vmap/grad-able.
    """

    built: Built
    opts: AeroOptions
    gains: powerplant.PIDGains
    n_steps: int
    sample_every: int
    ground: ground_contact.GroundContact | None = None  # None: from the vehicle's [ground]
    pilot: pilot.PilotStatic | None = None  # powerplant.mode = "rider"; None: the PID drive

    def __post_init__(self) -> None:
        if self.ground is None:
            object.__setattr__(self, "ground", ground_contact.make(self.vehicle, self.index))

    @property
    def vehicle(self) -> Vehicle:
        return self.built.vehicle

    @property
    def index(self) -> Index:
        return self.built.index

    @property
    def dt(self) -> float:
        return self.vehicle.sim.dt

    def default_design(self, dtype: DTypeLike | None = None) -> Design:
        return design_lib.default(self.vehicle, dtype)

    def model(self, design: Design) -> tuple[mjx.Model, ElementProps]:
        """The mjx.Model and element properties of a design (traced)."""
        mx = design_lib.apply(self.built.mjx_model, self.index, design)
        props = aero.element_props(self.vehicle, self.index,
                                   pitch=design_lib.element_pitch(self.index, design),
                                   dtype=design.height.dtype)
        return mx, props

    def init_state(self, mx: mjx.Model, design: Design) -> SimState:
        qpos, qvel = design_lib.initial_qpos_qvel(mx, self.index, design)
        d = mjx.make_data(mx)
        d = d.replace(qpos=qpos.astype(d.qpos.dtype), qvel=qvel.astype(d.qvel.dtype))
        z = jnp.zeros(self.index.n_rotors, d.qpos.dtype)
        pid = powerplant.init(design.omega_cmd.astype(z.dtype))
        if design.pid_integral0 is not None:  # a trimmed start: no speed error, steady torque
            om0 = z if design.omega0 is None else design.omega0.astype(z.dtype)
            pid = powerplant.PIDState(integral=design.pid_integral0.astype(z.dtype),
                                      prev_error=design.omega_cmd.astype(z.dtype) - om0)
        st = SimState(data=d, pid=pid, thrust=z, aero_torque=z, drive=z, drive_peak=z,
                      inflow=z)
        if self.pilot is not None:
            st = powerplant.rider_init(self, st, design)
        return st

    def loads(self, mx: mjx.Model, props: ElementProps, design: Design, st: SimState,
              d: mjx.Data
              ) -> tuple[jax.Array, jax.Array, powerplant.PIDState, dict[str, jax.Array],
                         jax.Array]:
        """Applied loads at a state whose position/velocity stages are computed.

        Returns (xfrc_applied (nbody, 6), ctrl (nu,), new PID state, outputs, drive (nr,)).
        ``xfrc_applied`` holds the aero and (``ground.enabled``) the ground loads; the outputs
        dict has the aero diagnostics, ``ground_*`` entries when the ground is on, and
        ``inflow_state`` (nr,), the dynamic-inflow state after this step (pitt_peters).
        """
        idx = self.index
        xfrc, xg, out = external_loads(self, mx, props, st.inflow, d)
        if xg is not None:
            xfrc = xfrc + xg
        spin = jnp.asarray(idx.spin, d.qvel.dtype)
        omega = spin * d.qvel[idx.hub_dof]
        q, pid = powerplant.pid_torque(self.gains, design.omega_cmd, omega, st.pid, self.dt)
        if idx.driven is not None and not np.all(idx.driven):
            q = jnp.where(jnp.asarray(idx.driven), q, 0.0)  # free bearings: no drive torque
        ctrl = jnp.zeros(mx.nu, d.qvel.dtype).at[idx.actuator].set(spin * q)
        return xfrc, ctrl, pid, out, q

    def step(self, mx: mjx.Model, props: ElementProps, design: Design,
             st: SimState, wrench: jax.Array | None = None) -> SimState:
        """One time step of the coupled rotor + body system.

        ``wrench``: (6,) external force (N) and moment (N m) on the carrier, world frame at
        its centre of mass (MuJoCo ``xfrc_applied``), e.g. a designed excitation
        (`hphjax.analysis.excitation`); None: none.
        """
        return self._step_jit(mx, props, design, st, wrench)

    @functools.cached_property
    def _step_jit(self) -> Callable[..., SimState]:
        return jax.jit(self._step)

    def _step(self, mx: mjx.Model, props: ElementProps, design: Design,
              st: SimState, wrench: jax.Array | None = None) -> SimState:
        if self.pilot is not None:  # the human powerplant (hphjax.model.powerplant.rider_step)
            if wrench is not None:
                raise NotImplementedError("an external wrench with powerplant.mode = rider")
            return powerplant.rider_step(self, mx, props, design, st)
        d = mjx.fwd_position(mx, st.data)
        d = mjx.fwd_velocity(mx, d)
        xfrc, ctrl, pid, out, q = self.loads(mx, props, design, st, d)
        if wrench is not None:
            xfrc = xfrc.at[self.index.carrier_body].add(wrench.astype(xfrc.dtype))
        d = d.replace(xfrc_applied=xfrc, ctrl=ctrl)
        d = mjx.fwd_actuation(mx, d)
        d = mjx.fwd_acceleration(mx, d)
        d = d.replace(qacc=d.qacc_smooth)
        if self.vehicle.sim.integrator == "rk4":
            d = mjx.rungekutta4(mx, d)  # applied loads held over the step (zero-order hold)
        else:
            qpos0 = d.qpos
            d = mjx.euler(mx, d)  # qvel (with implicit joint damping) and time
            d = d.replace(qpos=integrate_qpos(self.built.mj_model, qpos0, d.qvel, self.dt))
        inflow = out.get("inflow_state", st.inflow)
        if inflow is None:
            inflow = jnp.zeros_like(q)
        return SimState(data=d, pid=pid, thrust=out["thrust"], aero_torque=out["aero_torque"],
                        drive=q, drive_peak=jnp.maximum(st.drive_peak, jnp.abs(q)),
                        inflow=inflow)

    def observe(self, st: SimState, mx: mjx.Model) -> dict[str, jax.Array]:
        """Sampled outputs of one state (the fields of `Trajectory` without time)."""
        d = st.data
        idx = self.index
        omega = jnp.asarray(idx.spin, d.qvel.dtype) * d.qvel[idx.hub_dof]
        finite = jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))
        if idx.carrier_free:
            pos, vel = d.qpos[:3], d.qvel[:3]
            euler, rates = quat_to_euler(d.qpos[3:7]), d.qvel[3:6]
        else:  # test stand: the carrier pose is the design's, written by design.apply
            c = idx.carrier_body
            pos, euler = mx.body_pos[c].astype(d.qpos.dtype), quat_to_euler(mx.body_quat[c])
            vel = rates = jnp.zeros(3, d.qvel.dtype)
        driven = jnp.asarray(idx.driven if idx.driven is not None else True)
        drive = jnp.where(driven, st.drive, 0.0)
        return dict(pos=pos, vel=vel, euler=euler, rates=rates, omega=omega, torque=drive,
                    thrust=st.thrust, aero_torque=st.aero_torque, power=drive * omega,
                    torque_peak=jnp.where(driven, st.drive_peak, 0.0), qpos=d.qpos,
                    qvel=d.qvel, finite=finite,
                    **({} if st.rider is None else {"rider": powerplant.rider_observe(st)}))

    def rollout(self, design: Design, n_steps: int | None = None,
                sample_every: int | None = None, checkpoint: bool = True,
                excitation: jax.Array | None = None,
                state0: jax.Array | None = None) -> Trajectory:
        """Simulate from the design's initial state; pure (jit/vmap/grad).

        Args:
          design: traced design values (with ``initial.trim``: started on its hover trim,
            `hphjax.model.hover`, the design's attitude, velocity and rates on top).
          n_steps: number of steps (static; default from the vehicle's sim.duration).
          sample_every: output decimation (static; default from sim.sample_dt).
          checkpoint: wrap each sample block in ``jax.checkpoint`` (memory for gradients).
          excitation: None, or (n_steps // sample_every, 6 + nr) traced inputs held over each
            sample block: carrier force (N) and moment (N m), world frame, then offsets of the
            rotors' speed commands (rad/s). Built by `hphjax.analysis.excitation`.
          state0: None, or a packed state (`pack`, e.g. the periodic orbit's
            x* from `hphjax.analysis.orbit.solve`) to start from instead of the design's initial
            state (no trim then).
        """
        n_steps = self.n_steps if n_steps is None else n_steps
        every = self.sample_every if sample_every is None else sample_every
        if n_steps % every:
            raise ValueError(f"n_steps={n_steps} must be a multiple of sample_every={every}")
        if self.vehicle.initial.trim and state0 is None:  # start on the hover trim (traced)
            free = "height" if self.index.carrier_free else "none"
            design = trim_lib.trimmed_design(self, design, trim_lib.trim(self, design, free))
        mx, props = self.model(design)
        st0 = self.init_state(mx, design)
        if state0 is not None:
            st0 = unpack(self, state0, st0)

        def block(st: SimState, e: jax.Array | None) -> tuple[SimState, dict[str, jax.Array]]:
            st = st._replace(drive_peak=jnp.zeros_like(st.drive_peak))
            if e is None:
                dz, wrench = design, None
            else:  # a designed excitation, held over the block
                dz = design.replace(omega_cmd=design.omega_cmd + e[6:].astype(
                    design.omega_cmd.dtype))
                wrench = e[:6]
            st, _ = jax.lax.scan(lambda s, _: (self.step(mx, props, dz, s, wrench), None),
                                 st, None, length=every)
            return st, self.observe(st, mx)

        if checkpoint:
            block = jax.checkpoint(block)
        if excitation is not None:
            nr = self.index.n_rotors
            if excitation.shape != (n_steps // every, 6 + nr):
                raise ValueError(f"excitation must have shape {(n_steps // every, 6 + nr)} "
                                 f"(samples, 6 + rotors), got {excitation.shape}")
        _, obs = jax.lax.scan(block, st0, excitation, length=n_steps // every)
        first = self.observe(st0, mx)
        obs = jax.tree.map(lambda a, b: jnp.concatenate([a[None], b]), first, obs)
        time = jnp.arange(n_steps // every + 1) * (every * self.dt)
        return Trajectory(time=time.astype(obs["pos"].dtype), **obs)


def _layout(sim: Simulator) -> tuple[int, int, int, bool]:
    """(nq, nv, rotors, carrier free) of a simulator's packed state."""
    m = sim.built.mj_model
    return m.nq, m.nv, sim.index.n_rotors, bool(sim.index.carrier_free)


def pack(st: SimState) -> jax.Array:
    """SimState -> packed state x (nq + nv + 2 nr,)."""
    d = st.data
    return jnp.concatenate([d.qpos, d.qvel, st.pid.integral, st.pid.prev_error])


def unpack(sim: Simulator, x: jax.Array, template: SimState) -> SimState:
    """Packed state -> SimState (the other fields from ``template``)."""
    nq, nv, nr, _ = _layout(sim)
    d = template.data.replace(qpos=x[:nq], qvel=x[nq:nq + nv])
    return template._replace(data=d, pid=powerplant.PIDState(
        integral=x[nq + nv:nq + nv + nr], prev_error=x[nq + nv + nr:]))


def make_simulator(v: Vehicle) -> Simulator:
    """Vehicle -> `Simulator` (builds the MuJoCo and MJX models once)."""
    built = build(v)
    if not np.any(built.mj_model.dof_damping > 0):
        # No joint damping: Euler's implicit-damping refactorisation of M is a no-op; skip it.
        built.mj_model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_EULERDAMP)
    # the programs read the model with its design-written values fixed (`design.put_model`)
    built = dataclasses.replace(built, mjx_model=design_lib.put_model(built.mj_model,
                                                                      built.index))
    opts = aero.options(v)
    return Simulator(built=built, opts=opts, gains=powerplant.gains(v),
                     n_steps=v.n_steps, sample_every=v.sample_every,
                     ground=ground_contact.make(v, built.index),
                     pilot=powerplant.pilot_static(v))
