"""The sweep's vocabulary: each field's units, one-line description and trailing dims
(the attributes and dimension names of the store's arrays), and the vehicle as TOML text
(a group attribute)."""

from __future__ import annotations

import json
import math
from typing import Any

UNITS = {
    "rho_id": "|z| per sample", "sigma_id": "1/s", "eig_id": "z per sample",
    "rho_id_repeats": "|z| per sample", "rho_id_spread": "|z| per sample",
    "rho_fl": "|mu| per period", "rho_fl_per_sample": "|mu|^(dt_sample/T)", "sigma_fl": "1/s",
    "floquet_mu": "mu per period", "steady_thrust_N": "N", "steady_power_W": "W",
    "steady_height_m": "m", "min_height_m": "m", "max_height_m": "m", "max_drift_m": "m",
    "final_drift_m": "m", "final_speed_m_s": "m/s", "max_attitude_deg": "deg",
    "max_rate_rad_s": "rad/s", "peak_torque_Nm": "N m", "steady_rpm": "rpm",
    "box_exit_time_s": "s", "thumb_pos": "m", "thumb_euler": "rad",
    "z_xid": "z per identification sample (dt_xid)", "s_xid": "1/s", "s_xid_match": "1/s",
    "rho_xid": "|z| per identification sample", "sigma_xid": "1/s", "sigma_lo_xid": "1/s",
    "sigma_hi_xid": "1/s", "dt_xid": "s", "exc_u": "unit input signal",
    "exc_y": "m/s, rad/s (excited minus reference)",
}


def coord_attrs(name: str, grid: dict) -> dict[str, str]:
    """Units and description of a coordinate: a grid parameter or ``thumb_time``."""
    if name == "thumb_time":
        return {"units": "s", "description": "time of each thumbnail sample from the start "
                                             "of the simulation"}
    unit = next((ax.get("unit") for ax in grid["axes"] if ax["name"] == name), None)
    return {"units": unit or "1",
            "description": f"swept parameter {name} (grid axis, {grid['sampling']} sampling)"}


DESCRIPTIONS = {
    "status": "cell status code (attrs status_codes: ok, diverged, left box, not identified)",
    "stable_id": "identified verdict: spectral radius of the identified A below 1",
    "finite": "the whole trajectory stayed finite",
    "runaway": "speed or body rate passed the runaway limit",
    "left_box": "the vehicle left the box centred on the start",
    "below_ground": "the vehicle went below the ground plane",
    "identified": "N4SID returned a finite model (free response)",
    "rho_id": "spectral radius of the identified discrete-time A (free response)",
    "sigma_id": "growth rate ln(rho_id) / dt_sample of the identified model",
    "eig_id": "eigenvalues of the identified discrete-time A (free response)",
    "rho_id_repeats": "identified spectral radius of each repeat of the identification",
    "rho_id_spread": "max minus min identified spectral radius over the repeats",
    "rho_fl": "spectral radius of the exact Floquet multipliers of the hover orbit",
    "rho_fl_per_sample": "Floquet spectral radius as its per-sample equivalent",
    "sigma_fl": "growth rate ln(rho_fl) / period of the exact Floquet multipliers",
    "floquet_mu": "exact Floquet multipliers of the hover orbit (per rotor period)",
    "floquet_residual": "residual of the periodic-orbit solve",
    "floquet_verdict": "exact verdict code (attrs floquet_verdict_codes)",
    "steady_thrust_N": "mean total rotor thrust over the analysis window",
    "steady_power_W": "mean rider power over the analysis window",
    "steady_height_m": "mean height over the analysis window",
    "min_height_m": "lowest height reached", "max_height_m": "highest height reached",
    "max_drift_m": "largest horizontal distance from the start",
    "final_drift_m": "horizontal distance from the start at the end",
    "final_speed_m_s": "speed at the end of the simulation",
    "max_attitude_deg": "largest roll or pitch angle reached",
    "max_rate_rad_s": "largest body angular rate reached",
    "peak_torque_Nm": "largest rotor drive torque", "steady_rpm": "mean rotor speed",
    "box_exit_time_s": "time the vehicle left the box (NaN: never)",
    "thumb_pos": "position at the thumbnail times", "thumb_euler": "roll, pitch, yaw at the "
    "thumbnail times",
    "identified_xid": "N4SID returned a finite model (designed excitation)",
    "rho_xid": "spectral radius of the model identified from the designed excitation",
    "sigma_xid": "growth rate of the excited identification",
    "sigma_lo_xid": "lower end of the excited growth-rate band",
    "sigma_hi_xid": "upper end of the excited growth-rate band",
    "z_xid": "eigenvalues identified from the designed excitation (discrete time)",
    "s_xid": "continuous-time eigenvalues ln(z_xid) / dt_xid",
    "s_xid_match": "the exact Floquet exponent nearest each excited eigenvalue",
    "dominant_xid": "index order of the excited modes, most dominant first",
    "dt_xid": "sample time of the excited identification",
    "order_xid": "model order chosen by cross-validation (excited)",
    "order_gap_xid": "singular-value gap at the chosen order (excited)",
    "cv_error_xid": "cross-validation error of each candidate order (excited)",
    "singular_values_xid": "singular values of the block Hankel matrix (excited)",
    "verdict_xid": "excited verdict code (attrs excited_verdicts)",
    "exc_u": "designed excitation inputs of each record",
    "exc_y": "excited minus reference outputs of each record",
}


def field_dims(name: str, trailing: tuple[int, ...], grid_dims: list[str]) -> list[str]:
    """The dim names of result field ``name`` stored with trailing shape ``trailing``: the
    grid's dims, then the field's own (``mode``, ``record``, ...; ``NAME_dimJ`` otherwise)."""
    extra = {"eig_id": ["mode"], "floquet_mu": ["multiplier"], "rho_id_repeats": ["repeat"],
             "z_xid": ["mode_xid"], "s_xid": ["mode_xid"], "dominant_xid": ["mode_xid"],
             "s_xid_match": ["mode_xid"], "cv_error_xid": ["order_candidate"],
             "singular_values_xid": ["singular_value"],
             "exc_u": ["record", "exc_sample", "exc_input"],
             "exc_y": ["record", "exc_sample", "exc_output"],
             "thumb_pos": ["thumb_time", "xyz"], "thumb_euler": ["thumb_time", "rpy"]}
    names = extra.get(name, [f"{name}_dim{j}" for j in range(len(trailing))])
    return grid_dims + names[:len(trailing)]


def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) \
            else repr(x)
    if isinstance(x, int):
        return str(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_toml_value(v) for v in x if v is not None) + "]"
    return json.dumps(str(x))


def to_toml(d: dict, prefix: str = "") -> str:
    """A nested dict (the vehicle's `config.to_dict`) as TOML text; None values left out."""
    lines, tables = [], []
    for k, v in d.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v, False))
        elif isinstance(v, list) and v and all(isinstance(e, dict) for e in v):
            tables.extend((k, e, True) for e in v)
        else:
            lines.append(f"{k} = {_toml_value(v)}")
    text = "\n".join(lines) + ("\n" if lines else "")
    for k, v, many in tables:
        name = f"{prefix}{k}"
        text += f"\n[[{name}]]\n" if many else f"\n[{name}]\n"
        text += to_toml(v, f"{name}.")
    return text
