"""The sweep's per-cell verdict table (`hphjax.io.report_text.cell_table`) on small synthetic
rows: column labels with units, grid coordinates only as coordinates, and the agreement
columns. Pure text, no compute."""

from __future__ import annotations

import math

from hphjax.analysis import verdicts
from hphjax.analysis.verdicts import VERDICTS, VERDICTS_ID
from hphjax.io import report_text
from hphjax.sweep import FLOQUET_VERDICT, STATUS

RAW_FIELDS = ("identified_excited", "sigma_xid_per_s", "sigma_xid_band_per_s", "order_xid",
              "rho_fl", "rho_id", "sigma_fl_per_s", "steady_height_m", "max_drift_m")


def _cell(dihedral: float, designed: str, sigma: float, exact: str, rho_fl: float,
          thesis: str, rho_id: float, status: str = "ok") -> dict:
    """One row as `hphjax.sweep.store.cell_table` writes it for a --floquet --excite sweep."""
    return {"dihedral_deg": dihedral, "status": status, "below_ground": False,
            "identified": thesis, "rho_id": rho_id, "sigma_id_per_s": 0.01,
            "identified_excited": designed, "sigma_xid_per_s": sigma,
            "sigma_xid_band_per_s": [sigma - 1e-4, sigma + 1e-4], "order_xid": 9.0,
            "exact": exact, "rho_fl": rho_fl, "sigma_fl_per_s": math.log(rho_fl) / 1.5,
            "time_to_double_s": 1.5 * math.log(2) / math.log(rho_fl) if rho_fl > 1 else None,
            "time_to_half_s": -1.5 * math.log(2) / math.log(rho_fl) if rho_fl < 1 else None,
            "steady_height_m": 3.68, "max_drift_m": 4.7}


CELLS = [
    _cell(-1.0, "unstable", 0.05229, "unstable", 1.0816, "stable", 0.99952, "left_box"),
    _cell(0.0, "stable", -0.02765, "stable", 0.95938, "stable", 0.99741),
    _cell(1.0, "uncertain", 0.001, "stable", 0.94396, "unstable", 1.001),
    _cell(2.0, "not-identified", float("nan"), "no-trim", float("nan"), "-", float("nan"),
          "diverged"),
]
CELLS[3].update(order_xid=float("nan"), steady_height_m=float("nan"),
                max_drift_m=None)  # the diverged cell: no model, no flight (None: from JSON)


def _rows(txt: str, n: int) -> tuple[list[str], list[list[str]]]:
    """Header labels and the n rows of the aligned table: columns start where the dashes of
    its rule line start."""
    lines = txt.splitlines()
    rule = lines[1]
    starts = [i for i, ch in enumerate(rule) if ch == "-" and rule[i - 1] == " "]
    ends = [*starts[1:], None]

    def split(line: str) -> list[str]:
        return [line[a:b].strip() for a, b in zip(starts, ends)]

    return split(lines[0]), [split(ln) for ln in lines[2:2 + n]]


def test_labels_coordinates_and_agreement_columns():
    txt = report_text.cell_table(CELLS, ["dihedral_deg"])
    head, rows = _rows(txt, len(CELLS))
    assert head == ["dihedral_deg", "designed, sigma (1/s)",
                    "sigma band (1/s)", "order",
                    "exact, max |mu|/period", "thesis, max |z|/sample",
                    "designed = exact", "thesis = exact", "slowest mode", "height (m)",
                    "drift (m)", "status"], head
    assert not [f for f in RAW_FIELDS if f in txt.splitlines()[0]]
    col = {h: [r[j] for r in rows] for j, h in enumerate(head)}
    assert col["dihedral_deg"] == ["-1", "0", "1", "2"]
    assert col["designed, sigma (1/s)"] == ["unstable 0.05229", "stable -0.02765",
                                                     "uncertain 0.001", "not-identified"]
    assert col["sigma band (1/s)"][1] == "-0.02775 .. -0.02755"
    assert col["order"] == ["9", "9", "9", "-"]
    assert col["exact, max |mu|/period"] == ["unstable 1.0816", "stable 0.95938",
                                                          "stable 0.94396", "no-trim"]
    # yes / no only where both decide; uncertain, not-identified, no-trim and "-" decide nothing
    assert col["designed = exact"] == ["yes", "yes", "-", "-"]
    assert col["thesis = exact"] == ["no", "yes", "no", "-"]
    assert col["slowest mode"][0].startswith("doubles in 13.3")
    assert col["status"] == ["left_box", "ok", "ok", "diverged"]
    assert col["height (m)"] == ["3.68", "3.68", "3.68", "-"] and col["drift (m)"][3] == "-"
    assert "left_box: left the 10 m Sikorsky box" in txt and "diverged: non-finite" in txt


