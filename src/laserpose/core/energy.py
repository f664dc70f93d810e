"""Energy model of the B and C axes (SPEC section 3; paper eq 12-22).

Vectorized numpy over segments. Lengths in m, angles in rad, speeds in m/s,
energies in J. The compiled solver kernels (:mod:`laserpose.core.solver`) use the
same formulas on scalars; tests hold the two to each other. :func:`evaluate`
runs as one compiled loop doing the numpy operations of
:func:`evaluate_numpy` in the same order (so the same numbers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

KINETIC_MODES = ("absolute", "positive", "signed")
CUT, RAPID = 0, 1


def kappa(de, mode: str):
    """Cost of a kinetic-energy change (SPEC 3): ``|dE|``, ``max(dE, 0)`` or ``dE``."""
    de = np.asarray(de, dtype=float)
    if mode == "absolute":
        return np.abs(de)
    if mode == "positive":
        return np.maximum(de, 0.0)
    if mode == "signed":
        return de
    raise ValueError(f"unknown kinetic mode {mode!r}")


@dataclass
class Dynamics:
    """The energy parameters in SI units."""

    k_dl: float     # m/rad (eq 12)
    j_b: float      # kg m^2 (eq 15)
    j_c: float      # kg m^2, J_C + J_B^C (eq 15)
    m_b: float      # N m, M_Bmax (eq 18)
    m_c: float      # N m, M_Cmax
    k_eb: float     # N m s/rad, k_E,B
    k_ec: float     # N m s/rad, k_E,C

    @classmethod
    def of(cls, machine) -> "Dynamics":
        return cls(*machine.dynamics_vector())

    def vector(self) -> np.ndarray:
        return np.array([self.k_dl, self.j_b, self.j_c, self.m_b, self.m_c, self.k_eb, self.k_ec])


def segment_terms(d2, db, dc, feed, dyn: Dynamics):
    """Per-segment quantities of eq 12-20.

    Parameters
    ----------
    d2 : array_like
        Squared tip-path length of each segment, m^2.
    db, dc : array_like
        Angle changes, rad.
    feed : array_like or float
        Feed F, m/s.
    dyn : Dynamics

    Returns
    -------
    dict of ndarray
        ``L`` (m, eq 12), ``t`` (s), ``wb``, ``wc`` (rad/s, signed, eq 13-14),
        ``E`` (J, eq 15-16), ``Wf`` (J, eq 18-20 with magnitudes), ``feasible``
        (both torques ``M_max - k_E |w|`` >= 0). A segment of zero length has all
        terms zero.
    """
    d2, db, dc = (np.asarray(a, dtype=float) for a in (d2, db, dc))
    L = np.sqrt(d2 + dyn.k_dl ** 2 * (db * db + dc * dc))
    pos = L > 0
    safe = np.where(pos, L, 1.0)
    feed = np.broadcast_to(np.asarray(feed, dtype=float), L.shape)
    t = np.where(pos, L / feed, 0.0)
    wb = np.where(pos, feed * db / safe, 0.0)
    wc = np.where(pos, feed * dc / safe, 0.0)
    E = 0.5 * dyn.j_b * wb * wb + 0.5 * dyn.j_c * wc * wc
    tb = dyn.m_b - dyn.k_eb * np.abs(wb)
    tc = dyn.m_c - dyn.k_ec * np.abs(wc)
    Wf = tb * np.abs(db) + tc * np.abs(dc)
    return {"L": L, "t": t, "wb": wb, "wc": wc, "E": E, "Wf": Wf, "feasible": (tb >= 0) & (tc >= 0)}


@dataclass
class Evaluation:
    """Energies and times of one candidate sequence, per node of a plan.

    All arrays have one entry per node; entry 0 belongs to no segment.
    ``friction`` and ``kinetic`` split ``energy`` (J); ``time`` is the time of
    the segment arriving at the node (s, retract/approach included);
    ``rapid`` marks nodes arrived at by a rapid move; ``feasible`` is False
    where the arriving segment is infeasible.
    """

    energy: np.ndarray
    friction: np.ndarray
    kinetic: np.ndarray
    time: np.ndarray
    wb: np.ndarray
    wc: np.ndarray
    db: np.ndarray
    dc: np.ndarray
    rapid: np.ndarray
    rapid_energy: np.ndarray
    feasible: np.ndarray

    @property
    def total(self) -> float:
        return float(self.energy.sum())


def evaluate(kind, d2, feed, extra_time, B, C, dyn: Dynamics, mode: str = "absolute") -> Evaluation:
    """Energy of every node for chosen angles (eq 17, 21, 22 and SPEC 8).

    Parameters
    ----------
    kind : ndarray of int8, shape (n,)
        ``CUT`` where the segment arriving at node i joins two points of one
        contour, ``RAPID`` where it is a rapid move (entry 0 unused).
    d2 : ndarray, shape (n,)
        Squared tip-path length of the arriving segment, m^2.
    feed : ndarray, shape (n,)
        Feed of the arriving segment, m/s.
    extra_time : ndarray, shape (n,)
        Time added to the arriving segment (retract and approach), s.
    B, C : ndarray, shape (n,)
        The chosen angles, rad.
    dyn : Dynamics
    mode : {"absolute", "positive", "signed"}

    Returns
    -------
    Evaluation
        Node energies: ``Wf_n + kappa(dE_n)`` on cutting nodes (eq 21, dE by
        eq 17 with rest at each contour's ends), plus ``Wf + kappa(E) +
        kappa(-E)`` of an arriving rapid move (SPEC 8).
    """
    if mode not in KINETIC_MODES:
        raise ValueError(f"unknown kinetic mode {mode!r}")
    B = np.ascontiguousarray(B, dtype=float)
    C = np.ascontiguousarray(C, dtype=float)
    n = len(B)
    kind = np.ascontiguousarray(kind)
    d2 = np.ascontiguousarray(np.broadcast_to(np.asarray(d2, dtype=float), (n,)))
    feed = np.ascontiguousarray(np.broadcast_to(np.asarray(feed, dtype=float), (n,)))
    extra_time = np.ascontiguousarray(np.broadcast_to(np.asarray(extra_time, dtype=float), (n,)))
    out = _evaluate_kernel(kind == CUT, d2, feed, extra_time, B, C, dyn.k_dl ** 2, 0.5 * dyn.j_b,
                           0.5 * dyn.j_c, dyn.m_b, dyn.m_c, dyn.k_eb, dyn.k_ec, KINETIC_MODES.index(mode))
    energy, friction, kinetic, time, wb, wc, db, dc, rapid, rapid_energy, feasible = out
    return Evaluation(energy=energy, friction=friction, kinetic=kinetic, time=time, wb=wb, wc=wc, db=db,
                      dc=dc, rapid=rapid, rapid_energy=rapid_energy, feasible=feasible)


@njit(cache=True, inline="always")
def _kappa1(x, mode):
    if mode == 0:
        return abs(x)
    if mode == 1:
        return x if (x >= 0.0 or math.isnan(x)) else 0.0     # as np.maximum(x, 0.0)
    return x


@njit(cache=True)
def _evaluate_kernel(is_cut, d2, feed, extra_time, B, C, kdl2, hjb, hjc, mb, mc, keb, kec, mode):
    """One pass of :func:`evaluate_numpy` (same operations, same order)."""
    n = B.shape[0]
    db = np.zeros(n)
    dc = np.zeros(n)
    for i in range(1, n):
        db[i] = B[i] - B[i - 1]
        dc[i] = C[i] - C[i - 1]
    E = np.empty(n)
    energy = np.zeros(n)
    friction = np.zeros(n)
    kinetic = np.zeros(n)
    time = np.zeros(n)
    wb_o = np.zeros(n)
    wc_o = np.zeros(n)
    rapid = np.zeros(n, np.bool_)
    rapid_energy = np.zeros(n)
    feasible = np.ones(n, np.bool_)
    e_in = np.zeros(n)
    for i in range(n):
        L = math.sqrt(d2[i] + kdl2 * (db[i] * db[i] + dc[i] * dc[i]))
        if L > 0:
            t = L / feed[i]
            wb = feed[i] * db[i] / L
            wc = feed[i] * dc[i] / L
        else:
            t = 0.0
            wb = 0.0
            wc = 0.0
        e = hjb * wb * wb + hjc * wc * wc
        tb = mb - keb * abs(wb)
        tc = mc - kec * abs(wc)
        wf = tb * abs(db[i]) + tc * abs(dc[i])
        E[i] = e
        if i == 0:
            continue
        feasible[i] = (tb >= 0) and (tc >= 0)
        friction[i] = wf
        wb_o[i] = wb
        wc_o[i] = wc
        if is_cut[i]:
            e_in[i] = e
            time[i] = t + 0.0
        else:
            rapid[i] = True
            rk = _kappa1(e, mode) + _kappa1(-e, mode)
            kinetic[i] = rk         # the kappa(dE) term of point i is added below
            rapid_energy[i] = wf + rk
            time[i] = t + extra_time[i]
    for i in range(n):
        e_out = e_in[i + 1] if i + 1 < n else 0.0
        kin = _kappa1(e_out - e_in[i], mode)
        kinetic[i] = kin + kinetic[i]
        energy[i] = friction[i] + kinetic[i]
    return energy, friction, kinetic, time, wb_o, wc_o, db, dc, rapid, rapid_energy, feasible


def evaluate_numpy(kind, d2, feed, extra_time, B, C, dyn: Dynamics, mode: str = "absolute") -> Evaluation:
    """:func:`evaluate` in whole-array numpy (the reference of the compiled loop)."""
    n = len(B)
    kind = np.asarray(kind)
    db = np.zeros(n)
    dc = np.zeros(n)
    db[1:] = np.diff(B)
    dc[1:] = np.diff(C)
    seg = segment_terms(d2, db, dc, feed, dyn)
    seg_ok = seg["feasible"].copy()
    seg_ok[0] = True
    cut = np.zeros(n, dtype=bool)
    cut[1:] = kind[1:] == CUT
    e_in = np.where(cut, seg["E"], 0.0)
    e_out = np.zeros(n)
    e_out[:-1] = e_in[1:]
    kin = kappa(e_out - e_in, mode)
    rap = ~cut
    rap[0] = False
    rapid_kin = np.where(rap, kappa(seg["E"], mode) + kappa(-seg["E"], mode), 0.0)
    wf = np.where(cut | rap, seg["Wf"], 0.0)
    wf[0] = 0.0
    friction = wf
    kinetic = kin + rapid_kin
    time = np.where(cut | rap, seg["t"] + np.where(rap, extra_time, 0.0), 0.0)
    time[0] = 0.0
    rapid_energy = np.where(rap, seg["Wf"] + rapid_kin, 0.0)
    return Evaluation(energy=friction + kinetic, friction=friction, kinetic=kinetic, time=time,
                      wb=np.where(cut | rap, seg["wb"], 0.0), wc=np.where(cut | rap, seg["wc"], 0.0),
                      db=db, dc=dc, rapid=rap, rapid_energy=rapid_energy, feasible=seg_ok)
