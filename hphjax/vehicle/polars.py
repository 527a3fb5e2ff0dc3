"""Airfoil polars from NeuralFoil: (alpha, Re) Cl/Cd tables for the tabulated-airfoil option.

The thesis used a linear lift curve and a parabolic drag polar (eq. 2.41, 2.44) and lists
"measured airfoil data" among what is missing (ch. 5). This module builds Cl(alpha, Re) and
Cd(alpha, Re) tables for named airfoils with NeuralFoil (Sharpe & Hansman, "NeuralFoil: an
airfoil aerodynamics analysis tool using physics-informed machine learning", 2025; a neural
network trained on XFoil), from the airfoil coordinates that AeroSandbox ships (the UIUC
airfoil database; NACA 4-digit sections from their analytical equation), and stores them in
the package as ``hphjax/data/polars/<name>.json`` with their provenance.

The tables are the format of `hphjax.vehicle.schema.AirfoilTable` (``cl``, ``cd`` of shape
(len(reynolds), len(alpha_deg))), interpolated bilinearly by `hphjax.model.aero.bemt` (clamped at
the Reynolds edges; an angle outside ``alpha_deg`` is stalled: no lift, flat-plate drag).

NeuralFoil and AeroSandbox are needed only to (re)build a table (`build_table`, `build`,
``python -m hphjax.vehicle.polars``); loading a stored one (`load`, `airfoil_config`;
`hphjax.vehicle.config.airfoil_table`) needs numpy only.

The thesis's inflow models (eq. 2.50, 2.53 and the ``momentum`` model) are closed forms of
the *linear* lift curve, Cl = cl_alpha (alpha - alpha0); with a table they cannot read it and
take the airfoil's ``cl_alpha`` and zero-lift angle ``alpha0_deg`` instead (evaluated at the
pitch from zero lift, theta - alpha0: `hphjax.model.aero.bemt`). `airfoil_config` therefore also
returns the table's fitted lift slope and zero-lift angle (`linear_fit`); a cambered section
(E387 alpha0 = -3.6 deg, the DAE sections -5.8 to -6.7 deg) lifts at zero pitch, which the
closed forms with alpha0 = 0 miss. The ``uniform`` and ``pitt_peters`` inflow models iterate
the rotor thrust from the section forces themselves and are consistent with any table.
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import math
import types
from collections.abc import Iterable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from hphjax.vehicle.errors import ConfigError

# name -> (label, where the coordinates come from)
AIRFOILS: dict[str, tuple[str, str]] = {
    "e387": ("Eppler 387", "UIUC airfoil database e387.dat (AeroSandbox)"),
    "naca0012": ("NACA 0012", "NACA 4-digit equation (AeroSandbox)"),
    "dae11": ("DAE-11", "UIUC airfoil database dae11.dat (AeroSandbox)"),
    "dae21": ("DAE-21", "UIUC airfoil database dae21.dat (AeroSandbox)"),
    "dae31": ("DAE-31", "UIUC airfoil database dae31.dat (AeroSandbox)"),
}
# angles -12..20 deg by 0.25 deg (129): the attached range of every airfoil here plus its
# stall; Reynolds numbers 2e4..2e6, 21 log-spaced (a factor 1.26 apart: low-Re drag changes
# fast): an HPH blade from the root (Gamera's innermost element at 20 RPM: about 4.5e4) to the
# tip (Gamera 9e5, Da Vinci III 6e5; the GETR 1.4-2e5)
ALPHA_DEG: tuple[float, ...] = tuple(float(a) for a in np.arange(-12.0, 20.001, 0.25))
REYNOLDS: tuple[float, ...] = tuple(float(f"{x:.4g}") for x in np.geomspace(2e4, 2e6, 21))
DIGITS = 7  # significant digits stored
MODEL_SIZE = "xlarge"  # NeuralFoil's default
N_CRIT = 9.0  # e^9 transition (XFoil's "average wind tunnel")
# off-grid points stored beside each table with NeuralFoil's own values there, so that the
# interpolation error can be checked without NeuralFoil installed: (alpha deg, Re)
SAMPLES: tuple[tuple[float, float], ...] = ((-3.3, 6.1e4), (0.2, 1.37e5), (2.7, 2.6e5),
                                            (4.1, 4.4e5), (5.3, 8.04e5), (7.9, 1.2e6),
                                            (10.6, 1.8e5))


def data_dir() -> Path:
    """The package folder of the stored tables, ``hphjax/data/polars``."""
    return Path(str(resources.files("hphjax") / "data" / "polars"))


def names() -> list[str]:
    """Names of the stored tables."""
    return sorted(p.stem for p in data_dir().glob("*.json"))


def _neuralfoil() -> tuple[types.ModuleType, types.ModuleType]:
    """``(aerosandbox, neuralfoil)``, the table builder's own dependencies (the ``polars``
    extra): imported here, when a table is built, so that reading a stored one needs neither."""
    import aerosandbox  # noqa: PLC0415 - optional dependency of the builder (polars extra)
    import neuralfoil  # noqa: PLC0415 - optional dependency of the builder (polars extra)

    return aerosandbox, neuralfoil


def _coordinates(name: str) -> np.ndarray:
    """(n, 2) airfoil coordinates x/c, y/c from AeroSandbox (needs aerosandbox)."""
    asb, _ = _neuralfoil()
    af = asb.Airfoil(name)
    if af.coordinates is None:
        raise ValueError(f"airfoil {name!r}: AeroSandbox has no coordinates for it")
    return np.asarray(af.coordinates, dtype=float)


def neuralfoil_coefficients(name: str, alpha_deg: np.ndarray, reynolds: np.ndarray,
                            model_size: str = MODEL_SIZE,
                            n_crit: float = N_CRIT) -> dict[str, np.ndarray]:
    """NeuralFoil's Cl, Cd and analysis confidence at matching points (needs neuralfoil).

    Args:
      alpha_deg, reynolds: (n,) angle of attack (deg) and Reynolds number of each point.
    Returns:
      dict of (n,) arrays ``cl``, ``cd``, ``confidence``.
    """
    asb, nf = _neuralfoil()
    a = np.asarray(alpha_deg, float).ravel()
    re = np.asarray(reynolds, float).ravel()
    out = nf.get_aero_from_airfoil(asb.Airfoil(name, coordinates=_coordinates(name)), alpha=a,
                                   Re=re, n_crit=n_crit, model_size=model_size)
    return {"cl": np.asarray(out["CL"], float).reshape(a.shape),
            "cd": np.asarray(out["CD"], float).reshape(a.shape),
            "confidence": np.asarray(out["analysis_confidence"], float).reshape(a.shape)}


def _round(x: np.ndarray, digits: int = DIGITS) -> list:
    """Nested lists of x rounded to ``digits`` significant digits (compact JSON)."""
    return np.vectorize(lambda v: float(f"{v:.{digits}g}"))(np.asarray(x, float)).tolist()


def build_table(airfoil_name: str, alpha_deg: tuple[float, ...] = ALPHA_DEG,
                reynolds: tuple[float, ...] = REYNOLDS, model_size: str = MODEL_SIZE,
                n_crit: float = N_CRIT) -> dict[str, Any]:
    """Cl, Cd table of a named airfoil from NeuralFoil (needs neuralfoil and aerosandbox).

    Args:
      airfoil_name: an AeroSandbox airfoil name (UIUC database file name or NACA 4-digit).
      alpha_deg: (na,) increasing angles of attack, deg. reynolds: (nre,) increasing.
    Returns:
      a JSON-able dict: ``alpha_deg`` (na,), ``reynolds`` (nre,), ``cl``, ``cd`` and
      ``confidence`` (nre, na), ``samples`` (NeuralFoil at the off-grid `SAMPLES`) and
      ``provenance`` (tool versions, model size, n_crit, date, coordinate source and hash).
    """
    aerosandbox, neuralfoil = _neuralfoil()
    a = np.asarray(alpha_deg, float)
    re = np.asarray(reynolds, float)
    if a.ndim != 1 or a.size < 2 or np.any(np.diff(a) <= 0):
        raise ValueError("alpha_deg: allowed at least 2 increasing angles")
    if re.ndim != 1 or re.size < 1 or np.any(np.diff(re) <= 0) or np.any(re <= 0):
        raise ValueError("reynolds: allowed increasing positive Reynolds numbers")
    A, R = np.meshgrid(a, re)  # (nre, na)
    c = neuralfoil_coefficients(airfoil_name, A.ravel(), R.ravel(), model_size, n_crit)
    sa = np.array([s[0] for s in SAMPLES])
    sr = np.array([s[1] for s in SAMPLES])
    s = neuralfoil_coefficients(airfoil_name, sa, sr, model_size, n_crit)
    xy = _coordinates(airfoil_name)
    label, source = AIRFOILS.get(airfoil_name, (airfoil_name, "AeroSandbox"))
    return {
        "name": airfoil_name, "label": label,
        "alpha_deg": a.tolist(), "reynolds": re.tolist(),
        "cl": _round(c["cl"].reshape(A.shape)), "cd": _round(c["cd"].reshape(A.shape)),
        "confidence": _round(c["confidence"].reshape(A.shape), 3),
        "samples": {"alpha_deg": sa.tolist(), "reynolds": sr.tolist(), "cl": s["cl"].tolist(),
                    "cd": s["cd"].tolist()},
        "provenance": {
            "tool": "neuralfoil.get_aero_from_airfoil", "neuralfoil": neuralfoil.__version__,
            "aerosandbox": aerosandbox.__version__, "model_size": model_size,
            "n_crit": n_crit, "xtr_upper": 1.0, "xtr_lower": 1.0, "digits": DIGITS,
            "date": datetime.date.today().isoformat(), "coordinates": source,
            "coordinates_points": int(xy.shape[0]),
            "coordinates_sha256": hashlib.sha256(np.round(xy, 9).tobytes()).hexdigest()[:16],
            "command": f"python -m hphjax.vehicle.polars {airfoil_name}",
        },
    }


def save(table: dict[str, Any], folder: Path | None = None) -> Path:
    """Write a `build_table` dict to ``<folder>/<name>.json`` (default: the package folder)."""
    folder = data_dir() if folder is None else Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{table['name']}.json"
    path.write_text(json.dumps(table, indent=None, separators=(",", ":")) + "\n")
    return path


def load(name: str) -> dict[str, Any]:
    """A stored table (``hphjax/data/polars/<name>.json``) as a dict of lists.

    Raises `hphjax.vehicle.errors.ConfigError` (a ValueError) for a name that is not stored.
    """
    if name not in names():
        raise ConfigError(f"polar={name!r} is invalid: allowed {', '.join(names())} (stored "
                         f"tables in {data_dir()}; build others with "
                         "python -m hphjax.vehicle.polars)")
    return json.loads((data_dir() / f"{name}.json").read_text())


def interpolate(t: dict[str, Any], alpha_deg: np.ndarray,
                reynolds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bilinear (alpha, Re) interpolation of a table, clamped at its edges, in numpy.

    The same rule as `hphjax.model.aero.bemt._interp_table`, written separately. Args: (n,) arrays.
    Returns: cl, cd (n,).
    """
    a_tab = np.asarray(t["alpha_deg"], float)
    re_tab = np.asarray(t["reynolds"], float)
    a = np.asarray(alpha_deg, float)
    re = np.asarray(reynolds, float)
    out = []
    for key in ("cl", "cd"):
        tab = np.asarray(t[key], float)
        rows = np.stack([np.interp(a, a_tab, row) for row in tab])  # (nre, n)
        if re_tab.size == 1:
            out.append(rows[0])
            continue
        j = np.clip(np.searchsorted(re_tab, re) - 1, 0, re_tab.size - 2)
        w = np.clip((re - re_tab[j]) / (re_tab[j + 1] - re_tab[j]), 0.0, 1.0)
        idx = np.arange(a.size)
        out.append((1 - w) * rows[j, idx] + w * rows[j + 1, idx])
    return out[0], out[1]


