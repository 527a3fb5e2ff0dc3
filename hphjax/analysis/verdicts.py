"""The verdict and status vocabularies and the Floquet verdict rule: one home, shared by the
orbit, the identification, the sweep, its store and the reports (no dependencies: the text and
figure modules read them without JAX).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import jax
    import numpy as np

VERDICTS = ("stable", "neutral", "unstable", "no-trim")
"""Floquet verdict codes 0..3 (`hphjax.analysis.orbit.FloquetResult.verdict`); "no-trim": no
periodic orbit was found."""
FLOQUET_VERDICT = dict(enumerate(VERDICTS))
"""The same codes as a mapping (the sweep's stored ``floquet_verdict_codes``)."""

VERDICTS_ID = ("stable", "uncertain", "unstable", "not-identified")
"""Codes 0..3 of the verdict identified from a designed excitation
(`hphjax.analysis.identification.identify_excited`)."""

VERDICTS_THESIS = ("stable", "unstable")
"""The thesis's free-response verdict (`thesis_verdict`): stable iff every eigenvalue of the
identified discrete model lies inside the unit circle (thesis eq. 2.59-2.60)."""

NO_VERDICT = "-"
"""Where a method gives no verdict (no model): the reports' placeholder, which decides nothing."""

# Spelling: verdicts are words ("no-trim", "not-identified": a method's answer, printed);
# statuses are identifiers ("left_box", "not_identified": a cell's outcome, also a key of the
# stored status codes). "not-identified" is the designed-excitation verdict of a cell whose
# fit failed; "not_identified" the status of a cell whose free-response fit failed.

# Status codes, per cell; precedence: diverged > not identified > left box > ok.
OK, DIVERGED, LEFT_BOX, NOT_IDENTIFIED = 0, 1, 2, 3
STATUS = {OK: "ok", DIVERGED: "diverged", LEFT_BOX: "left_box", NOT_IDENTIFIED: "not_identified"}


def floquet_code(radius: np.ndarray | np.floating | jax.Array,
                 neutral_tol: float) -> np.ndarray | np.integer | jax.Array:
    """The Floquet verdict code of a spectral radius max |mu| (numpy or JAX array, any shape):
    2 unstable above 1 + ``neutral_tol``, 0 stable below 1 - ``neutral_tol``, 1 neutral
    between (and for NaN; the caller marks a missing orbit 3). Multipliers within the
    tolerance of the unit circle are neutral: with rigid rotors and the COM in the hub plane
    nothing restores the attitude, so roll and pitch are neutral to round-off."""
    return 1 + (radius > 1.0 + neutral_tol).astype(int) - (radius < 1.0 - neutral_tol).astype(int)


def thesis_verdict(rho: float) -> str:
    """`VERDICTS_THESIS` word of an identified spectral radius max |z| (thesis eq. 2.59-2.60:
    stable iff |z| < 1), `NO_VERDICT` where it is not finite (no model)."""
    if not math.isfinite(rho):
        return NO_VERDICT
    return VERDICTS_THESIS[int(rho >= 1.0)]
