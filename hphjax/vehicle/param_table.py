"""The rows of the one design-parameter table (`PARAMETERS`, `Parameter`): plain data, no JAX.

Each row holds what `hphjax.vehicle.params` describes: the user name, the `Design` leaf it
writes, units, bounds, config key, tuning scale and the path restrictions. The CLI's help
text reads the table from here without importing JAX; `hphjax.vehicle.params` re-exports
it beside the functions that select parameters and write their values into a design.
"""

from __future__ import annotations

import dataclasses
import math

from hphjax.vehicle.units import RAD_S_PER_RPM

_DEG = math.pi / 180.0


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One row of the table (see the module docstring)."""

    name: str
    leaf: str
    unit: str
    si: float  # user unit -> SI
    bounds: tuple[float, float]  # user units, inclusive
    help: str
    config_key: str  # rotor fields get "rotors.<all|N>." in front
    tune_scale: float
    ref: float = 1.0
    per_rotor: bool = False
    rotors: str = "all"  # every-rotor form touches: "all", "carrier" or "driven"
    component: int | None = None
    changes_period: bool = False
    initial_condition: bool = False


PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    Parameter("dihedral_deg", "dihedral", "deg", _DEG, (-30.0, 30.0),
              "rotor disc tilt about the axis normal to the arm, + = outer edge up",
              "dihedral_deg", 1.0, per_rotor=True, rotors="carrier"),
    Parameter("carrier_z_m", "carrier_z", "m", 1.0, (-10.0, 10.0),
              "carrier COM height above the hub plane", "carrier.com_z", 0.25),
    Parameter("pitch_scale", "pitch_scale", "", 1.0, (0.1, 3.0),
              "collective pitch multiplier (every element pitch of a rotor)", "pitch_scale",
              0.02, per_rotor=True),
    Parameter("mass_scale", "mass_scale", "", 1.0, (0.1, 10.0),
              "blade element mass multiplier", "mass_scale", 0.05, per_rotor=True),
    Parameter("inertia_scale", "inertia_scale", "", 1.0, (0.1, 10.0),
              "blade element own-inertia multiplier", "inertia_scale", 0.05, per_rotor=True),
    Parameter("stiffness_scale", "stiffness_scale", "", 1.0, (0.0, 100.0),
              "blade spring stiffness multiplier (hinge, elastic)", "stiffness_scale", 0.05,
              per_rotor=True),
    Parameter("roll_deg", "attitude", "deg", _DEG, (-90.0, 90.0), "initial roll",
              "initial.roll_deg", 1.0, component=0, initial_condition=True),
    Parameter("pitch_deg", "attitude", "deg", _DEG, (-90.0, 90.0), "initial pitch",
              "initial.pitch_deg", 1.0, component=1, initial_condition=True),
    Parameter("height_m", "height", "m", 1.0, (-10.0, 1000.0),
              "initial hub-plane height above the ground", "initial.height", 0.1,
              initial_condition=True),
    Parameter("vx_m_s", "velocity", "m/s", 1.0, (-30.0, 30.0), "initial velocity, world x",
              "initial.velocity.0", 0.1, component=0, initial_condition=True),
    Parameter("vy_m_s", "velocity", "m/s", 1.0, (-30.0, 30.0),
              "initial velocity, world y (lateral)", "initial.velocity.1", 0.1, component=1,
              initial_condition=True),
    Parameter("vz_m_s", "velocity", "m/s", 1.0, (-30.0, 30.0), "initial velocity, world z",
              "initial.velocity.2", 0.1, component=2, initial_condition=True),
    Parameter("rpm", "omega_cmd", "rpm", RAD_S_PER_RPM, (1.0, 50.0 / RAD_S_PER_RPM),
              "commanded speed of the driven rotors (initial speeds scale with it)", "rpm",
              0.5, per_rotor=True, rotors="driven", changes_period=True),
    Parameter("rotor_spacing_m", "rotor_pos", "m", 1.0, (0.1, 100.0),
              "horizontal hub distance from the vehicle axis (carrier-mounted rotors)",
              "spacing", 0.1, rotors="carrier"),
)}
