"""The model layer: a validated vehicle turned into something that flies. The MJCF build and
its static index (`model`, on the rotor and blade geometry of `geometry`), the traced design
values (`design`), the aerodynamics (`aero`: BEMT, inflow, ground effect, element loads),
ground contact, the powerplant, rider and pilot, the rotation conversions (`rotations`:
quaternions, Euler angles, rotation vectors and matrices), position integration and 3-vector
kernels (`integrate`, `vec3`), the MJX import (`_mjx`), the hover trim every rollout may start
from (`hover`), the time response (`rollout`: `Simulator`, `Trajectory`, the state pack/unpack),
the user-level constructors (`api`) and the check of the results that need float64
(`precision`). Imports only the vehicle layer below it."""
