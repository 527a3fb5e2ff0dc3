"""The numba peer: the lockstep of `hphjax_bench.peers_c.lockstep_rollout` with the whole
loop compiled by numba (`numba_lockstep_rollout`).

``mj_step1`` / ``mj_step2`` of MuJoCo C are called through ``ctypes`` in a ``prange`` over
the vehicles, the loads (`NumbaLoads`, built by `numba_loads` from the numpy port's
`hphjax_bench.peers_numpy.NumpyLoads`: its formulas per element, inflow ``local`` /
``tiploss`` / ``momentum``) in a ``prange`` over every (vehicle, element) pair, read from and
written to the ``MjData`` arrays in place; `numba_loads_call` evaluates the loads alone.

numba is optional (the ``bench`` extra, ``pip install 'hphjax[bench]'``): it is imported
inside the functions that use it, so that this module (and every other suite) loads
without it, and so that ``OMP_WAIT_POLICY`` is set before numba first starts OpenMP
(`_numba_kernels`).
"""

from __future__ import annotations

import ctypes
import dataclasses
import glob
import os
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from hphjax_bench.peers_c import mj_data
from hphjax_bench.peers_numpy import NumpyLoads

if TYPE_CHECKING:
    from hphjax.model.rollout import Simulator

_INFLOW_CODES = {"local": 0, "tiploss": 1, "momentum": 2}
_KG_CODES = {"none": 0, "atlas": 1, "cheeseman_bennett": 2, "hayden": 3, "table": 4}


def _mujoco_library_path() -> str:
    """The ``libmujoco.so`` that the ``mujoco`` Python bindings load (same file, same copy)."""
    d = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(d, "libmujoco.so*"))) + sorted(
        glob.glob(os.path.join(d, "libmujoco*.dylib")))
    if not found:
        raise RuntimeError(f"bench peers: no libmujoco shared library next to {d}")
    return found[0]


_KERNELS: dict = {}


def _inflow_kernels(njit: Callable) -> tuple[Callable, ...]:
    """The numba inflow helpers: ``(kg_of, lam_closed, prandtl, root_momentum)``."""

    @njit
    def kg_of(zr: float, code: int | np.integer, min_ratio: float, cb_floor: float, tz: np.ndarray,
              tk: np.ndarray) -> float:
        z = max(zr, min_ratio)
        if code == 1:
            return 1.0 / (1.0 + (0.25 / z) ** 2)
        if code == 2:
            return max(1.0 - (0.25 / z) ** 2, cb_floor)
        if code == 3:
            return min(1.0 / (0.9926 + 0.0379 * (2.0 / z) ** 2), 1.0)
        if code == 4:
            return np.interp(z, tz, tk)
        return 1.0

    @njit
    def lam_closed(sigma: float, cla: float, theta: float, r: float, F: float) -> float:
        a = sigma * cla
        arg = max(1.0 + 32.0 * F * theta * r / a, 0.0)
        return a / (16.0 * F) * (np.sqrt(arg) - 1.0)

    @njit
    def prandtl(nb: float, r: float, lam: float) -> float:
        f = 0.5 * nb * (1.0 - r) / max(abs(lam), 1e-6)
        return (2.0 / np.pi) * np.arccos(min(max(np.exp(-f), 0.0), 1.0 - 1e-12))

    @njit
    def root_momentum(B: float, C: float) -> float:
        tiny = 1e-20
        if B > 0.0:
            Sp = np.sqrt(max(B * B + C, 0.0) + tiny)
            return max(C, -B * B) / (Sp + B)
        return np.sqrt(max(B * B + C, 0.0) + tiny) - B

    return kg_of, lam_closed, prandtl, root_momentum


