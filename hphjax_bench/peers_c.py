"""The plain-MuJoCo-C peers of the MJX rollout, stepping MuJoCo C with the numpy loads of
`hphjax_bench.peers_numpy`:

* `naive_rollout`: one `mujoco.MjData`, a Python loop of ``mj_step1`` -> numpy loads ->
  ``xfrc_applied`` / ``ctrl`` -> ``mj_step2`` (the staged step of
  `hphjax.model.rollout.Simulator.step`: forces from the current positions and velocities).
* `lockstep_rollout`: B ``MjData`` stepped in lockstep, ONE vectorised numpy loads call
  per step for the whole batch (gather the kinematics of every vehicle, one call, scatter);
  `lockstep_profile`: the same loop timed by part.
* `bare_rollout`: ``mujoco.rollout`` (multi-threaded C) of the same model with zero
  applied loads: not a peer (open loop, no aero: the BEMT feedback cannot be expressed in
  it) but the ceiling of plain-C stepping of this model.

`initial_states`: the MuJoCo states a batch of designs starts from, exactly as the MJX
rollout starts.
"""

from __future__ import annotations

import math
import os
import time
from typing import TYPE_CHECKING

import jax
import mujoco
import numpy as np

from hphjax_bench.peers_numpy import NumpyLoads, gather

if TYPE_CHECKING:
    from hphjax.model.design import Design
    from hphjax.model.rollout import Simulator

try:
    from mujoco import rollout as mj_rollout
except ImportError:  # pragma: no cover - old mujoco
    mj_rollout = None


def initial_states(sim: Simulator, designs: Design) -> tuple[np.ndarray, np.ndarray, tuple]:
    """(qpos (B, nq), qvel (B, nv), PID state ((B, nr), (B, nr))) of a batch of designs
    (a `Design` with a leading axis B on every leaf), exactly as the MJX rollout starts."""

    def one(d: Design) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
        mx, _ = sim.model(d)
        st = sim.init_state(mx, d)
        return st.data.qpos, st.data.qvel, st.pid.integral, st.pid.prev_error

    qpos, qvel, integ, prev = jax.jit(jax.vmap(one))(designs)
    return (np.asarray(qpos, float), np.asarray(qvel, float),
            (np.asarray(integ, float), np.asarray(prev, float)))


def mj_data(m: mujoco.MjModel, qpos: np.ndarray, qvel: np.ndarray) -> mujoco.MjData:
    """A fresh `mujoco.MjData` of ``m`` at the state (``qpos``, ``qvel``)."""
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    return d


# --------------------------------------------------------------------------- peers


def naive_rollout(sim: Simulator, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray,
                  pid0: tuple[np.ndarray, np.ndarray], n_steps: int, record: bool = False
                  ) -> dict:
    """One vehicle, Python loop: mj_step1 -> numpy loads -> xfrc_applied/ctrl -> mj_step2.

    Args: qpos0 (nq,), qvel0 (nv,), pid0 ((nr,), (nr,)). record: keep qpos per step.
    Returns: ``wall_s``, ``steps``, final ``qpos`` (nq,), ``qvel``; with ``record`` also
    ``qpos_steps`` (n_steps, nq) (the state after each step).
    """
    m = sim.built.mj_model
    d = mj_data(m, qpos0, qvel0)
    state = (np.array(pid0[0], float), np.array(pid0[1], float))
    rec = np.empty((n_steps, m.nq)) if record else None
    kin = gather(d)  # views into MjData: refreshed by every mj_step1
    t0 = time.perf_counter()
    for k in range(n_steps):
        mujoco.mj_step1(m, d)
        xfrc, ctrl, state = loads(kin, state)
        d.xfrc_applied[:] = xfrc
        d.ctrl[:] = ctrl
        mujoco.mj_step2(m, d)
        if record:
            rec[k] = d.qpos
    wall = time.perf_counter() - t0
    out = {"wall_s": wall, "steps": n_steps, "qpos": d.qpos.copy(), "qvel": d.qvel.copy()}
    if record:
        out["qpos_steps"] = rec
    return out