def test_coordinates_without_dims_are_the_non_result_fields():
    """Without the sweep's dims the coordinates are what is left after the known result
    fields: the --excite fields are not taken for coordinates."""
    cells = [{**c, "mass_scale.1": 1.5} for c in CELLS]
    head, _ = _rows(report_text.cell_table(cells), len(cells))
    assert head[:2] == ["dihedral_deg", "mass_scale.1"]
    assert head[2] == "designed, sigma (1/s)"


def test_columns_follow_the_fields_present():
    """No --excite: no designed columns; no --floquet: neither agreement column."""
    drop = ("identified_excited", "sigma_xid_per_s", "sigma_xid_band_per_s", "order_xid")
    plain = [{k: v for k, v in c.items() if k not in drop} for c in CELLS]
    head, rows = _rows(report_text.cell_table(plain, ["dihedral_deg"]), len(plain))
    assert not {"designed, sigma (1/s)", "sigma band (1/s)", "order", "designed = exact"} & set(
        head)
    assert "thesis = exact" in head and [r[head.index("thesis = exact")] for r in rows] == [
        "no", "yes", "no", "-"]
    free = [{k: v for k, v in c.items() if k not in ("exact", "rho_fl", "sigma_fl_per_s")}
            for c in plain]
    head, _ = _rows(report_text.cell_table(free, ["dihedral_deg"]), len(free))
    assert not [h for h in head if "=" in h or h.startswith("exact")]


def test_sweep_text_uses_dims_and_counts_designed_verdicts():
    res = {"dims": ["dihedral_deg"], "shape": [4], "n_cells": 4,
           "status": {"ok": 2, "left_box": 1, "diverged": 1},
           "excited_verdicts": {"stable": 1, "uncertain": 1, "unstable": 1, "not-identified": 1},
           "floquet_verdicts": {"stable": 2, "neutral": 0, "unstable": 1, "no-trim": 1},
           "cells": CELLS}
    txt = report_text.render("sweep", res)
    assert "designed verdicts: stable 1, uncertain 1" in txt
    assert "designed = exact" in txt and "{'" not in txt and "identified_excited" not in txt


def test_the_vocabularies_it_reads_are_the_verdicts_homes():
    """The decided verdicts and the status legend come from the verdict vocabularies
    (`hphjax.analysis.verdicts`): the exact ones and the designed ones share the two deciding
    words; every status has its legend line."""
    assert FLOQUET_VERDICT == dict(enumerate(VERDICTS))
    assert VERDICTS_ID == ("stable", "uncertain", "unstable", "not-identified")
    assert set(report_text.DECIDED) == set(VERDICTS) & set(VERDICTS_ID) == {"stable", "unstable"}
    assert set(verdicts.VERDICTS_THESIS) == set(report_text.DECIDED)  # the thesis's method
    assert [verdicts.thesis_verdict(r) for r in (0.99, 1.0, 1.2, float("nan"), math.inf)] == \
        ["stable", "unstable", "unstable", verdicts.NO_VERDICT, verdicts.NO_VERDICT]
    # one spelling per concept: verdicts are hyphenated words, statuses identifiers
    assert all("_" not in w for w in (*VERDICTS, *VERDICTS_ID))
    assert all(w.isidentifier() for w in STATUS.values())
    assert set(report_text.STATUS_WORDS) == set(STATUS.values())
    assert report_text.agree("stable", "stable") == "yes"
    assert report_text.agree("unstable", "stable") == "no"
    assert report_text.agree("neutral", "neutral") == "-"
