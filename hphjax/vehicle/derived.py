"""Quantities derived from a vehicle: each rotor's speed, mount and element radii, the
stall angle of its airfoil, and the design-point inflow (axial velocity and the inflow angles
of the closed-form BEMT inflow, thesis eq. 2.50) that validation checks against."""

from __future__ import annotations

import math
from collections.abc import Sequence

from hphjax.vehicle.checks import _finite, _per_element
from hphjax.vehicle.schema import Airfoil, Rotor, Vehicle
from hphjax.vehicle.units import rpm_to_rad_s


def stall_angle_deg(af: Airfoil, i: int = 0) -> float:
    """Attached-flow limit of the drag-polar airfoil, deg: cl_max / cl_alpha."""
    # a scalar, one value for every element, or one per element (see _per_element)
    vals = (af.cl_alpha,) if isinstance(af.cl_alpha, int | float) else tuple(af.cl_alpha)
    cla = vals[0] if len(vals) == 1 else vals[i]
    return math.degrees(af.cl_max / cla)


def rotor_rpm(v: Vehicle, i: int) -> float:
    """Commanded (driven) or nominal (undriven) speed of rotor ``i``, RPM."""
    r = v.rotors[i]
    return v.powerplant.rpm if r.rpm is None else r.rpm


def rotor_parent(v: Vehicle, i: int) -> int:
    """Index of the rotor that rotor ``i`` is mounted on, or -1 for the carrier."""
    m = v.rotors[i].mount
    if m == "carrier":
        return -1
    hits = [k for k, r in enumerate(v.rotors) if r.name == m]
    return hits[0] if len(hits) == 1 and hits[0] != i else -2  # -2: invalid (validate says)


def element_r(r: Rotor) -> tuple[float, ...]:
    """r/R of the element centres of one blade (midpoints of N equal spans past the cutout)."""
    dr = (1.0 - r.root_cutout) / r.n_elements
    return tuple(r.root_cutout + (j + 0.5) * dr for j in range(r.n_elements))


def design_axial_velocity(v: Vehicle, i: int) -> float:
    """Axial velocity through rotor ``i``'s disc at its design point, m/s.

    ``design_axial_velocity`` if given; else, for a rotor mounted on another rotor's blade
    (tip propeller), that blade's speed Omega_parent mount_r R_parent (the main rotor's
    motion seen as axial inflow); else 0 (hover).
    """
    r = v.rotors[i]
    if r.design_axial_velocity is not None:
        return float(r.design_axial_velocity)
    k = rotor_parent(v, i)
    if k < 0:
        return 0.0
    return rpm_to_rad_s(rotor_rpm(v, k)) * r.mount_r * v.rotors[k].radius


def _inflow_angles_deg(n_blades: int, radius: float, x: Sequence[float],
                      chord: Sequence[float], pitch_deg: Sequence[float],
                      cl_alpha: Sequence[float], omega: float, v_axial: float,
                      alpha0_deg: Sequence[float] | None = None) -> tuple[float, ...]:
    """phi_j = atan2(lambda_j Omega R + V, Omega x_j R), deg, per element (N,): lambda_j of
    eq. 2.50 at the element's whole-rotor solidity sigma = Nb c / (pi R), Cl_alpha and pitch
    from zero lift, theta - alpha0 (``alpha0_deg`` None: 0, the symmetric section)."""
    out = []
    a0s = (0.0,) * len(x) if alpha0_deg is None else alpha0_deg
    for xj, c, th_deg, cla, a0 in zip(x, chord, pitch_deg, cl_alpha, a0s):
        a = n_blades * c / (math.pi * radius) * cla  # sigma Cl_alpha
        th = math.radians(th_deg - a0)
        lam = a / 16.0 * (math.sqrt(max(1.0 + 32.0 * th * xj / a, 0.0)) - 1.0) if a > 0 else 0.0
        out.append(math.degrees(math.atan2(lam * omega * radius + v_axial, omega * xj * radius)))
    return tuple(out)


def design_inflow_angles_deg(v: Vehicle, i: int) -> tuple[float, ...]:
    """Inflow angle phi = atan2(lambda Omega R + V, Omega r R) per element of one blade, deg,
    at the design point: axial velocity V (`design_axial_velocity`), speed `rotor_rpm`,
    induced inflow lambda(r) of the thesis's local model (eq. 2.50, whole-rotor solidity,
    no tip loss, out of ground effect) at the described pitch (from zero lift: minus
    ``airfoil.alpha0_deg``).

    Used by `validate` for rotors in axial flow (V != 0, e.g. tip propellers): the effective
    angle of attack pitch - phi (eq. 2.40) must stay below stall there.
    """
    r = v.rotors[i]
    n = r.n_elements
    vax = design_axial_velocity(v, i)
    rpm = rotor_rpm(v, i)
    om = rpm_to_rad_s(rpm) if _finite(rpm) else 0.0
    chord = _per_element(r.chord, n, f"rotors[{i}].chord")
    pitch = _per_element(r.pitch_deg, n, f"rotors[{i}].pitch_deg")
    cla = _per_element(r.airfoil.cl_alpha, n, f"rotors[{i}].airfoil.cl_alpha")
    a0 = _per_element(r.airfoil.alpha0_deg, n, f"rotors[{i}].airfoil.alpha0_deg")
    return _inflow_angles_deg(r.n_blades, r.radius, element_r(r), chord,
                              [x * r.pitch_scale for x in pitch], cla, om, vax, a0)
