"""Status and verdict codes of a sweep cell, shared by the sweep, its store and the reports
(no dependencies: the text and figure modules read them without JAX)."""

# Status codes, per cell; precedence: diverged > not identified > left box > ok.
OK, DIVERGED, LEFT_BOX, NOT_IDENTIFIED = 0, 1, 2, 3
STATUS = {OK: "ok", DIVERGED: "diverged", LEFT_BOX: "left_box", NOT_IDENTIFIED: "not_identified"}
# Floquet verdict codes: `hphjax.analysis.orbit.VERDICTS` (3 = "no-trim": no periodic orbit found)
FLOQUET_VERDICT = {0: "stable", 1: "neutral", 2: "unstable", 3: "no-trim"}