def linear_fit(t: dict[str, Any], reynolds: float, lo_deg: float = -2.0,
               hi_deg: float = 6.0) -> dict[str, float]:
    """Linear-lift, parabolic-drag fit of a table at one Reynolds number (eq. 2.41, 2.44).

    Least squares Cl = a (alpha - alpha0) over lo..hi deg, and Cd = Cd0 + K (Cl - Cl_md)^2
    reduced to the thesis's form Cd ~ cd_min + K Cl^2 by reporting K and cd_min separately.
    Returns: cl_alpha (1/rad), alpha0_deg, cd_min, k, cl_max (the table's largest Cl there).
    """
    a = np.asarray(t["alpha_deg"], float)
    cl, cd = interpolate(t, a, np.full(a.size, reynolds))
    m = (a >= lo_deg) & (a <= hi_deg)
    slope, icpt = np.polyfit(np.radians(a[m]), cl[m], 1)
    k2, k1, k0 = np.polyfit(cl[m], cd[m], 2)
    return {"reynolds": float(reynolds), "cl_alpha": float(slope),
            "alpha0_deg": float(-math.degrees(icpt / slope)), "cd_min": float(cd.min()),
            "k": float(k2), "cl_max": float(cl.max())}


def airfoil_config(name: str, reynolds: float | None = None) -> dict[str, Any]:
    """``rotors.N.airfoil`` fields that select a stored table (a dict for a TOML/raw config).

    ``cl_alpha`` and ``alpha0_deg`` are the table's lift slope and zero-lift angle fitted at
    ``reynolds`` (default: the middle of the table, geometric) for the inflow closed forms
    (eq. 2.50, 2.53, Leishman 3.131), which cannot read a table.
    """
    t = load(name)
    re = float(np.sqrt(t["reynolds"][0] * t["reynolds"][-1])) if reynolds is None else reynolds
    fit = linear_fit(t, re)
    return {"cl_alpha": fit["cl_alpha"], "alpha0_deg": fit["alpha0_deg"],
            "table": {k: t[k] for k in ("alpha_deg", "reynolds", "cl", "cd")}}


