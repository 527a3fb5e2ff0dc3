"""The one check of the results that need float64 (``jax_enable_x64``).

JAX computes in float32 unless ``jax_enable_x64`` is on: `hphjax.configure` (float64 by
default) or the CLI turns it on, ``import hphjax`` does not. The rollout, the trim and the
figures of merit work in float32 too; the orbit solver (residuals of 1e-12), the N4SID
identifications and the eigenvalue derivatives do not, and their public functions refuse
float32 through `require_float64`.
"""

from __future__ import annotations

import jax
import numpy as np
import numpy.typing as npt

from hphjax.vehicle.errors import ConfigError


def require_float64(what: str, why: str = "", dtype: npt.DTypeLike | None = None) -> None:
    """A one-line `ConfigError` naming ``what`` (and ``why``) unless JAX runs in float64 and,
    where given, ``dtype`` (of the design's arrays, maybe built before float64 was turned on)
    is float64."""
    # jax's Config holds its options as dynamic attributes, which its hints do not list
    x64 = bool(jax.config.jax_enable_x64)  # type: ignore[attr-defined]
    if x64 and (dtype is None or np.dtype(dtype) == np.float64):
        return
    why = f" ({why})" if why else ""
    raise ConfigError(f"{what} needs float64{why}: call hphjax.configure() (or "
                      "jax.config.update(\"jax_enable_x64\", True)) before building the "
                      "simulator and its designs")