def _section_kernels(njit: Callable) -> tuple[Callable, ...]:
    """The numba section loads and smooth-ground helpers: ``(section, softplus, sigmoid)``."""

    @njit
    def section(theta: float, UT: float, UR: float, UP: float, chord: float, dr: float,
                cla: float, cd0: float, k: float, cl_max: float, cd90: float, alpha0: float,
                rho: float) -> tuple[float, float]:
        U2 = UT * UT + UR * UR + UP * UP
        phi = np.arctan2(UP, UT)
        alpha = theta - phi
        if UT == 0.0 and UP == 0.0:
            c, s = 1.0, 0.0
        else:
            u_ip = np.sqrt(UT * UT + UP * UP)
            c, s = UT / u_ip, UP / u_ip
        q = 0.5 * rho * U2 * (chord * dr)
        a_zl = alpha - alpha0
        if UT > 0.0 and abs(a_zl) <= cl_max / cla:
            cl = cla * a_zl
            cd = cd0 + k * cl * cl
        else:
            cl = 0.0
            cd = cd0 + cd90 * (np.sin(theta) * c - np.cos(theta) * s) ** 2
        L, D = q * cl, q * cd
        return -D * c - L * s, -D * s + L * c

    @njit
    def softplus(x: float) -> float:  # numpy's logaddexp(0, x)
        if x == 0.0:
            return np.log(2.0)
        if x > 0.0:
            return x + np.log1p(np.exp(-x))
        return np.log1p(np.exp(x))

    @njit
    def sigmoid(x: float) -> float:
        return 0.5 * (1.0 + np.tanh(0.5 * x))

    return section, softplus, sigmoid


def _element_kernel(njit: Callable, kg_of: Callable, lam_closed: Callable, prandtl: Callable,
                    root_momentum: Callable, section: Callable) -> Callable:
    """The numba BEMT of one blade element (``element``)."""

    @njit
    def element(sxp: np.ndarray, sxm: np.ndarray, cvel: np.ndarray, scom: np.ndarray,
                xipos: np.ndarray, e: int | np.integer, iprm: np.ndarray, fprm: np.ndarray,
                P: np.ndarray, el: np.ndarray, tz: np.ndarray, tk: np.ndarray,
                out: np.ndarray) -> None:
        """out (6,) <- force and torque of element e of one vehicle (its MjData arrays)."""
        inflow, kgc, gem, iters, mtl = iprm[0], iprm[1], iprm[2], iprm[3], iprm[4]
        rho, gz, kg_min, cbf = fprm[0], fprm[1], fprm[2], fprm[3]
        st, bd, rt = el[0, e], el[1, e], el[2, e]
        p0, p1, p2 = sxp[st, 0], sxp[st, 1], sxp[st, 2]
        R = sxm[st]
        w0, w1, w2 = cvel[bd, 0], cvel[bd, 1], cvel[bd, 2]
        d0, d1, d2 = p0 - scom[rt, 0], p1 - scom[rt, 1], p2 - scom[rt, 2]
        v0 = cvel[bd, 3] + (w1 * d2 - w2 * d1)
        v1 = cvel[bd, 4] + (w2 * d0 - w0 * d2)
        v2 = cvel[bd, 5] + (w0 * d1 - w1 * d0)
        UT = R[0] * v0 + R[3] * v1 + R[6] * v2  # R^T v (R row-major 3 x 3)
        UR = R[1] * v0 + R[4] * v1 + R[7] * v2
        Vn = R[2] * v0 + R[5] * v1 + R[8] * v2
        radius = P[9, e]
        omega_r = el[3, e] * (w0 * R[2] + w1 * R[5] + w2 * R[8]) * radius
        kg = kg_of((p2 - gz) / radius, kgc, kg_min, cbf, tz, tk)
        r, chord, theta, cla, nb = P[0, e], P[2, e], P[3, e], P[4, e], P[10, e]
        theta_zl = theta - P[11, e]
        ge = 1.0 / (kg * kg) if gem == 1 else 1.0
        sigma = nb * chord / (np.pi * radius)
        if inflow == 2:  # momentum
            a = sigma * cla
            om = max(omega_r, 0.0)
            bb = a * om / (16.0 * 1.0 * ge)
            up = root_momentum(bb - 0.5 * Vn, 2.0 * bb * theta_zl * r * om)
            if mtl == 1:
                for _ in range(iters):
                    F = max(prandtl(nb, r, up / max(om, 1e-6)), 1e-6)
                    bb = a * om / (16.0 * F * ge)
                    up = root_momentum(bb - 0.5 * Vn, 2.0 * bb * theta_zl * r * om)
            vi = (up if gem == 1 else Vn + kg * (up - Vn)) - Vn
        else:  # local, tiploss
            lam = lam_closed(sigma, cla, theta_zl, r, ge)
            if inflow == 1:
                for _ in range(iters):
                    F = prandtl(nb, r, lam)
                    lam = lam_closed(sigma, cla, theta_zl, r, F * ge)
            lam = lam if gem == 1 else kg * lam
            vi = lam * omega_r
        Fx, Fz = section(theta, UT, UR, vi + Vn, chord, P[1, e], cla, P[5, e], P[6, e],
                         P[7, e], P[8, e], P[11, e], rho)
        F0 = R[0] * Fx + R[2] * Fz
        F1 = R[3] * Fx + R[5] * Fz
        F2 = R[6] * Fx + R[8] * Fz
        c0, c1, c2 = p0 - xipos[bd, 0], p1 - xipos[bd, 1], p2 - xipos[bd, 2]
        out[0], out[1], out[2] = F0, F1, F2
        out[3] = c1 * F2 - c2 * F1
        out[4] = c2 * F0 - c0 * F2
        out[5] = c0 * F1 - c1 * F0

    return element


