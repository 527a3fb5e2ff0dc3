"""Ground effect on the inflow: kG(z/R) (thesis eq. 2.54-2.55), a family of published curves.

The thesis defines kG = P_IGE / P_OGE (2.54), the ratio of the induced powers in and out of
ground effect at the same thrust, and applies it to the inflow at every radial station,
lambda_IGE(r) = kG lambda_OGE(r) (2.55): at equal thrust the induced power is T v_i, so the
power ratio and the induced-velocity ratio are one number. Every curve below is used as that
inflow factor. Out of ground effect (OGE) means kG = 1; z/R = 2 is not OGE for any of them.

Curves (``aero.ground_effect``; z = hub height above the ground, R = rotor radius):

- ``atlas`` (default; G-A): kG = 1 / (1 + (R / 4z)^2), the inflow factor of the public
  AeroVelo Atlas design code (GitHub thearn/Atlas, which writes v_i / (1 + (R/4h)^2)). It has
  the horizontal asymptote 1 the thesis asks for, is 0.984 at z/R = 2 and stays positive at
  HPH heights (0.138 at z/R = 0.1, 0.265 at 0.15, 0.39 at 0.2).
- ``cheeseman_bennett`` (G-CB): kG = max(1 - (R / 4z)^2, floor), Cheeseman & Bennett, "The
  effect of the ground on a helicopter rotor in forward flight", ARC R&M 3021, 1955 (the
  method of images for a point source at the rotor, hover limit; their T_IGE / T_OGE at
  constant power is 1 / (1 - (R/4z)^2), whose inverse is the inflow factor here). The curve
  is 0 at z/R = 0.25 and negative below, where it has no meaning: it is held at the documented
  floor ``aero.ge_cb_floor`` [0.1] (reached at z/R = 1 / (4 sqrt(1 - floor)) = 0.264 for 0.1),
  so below about z/R = 0.26 this model gives a constant, height-independent ground effect.
- ``hayden`` (G-H): kG = min(1, 1 / (0.9926 + 0.0379 (2R / z)^2)), J. S. Hayden, "The effect
  of the ground on helicopter hovering power required", AHS 32nd Annual National V/STOL
  Forum, Washington DC, 1976: a fit of the hover power ratio P_IGE / P_OGE at equal thrust
  from flight tests, used here, as eq. 2.54 defines it, as the inflow factor. The fit tends to
  1 / 0.9926 = 1.0075 far from the ground (a fitting artefact: it crosses 1 at z/R = 4.53);
  it is capped at 1 so that OGE means kG = 1. 0.129 at z/R = 0.15, 0.062 at 0.1.
- ``table``: a user curve kG(z/R) (``ge_z_over_r``, ``ge_kg``), linearly interpolated and held
  constant outside its range.
- ``none``: kG = 1.

Every curve's argument is clamped below at ``aero.ge_min_height_ratio`` [0.02].

The functions take the array module ``xp`` (default ``jax.numpy``; ``numpy`` for the plain
numpy BEMT of `hphjax_bench.peers_numpy`), so that both evaluate the same closed forms.

How kG enters (`hphjax.vehicle.schema.Aero.ground_effect_mode`):
- ``scale_inflow`` (thesis eq. 2.55): the out-of-ground-effect inflow is solved first and then
  multiplied by kG: lambda_IGE(r) = kG lambda_OGE(r).
- ``momentum``: kG enters the momentum balance, dCT = 4 F lambda^2 r dr / kG^2, so that the
  inflow and the thrust it produces are consistent (the same thrust needs kG times the
  OGE inflow); in the closed forms F is replaced by F / kG^2.
"""

from __future__ import annotations

import types
from typing import overload

import jax
import jax.numpy as jnp
import numpy as np
import numpy.typing as npt

MODELS = ("atlas", "cheeseman_bennett", "hayden", "none", "table")
CB_FLOOR = 0.1  # default floor of the Cheeseman-Bennett kG (config: aero.ge_cb_floor)


@overload
def kg_atlas(z_over_r: float, xp: types.ModuleType = jnp) -> float: ...


@overload
def kg_atlas(z_over_r: jax.Array, xp: types.ModuleType = jnp) -> jax.Array: ...


@overload
def kg_atlas(z_over_r: np.ndarray, xp: types.ModuleType = jnp) -> np.ndarray: ...


def kg_atlas(z_over_r: float | jax.Array | np.ndarray,
             xp: types.ModuleType = jnp) -> float | jax.Array | np.ndarray:
    """kG = 1 / (1 + (1 / (4 z/R))^2) (G-A). Any shape (a float for a float)."""
    return 1.0 / (1.0 + (0.25 / z_over_r) ** 2)


def kg_cheeseman_bennett(z_over_r: float | jax.Array | np.ndarray, floor: float = CB_FLOOR,
                         xp: types.ModuleType = jnp) -> jax.Array | np.ndarray:
    """kG = max(1 - (1 / (4 z/R))^2, floor) (G-CB). Any shape."""
    return xp.maximum(1.0 - (0.25 / z_over_r) ** 2, floor)


def kg_hayden(z_over_r: float | jax.Array | np.ndarray,
              xp: types.ModuleType = jnp) -> jax.Array | np.ndarray:
    """kG = min(1, 1 / (0.9926 + 0.0379 (2 / (z/R))^2)) (G-H). Any shape."""
    return xp.minimum(1.0 / (0.9926 + 0.0379 * (2.0 / z_over_r) ** 2), 1.0)


@overload
def ground_factor(z_over_r: float | jax.Array | np.ndarray, model: str,
                  table_z: npt.ArrayLike | None = None, table_kg: npt.ArrayLike | None = None,
                  min_ratio: float = 0.02, cb_floor: float = CB_FLOOR) -> jax.Array: ...


@overload
def ground_factor(z_over_r: float | jax.Array | np.ndarray, model: str,
                  table_z: npt.ArrayLike | None = None, table_kg: npt.ArrayLike | None = None,
                  min_ratio: float = 0.02, cb_floor: float = CB_FLOOR, *,
                  xp: types.ModuleType) -> jax.Array | np.ndarray: ...


def ground_factor(z_over_r: float | jax.Array | np.ndarray, model: str,
                  table_z: npt.ArrayLike | None = None, table_kg: npt.ArrayLike | None = None,
                  min_ratio: float = 0.02, cb_floor: float = CB_FLOOR,
                  xp: types.ModuleType = jnp) -> jax.Array | np.ndarray:
    """kG at height ratio z/R (any shape), its argument clamped below at ``min_ratio``.

    Args:
      z_over_r: height of the point (hub or element) above the ground / R, any shape.
      model: one of `MODELS`. table_z, table_kg: the ``table`` curve (increasing z/R).
      cb_floor: the floor of ``cheeseman_bennett``.
      xp: the array module, ``jax.numpy`` (default) or ``numpy``.
    Returns:
      kG, the shape of ``z_over_r``.
    """
    zr = xp.maximum(z_over_r, min_ratio)
    if model == "none":
        return xp.ones_like(zr)
    if model == "atlas":
        return kg_atlas(zr, xp)
    if model == "cheeseman_bennett":
        return kg_cheeseman_bennett(zr, cb_floor, xp)
    if model == "hayden":
        return kg_hayden(zr, xp)
    if model == "table":
        return xp.interp(zr, xp.asarray(table_z), xp.asarray(table_kg))
    raise ValueError(f"aero.ground_effect={model!r} is invalid: allowed {' | '.join(MODELS)}")