def with_polar(data: dict, name: str, reynolds: float | None = None) -> dict:
    """A raw vehicle dict (`hphjax.vehicle.config.load_dict`) with every rotor on the stored table.

    The table goes into ``rotor_template.airfoil`` and each ``rotors`` entry's airfoil
    (every rotor must share one table: `hphjax.model.aero.element_props`).
    """
    af = airfoil_config(name, reynolds)
    out = dict(data)
    tmpl = dict(out.get("rotor_template", {}))
    tmpl["airfoil"] = {**tmpl.get("airfoil", {}), **af}
    out["rotor_template"] = tmpl
    out["rotors"] = [{**r, "airfoil": {**r.get("airfoil", {}), **af}} if "airfoil" in r else r
                     for r in out.get("rotors", [])]
    return out


def toml_table(name: str, reynolds: float | None = None, prefix: str = "rotor_template") -> str:
    """TOML text of ``[<prefix>.airfoil]`` with the stored table inline (for a config file)."""
    t = load(name)
    af = airfoil_config(name, reynolds)
    def arr(x: Iterable[float]) -> str:
        return "[" + ", ".join(repr(float(v)) for v in x) + "]"
    lines = [f"[{prefix}.airfoil]", f"cl_alpha = {af['cl_alpha']!r}  # 1/rad, the table's "
             "slope (for the eq. 2.50 inflow)", f"alpha0_deg = {af['alpha0_deg']!r}  # deg, "
             "the table's zero-lift angle (eq. 2.50 at theta - alpha0)",
             f"[{prefix}.airfoil.table]",
             f"alpha_deg = {arr(t['alpha_deg'])}", f"reynolds = {arr(t['reynolds'])}"]
    for key in ("cl", "cd"):
        lines.append(f"{key} = [")
        lines += [f"  {arr(row)}," for row in t[key]]
        lines.append("]")
    return "\n".join(lines) + "\n"


