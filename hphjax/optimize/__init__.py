"""The design-optimisation layer (named ``optimize`` so that it does not clash with the traced
design values of `hphjax.model.design`): derivatives of the stability, thrust, power and hover
height with respect to named design parameters, exact through the Floquet orbit or through
the identified model (`gradients`), and gradient-based tuning of a design for stability under
constraints (`tuning`). Imports only the analysis, model and vehicle layers below it."""

from __future__ import annotations
