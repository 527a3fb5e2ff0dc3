"""Figures of merit of a time response: hover height, thrust, power, drift, attitude.

`figures_of_merit` is their one definition, with one name per quantity: a sweep cell's
fields (`hphjax.sweep.evaluate`, traced, ``xp = jax.numpy``) and `summarize`, the report of
``hphjax simulate`` and ``hphjax stability`` (numpy, with per-rotor details beside them).
"""

from __future__ import annotations

import types
from collections.abc import Mapping
from typing import Any

import numpy as np

from hphjax.vehicle.units import rad_s_to_rpm


def settle_time(t: np.ndarray, y: np.ndarray, rel: float = 0.02, abs_tol: float = 1e-9) -> float:
    """First time after which ``y`` stays within ``rel`` of its final value (any shape (S, ...))."""
    y = y.reshape(len(t), -1)
    final = y[-1]
    band = np.maximum(rel * np.abs(final), abs_tol)
    outside = np.any(np.abs(y - final) > band, axis=1)
    idx = np.nonzero(outside)[0]
    return float(t[0] if len(idx) == 0 else t[min(idx[-1] + 1, len(t) - 1)])


def figures_of_merit(tr: Mapping[str, Any], tail: float = 0.1,
                     xp: types.ModuleType = np, n_tail: int | None = None) -> dict[str, Any]:
    """The figures of merit of one time response, () each.

    ``tr``: ``time`` (S,) s, ``pos`` / ``vel`` / ``euler`` / ``rates`` (S, 3) (m, m/s, rad,
    rad/s), ``thrust`` / ``power`` / ``torque_peak`` / ``omega`` (S, nr) (N, W, N m, rad/s),
    e.g. a `Trajectory`'s fields. ``tail``: the fraction of the samples at the end that
    the steady values average (``n_tail``: that many samples instead). ``xp``: ``numpy``
    or ``jax.numpy`` (traced).

    Returns steady_thrust_N (all rotors), steady_power_W (shaft power, all rotors),
    steady_height_m, min_height_m, max_height_m, max_drift_m (horizontal, from the start),
    final_drift_m, final_speed_m_s, max_attitude_deg (the largest |roll| or |pitch|),
    max_rate_rad_s, peak_torque_Nm (the largest drive torque at any step), steady_rpm
    (mean over the rotors).
    """
    n = max(1, int(tr["time"].shape[0] * tail)) if n_tail is None else int(n_tail)
    pos, vel = tr["pos"], tr["vel"]
    drift = xp.linalg.norm(pos[:, :2] - pos[0, :2], axis=1)
    return dict(
        steady_thrust_N=xp.mean(xp.sum(tr["thrust"][-n:], axis=1)),
        steady_power_W=xp.mean(xp.sum(tr["power"][-n:], axis=1)),
        steady_height_m=xp.mean(pos[-n:, 2]),
        min_height_m=xp.min(pos[:, 2]),
        max_height_m=xp.max(pos[:, 2]),
        max_drift_m=xp.max(drift),
        final_drift_m=drift[-1],
        final_speed_m_s=xp.linalg.norm(vel[-1]),
        max_attitude_deg=xp.rad2deg(xp.max(xp.abs(tr["euler"][:, :2]))),
        max_rate_rad_s=xp.max(xp.abs(tr["rates"])),
        peak_torque_Nm=xp.max(xp.abs(tr["torque_peak"])),
        steady_rpm=rad_s_to_rpm(xp.mean(tr["omega"][-n:])),
    )


def summarize(tr: dict, tail: float = 0.1) -> dict:
    """Summary of a `Trajectory.to_numpy()` dict: `figures_of_merit` and, beside them, the
    duration, finiteness, final height and climb rate, per-rotor steady torque, thrust and
    speed, the torque's settling time and the largest |roll| and |pitch| apart. ``tail``:
    fraction of the end averaged. A dict without ``torque_peak`` takes the sampled torque."""
    t = tr["time"]
    n = max(1, int(len(t) * tail))
    z = tr["pos"][:, 2]
    fom = figures_of_merit({**tr, "torque_peak": tr.get("torque_peak", tr["torque"])}, tail)
    return {
        "duration_s": float(t[-1]),
        "finite": bool(np.all(tr["finite"])),
        "final_height_m": float(z[-1]),
        **{k: float(v) for k, v in fom.items()},
        "final_climb_rate_m_s": float(tr["vel"][-1, 2]),
        "steady_torque_Nm": np.mean(tr["torque"][-n:], axis=0).tolist(),
        "torque_settle_time_s": settle_time(t, tr["torque"]),
        "rotor_steady_thrust_N": np.mean(tr["thrust"][-n:], axis=0).tolist(),
        "rotor_steady_rpm": rad_s_to_rpm(np.mean(tr["omega"][-n:], axis=0)).tolist(),
        "max_roll_deg": float(np.degrees(np.max(np.abs(tr["euler"][:, 0])))),
        "max_pitch_deg": float(np.degrees(np.max(np.abs(tr["euler"][:, 1])))),
    }