def _vehicle_kernel(njit: Callable, softplus: Callable, sigmoid: Callable) -> Callable:
    """The numba per-vehicle sums onto bodies, ground and PID (``vehicle``)."""

    @njit
    def vehicle(fe: np.ndarray, cvel: np.ndarray, scom: np.ndarray, xipos: np.ndarray,
                xpos: np.ndarray, xmat: np.ndarray, qvel: np.ndarray, iprm: np.ndarray,
                fprm: np.ndarray, el: np.ndarray, gli: np.ndarray, glf: np.ndarray,
                gpar: np.ndarray, pidi: np.ndarray, pidf: np.ndarray, pid_i: np.ndarray,
                pid_p: np.ndarray, ox: np.ndarray, oc: np.ndarray) -> None:
        """One vehicle's ox (nbody, 6) <- the element loads fe (ne, 6) summed onto their
        bodies + the smooth ground (`NumpyLoads.ground`); oc (nu,) <- the PID drive
        (`NumpyLoads.pid`), its state pid_i, pid_p (nr,) updated."""
        ne = fe.shape[0]
        nbody = ox.shape[0]
        ox[:, :] = 0.0
        for e in range(ne):
            for j in range(6):
                ox[el[1, e], j] += fe[e, j]
        if iprm[5] == 1:
            k, c, s = gpar[0], gpar[1], gpar[2]
            mu, ve, g_z = gpar[3], gpar[4], gpar[5]
            gx = np.zeros((nbody, 6))
            for j in range(gli.shape[1]):
                rb, com, fb, rt = gli[0, j], gli[1, j], gli[2, j], gli[3, j]
                if com == 1:
                    cb = iprm[6]
                    q0, q1, q2 = xipos[cb, 0], xipos[cb, 1], xipos[cb, 2]
                else:
                    M = xmat[rb]
                    a0, a1, a2 = glf[0, j], glf[1, j], glf[2, j]
                    q0 = xpos[rb, 0] + (M[0] * a0 + M[1] * a1 + M[2] * a2)
                    q1 = xpos[rb, 1] + (M[3] * a0 + M[4] * a1 + M[5] * a2)
                    q2 = xpos[rb, 2] + (M[6] * a0 + M[7] * a1 + M[8] * a2)
                w0, w1, w2 = cvel[fb, 0], cvel[fb, 1], cvel[fb, 2]
                d0, d1, d2 = q0 - scom[rt, 0], q1 - scom[rt, 1], q2 - scom[rt, 2]
                v0 = cvel[fb, 3] + (w1 * d2 - w2 * d1)
                v1 = cvel[fb, 4] + (w2 * d0 - w0 * d2)
                v2 = cvel[fb, 5] + (w0 * d1 - w1 * d0)
                x = (g_z - q2) / s
                spring = k * s * softplus(x)
                ratio = 1.0 if x < -30.0 else sigmoid(x) / softplus(x)
                u = 1.0 + c * (-v2) / (k * s) * ratio
                n = spring * 0.1 * softplus(u / 0.1)
                speed = np.sqrt(v0 * v0 + v1 * v1 + 0.0 * 0.0 + (1e-6 * ve) ** 2)
                t = mu * n * np.tanh(speed / ve) / speed
                f0, f1, f2 = -t * v0, -t * v1, -t * 0.0 + n
                e0, e1, e2 = q0 - xipos[fb, 0], q1 - xipos[fb, 1], q2 - xipos[fb, 2]
                gx[fb, 0] += f0
                gx[fb, 1] += f1
                gx[fb, 2] += f2
                gx[fb, 3] += e1 * f2 - e2 * f1
                gx[fb, 4] += e2 * f0 - e0 * f2
                gx[fb, 5] += e0 * f1 - e1 * f0
            for i in range(nbody):
                for j in range(6):
                    ox[i, j] += gx[i, j]
        oc[:] = 0.0
        for j in range(pid_i.shape[0]):
            omega = pidf[0, j] * qvel[pidi[0, j]]
            err = pidf[1, j] - omega
            i0 = pid_i[j]
            integ = i0 + err * fprm[8]
            tq = fprm[4] * err + fprm[5] * integ + fprm[6] * (err - pid_p[j]) / fprm[8]
            if iprm[7] == 1:
                if abs(tq) > fprm[7]:
                    integ = i0
                tq = min(max(tq, -fprm[7]), fprm[7])
            if pidi[2, j] == 0:
                tq = 0.0
            pid_i[j] = integ
            pid_p[j] = err
            oc[pidi[1, j]] = pidf[0, j] * tq

    return vehicle


