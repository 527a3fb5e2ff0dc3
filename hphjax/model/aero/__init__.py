"""BEMT aerodynamics (thesis sec. 2.4): pure JAX force functions of the body states."""

from hphjax.model.aero.bemt import AeroOptions, ElementProps, element_forces, section_forces
from hphjax.model.aero.forces import aero_loads, element_props, hover_loads, options
from hphjax.model.aero.ground import ground_factor, kg_atlas, kg_cheeseman_bennett, kg_hayden

__all__ = ["AeroOptions", "ElementProps", "aero_loads", "element_forces", "element_props",
           "ground_factor", "hover_loads", "kg_atlas", "kg_cheeseman_bennett", "kg_hayden",
           "options", "section_forces"]
