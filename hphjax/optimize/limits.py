"""The tuning's choices and default limits as plain constants (no JAX): the objectives, the
paths, the human power budget and the required hover height (`hphjax.optimize.tuning`
uses them; the CLI's ``tune`` parser shows them without importing JAX).
"""

from __future__ import annotations

OBJECTIVES = ("smooth_radius", "radius")
PATHS = ("floquet", "sysid")

# Human power budget (published flight reports, not the thesis): AeroVelo's Atlas pilot
# held about 700 W after a 10 s climb at about 1100 W; the Wilson (Bicycling Science) fit
# gives a first-class athlete 502 W for 60 s (the Sikorsky prize duration) and 815 W for
# 10 s. 700 W is the sustained figure of the one vehicle that won the prize.
DEFAULT_POWER_BUDGET_W = 700.0
# The Sikorsky prize height (3 m) as the required hover height.
DEFAULT_MIN_HOVER_HEIGHT_M = 3.0