def _parallel_kernels(numba: Any, pjit: Callable, step1_c: Any, step2_c: Any,
                      element: Callable, vehicle: Callable) -> tuple[Callable, ...]:
    """The numba ``prange`` kernels: ``(loads, rollout_vehicles, rollout_elements)``."""

    @pjit
    def loads(sxp: Sequence[np.ndarray], sxm: Sequence[np.ndarray], cvel: Sequence[np.ndarray],
              scom: Sequence[np.ndarray], xipos: Sequence[np.ndarray],
              xpos: Sequence[np.ndarray], xmat: Sequence[np.ndarray],
              qvel: Sequence[np.ndarray], iprm: np.ndarray, fprm: np.ndarray, P: np.ndarray,
              el: np.ndarray, gli: np.ndarray, glf: np.ndarray, gpar: np.ndarray,
              pidi: np.ndarray, pidf: np.ndarray, tz: np.ndarray, tk: np.ndarray,
              pid_i: np.ndarray, pid_p: np.ndarray, fe: np.ndarray, out_x: np.ndarray,
              out_c: np.ndarray) -> None:
        """out_x (B, nbody, 6), out_c (B, nu) <- the loads of B vehicles (typed lists of
        their MjData arrays); pid_i, pid_p (B, nr) updated; fe (B, ne, 6) scratch.

        A ``prange`` over every (vehicle, element) pair (`element`), then one over the
        vehicles (`vehicle`). iprm: inflow code, kG code, ground-effect momentum mode
        (0/1), iterations, momentum tip loss (0/1), ground contact on (0/1), carrier body,
        torque limit on (0/1). fprm: rho, ground z, kG min ratio, CB floor, kp, ki, kd,
        torque limit, dt. P (12, ne): r, dr, chord, pitch, cl_alpha, cd0, k, cl_max, cd90,
        radius, n_blades, alpha0. el (4, ne) ints: site, body, root body, spin sign. Ground
        points: gli (4, nc) ints (reference body, COM flag, force body, root body), glf
        (3, nc) the point in the reference body's frame; gpar: stiffness, damping,
        smoothing, friction, slip velocity, ground z. PID: pidi (3, nr) ints (hub dof,
        actuator, driven), pidf (2, nr) (spin sign, commanded speed). tz, tk: the
        ``table`` kG curve.
        """
        B, ne = fe.shape[0], fe.shape[1]
        for i in numba.prange(B * ne):
            b, e = np.int64(i) // ne, np.int64(i) % ne
            element(sxp[b], sxm[b], cvel[b], scom[b], xipos[b], e, iprm, fprm, P, el, tz, tk,
                    fe[b, e])
        for bu in numba.prange(B):
            b = np.int64(bu)
            vehicle(fe[b], cvel[b], scom[b], xipos[b], xpos[b], xmat[b], qvel[b], iprm, fprm,
                    el, gli, glf, gpar, pidi, pidf, pid_i[b], pid_p[b], out_x[b], out_c[b])

    @pjit
    def rollout_vehicles(mptr: np.uint64, dptr: np.ndarray, sxp: Sequence[np.ndarray],
                         sxm: Sequence[np.ndarray], cvel: Sequence[np.ndarray],
                         scom: Sequence[np.ndarray], xipos: Sequence[np.ndarray],
                         xpos: Sequence[np.ndarray], xmat: Sequence[np.ndarray],
                         qvel: Sequence[np.ndarray], xfrc: Sequence[np.ndarray],
                         ctrl: Sequence[np.ndarray], iprm: np.ndarray, fprm: np.ndarray,
                         P: np.ndarray, el: np.ndarray, gli: np.ndarray, glf: np.ndarray,
                         gpar: np.ndarray, pidi: np.ndarray, pidf: np.ndarray, tz: np.ndarray,
                         tk: np.ndarray, pid_i: np.ndarray, pid_p: np.ndarray, fe: np.ndarray,
                         n_steps: int) -> None:
        """``n_steps`` lockstep steps of the B ``MjData`` at addresses ``dptr``, one
        ``prange`` over the vehicles per step: mj_step1, the vehicle's elements, its sums,
        ground and PID written into xfrc_applied / ctrl, mj_step2."""
        B, ne = fe.shape[0], fe.shape[1]
        for _ in range(n_steps):
            for bu in numba.prange(B):
                b = np.int64(bu)
                step1_c(mptr, dptr[b])
                s_, m_, c_, sc_, xi_ = sxp[b], sxm[b], cvel[b], scom[b], xipos[b]
                for e in range(ne):
                    element(s_, m_, c_, sc_, xi_, e, iprm, fprm, P, el, tz, tk, fe[b, e])
                vehicle(fe[b], c_, sc_, xi_, xpos[b], xmat[b], qvel[b], iprm, fprm, el, gli,
                        glf, gpar, pidi, pidf, pid_i[b], pid_p[b], xfrc[b], ctrl[b])
                step2_c(mptr, dptr[b])

    @pjit
    def rollout_elements(mptr: np.uint64, dptr: np.ndarray, sxp: Sequence[np.ndarray],
                         sxm: Sequence[np.ndarray], cvel: Sequence[np.ndarray],
                         scom: Sequence[np.ndarray], xipos: Sequence[np.ndarray],
                         xpos: Sequence[np.ndarray], xmat: Sequence[np.ndarray],
                         qvel: Sequence[np.ndarray], xfrc: Sequence[np.ndarray],
                         ctrl: Sequence[np.ndarray], iprm: np.ndarray, fprm: np.ndarray,
                         P: np.ndarray, el: np.ndarray, gli: np.ndarray, glf: np.ndarray,
                         gpar: np.ndarray, pidi: np.ndarray, pidf: np.ndarray, tz: np.ndarray,
                         tk: np.ndarray, pid_i: np.ndarray, pid_p: np.ndarray, fe: np.ndarray,
                         n_steps: int) -> None:
        """As `rollout_vehicles` with three ``prange`` per step: mj_step1 over the vehicles,
        the BEMT over every (vehicle, element) pair, sums + ground + PID + mj_step2 over
        the vehicles."""
        B, ne = fe.shape[0], fe.shape[1]
        for _ in range(n_steps):
            for bu in numba.prange(B):
                step1_c(mptr, dptr[np.int64(bu)])
            for i in numba.prange(B * ne):
                b, e = np.int64(i) // ne, np.int64(i) % ne
                element(sxp[b], sxm[b], cvel[b], scom[b], xipos[b], e, iprm, fprm, P, el, tz,
                        tk, fe[b, e])
            for bu in numba.prange(B):
                b = np.int64(bu)
                vehicle(fe[b], cvel[b], scom[b], xipos[b], xpos[b], xmat[b], qvel[b], iprm,
                        fprm, el, gli, glf, gpar, pidi, pidf, pid_i[b], pid_p[b], xfrc[b],
                        ctrl[b])
                step2_c(mptr, dptr[b])

    return loads, rollout_vehicles, rollout_elements