def lockstep_rollout(sim: Simulator, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray,
                     pid0: tuple[np.ndarray, np.ndarray], n_steps: int) -> dict:
    """B MjData in lockstep, ONE vectorised numpy loads call per step for the whole batch.

    Args: qpos0 (B, nq), qvel0 (B, nv), pid0 ((B, nr), (B, nr)).
    Returns: ``wall_s``, ``steps``, ``batch``, final ``qpos`` (B, nq), ``qvel`` (B, nv).
    """
    m = sim.built.mj_model
    datas = [mj_data(m, q, v) for q, v in zip(qpos0, qvel0)]
    state = (np.array(pid0[0], float), np.array(pid0[1], float))
    step1, step2 = mujoco.mj_step1, mujoco.mj_step2
    t0 = time.perf_counter()
    for _ in range(n_steps):
        for d in datas:
            step1(m, d)
        xfrc, ctrl, state = loads(gather(datas), state)
        for b, d in enumerate(datas):
            d.xfrc_applied[:] = xfrc[b]
            d.ctrl[:] = ctrl[b]
            step2(m, d)
    wall = time.perf_counter() - t0
    return {"wall_s": wall, "steps": n_steps, "batch": len(datas),
            "qpos": np.stack([d.qpos for d in datas]), "qvel": np.stack([d.qvel for d in datas])}


def bare_rollout(sim: Simulator, qpos0: np.ndarray, qvel0: np.ndarray, n_steps: int,
                 nthread: int | None = None) -> dict | None:
    """``mujoco.rollout`` of B vehicles with zero controls and loads (no aero, open loop):
    the ceiling of plain-C stepping of the model, multi-threaded. None when unavailable.

    Args: qpos0 (B, nq), qvel0 (B, nv). nthread: threads (default: CPU count).
    Returns: ``wall_s`` (best of 2, the thread pool warmed up), ``steps``, ``batch``,
    ``nthread``.
    """
    if mj_rollout is None:  # pragma: no cover - old mujoco
        return None
    m = sim.built.mj_model
    B = qpos0.shape[0]
    nthread = nthread or os.cpu_count() or 1
    d = mujoco.MjData(m)
    size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state0 = np.empty((B, size))
    for b in range(B):
        d.qpos[:], d.qvel[:] = qpos0[b], qvel0[b]
        mujoco.mj_getState(m, d, state0[b], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    best = math.inf
    with mj_rollout.Rollout(nthread=nthread) as r:
        for _ in range(2):
            t0 = time.perf_counter()
            r.rollout([m] * B, datas, state0, nstep=n_steps)
            best = min(best, time.perf_counter() - t0)
    return {"wall_s": best, "steps": n_steps, "batch": B, "nthread": nthread}


def lockstep_profile(sim: Simulator, loads: NumpyLoads, qpos0: np.ndarray, qvel0: np.ndarray,
                     pid0: tuple[np.ndarray, np.ndarray], n_steps: int) -> dict:
    """Where the lockstep peer's time goes: seconds in ``mj_step1``, gathering the
    kinematics, the numpy loads call, writing the loads + ``mj_step2`` (same loop as
    `lockstep_rollout`, timed by part; the timers add ~1 us per part and step)."""
    m = sim.built.mj_model
    datas = [mj_data(m, q, v) for q, v in zip(qpos0, qvel0)]
    state = (np.array(pid0[0], float), np.array(pid0[1], float))
    t = dict(mj_step1=0.0, gather=0.0, numpy_loads=0.0, scatter_mj_step2=0.0)
    clock = time.perf_counter
    for _ in range(n_steps):
        t0 = clock()
        for d in datas:
            mujoco.mj_step1(m, d)
        t1 = clock()
        kin = gather(datas)
        t2 = clock()
        xfrc, ctrl, state = loads(kin, state)
        t3 = clock()
        for b, d in enumerate(datas):
            d.xfrc_applied[:] = xfrc[b]
            d.ctrl[:] = ctrl[b]
            mujoco.mj_step2(m, d)
        t4 = clock()
        t["mj_step1"] += t1 - t0
        t["gather"] += t2 - t1
        t["numpy_loads"] += t3 - t2
        t["scatter_mj_step2"] += t4 - t3
    total = sum(t.values())
    return {"steps": n_steps, "batch": len(datas), "seconds": t,
            "fraction": {k: v / total for k, v in t.items()}}

