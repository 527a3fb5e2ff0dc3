"""The pilot: what power the rider is asked for, inside the rider's envelope.

Two laws (``pilot.law``):

``profile``  a commanded-power profile over the flight: the short-duration climb power, then a
    hold power,
        P_dem(t) = P_climb  (t < t_climb),   P_hold  (t >= t_climb)                     (P1)

``hold``     a height-holding pilot: a PI law from the height error he sees, delayed by his
    reaction time tau_d, to a power demand,
        e(t) = h_ref - h(t - tau_d),   P_dem = P_ff + k_p e + k_i int e dt               (P2)
    with conditional-integration anti-windup (the integral freezes while the demand lies
    outside [0, P_env] in the direction of e). A human reaction delay of 0.2-0.3 s and the
    crossover model of McRuer & Jex (1967, IEEE Trans HFE-8:231) motivate the delay line.

Both then pass the power-rate limit r (a rider cannot step his effort),
        P_cmd(t + dt) = P_cmd(t) + clip(P_dem - P_cmd(t), -r dt, r dt)                   (P3)
and the rider's envelope (`hphjax.model.rider.envelope`, eq. R4: the power-duration limit over the
elapsed flight through the W' balance),
        P* = clip(P_cmd, 0, P_env(W_bal))                                                (P4)
The command kept for the next step is P* itself: the rate limit acts on what the rider
delivers, so an exhausted rider cannot jump back up when W' recovers.

The height the pilot sees is the hub-plane height (the carrier frame origin), from a delay
line of ``round(tau_d / dt)`` steps (static) carried in `hphjax.model.rider.RiderState.delay`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from hphjax.model.rider import RiderParams

LAWS = ("profile", "hold")


@dataclasses.dataclass(frozen=True)
class PilotStatic:
    """Static (untraced) pilot structure: the law and the delay-line length in steps."""

    law: str = "hold"
    delay_steps: int = 0


def power_command(p: RiderParams, ps: PilotStatic, t: jax.Array, h_seen: jax.Array,
                  power_cmd: jax.Array, integral: jax.Array, p_env: jax.Array,
                  dt: float) -> tuple[jax.Array, jax.Array, jax.Array]:
    """One pilot step: (P* () W, new rate-limited command () W, new integral () m s).

    Args: t () s elapsed flight time; h_seen () m the (delayed) height the pilot sees;
      power_cmd () W the previous command; integral () m s; p_env () W the envelope (R4).
    """
    if ps.law == "profile":
        dem = jnp.where(t < p.climb_time, p.climb_power, p.hold_power)  # (P1)
        new_int = integral
    else:
        e = p.target_height - h_seen
        dem = p.feedforward + p.kp * e + p.ki * integral  # (P2)
        windup = ((dem > p_env) & (e > 0)) | ((dem < 0) & (e < 0))
        new_int = jnp.where(windup, integral, integral + e * dt)
    step = p.rate_limit * dt
    cmd = jnp.clip(power_cmd + jnp.clip(dem - power_cmd, -step, step), 0.0, p_env)  # (P3-P4)
    return cmd, cmd, new_int


def push_delay(delay: jax.Array, h: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Delay line: (the height seen now (), the new line (nd,)); nd = 0 sees ``h`` itself."""
    if delay.shape[0] == 0:
        return h, delay
    return delay[0], jnp.concatenate([delay[1:], h[None]])
