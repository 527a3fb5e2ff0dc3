"""The verdict and status vocabularies and the Floquet verdict rule: one home, shared by the
orbit, the identification, the sweep, its store and the reports (no dependencies: the text and
figure modules read them without JAX).
"""

VERDICTS = ("stable", "neutral", "unstable", "no-trim")
"""Floquet verdict codes 0..3 (`hphjax.analysis.orbit.FloquetResult.verdict`); "no-trim": no
periodic orbit was found."""
FLOQUET_VERDICT = dict(enumerate(VERDICTS))
"""The same codes as a mapping (the sweep's stored ``floquet_verdict_codes``)."""

VERDICTS_ID = ("stable", "uncertain", "unstable", "not-identified")
"""Codes 0..3 of the verdict identified from a designed excitation
(`hphjax.analysis.identification.identify_excited`)."""

# Status codes, per cell; precedence: diverged > not identified > left box > ok.
OK, DIVERGED, LEFT_BOX, NOT_IDENTIFIED = 0, 1, 2, 3
STATUS = {OK: "ok", DIVERGED: "diverged", LEFT_BOX: "left_box", NOT_IDENTIFIED: "not_identified"}


def floquet_code(radius, neutral_tol: float):
    """The Floquet verdict code of a spectral radius max |mu| (numpy or JAX array, any shape):
    2 unstable above 1 + ``neutral_tol``, 0 stable below 1 - ``neutral_tol``, 1 neutral
    between (and for NaN; the caller marks a missing orbit 3). Multipliers within the
    tolerance of the unit circle are neutral: with rigid rotors and the COM in the hub plane
    nothing restores the attitude, so roll and pitch are neutral to round-off."""
    return 1 + (radius > 1.0 + neutral_tol).astype(int) - (radius < 1.0 - neutral_tol).astype(int)
