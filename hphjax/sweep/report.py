"""A sweep's loaded results (`SweepResult`), their short summary and per-cell table.

`summary` is what ``hphjax sweep`` and ``hphjax plot`` print (``--json``: as JSON); sweeps
of at most `CELL_TABLE_MAX` cells get `cell_table`'s rows in it.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from hphjax.analysis.verdicts import STATUS, VERDICTS_ID, thesis_verdict


@dataclasses.dataclass
class SweepResult:
    """Loaded results: ``arrays`` shaped by the grid dims (+ trailing dims), ``meta``, the
    store's ``path`` (`hphjax.sweep.load_sweep` reads it as an `xarray.Dataset`)."""

    arrays: dict[str, np.ndarray]
    meta: dict
    path: Path | None = None

    @property
    def dims(self) -> list[str]:
        return self.meta["grid"]["dims"]

    def status_counts(self) -> dict[str, int]:
        st = self.arrays["status"]
        return {name: int(np.sum(st == c)) for c, name in STATUS.items()}



def summary(res: SweepResult) -> dict:
    """Short JSON-able summary: dims, status counts, spectral radius ranges, timing."""
    a = res.arrays
    s: dict[str, Any] = {"dims": res.meta["dims"], "shape": res.meta["shape"],
                         "n_cells": res.meta["n_cells"], "status": res.meta["status_counts"]}
    for k in ("rho_id", "rho_fl", "rho_fl_per_sample"):
        if k in a and np.any(np.isfinite(a[k])):
            s[f"{k}_range"] = [float(np.nanmin(a[k])), float(np.nanmax(a[k]))]
    if "stable_id" in a:
        s["stable_identified_cells"] = int(np.sum(a["stable_id"]))
    if "verdict_xid" in a:
        s["excited_verdicts"] = {n: int(np.sum(a["verdict_xid"] == c))
                                 for c, n in enumerate(VERDICTS_ID)}
    if "floquet_verdict" in a:
        fv = a["floquet_verdict"]
        s["floquet_verdicts"] = {n: int(np.sum(fv == int(c)))
                                 for c, n in res.meta["floquet_verdict_codes"].items()}
    s["timing"] = res.meta.get("timing", {})
    if res.path is not None:
        s["results"] = str(res.path)
    if res.meta["n_cells"] <= CELL_TABLE_MAX:
        s["cells"] = cell_table(res)
    return s


CELL_TABLE_MAX = 64
"""Sweeps of at most this many cells get a per-cell verdict table in their summary."""


def cell_table(res: SweepResult) -> list[dict]:
    """One row per cell: coordinates, status, identified and exact verdicts with growth
    rates (1/s) and time to double (> 0) or half (< 0), hover height and drift."""
    a, m = res.arrays, res.meta
    codes = {int(k): v for k, v in m["status_codes"].items()}
    fcodes = {int(k): v for k, v in m.get("floquet_verdict_codes", {}).items()}
    n = int(m["n_cells"])
    shape = tuple(m["shape"])
    idx = np.unravel_index(np.arange(n), shape)
    factorial = m["grid"].get("sampling", "factorial") == "factorial"
    names = [ax["name"] for ax in m["grid"]["axes"]]
    rows = []
    for c in range(n):
        pick = tuple(i[c] for i in idx)
        row: dict[str, Any] = {}
        for j, name in enumerate(names):
            vals = np.asarray(a[f"coord:{name}"])
            row[name] = float(vals[pick[j]] if factorial else vals[c])

        def get(k: str, pick: tuple[np.intp, ...] = pick) -> float:
            return float(np.asarray(a[k])[pick]) if k in a else float("nan")

        row["status"] = codes.get(int(np.asarray(a["status"])[pick]), "?")
        row["below_ground"] = bool(np.asarray(a["below_ground"])[pick]) \
            if "below_ground" in a else False
        rid, sid = get("rho_id"), get("sigma_id")
        row["identified"] = thesis_verdict(rid)
        row.update(rho_id=rid, sigma_id_per_s=sid)
        if "verdict_xid" in a:
            row["identified_excited"] = VERDICTS_ID[int(np.asarray(a["verdict_xid"])[pick])]
            row.update(sigma_xid_per_s=get("sigma_xid"), sigma_xid_band_per_s=[
                get("sigma_lo_xid"), get("sigma_hi_xid")], order_xid=get("order_xid"))
        if "rho_fl" in a:
            row["exact"] = fcodes.get(int(np.asarray(a["floquet_verdict"])[pick]), "?")
            row.update(rho_fl=get("rho_fl"), sigma_fl_per_s=get("sigma_fl"))
        sig = row.get("sigma_fl_per_s", sid)
        row["time_to_double_s"] = float(np.log(2) / sig) if np.isfinite(sig) and sig > 0 \
            else None
        row["time_to_half_s"] = float(np.log(2) / -sig) if np.isfinite(sig) and sig < 0 \
            else None
        row.update(steady_height_m=get("steady_height_m"), max_drift_m=get("max_drift_m"))
        rows.append(row)
    return rows