def _numba_kernels() -> dict:
    """The numba functions of the numba peer (compiled on first call; numba imported here).

    ``loads``: the loads of `NumpyLoads.__call__` for B vehicles, read straight from each
    ``MjData``'s arrays (typed lists of its views): one ``prange`` over every (vehicle,
    element) pair for the BEMT (``element``), one over the vehicles for the sums onto bodies,
    the ground points and the PID loop (``vehicle``). ``rollout_vehicles`` /
    ``rollout_elements``: ``n_steps`` lockstep steps with ``mj_step1`` / ``mj_step2`` of
    MuJoCo C called through ``ctypes`` and the same two functions, in one ``prange`` over
    the vehicles per step, or in three (vehicles, (vehicle, element) pairs, vehicles).
    """
    if _KERNELS:
        return _KERNELS
    # OpenMP's default active wait spins each thread at a parallel region's end: on an
    # oversubscribed host a descheduled thread then stalls every region (one or three per
    # step), and 2 threads run slower than 1; passive waiting sleeps instead. Read by the
    # OpenMP runtime when numba first starts it; a value the user set is kept.
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    import numba  # noqa: PLC0415 - optional, after OMP_WAIT_POLICY (module docstring)

    lib = ctypes.CDLL(_mujoco_library_path())
    step1_c, step2_c = lib.mj_step1, lib.mj_step2
    for f in (step1_c, step2_c):  # (const mjModel*, mjData*): addresses as 64-bit integers
        f.argtypes = [ctypes.c_uint64, ctypes.c_uint64]
        f.restype = None
    njit = numba.njit(cache=False, fastmath=False, nogil=True)
    pjit = numba.njit(cache=False, fastmath=False, nogil=True, parallel=True)

    kg_of, lam_closed, prandtl, root_momentum = _inflow_kernels(njit)
    section, softplus, sigmoid = _section_kernels(njit)
    element = _element_kernel(njit, kg_of, lam_closed, prandtl, root_momentum, section)
    vehicle = _vehicle_kernel(njit, softplus, sigmoid)
    loads, rollout_vehicles, rollout_elements = _parallel_kernels(
        numba, pjit, step1_c, step2_c, element, vehicle)
    _KERNELS.update(loads=loads, rollout_vehicles=rollout_vehicles,
                    rollout_elements=rollout_elements)
    return _KERNELS


