"""Hover performance of one rotor from the force function alone (no multi-body model).

CT = T / (rho A (Omega R)^2), CP = P / (rho A (Omega R)^3), FM = CT^1.5 / (sqrt(2) CP)
(Leishman, Principles of Helicopter Aerodynamics, eq. 2.20-2.36).

Two operating points at the same speed, pitch and climb: at the given hub height z/R, in
ground effect (IGE) through kG(z/R) of ``aero.ground_effect`` (`hphjax.model.aero.ground`), and out
of ground effect (OGE: kG = 1, the same rotor with the ground removed). No finite height is
OGE in the model: every curve is below 1 at z/R = 2 (Atlas 0.984), so the label says IGE
with the kG it used. The figure of merit compares the shaft power with the ideal (momentum)
power of the same thrust OUT of ground effect, P_ideal = T^1.5 / sqrt(2 rho A) (eq. P1): in
ground effect the induced power is kG times smaller (thesis eq. 2.54), so FM can exceed 1
there; FM against the ideal power in ground effect, kG P_ideal (eq. P2), is reported beside it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from hphjax.model import aero, model
from hphjax.vehicle.checks import SPEED_OF_SOUND, ensure
from hphjax.vehicle.schema import Vehicle
from hphjax.vehicle.units import rad_s_to_rpm, rpm_to_rad_s


def hover_performance(v: Vehicle, rotor: int = 0, rpm: float | None = None,
                      height_ratio: float = 2.0, climb: float = 0.0) -> dict:
    """Thrust, torque, power and coefficients of ``v.rotors[rotor]`` in axial flight.

    Args:
      rpm: rotor speed (default: the powerplant's commanded speed).
      height_ratio: hub height above ground / R (ground effect through kG(z/R)); the result
        says the height (``hub_height_m``) and the regime (``regime``, ``kG_hub``).
      climb: axial climb velocity, m/s.
    Returns:
      a flat dict: the values at the height (``thrust_N`` ... ``figure_of_merit``), the same
      rotor out of ground effect (``*_oge``), and the figure of merit explained (module doc).
    """
    ensure(0 <= rotor < v.n_rotors, "rotor", rotor, f"0..{v.n_rotors - 1}")
    ensure(math.isfinite(height_ratio) and 0 < height_ratio <= 1000, "height_ratio",
           height_ratio, "0 < z/R <= 1000 (--height-ratio)")
    ensure(math.isfinite(climb) and -50 <= climb <= 50, "climb", climb,
           "-50..50 m/s (--climb, the axial climb velocity)")
    rpm = v.powerplant.rpm if rpm is None else rpm
    r = v.rotors[rotor]
    rpm_max = min(2000.0, rad_s_to_rpm(SPEED_OF_SOUND / r.radius))
    ensure(math.isfinite(rpm) and 0 < rpm <= rpm_max, "rpm", rpm,
           f"0 < rpm <= {rpm_max:.4g} (a tip speed below the speed of sound, "
           f"{SPEED_OF_SOUND:g} m/s, for rotors[{rotor}].radius={r.radius:g} m)")
    b = model.build(v)
    props = aero.element_props(v, b.index)
    omega = rpm_to_rad_s(rpm)
    opts = aero.options(v)
    rho = v.env.rho
    area = math.pi * r.radius**2
    vt = omega * r.radius
    sel = np.asarray(b.index.el_rotor) == rotor

    def point(o: aero.AeroOptions) -> tuple[float, float, float, Any]:
        T, Q, P, diag = aero.hover_loads(props, o, b.index, jnp.full(v.n_rotors, omega),
                                         height_ratio, climb)
        return float(T[rotor]), float(Q[rotor]), float(P[rotor]), diag

    T, Q, P, diag = point(opts)
    T0, Q0, P0, _ = point(dataclasses.replace(opts, ground_effect="none"))
    kg = float(aero.ground_factor(height_ratio, v.aero.ground_effect,
                                  v.aero.ge_z_over_r or None, v.aero.ge_kg or None,
                                  v.aero.ge_min_height_ratio, v.aero.ge_cb_floor))
    ct, cp = T / (rho * area * vt**2), P / (rho * area * vt**3)
    ct0, cp0 = T0 / (rho * area * vt**2), P0 / (rho * area * vt**3)

    def fm(c_t: float, c_p: float) -> float:
        return max(c_t, 0.0) ** 1.5 / (math.sqrt(2) * c_p) if c_p > 0 else 0.0

    ideal = T**1.5 / math.sqrt(2 * rho * area) if T > 0 else 0.0  # (P1), OGE
    oge = kg == 1.0
    regime = ("OGE (kG = 1)" if oge else
              f"IGE: kG = {kg:.4g} at z/R = {height_ratio:g} ({v.aero.ground_effect} curve); "
              "out of ground effect means kG = 1, the *_oge values")
    return {
        "rotor": r.name, "rpm": rpm, "pitch_deg": np.degrees(np.asarray(props.pitch)[sel]).mean(),
        "height_ratio": height_ratio, "hub_height_m": height_ratio * r.radius,
        "ground_effect": v.aero.ground_effect, "regime": regime, "inflow": v.aero.inflow,
        "elements_per_blade": r.n_elements, "thrust_N": T, "torque_Nm": Q, "power_W": P,
        "CT": ct, "CP": cp, "figure_of_merit": fm(ct, cp),
        "ideal_power_W": ideal,
        "ideal_power_ige_W": kg * ideal,  # (P2)
        "figure_of_merit_ige_ideal": kg * ideal / P if P > 0 else 0.0,
        "figure_of_merit_note": (
            "figure_of_merit = ideal_power_W / power_W with the ideal (momentum) power OUT of "
            "ground effect, T^1.5/sqrt(2 rho A): it can exceed 1 in ground effect, where the "
            "induced power is kG times smaller; figure_of_merit_ige_ideal uses kG times that "
            "ideal; figure_of_merit_oge is the OGE rotor's"),
        "thrust_oge_N": T0, "torque_oge_Nm": Q0, "power_oge_W": P0, "CT_oge": ct0,
        "CP_oge": cp0, "figure_of_merit_oge": fm(ct0, cp0),
        "tip_reynolds": vt * float(np.mean(np.asarray(props.chord)[sel])) / v.env.nu,
        "kG_hub": kg,
        "stalled_elements": int(np.asarray(diag["stalled"])[sel].sum()),
    }
