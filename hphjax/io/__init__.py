"""The input/output layer: how results leave the library. Labelled arrays on disk (``.npz`` of
named arrays with a JSON sidecar), strict JSON, atomic writes and output-folder checks
(`results`), the text tables and verdict lines of reports (`report_text`), the figures
(`plots`; of sweeps `plots_sweep`, of missions `plots_mission`; matplotlib on numpy arrays,
never JAX) and the progress lines of long runs (`progress`: `ProgressBar`). Imports only the
analysis and vehicle layers below it."""

from __future__ import annotations