@dataclasses.dataclass(frozen=True, eq=False)
class NumbaLoads:
    """The loads of a `NumpyLoads` as the flat arrays the numba kernels take (see
    `_numba_kernels`): same vehicle, same formulas, evaluated per element in compiled
    code. Build with `numba_loads`; call with `numba_loads_call` or step with
    `numba_lockstep_rollout`."""

    iprm: np.ndarray  # (8,) int64
    fprm: np.ndarray  # (9,) float64
    P: np.ndarray  # (12, ne)
    el: np.ndarray  # (4, ne) int64
    gli: np.ndarray  # (4, nc) int64
    glf: np.ndarray  # (3, nc)
    gpar: np.ndarray  # (6,)
    pidi: np.ndarray  # (3, nr) int64
    pidf: np.ndarray  # (2, nr)
    tz: np.ndarray  # the table kG curve's z/R (length >= 1)
    tk: np.ndarray
    nbody: int
    nu: int


def numba_loads(loads: NumpyLoads) -> NumbaLoads:
    """`NumbaLoads` of the numpy loads (inflow ``local``, ``tiploss`` or ``momentum``; every
    kG curve; the ground and the PID loop as `NumpyLoads`)."""
    o = loads.opts
    if o.inflow not in _INFLOW_CODES:
        raise ValueError(f"bench peers: aero.inflow={o.inflow!r} is not ported to numba "
                         f"(allowed {' | '.join(_INFLOW_CODES)})")
    if o.ground_effect not in _KG_CODES:
        raise ValueError(f"bench peers: aero.ground_effect={o.ground_effect!r} is invalid")
    p, gc, g = loads.props, loads.gc, loads.gains
    table = o.ground_effect == "table"
    iprm = np.array([_INFLOW_CODES[o.inflow], _KG_CODES[o.ground_effect],
                     int(o.ground_effect_mode == "momentum"), int(o.iterations),
                     int(bool(o.momentum_tip_loss)), int(bool(gc.enabled)),
                     int(gc.carrier_body), int(g.torque_limit is not None)], np.int64)
    fprm = np.array([o.rho, loads.ground_z, o.ge_min_height_ratio, o.ge_cb_floor, g.kp, g.ki,
                     g.kd, 0.0 if g.torque_limit is None else g.torque_limit, loads.dt],
                    np.float64)
    P = np.stack([p.r, p.dr, p.chord, p.pitch, p.cl_alpha, p.cd0, p.k, p.cl_max, p.cd90,
                  p.radius, p.n_blades, p.alpha0]).astype(np.float64)
    el = np.stack([loads.sites, loads.el_body, loads.el_root,
                   np.asarray(loads.el_spin).round()]).astype(np.int64)
    if not np.array_equal(el[3], loads.el_spin):
        raise ValueError("bench peers: element spin signs other than +-1")
    gli = np.stack([loads.g_bid, loads.g_com.astype(np.int64), loads.g_body,
                    loads.g_root]).astype(np.int64)
    glf = np.ascontiguousarray(np.asarray(loads.g_local, np.float64).T.reshape(3, -1))
    gpar = np.array([gc.stiffness, gc.damping, gc.smoothing, gc.friction, gc.slip_velocity,
                     gc.ground_z], np.float64)
    pidi = np.stack([loads.hub_dof, loads.actuator, loads.driven.astype(np.int64)]
                    ).astype(np.int64)
    pidf = np.stack([loads.spin, loads.omega_cmd]).astype(np.float64)
    tz = np.asarray(o.ge_z_over_r if table else (0.0,), np.float64)
    tk = np.asarray(o.ge_kg if table else (1.0,), np.float64)
    return NumbaLoads(iprm=iprm, fprm=fprm, P=np.ascontiguousarray(P), el=el, gli=gli,
                      glf=glf, gpar=gpar, pidi=pidi, pidf=pidf, tz=tz, tk=tk,
                      nbody=int(loads.nbody), nu=int(loads.nu))


