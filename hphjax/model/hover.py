"""Hover trim: the equilibrium a vehicle hovers at, and the state a simulation starts from.

At hover the carrier is at rest and every rotor turns at a constant speed, so every
generalized force vanishes (MuJoCo's ``qfrc_smooth = qfrc_passive - qfrc_bias +
qfrc_actuator + J^T f_applied``, with the BEMT and ground loads as applied forces):

* carrier vertical (free carrier only): thrust + ground force = weight, with ground effect
  (thesis eq. 2.54-2.55, through the force function itself);
* each driven hub: the drive torque equals the aerodynamic torque, Q = Q_aero; the PID speed
  loop then holds it with zero speed error, so its integral is Q / Ki (thesis app. A.2:
  Q = Kp e + Ki int e + Kd de/dt with e = 0);
* each undriven hub (a free bearing: Da Vinci III's main rotor, turned by its tip
  propellers): the net torque about its axis is zero; its speed is an unknown, solved by
  Newton at every candidate value of the free variable.

One variable is free: the hover ``height`` (given collective and rpm), the ``collective``
(a common factor on every rotor's pitch scale, given height and rpm) or the ``rpm`` (a common
factor on the driven rotors' speed commands, given height and collective); a fixed carrier
(test stand) has ``none`` (only the torque balance). The free variable is found by scanning
its range on a grid for the sign change of the vertical force (the highest height, or the
lowest collective / rpm, that balances the weight) and refining by bisection: a fixed number
of force evaluations, so `trim` is pure (jit, vmap, grad through the bisection's end points
is not meaningful: use the orbit for derivatives).

Loads are averaged over ``n_phase`` blade azimuths of one blade passage (a two-bladed rotor's
loads repeat every half revolution; at a level disc they do not vary at all). Blades sit at
their spring reference (no coning): for hinged or elastic blades the trim is the rigid-blade
equilibrium, and `hphjax.analysis.orbit` refines it to the periodic orbit.

Per rotor the result carries thrust, torque, power and the hover coefficients (Leishman,
Principles of Helicopter Aerodynamics, eq. 2.21, 2.29, 2.44): CT = T / (rho A (Omega R)^2),
CP = P / (rho A (Omega R)^3), FM = CT^{3/2} / (sqrt 2 CP), and the ground-effect factor kG at
the hub height.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import jax
import jax.numpy as jnp
import numpy as np

from hphjax.model import aero
from hphjax.model._mjx import mjx
from hphjax.model.aero import inflow_dynamic
from hphjax.model.aero.ground import ground_factor
from hphjax.model.design import Design
from hphjax.model.loads import external_loads
from hphjax.vehicle.errors import ConfigError
from hphjax.vehicle.units import rad_s_to_rpm

if TYPE_CHECKING:
    from hphjax.model.powerplant import SimulatorLike

FREE = ("height", "collective", "rpm", "none")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class TrimResult:
    """Hover trim of one design (arrays; a leading batch axis under vmap). nr = rotors.

    free: the free variable (static). value: () its trimmed value (m above the ground for
    height; the factor on the design's pitch scales for collective; the factor on the driven
    rotors' speed commands for rpm; 0 for none). ok: () bool, a trim exists in the range.
    height: () m hub-plane height. omega: (nr,) rad/s. drive_torque, aero_torque: (nr,) N m
    (spin sense; zero drive on undriven rotors). thrust: (nr,) N along each hub axis.
    power: (nr,) W shaft power. ct, cp, fm, kg: (nr,). weight: () N. vertical_force: ()
    N, the residual net vertical force at the trim. thrust_to_weight: () the total thrust /
    weight at the trim. best_thrust_to_weight, best_value: () the largest T/W over the free
    variable's range, and where (for the "no trim" message). lo, hi: () the range scanned.
    pid_integral: (nr,) the PID integral that holds the drive torque. scan_values,
    scan_thrust_to_weight: (n_grid,) the scanned free variable and the vertical lift /
    weight there (the curve whose crossing of 1 is the trim; empty for ``none``).
    """

    value: jax.Array
    ok: jax.Array
    height: jax.Array
    omega: jax.Array
    drive_torque: jax.Array
    aero_torque: jax.Array
    thrust: jax.Array
    power: jax.Array
    ct: jax.Array
    cp: jax.Array
    fm: jax.Array
    kg: jax.Array
    weight: jax.Array
    vertical_force: jax.Array
    thrust_to_weight: jax.Array
    best_thrust_to_weight: jax.Array
    best_value: jax.Array
    lo: jax.Array
    hi: jax.Array
    pid_integral: jax.Array
    scan_values: jax.Array
    scan_thrust_to_weight: jax.Array
    free: str = dataclasses.field(default="height", metadata=dict(static=True))

    def explain(self) -> str:
        """One line: where the trim is, or why there is none (concrete values)."""
        unit = {"height": " m", "collective": " x pitch", "rpm": " x rpm", "none": ""}
        u = unit[self.free]
        if bool(self.ok) and self.free == "none":
            return (f"trim: torques balanced at hub height {float(self.height):.6g} m, "
                    f"rotor thrust {float(np.sum(self.thrust)):.5g} N, shaft power "
                    f"{float(np.sum(self.power)):.5g} W")
        if bool(self.ok):
            what = ("" if self.free == "height" else
                    f"{self.free} factor {float(self.value):.6g}, ")
            return (f"trim: {what}hub height {float(self.height):.6g} m, weight "
                    f"{float(self.weight):.5g} N, shaft power {float(np.sum(self.power)):.5g} W")
        tw, at = float(self.best_thrust_to_weight), float(self.best_value)
        lo, hi = float(self.lo), float(self.hi)
        if tw < 1.0:
            return (f"no hover trim: thrust/weight is at most {tw:.4f} (at {self.free} = "
                    f"{at:.4g}{u}) over {self.free} {lo:.4g}..{hi:.4g}{u}")
        return (f"no hover trim: thrust exceeds the weight over the whole range {self.free} "
                f"{lo:.4g}..{hi:.4g}{u} (thrust/weight >= {float(self.thrust_to_weight):.4f}):"
                " the vehicle climbs out of ground effect")

    def to_dict(self) -> dict:
        """JSON-able per-rotor table and totals (concrete values)."""
        rows = [{k: float(np.asarray(getattr(self, k))[i]) for k in
                 ("omega", "drive_torque", "aero_torque", "thrust", "power", "ct", "cp", "fm",
                  "kg", "pid_integral")} for i in range(np.asarray(self.omega).shape[0])]
        for r in rows:
            r["rpm"] = rad_s_to_rpm(r["omega"])
        return {"free": self.free, "ok": bool(self.ok), "value": float(self.value),
                "height_m": float(self.height), "weight_N": float(self.weight),
                "thrust_N": float(np.sum(self.thrust)), "power_W": float(np.sum(self.power)),
                "thrust_to_weight": float(self.thrust_to_weight),
                "vertical_force_residual_N": float(self.vertical_force),
                "best_thrust_to_weight": float(self.best_thrust_to_weight),
                "best_value": float(self.best_value), "range": [float(self.lo),
                                                                 float(self.hi)],
                "message": self.explain(), "rotors": rows,
                "scan": {"values": np.asarray(self.scan_values).tolist(),
                         "thrust_to_weight": np.asarray(self.scan_thrust_to_weight).tolist()}}


def _free_value_design(sim: SimulatorLike, design: Design, free: str,
                       value: jax.Array) -> Design:
    """The design with the free variable at ``value`` (traced)."""
    if free == "height":
        return design.replace(height=sim.vehicle.env.ground_z + value)
    if free == "collective":
        return design.replace(pitch_scale=design.pitch_scale * value)
    if free == "rpm":
        driven = jnp.asarray(sim.index.driven_mask())
        return design.replace(omega_cmd=jnp.where(driven, design.omega_cmd * value,
                                                  design.omega_cmd))
    return design


def _range(sim: SimulatorLike, design: Design, free: str) -> tuple[float, float]:
    """Scanned range of the free variable (static floats)."""
    if free == "height":
        R = float(np.max(sim.index.radius))
        return 0.05 * R, 20.0 * R
    if free == "collective":
        return 0.1, 3.0
    if free == "rpm":
        return 0.05, 3.0
    return 0.0, 0.0


def _generalized_forces(sim: SimulatorLike, design: Design, omega: jax.Array,
                        phase: jax.Array) -> dict:
    """qfrc_smooth with zero drive at the hover state: carrier at rest and level (yaw kept),
    hubs at speeds ``omega`` (nr,) rad/s and azimuth ``phase`` x (2 pi / Nb). Returns the
    vertical generalized force (free carrier), the hub generalized forces (nr,) (spin sense)
    and the aero outputs."""
    idx = sim.index
    flat = design.replace(attitude=design.attitude * jnp.array([0.0, 0.0, 1.0]),
                          velocity=jnp.zeros_like(design.velocity),
                          rates=jnp.zeros_like(design.rates), omega0=omega)
    mx, props = sim.model(flat)
    st = sim.init_state(mx, flat)
    d = st.data
    spin = jnp.asarray(idx.spin, d.qpos.dtype)
    az = spin * phase * 2 * jnp.pi / jnp.asarray(idx.n_blades, d.qpos.dtype)
    d = d.replace(qpos=d.qpos.at[np.asarray(idx.hub_qpos)].add(az))
    d = mjx.fwd_position(mx, d)
    d = mjx.fwd_velocity(mx, d)
    if sim.opts.inflow == "pitt_peters":
        # the dynamic inflow's steady state is the momentum inflow of the thrust it produces
        # (relaxed by the state's own update with a long step, i.e. d nu/dt -> 0)
        radius = jnp.asarray(idx.radius, d.qvel.dtype)

        def fp(nu: jax.Array, _x: None) -> tuple[jax.Array, None]:
            pr = dataclasses.replace(props, inflow_state=nu[idx.el_rotor])
            _, o = aero.aero_loads(mx, idx, pr, sim.opts, d, sim.vehicle.env.ground_z)
            return inflow_dynamic.update(nu, o["inflow_thrust"], o["rotor_vc"], sim.opts.rho,
                                         radius, 100.0), None

        nu, _ = jax.lax.scan(fp, jnp.full(idx.n_rotors, 1.0, d.qvel.dtype), None, length=30)
    else:
        nu = None
    xfrc, xg, out = external_loads(sim, mx, props, nu, d)
    if xg is not None:
        xfrc = xfrc + xg
    d = d.replace(xfrc_applied=xfrc, ctrl=jnp.zeros(mx.nu, d.qvel.dtype))
    d = mjx.fwd_actuation(mx, d)
    d = mjx.fwd_acceleration(mx, d)
    q = d.qfrc_smooth
    hub = spin * q[np.asarray(idx.hub_dof)]
    fz = q[2] if idx.carrier_free else jnp.zeros((), q.dtype)
    weight = jnp.sum(mx.body_mass) * sim.vehicle.env.g
    return dict(fz=fz, hub=hub, thrust=out["thrust"], aero_torque=out["aero_torque"],
                weight=weight, hub_z=d.xpos[np.asarray(idx.rotor_body), 2])


def _phase_mean(sim: SimulatorLike, design: Design, omega: jax.Array,
                n_phase: int) -> dict[str, jax.Array]:
    phases = jnp.arange(n_phase, dtype=design.height.dtype) / n_phase
    outs = jax.vmap(lambda ph: _generalized_forces(sim, design, omega, ph))(phases)
    return jax.tree.map(lambda a: jnp.mean(a, axis=0), outs)


@functools.lru_cache(maxsize=32)
def _balanced_jit(sim: SimulatorLike, n_phase: int, newton: int
                  ) -> Callable[[Design], dict[str, jax.Array]]:
    """One jitted `_balanced` per simulator and options: the trim's shape pass and its
    scan trace the force evaluation once."""
    return jax.jit(lambda d: _balanced(sim, d, n_phase, newton))


def _balanced(sim: SimulatorLike, design: Design, n_phase: int, newton: int) -> dict:
    """Loads at hover with the undriven rotors' speeds solved for zero hub torque."""
    idx = sim.index
    undriven = ~idx.driven_mask()
    omega = design.omega_cmd
    if np.any(undriven):
        sel = np.nonzero(undriven)[0]

        def resid(w: jax.Array) -> jax.Array:
            return _phase_mean(sim, design, omega.at[sel].set(w), n_phase)["hub"][sel]

        def newton_step(w: jax.Array, _: None) -> tuple[jax.Array, None]:
            r, J = resid(w), jax.jacfwd(resid)(w)
            step = jnp.linalg.solve(J, -r)
            return jnp.clip(w + step, 0.2 * w, 5.0 * w), None

        w, _ = jax.lax.scan(newton_step, omega[sel], None, length=newton)
        omega = omega.at[sel].set(w)
    out = _phase_mean(sim, design, omega, n_phase)
    out["omega"] = omega
    return out


def trim(sim: SimulatorLike, design: Design, free: str = "height", *, n_grid: int = 48,
         n_bisect: int = 52, n_phase: int = 4, newton: int = 6) -> TrimResult:
    """Hover equilibrium of one design with ``free`` the unknown (pure; jit / vmap).

    Args:
      sim: the vehicle's `hphjax.model.rollout.Simulator`.
      design: the design (its attitude, velocity and rates are ignored: hover is level and
        at rest; the heading is kept).
      free: ``height`` | ``collective`` | ``rpm`` | ``none`` (fixed carriers: only
        ``none``; for a free carrier ``none`` trims the torques at the design's height).
      n_grid, n_bisect: scan points and bisection steps of the free variable.
      n_phase: blade azimuths averaged per evaluation. newton: Newton steps for the speed
        of undriven rotors.
    Returns: `TrimResult` (``ok`` False where no trim exists in the range: see `explain`).
    """
    if free not in FREE:
        raise ConfigError(f"trim free={free!r} is invalid: allowed {', '.join(FREE)}")
    if not sim.index.carrier_free and free != "none":
        raise ConfigError(f"trim free={free!r} is invalid for a fixed carrier (test stand): "
                          "allowed none (the stand holds the height)")
    lo, hi = _range(sim, design, free)
    dtype = design.height.dtype

    balanced = _balanced_jit(sim, n_phase, newton)

    def at(value: jax.Array) -> tuple[Design, dict[str, jax.Array]]:
        d = _free_value_design(sim, design, free, value)
        return d, balanced(d)

    if free == "none":
        value = jnp.zeros((), dtype)
        d, out = at(value)
        ok = jnp.asarray(True) if not sim.index.carrier_free else \
            jnp.abs(out["fz"]) < 1e-6 * out["weight"]
        best_tw = (out["fz"] + out["weight"]) / out["weight"]
        best_at = value
        grid, tw = jnp.zeros(0, dtype), jnp.zeros(0, dtype)
    else:
        if free == "height":  # log-spaced: ground effect changes fastest near the ground
            grid = jnp.exp(jnp.linspace(math.log(lo), math.log(hi), n_grid)).astype(dtype)
        else:
            grid = jnp.linspace(lo, hi, n_grid, dtype=dtype)
        sign_a = 1.0 if free == "height" else -1.0  # sign of fz at the bracket's lower end

        def bracket(fz: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
            above = fz > 0.0  # net upward force
            if free == "height":
                # the highest crossing from "lifts" (below) to "sinks" (above): hover height
                cross = above[:-1] & ~above[1:]
                k = (n_grid - 2) - jnp.argmax(cross[::-1])
            else:  # the lowest collective / rpm that lifts
                cross = ~above[:-1] & above[1:]
                k = jnp.argmax(cross)
            return grid[k], grid[k + 1], jnp.any(cross)

        # One scan, one copy of the force evaluation in the compiled program (the compile
        # is the cost): steps 0..n_grid-1 scan the grid, then bisection, then the midpoint.
        def body(c: tuple[jax.Array, jax.Array, jax.Array, jax.Array, dict[str, jax.Array],
                          jax.Array], k: jax.Array,
                 ) -> tuple[tuple[jax.Array, jax.Array, jax.Array, jax.Array,
                                  dict[str, jax.Array], jax.Array], None]:
            fzg, a, b, ok, _, _ = c
            x = jnp.where(k < n_grid, grid[jnp.minimum(k, n_grid - 1)], 0.5 * (a + b))
            o = at(x)[1]
            fzg = jnp.where(k < n_grid, fzg.at[jnp.minimum(k, n_grid - 1)].set(o["fz"]), fzg)
            a2, b2, ok2 = bracket(fzg)
            same = jnp.sign(o["fz"]) == sign_a
            bis = k >= n_grid
            a = jnp.where(k == n_grid - 1, a2, jnp.where(bis & same, x, a))
            b = jnp.where(k == n_grid - 1, b2, jnp.where(bis & ~same, x, b))
            ok = jnp.where(k == n_grid - 1, ok2, ok)
            return (fzg, a, b, ok, o, x), None

        o0 = jax.eval_shape(lambda x: at(x)[1], grid[0])
        o0 = jax.tree.map(lambda t: jnp.zeros(t.shape, t.dtype), o0)
        c0 = (jnp.zeros(n_grid, dtype), grid[0], grid[-1], jnp.asarray(False), o0, grid[0])
        (fzg, a, b, ok, out, value), _ = jax.lax.scan(body, c0,
                                                       jnp.arange(n_grid + n_bisect + 1))
        # (the last step evaluated the midpoint of the final bracket: value, out)
        d = _free_value_design(sim, design, free, value)
        weight = out["weight"]
        tw = (fzg + weight) / weight
        j = jnp.argmax(tw)
        best_tw, best_at = tw[j], grid[j]
    return _result(sim, d, out, free, value, ok, best_tw, best_at, lo, hi, grid, tw)


def _result(sim: SimulatorLike, d: Design, out: dict[str, jax.Array], free: str,
            value: jax.Array, ok: jax.Array, best_tw: jax.Array, best_at: jax.Array, lo: float,
            hi: float, grid: jax.Array, tw: jax.Array) -> TrimResult:
    idx = sim.index
    driven = jnp.asarray(idx.driven_mask())
    omega = out["omega"]
    q = jnp.where(driven, -out["hub"], 0.0)  # the drive that cancels the hub's net torque
    thrust = out["thrust"]
    power = q * omega
    rho = sim.opts.rho
    R = jnp.asarray(idx.radius, omega.dtype)
    A = jnp.pi * R**2
    tip = jnp.maximum(jnp.abs(omega) * R, 1e-12)
    ct = thrust / (rho * A * tip**2)
    # shaft power of a driven rotor = its aero torque x speed at trim (undriven: aero too)
    p_aero = out["aero_torque"] * omega
    cp = p_aero / (rho * A * tip**3)
    fm = jnp.where(cp > 0, jnp.maximum(ct, 0.0) ** 1.5 / (math.sqrt(2.0) * cp), 0.0)
    zr = (out["hub_z"] - sim.vehicle.env.ground_z) / R
    o = sim.opts
    kg = ground_factor(zr, o.ground_effect, o.ge_z_over_r or None, o.ge_kg or None,
                       o.ge_min_height_ratio, o.ge_cb_floor)
    ki = sim.gains.ki
    integral = q / ki if ki else jnp.zeros_like(q)
    hub_z0 = d.height
    return TrimResult(value=jnp.asarray(value), ok=jnp.asarray(ok), height=hub_z0,
                      omega=omega, drive_torque=q, aero_torque=out["aero_torque"],
                      thrust=thrust, power=power, ct=ct, cp=cp, fm=fm, kg=kg,
                      weight=out["weight"], vertical_force=out["fz"],
                      thrust_to_weight=(out["fz"] + out["weight"]) / out["weight"],
                      best_thrust_to_weight=jnp.asarray(best_tw),
                      best_value=jnp.asarray(best_at), lo=jnp.asarray(lo, omega.dtype),
                      hi=jnp.asarray(hi, omega.dtype), pid_integral=integral,
                      scan_values=grid, scan_thrust_to_weight=tw, free=free)


def trimmed_design(sim: SimulatorLike, design: Design, tr: TrimResult) -> Design:
    """The design started on its trim: free variable set, rotors at their trimmed speeds,
    PID integrals at the steady torque. The design's initial attitude, velocity and rates
    are kept (a perturbation on top of the trim)."""
    d = _free_value_design(sim, design, tr.free, tr.value)
    return d.replace(omega0=tr.omega, pid_integral0=tr.pid_integral)
