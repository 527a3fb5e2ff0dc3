"""experiments/REPORT.md from the experiments' JSON and figures (never typed by hand).

Every number in the report is read from a JSON file under experiments/results/ through `Src`,
which records each formatted value with its file and key path; tests/test_report.py
regenerates the report from the git-tracked results, compares it with the committed one, and
checks that every number in its tables is one of those records (so: commit new results, then
run this script and commit REPORT.md). A section whose JSON is missing says "not yet run:"
with the command that makes it.

    python experiments/report.py [--results experiments/results] [--out experiments/REPORT.md]
    python experiments/report.py --check   (exit 1 if the committed report is stale)
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path
from typing import Any, NamedTuple

ROOT = Path(__file__).resolve().parents[1]


class Record(NamedTuple):
    """One value as it appears in the report, and where it came from."""

    text: str
    file: str  # relative to the repository root
    keys: list  # key path into the JSON
    kind: str  # "num" (format(value * scale, fmt)), "txt" (str(value)) or "key" (a dict key)
    fmt: str = ""
    scale: float = 1.0


class Src:
    """One JSON file; `num` and `txt` format a value and record where it came from."""

    def __init__(self, path: Path, records: list, root: Path):
        self.path = path
        self.rel = path.relative_to(root).as_posix() if path.is_relative_to(root) else str(path)
        self.data = json.loads(path.read_text())
        self.records = records

    def get(self, *keys: Any) -> Any:
        d = self.data
        for k in keys:
            d = d[k]
        return d

    def _rec(self, text: str, keys: tuple, kind: str, fmt: str = "", scale: float = 1.0) -> str:
        self.records.append(Record(text, self.rel, list(keys), kind, fmt, scale))
        return text

    def num(self, *keys: Any, fmt: str = ".4g", scale: float = 1.0, missing: str = "-") -> str:
        v = self.get(*keys)
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return missing
        return self._rec(fmt_value(v, fmt, scale), keys, "num", fmt, scale)

    def key(self, name: str, *keys: Any) -> str:
        """A dictionary key of ``get(*keys)`` used as a label (e.g. a CT probe)."""
        assert name in self.get(*keys), (name, keys)
        return self._rec(str(name), (*keys, name), "key")

    def txt(self, *keys: Any) -> str:
        v = self.get(*keys)
        if v is None:
            return "-"
        return self._rec(fmt_txt(v), keys, "txt")


def fmt_value(v: Any, fmt: str = ".4g", scale: float = 1.0) -> str:
    """The formatting `Src.num` applies (also the test's re-resolution)."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    return format(v * scale, fmt)


def fmt_txt(v: Any) -> str:
    """The formatting `Src.txt` applies."""
    return ("yes" if v else "no") if isinstance(v, bool) else str(v)


def _link(path: Path, report_dir: Path) -> str:
    """A figure's path relative to the report's folder (markdown link target)."""
    return Path(os.path.relpath(path, report_dir)).as_posix()


def table(header: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return out + [""]


def not_run(command: str, what: str) -> list[str]:
    return [f"Not yet run: `{command}` ({what} missing).", ""]


def _load(results: Path, rel: str, records: list, root: Path) -> Src | None:
    p = results / rel
    return Src(p, records, root) if p.is_file() else None


def _fig(src: Src, rel_figure: str, alt: str, report_dir: Path) -> list[str]:
    p = src.path.parent / rel_figure
    if not p.is_file():
        return [f"(figure {rel_figure} not found)", ""]
    return [f"![{alt}]({_link(p, report_dir)})", ""]


# ------------------------------------------------------------------------------- sections


def validation(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    out = ["## 1. Validation: UMD GETR and FSTR rotors (thesis sec. 3.4.2, Table 3.2)", ""]
    s = _load(results, "validation/validation.json", records, root)
    if s is None:
        return out + not_run("python experiments/validation.py", "validation/validation.json")
    out += [f"Command: `{s.txt('command')}`. CT-CP over the collective from hphjax's BEMT (10 "
            "elements, eq. 2.50 inflow), the same with the stored NeuralFoil table (eq. 2.50, "
            "and with the uniform inflow eq. 2.49), an independent numpy BEMT (exact-angle "
            "annulus momentum, 200 annuli; linear polar and NeuralFoil table), and momentum "
            f"theory CP = kG kappa CT^1.5/sqrt(2) + sigma Cd0/8 with kappa = {s.num('kappa')}.",
            ""]
    rows = []
    for name in s.get("cases"):
        rows.append([name, s.txt("cases", name, "thesis_figure"),
                     s.num("cases", name, "rpm"), s.num("cases", name, "z_over_r"),
                     s.num("cases", name, "kG", fmt=".3f"),
                     s.num("cases", name, "solidity", fmt=".4f"),
                     s.num("cases", name, "tip_reynolds", fmt=".3g"),
                     s.num("cases", name, "thesis_tip_reynolds", fmt=".3g"),
                     s.txt("cases", name, "polar")])
    out += table(["case", "thesis fig.", "RPM", "z/R", "kG", "solidity", "tip Re",
                  "tip Re (thesis)", "NeuralFoil polar"], rows)
    methods = ["hphjax", "hphjax_neuralfoil", "hphjax_neuralfoil_uniform", "numpy_bemt",
               "numpy_bemt_neuralfoil", "momentum"]
    rows = []
    for name in s.get("cases"):
        for probe in s.get("cases", name, "cp_at_ct"):
            rows.append([name, s.key(probe, "cases", name, "cp_at_ct")]
                        + [s.num("cases", name, "cp_at_ct", probe, m, fmt=".4g", scale=1e4)
                           for m in methods])
    out += ["CP x 1e4 at the given CT (interpolated on each curve's rising part; '-': the "
            "curve does not reach that CT):", ""]
    out += table(["case", "CT", *methods], rows)
    pub = s.get("published_data")
    out += ["Published data: " + s.txt("published_data", "statement"), ""]
    out += [f"Searches ({len(pub['searches'])}):", ""]
    out += [f"- {s.txt('published_data', 'searches', i, 'corpus')}: "
            f"\"{s.txt('published_data', 'searches', i, 'query')}\""
            for i in range(len(pub["searches"]))] + [""]
    out += ["The uniform-inflow curve's lowest GETR points (collective 1-2 deg) put the root "
            "elements past the table's smallest angle (stalled, flat-plate drag) and are not "
            "physical. The eq. 2.50 curves with a table take its fitted lift slope and "
            "zero-lift angle (the closed form at theta - alpha0).", ""]
    out += _fig(s, s.get("figure"), "validation CT-CP", report_dir)
    return out


def verification(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    out = ["## 2. Verification: Richardson extrapolation and GCI (thesis sec. 3.4.1, Table 3.1)",
           ""]
    s = _load(results, "verification/verification.json", records, root)
    cmd = "python experiments/verification.py --out experiments/results/verification"
    if s is None:
        return out + not_run(cmd, "verification/verification.json")
    try:
        out += [f"From `{s.rel}` (engineer A's experiment; smoke: {s.txt('smoke')}).", ""]
        rows = []

        def rich(label, r_keys):
            rows.append([label, s.num(*r_keys, "order", fmt=".4g"),
                         s.num(*r_keys, "extrapolated", fmt=".7g"),
                         s.num(*r_keys, "rel_error", fmt=".3g", scale=100),
                         s.num(*r_keys, "gci_fine", fmt=".3g", scale=100),
                         s.num(*r_keys, "asymptotic", fmt=".4g"),
                         s.txt(*r_keys, "oscillatory")])

        if "elements" in s.data:
            for kind in ("uniform", "tapered"):
                if kind not in s.get("elements"):
                    continue
                n = s.get("elements", kind, "thesis_ladder", "N")
                for q in ("CP", "CT"):
                    rich(f"elements {kind}, {q}, N = {n}",
                         ("elements", kind, "thesis_ladder", f"richardson_{q}"))
                ld = s.get("elements", kind, "ladder", "N")
                for q in ("CP", "CT"):
                    tr = s.get("elements", kind, "ladder", f"richardson_{q}")
                    for i in range(len(tr)):
                        rich(f"elements {kind}, {q}, N = {ld[i:i + 3]}",
                             ("elements", kind, "ladder", f"richardson_{q}", i))
        for part in ("time_step", "floquet"):
            if part not in s.data:
                continue
            dts = [r["dt"] for r in s.get(part, "rows")]
            for key in s.get(part):
                if not key.startswith("richardson_"):
                    continue
                tr = s.get(part, key)
                for i in range(len(tr)):
                    rich(f"{part}, {key[11:]}, dt = {dts[i:i + 3]}", (part, key, i))
        out += table(["study (coarse, medium, fine)", "order p", "extrapolated",
                      "e_a (%)", "GCI_fine (%)", "asymptotic ratio", "oscillatory"], rows)
        if "elements" in s.data and "thesis_table_3_1" in s.get("elements"):
            t = ("elements", "thesis_table_3_1")
            out += ["Thesis Table 3.1 as printed: N = " + s.txt(*t, "N") + ", order "
                    + s.num(*t, "order") + ", GCI_fine " + s.num(*t, "GCI21_fine_percent")
                    + " %, extrapolated relative error " + s.num(*t, "e21_ext_percent")
                    + " % (an arithmetic slip: the extrapolated CP "
                    + s.num(*t, "CP21_ext") + " is not within 0.03 % of CP1 "
                    + s.num(*t, "CP1") + ").", ""]
        for f in s.get("files") if "files" in s.data else []:
            p = Path(f)
            p = p if p.is_absolute() else root / p
            if p.is_file():
                out += [f"![{p.stem}]({_link(p, report_dir)})", ""]
    except (KeyError, TypeError, IndexError) as err:
        out += [f"(verification.json in a format this report does not know: {err!r})", ""]
    return out


def ground_effect(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    out = ["## 3. Ground-effect family: hover height and power under each kG curve", ""]
    s = _load(results, "ground_effect/ground_effect_family.json", records, root)
    cmd = "python experiments/ground_effect_family.py --out experiments/results/ground_effect"
    if s is None:
        return out + not_run(cmd, "ground_effect/ground_effect_family.json")
    try:
        out += [f"From `{s.rel}` (engineer A's experiment; smoke: {s.txt('smoke')}); hover trim "
                "with the height free (fixed collective and rpm) or the rpm free (fixed hub "
                "height), ground contact off.", ""]
        rows = []
        for i in range(len(s.get("rows"))):
            row = s.get("rows", i)
            rows.append([s.txt("rows", i, "vehicle"), s.txt("rows", i, "ground_effect"),
                         s.txt("rows", i, "free") if "free" in row else "height",
                         s.num("rows", i, "main_rotor_rpm", fmt=".4g")
                         if "main_rotor_rpm" in row else "-",
                         s.txt("rows", i, "ok"), s.num("rows", i, "hub_height_m", fmt=".4g"),
                         s.num("rows", i, "z_over_R", fmt=".4g"),
                         s.num("rows", i, "kG_hub", fmt=".4g"),
                         s.num("rows", i, "power_W", fmt=".4g"),
                         s.num("rows", i, "thrust_to_weight", fmt=".4g"),
                         s.num("rows", i, "best_thrust_to_weight", fmt=".4g")])
        out += table(["vehicle", "kG model", "free", "main rotor RPM", "trimmed",
                      "hub height (m)", "z/R", "kG at hub",
                      "power (W)", "T/W", "best T/W scanned"], rows)
        if "figure" in s.data:
            p = Path(s.get("figure"))
            p = p if p.is_absolute() else root / p
            if p.is_file():
                out += [f"![ground effect]({_link(p, report_dir)})", ""]
    except (KeyError, TypeError, IndexError) as err:
        out += [f"(ground_effect_family.json in a format this report does not know: {err!r})",
                ""]
    return out


def polar_section(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    out = ["## 4. Airfoil polars: NeuralFoil tables vs the thesis's linear lift, parabolic drag",
           ""]
    s = _load(results, "polars/polar_study.json", records, root)
    if s is None:
        return out + not_run("python experiments/polar_study.py", "polars/polar_study.json")
    out += [f"Command: `{s.txt('command')}`. One Gamera rotor (R {s.num('rotor', 'radius_m')} m, "
            f"c {s.num('rotor', 'chord_m')} m, {s.num('rotor', 'n_blades')} blades, "
            f"{s.num('rotor', 'rpm')} RPM, tip Re {s.num('rotor', 'tip_reynolds', fmt='.3g')}); "
            f"Gamera {s.num('gamera', 'mass_kg', fmt='.4g')} kg, "
            f"{s.num('gamera', 'thrust_per_rotor_N', fmt='.4g')} N per rotor.", ""]
    rows = []
    for name in s.get("fits"):
        p = s.get("provenance", name)
        rows.append([name, s.num("fits", name, "cl_alpha", fmt=".4g"),
                     s.num("fits", name, "alpha0_deg", fmt=".3g"),
                     s.num("fits", name, "cd_min", fmt=".4g"), s.num("fits", name, "k", fmt=".3g"),
                     s.num("fits", name, "cl_max", fmt=".3g"),
                     f"neuralfoil {s.txt('provenance', name, 'neuralfoil')}, "
                     f"{s.txt('provenance', name, 'model_size')}, "
                     f"{s.txt('provenance', name, 'date')}"])
        del p
    first = next(iter(s.get("fits")), None)
    re_fit = s.num("fits", first, "reynolds", fmt=".3g") if first else "-"
    out += [f"Linear fits of each table at Re = {re_fit} (0.75 of the tip Re; lift over -2..6 "
            "deg, drag as cd_min + K Cl^2; compare the thesis's Table 4.1 polar, the "
            "thesis_linear rows below):", ""]
    out += table(["polar", "cl_alpha (1/rad)", "alpha0 (deg)", "cd_min", "K", "cl_max",
                  "provenance"], rows)
    keys = ["IGE z/R=0.1|hphjax_local", "IGE z/R=0.1|hphjax_uniform", "IGE z/R=0.1|numpy_bemt",
            "OGE|hphjax_local", "OGE|hphjax_uniform", "OGE|numpy_bemt"]
    rows = []
    for name in s.get("hover"):
        rows.append([name] + [
            s.num("hover", name, k, "gamera_power_W", fmt=".4g")
            if "gamera_power_W" in s.get("hover", name, k) else "-" for k in keys]
            + [s.num("hover", name, "IGE z/R=0.1|numpy_bemt", "pitch_deg", fmt=".3g"),
               s.num("hover", name, "OGE|numpy_bemt", "pitch_deg", fmt=".3g")])
    out += ["Gamera hover power (W, four rotors at 20 RPM, each carrying a quarter of the "
            "weight; IGE at z/R = 0.1, OGE with kG = 1) and the collective it needs (numpy "
            "BEMT):", ""]
    out += table(["polar", "IGE hphjax eq. 2.50", "IGE hphjax uniform", "IGE numpy BEMT",
                  "OGE hphjax eq. 2.50", "OGE hphjax uniform", "OGE numpy BEMT",
                  "IGE collective (deg)", "OGE collective (deg)"], rows)
    rows = []
    for name in s.get("thesis_pitch"):
        rows.append([name] + [s.num("thesis_pitch", name, k, q, fmt=".4g")
                              for k in ("IGE z/R=0.1|numpy_bemt", "OGE|numpy_bemt")
                              for q in ("thrust_N", "power_W")])
    out += ["At the thesis's 5 deg collective (one rotor, numpy BEMT):", ""]
    out += table(["polar", "IGE thrust (N)", "IGE power (W)", "OGE thrust (N)",
                  "OGE power (W)"], rows)
    out += ["The eq. 2.50 columns use the closed-form inflow of the linear lift curve, "
            "evaluated with the table's fitted lift slope at the pitch from zero lift, "
            "theta - alpha0 (the cambered sections e387 and dae* lift at zero pitch); the "
            "uniform inflow and the numpy BEMT use the table's section forces themselves.", ""]
    out += _fig(s, s.get("figure"), "polar CT-CP", report_dir)
    return out


def chapter4(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    out = ["## 5. The thesis's chapter 4", "", "### 4.1 Time responses: base and perturbation "
           "cases, identified and exact", ""]
    s = _load(results, "chapter4.json", records, root)
    if s is None:
        out += not_run("python experiments/thesis_studies.py --studies --out "
                       "experiments/results", "chapter4.json")
    else:
        out += [f"Command: `{s.txt('command')}` (device {s.txt('device')}; source commit "
                f"{s.txt('git', 'head')}, hphjax modified: {s.txt('git', 'hphjax_modified')}; "
                f"extra overrides {s.txt('case_overrides')}). Identified: N4SID, order from the "
                "singular values, u = rotor torques, y = carrier velocity, displacement, body "
                "rates, window 5 s to the end, per sample; exact: Floquet multipliers of the "
                "hover orbit (Newton from the hover trim), per period.", ""]
        rows = []
        for name in s.get("cases"):
            c = ("cases", name)
            ex = s.get(*c, "exact")
            ident = (f"{s.txt(*c, 'identified', 'verdict')} "
                     f"{s.num(*c, 'identified', 'spectral_radius', fmt='.5g')} "
                     f"(order {s.num(*c, 'identified', 'order')})")
            if not ex.get("available"):
                exact = "n/a"
            elif ex.get("verdict") in ("stable", "unstable"):
                exact = (f"{s.txt(*c, 'exact', 'verdict')} "
                         f"{s.num(*c, 'exact', 'spectral_radius', fmt='.5g')}")
            else:  # no orbit found: its radius means nothing
                exact = (f"{s.txt(*c, 'exact', 'verdict')} (orbit residual "
                         f"{s.num(*c, 'exact', 'orbit_residual', fmt='.2g')})")
            rows.append([
                name, s.txt(*c, "thesis_figure"), s.txt(*c, "thesis_verdict"), ident, exact,
                s.txt(*c, "identified_agrees_with_thesis"), s.txt(*c, "exact_agrees_with_thesis"),
                s.num(*c, "summary", "final_height_m", fmt=".3g"),
                s.num(*c, "summary", "max_drift_m", fmt=".3g"),
                s.num(*c, "summary", "max_roll_deg", fmt=".3g"),
                s.num(*c, "summary", "peak_torque_Nm", fmt=".4g")])
        out += table(["case", "thesis fig.", "thesis verdict", "identified", "exact (Floquet)",
                      "identified = thesis", "exact = thesis", "final height (m)",
                      "max drift (m)", "max roll (deg)", "peak torque (N m)"], rows)
        out += ["The thesis's words on each response:", ""]
        out += [f"- {name} (fig. {s.txt('cases', name, 'thesis_figure')}): "
                f"{s.txt('cases', name, 'thesis_response')}." for name in s.get("cases")] + [""]
        for name in s.get("cases"):
            for f in s.get("cases", name, "figures"):
                if f.endswith("time_response.png"):
                    p = s.path.parent / f
                    if p.is_file():
                        out += [f"![{name}]({_link(p, report_dir)})", ""]
    out += ["### 4.2 Parameter studies (figs. 4.14, 4.15), identified and exact", ""]
    files = [("thesis_studies_gamera_h200.json", "gamera_dihedral"),
             ("thesis_studies_da_vinci_cpu.json", "da_vinci_carrier_z")]
    for fname, study in files:
        st = _load(results, fname, records, root)
        if st is None or study not in st.get("studies"):
            out += not_run(f"python experiments/thesis_studies.py --cases --studies {study}",
                           f"{fname}")
            continue
        k = ("studies", study)
        out += [f"**{study}** (thesis fig. {st.txt(*k, 'thesis_figure')}; `{st.rel}`, device "
                f"{st.txt('device')}). Thesis: \"{st.txt(*k, 'thesis_claim')}\".", ""]
        checks = st.get(*k, "checks")
        names = list(next(iter(checks.values())).keys())
        rows = [[tag] + [st.txt(*k, "checks", tag, n) if n in checks[tag] else "-"
                         for n in names] for tag in checks]
        out += table(["ours (spectrum, grid)", *names], rows)
        g = (*k, "grids", "thesis")
        vals = st.get(*g, "values")
        has_fl = "rho_fl" in st.get(*g)
        rows = []
        for i in range(len(vals)):
            rows.append([st.num(*g, "values", i, fmt=".3g"),
                         st.num(*g, "rho_id", i, fmt=".5f"),
                         st.txt(*g, "status", i)]
                        + ([st.num(*g, "rho_fl", i, fmt=".5f"),
                            st.num(*g, "rho_fl_per_sample", i, fmt=".6f"),
                            st.txt(*g, "floquet_verdict", i)] if has_fl else []))
        out += table(["value", "identified max abs(z) per sample", "status"]
                     + (["exact max abs(mu) per period", "exact per sample", "exact verdict"]
                        if has_fl else []), rows)
    for img in ("thesis_fig4_14_dihedral.png", "thesis_fig4_15_carrier_z.png"):
        p = root / "docs" / "img" / img
        if p.is_file():
            out += [f"![{img}]({_link(p, report_dir)})", ""]
    return out


def _scalar_rows(s: Src, keys: tuple, depth: int = 2, prefix: str = "") -> list[list[str]]:
    """[path, value] rows of the scalar leaves under ``keys`` (dicts only, ``depth`` deep)."""
    rows = []
    d = s.get(*keys)
    if not isinstance(d, dict):
        return rows
    for k, v in d.items():
        label = f"{prefix}{k}"
        if isinstance(v, bool | str) or v is None:
            rows.append([label, s.txt(*keys, k)])
        elif isinstance(v, int | float):
            rows.append([label, s.num(*keys, k, fmt=".6g")])
        elif isinstance(v, dict) and depth > 1:
            rows += _scalar_rows(s, (*keys, k), depth - 1, f"{label}.")
    return rows


def identification(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    out = ["## 6. Identification: designed excitation vs the thesis's free response vs exact",
           ""]
    s = _load(results, "identification/identification.json", records, root)
    if s is None:
        return out + not_run("python experiments/identification_study.py --out "
                             "experiments/results/identification --studies gamera_dihedral "
                             "da_vinci_carrier_z --n 101 --checks",
                             "identification/identification.json")
    out += _identification_studies(s, report_dir)
    s32 = _load(results, "identification_map32/identification.json", records, root)
    if s32 is not None:  # the 32 x 32 map, its own run (README: the command)
        out += _identification_studies(s32, report_dir)
    return out


def _identification_studies(s: Src, report_dir: Path) -> list[str]:
    """Section 6's tables of one identification_study JSON."""
    out = []
    try:
        out += [f"From `{s.rel}` (the identification engineer's experiment; device "
                f"{s.txt('device')}, smoke: {s.txt('smoke')}).", ""]
        for name in s.get("studies"):
            st = ("studies", name)
            rows = _scalar_rows(s, (*st, "metrics"))
            if "noise" in s.get(*st):
                rows += _scalar_rows(s, (*st, "noise", "metrics"), prefix="with 1 % noise: ")
            out += [f"**{name}**:", ""]
            out += table(["metric", "value"], rows) if rows else ["(no metrics)", ""]
            png = s.path.parent / f"{name}.png"
            if png.is_file():
                out += [f"![{name}]({_link(png, report_dir)})", ""]
        if "checks" in s.data:
            rows = _scalar_rows(s, ("checks",))
            out += ["Checks (linearity, gradient of the identified radius):", ""]
            out += table(["check", "value"], rows)
    except (KeyError, TypeError, IndexError) as err:
        out += [f"({s.rel} in a format this report does not know: {err!r})", ""]
    return out


def flight_records(results: Path, records: list, root: Path, report_dir: Path) -> list[str]:
    """Section 7: the flown vehicles, pilots on board, beside their records."""
    out = ["## 7. Flight records: hphjax beside the flights that happened", ""]
    s = _load(results, "flight_records/flight_records.json", records, root)
    if s is None:
        return out + not_run("python experiments/flight_records.py",
                             "flight_records/flight_records.json")
    try:
        out += [f"From `{s.rel}` (`python experiments/flight_records.py`; smoke: "
                f"{s.txt('smoke')}; {s.num('wall_s', fmt='.0f')} s on this machine's CPU). "
                "Every vehicle flies with its pilot on board (`hphjax.model.rider.on_board`) "
                "and the pilot 1 cm off the centre line (`rider.cg_offset`); each preset's TOML "
                "gives the public source of every value, or how it was estimated. Comparable "
                f"numbers: {s.num('comparable_numbers', fmt='.0f')}.", ""]
        rows = []
        for i, r in enumerate(s.get("rows")):
            num = isinstance(r["record"], int | float) and not isinstance(r["record"], bool)
            rows.append([s.txt("rows", i, "vehicle"), s.txt("rows", i, "quantity"),
                         (s.num("rows", i, "record", fmt=".4g") + " " + s.txt("rows", i, "unit"))
                         if num else s.txt("rows", i, "record"),
                         s.txt("rows", i, "source"),
                         s.num("rows", i, "predicted", fmt=".4g") if num
                         else s.txt("rows", i, "predicted"),
                         s.num("rows", i, "ratio", fmt=".3g"), s.txt("rows", i, "note")])
        out += table(["vehicle", "quantity", "record", "source", "hphjax", "hphjax / record",
                      "how predicted"], rows)
        out += ["Hover pilot power (W: shaft power / drivetrain efficiency of the hover trim, "
                "collective free, at the recorded rotor speed) at the recorded height under "
                "each ground-effect curve (`aero.ground_effect`):", ""]
        rows = []
        for name, veh in s.get("vehicles").items():
            own = next(iter(veh["hover"]))  # the preset's own curve comes first
            for hk in veh["hover"][own]:
                cells = [s.txt("vehicles", name, "rows", 0, "vehicle"),
                         s.key(hk, "vehicles", name, "hover", own),
                         s.num("vehicles", name, "hover", own, hk, "hub_height_m", fmt=".3g")]
                for curve in ("atlas", "hayden", "cheeseman_bennett", "none"):
                    cells.append(s.num("vehicles", name, "hover", curve, hk, "pilot_power_W",
                                       fmt=".4g") if curve in veh["hover"] else "-")
                rows.append(cells)
        out += table(["vehicle", "point", "hub height (m)", "atlas", "hayden",
                      "cheeseman_bennett", "none (OGE)"], rows)
        out += ["The coupled flights (rider drive, ground contact, 70 s windows): the mission "
                "(hold pilot, 3.5 m target), the flight held at the recorded height, the "
                "greatest height (a target the rider cannot reach), and the sensitivity to "
                "the rider's 60 s power P60 (central differences of 5 % on the same compiled "
                "rollout):", ""]
        rows = []
        for name in s.get("vehicles"):
            f = ("vehicles", name, "flights")
            rows.append([s.txt("vehicles", name, "rows", 0, "vehicle"),
                         s.num(*f, "pilot_on_board", "pilot_mass_kg", fmt=".4g"),
                         s.num(*f, "pilot_on_board", "gross_mass_kg", fmt=".4g"),
                         s.num(*f, "rider", "power_60s_W", fmt=".4g"),
                         s.num(*f, "mission", "max_height", fmt=".3g"),
                         s.num(*f, "mission", "flight_time", fmt=".4g"),
                         s.num(*f, "mission", "drift_m", fmt=".3g"),
                         s.txt(*f, "mission", "passed"),
                         s.num(*f, "mission", "margin_height", fmt="+.2f"),
                         s.num(*f, "mission", "margin_box", fmt="+.2f"),
                         s.num(*f, "mission", "margin_energy", fmt="+.0f"),
                         s.num(*f, "at_record_height", "flight_time", fmt=".4g"),
                         s.num(*f, "greatest_height", "max_height", fmt=".3g"),
                         s.num(*f, "rider_power_sensitivity", "greatest_height",
                               "d_max_height_d_p60_m_per_W", fmt=".3g", scale=100.0),
                         s.num(*f, "rider_power_sensitivity", "at_record_height",
                               "d_flight_time_d_p60_s_per_W", fmt=".3g", scale=100.0)])
        out += table(["vehicle", "pilot (kg)", "gross (kg)", "P60 (W)", "mission: max height "
                      "(m)", "flight (s)", "drift (m)", "passed", "height margin (m)",
                      "box margin (m)", "energy margin (J)", "at record height: flight (s)",
                      "greatest height (m)", "d greatest height / d P60 (m per 100 W)",
                      "d flight at record height / d P60 (s per 100 W)"], rows)
        for line in s.get("findings"):
            out += [f"- {line}"]
        out += [""]
        out += _fig(s, "flight_records.png", "flight records", report_dir)
    except (KeyError, TypeError, IndexError) as err:
        out += [f"(flight_records.json in a format this report does not know: {err!r})", ""]
    return out


SECTIONS = (validation, verification, ground_effect, polar_section, chapter4, identification,
            flight_records)


def build(results: Path, report_path: Path, root: Path = ROOT) -> tuple[str, list[Record]]:
    """(markdown, records) of the report for the results folder."""
    records: list[Record] = []
    lines = ["# hphjax: validation, verification and the thesis's chapter 4", "",
             "Generated by `python experiments/report.py` from the JSON files and figures under "
             "experiments/results/; do not edit (tests/test_report.py regenerates it and "
             "checks that every number in its tables comes from a JSON file).", ""]
    for section in SECTIONS:
        lines += section(results, records, root, report_path.parent)
    return "\n".join(lines).rstrip() + "\n", records


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", default=str(ROOT / "experiments" / "results"))
    p.add_argument("--out", default=str(ROOT / "experiments" / "REPORT.md"))
    p.add_argument("--check", action="store_true", help="exit 1 if --out is not up to date")
    p.add_argument("--smoke", action="store_true", help="build into memory only, print size")
    a = p.parse_args(argv)
    out = Path(a.out).resolve()
    text, records = build(Path(a.results).resolve(), out)
    if a.smoke:
        print(f"report: {len(text)} characters, {len(records)} numbers from JSON")
        return 0
    if a.check:
        same = out.is_file() and out.read_text() == text
        print("up to date" if same else f"{out} is stale: run python experiments/report.py")
        return 0 if same else 1
    out.write_text(text)
    print(f"wrote {out} ({len(records)} values from JSON)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