_VIEW_FIELDS = ("site_xpos", "site_xmat", "cvel", "subtree_com", "xipos", "xpos", "xmat",
                "qvel", "xfrc_applied", "ctrl")


def _views(datas: Sequence[mujoco.MjData]) -> tuple:
    """numba typed lists of each ``MjData``'s arrays (views: no copy; the kernels read the
    kinematics from, and write ``xfrc_applied`` / ``ctrl`` into, MuJoCo's own memory)."""
    from numba.typed import List  # noqa: PLC0415 - optional (module docstring)

    out = []
    for f in _VIEW_FIELDS:
        lst = List()
        for d in datas:
            lst.append(getattr(d, f))
        out.append(lst)
    return tuple(out)


def _args(nl: NumbaLoads) -> tuple:
    return (nl.iprm, nl.fprm, nl.P, nl.el, nl.gli, nl.glf, nl.gpar, nl.pidi, nl.pidf, nl.tz,
            nl.tk)


def numba_loads_call(nl: NumbaLoads, datas: Sequence[mujoco.MjData],
                     pid: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, tuple]:
    """The loads of B ``MjData`` (each after ``mj_step1``) by the numba kernel.

    Args: datas: list of B `mujoco.MjData`; pid ((B, nr), (B, nr)).
    Returns: (xfrc (B, nbody, 6), ctrl (B, nu), new PID state), as `NumpyLoads.__call__`.
    """
    k = _numba_kernels()
    v = _views(datas)
    B = len(datas)
    pid_i, pid_p = (np.array(x, np.float64, copy=True) for x in pid)
    out_x, out_c = np.zeros((B, nl.nbody, 6)), np.zeros((B, nl.nu))
    fe = np.zeros((B, nl.P.shape[1], 6))
    k["loads"](*v[:8], *_args(nl), pid_i, pid_p, fe, out_x, out_c)
    return out_x, out_c, (pid_i, pid_p)