def linear_parabolic_table(cl_alpha: float, cd0: float, k: float,
                           alpha_deg: tuple[float, ...] = tuple(np.arange(-10.0, 10.01, 0.05)),
                           reynolds: tuple[float, ...] = (1e4, 1e7),
                           alpha0_deg: float = 0.0) -> dict[str, Any]:
    """The thesis's polar as a table: Cl = cl_alpha (alpha - alpha0) (2.41), Cd = cd0 + K Cl^2
    (2.44); ``alpha0_deg`` 0 (default): the thesis's symmetric section.

    Every Reynolds row is the same; for checks of the tabulated path against the closed form.
    """
    a = np.asarray(alpha_deg, float)
    cl = cl_alpha * np.radians(a - alpha0_deg)
    cd = cd0 + k * cl**2
    return {"alpha_deg": a.tolist(), "reynolds": list(reynolds),
            "cl": [cl.tolist()] * len(reynolds), "cd": [cd.tolist()] * len(reynolds)}


def main(argv: list[str] | None = None) -> int:
    """``python -m hphjax.vehicle.polars [NAME ...] [--out DIR]``: build and store tables."""
    p = argparse.ArgumentParser(description="Build NeuralFoil Cl/Cd tables into the package.")
    p.add_argument("names", nargs="*", default=list(AIRFOILS), help="AeroSandbox airfoil names")
    p.add_argument("--out", default=None, help="folder (default: hphjax/data/polars)")
    p.add_argument("--model-size", default=MODEL_SIZE)
    a = p.parse_args(argv)
    for n in a.names:
        t = build_table(n, model_size=a.model_size)
        conf = np.asarray(t["confidence"])
        print(f"{n}: {save(t, a.out)} (confidence {conf.min():.2f}..{conf.max():.2f})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
