"""Figures of merit of a time response (numpy): hover height, torques, drift, attitude."""

from __future__ import annotations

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


def summarize(tr: dict, tail: float = 0.1) -> dict:
    """Summary of a `Trajectory.to_numpy()` dict. ``tail``: fraction of the end averaged."""
    t = tr["time"]
    n = max(1, int(len(t) * tail))
    z = tr["pos"][:, 2]
    horiz = np.linalg.norm(tr["pos"][:, :2] - tr["pos"][0, :2], axis=1)
    return {
        "duration_s": float(t[-1]),
        "finite": bool(np.all(tr["finite"])),
        "final_height_m": float(z[-1]),
        "steady_height_m": float(np.mean(z[-n:])),
        "min_height_m": float(np.min(z)),
        "max_height_m": float(np.max(z)),
        "final_climb_rate_m_s": float(tr["vel"][-1, 2]),
        "peak_torque_Nm": float(np.max(np.abs(tr["torque_peak"]))) if "torque_peak" in tr
        else float(np.max(np.abs(tr["torque"]))),
        "steady_torque_Nm": np.mean(tr["torque"][-n:], axis=0).tolist(),
        "torque_settle_time_s": settle_time(t, tr["torque"]),
        "steady_thrust_N": np.mean(tr["thrust"][-n:], axis=0).tolist(),
        "total_steady_thrust_N": float(np.mean(tr["thrust"][-n:].sum(1))),
        "total_steady_power_W": float(np.mean(tr["power"][-n:].sum(1))),
        "steady_rpm": rad_s_to_rpm(np.mean(tr["omega"][-n:], axis=0)).tolist(),
        "max_drift_m": float(np.max(horiz)),
        "final_drift_m": float(horiz[-1]),
        "max_roll_deg": float(np.degrees(np.max(np.abs(tr["euler"][:, 0])))),
        "max_pitch_deg": float(np.degrees(np.max(np.abs(tr["euler"][:, 1])))),
        "max_rate_rad_s": float(np.max(np.abs(tr["rates"]))),
    }