NUMBA_LAYOUTS = ("vehicles", "elements")


def numba_lockstep_rollout(sim: Simulator, loads: NumpyLoads, qpos0: np.ndarray,
                           qvel0: np.ndarray, pid0: tuple[np.ndarray, np.ndarray],
                           n_steps: int, nl: NumbaLoads | None = None, layout: str = "vehicles",
                           threads: int | None = None) -> dict:
    """B MjData in lockstep, the whole loop compiled with numba, ``mj_step1`` / ``mj_step2``
    of MuJoCo C called through ``ctypes`` and the loads of `numba_loads_call` (the same
    element and vehicle functions), reading and writing the MjData arrays in place.
    ``layout="vehicles"``: one ``prange`` over the vehicles per step (each thread steps its
    vehicles whole); ``"elements"``: three per step (mj_step1 over the vehicles, the BEMT
    over every (vehicle, element) pair, sums + ground + PID + mj_step2 over the vehicles).
    The kernels are compiled (and run once on copies) before the clock starts.

    Args: qpos0 (B, nq), qvel0 (B, nv), pid0 ((B, nr), (B, nr)); nl: the `NumbaLoads`
    (default ``numba_loads(loads)``); threads: numba threads (default: numba's, one per
    core), restored after.
    Returns: ``wall_s``, ``steps``, ``batch``, ``threads`` (numba's), ``compile_s`` (the
    first call, compile and one step, 0-ish once compiled), final ``qpos`` (B, nq),
    ``qvel`` (B, nv).
    """
    import numba  # noqa: PLC0415 - optional (module docstring)

    k = _numba_kernels()
    nl = numba_loads(loads) if nl is None else nl
    m = sim.built.mj_model
    B = qpos0.shape[0]

    def setup() -> tuple[list[mujoco.MjData], np.ndarray, tuple, tuple[np.ndarray, ...]]:
        datas = [mj_data(m, q, v) for q, v in zip(qpos0, qvel0)]
        ptr = np.array([d._address for d in datas], np.uint64)
        pid = tuple(np.array(x, np.float64, copy=True) for x in pid0)
        return datas, ptr, _views(datas), pid

    if layout not in NUMBA_LAYOUTS:
        raise ValueError(f"layout={layout!r} is invalid: allowed {' | '.join(NUMBA_LAYOUTS)}")
    kern = k[f"rollout_{layout}"]

    def go(datas: list[mujoco.MjData], ptr: np.ndarray, v: tuple, pid: tuple[np.ndarray, ...],
           n: int) -> None:
        kern(np.uint64(m._address), ptr, *v, *_args(nl), pid[0], pid[1],
             np.zeros((B, nl.P.shape[1], 6)), n)

    before = numba.get_num_threads()
    numba.set_num_threads(before if threads is None else int(threads))
    try:
        used = numba.get_num_threads()
        t0 = time.perf_counter()
        go(*setup(), 1)  # compile (first call in the process) and one step on copies
        compile_s = time.perf_counter() - t0
        datas, ptr, v, pid = setup()
        t0 = time.perf_counter()
        go(datas, ptr, v, pid, n_steps)
        wall = time.perf_counter() - t0
    finally:
        numba.set_num_threads(before)
    return {"wall_s": wall, "steps": n_steps, "batch": B, "threads": used, "layout": layout,
            "compile_s": compile_s,
            "qpos": np.stack([d.qpos for d in datas]), "qvel": np.stack([d.qvel for d in datas])}
