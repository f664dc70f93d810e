"""Energy model of the B and C axes (SPEC section 3; paper eq 12-22).

Lengths in m, angles in rad, speeds in m/s, energies in J. Each formula is written once, as a
compiled scalar helper: :func:`segment` (eq 12-20) and :func:`kappa` (the kinetic term), which
the solver's kernels (:mod:`laserpose.core.solver`) and :func:`evaluate` inline alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from laserpose.core.jit import column, njit

from laserpose.core.model import KINETIC_MODES

CUT, RAPID = 0, 1


def mode_code(mode: str) -> int:
    """The kernels' code of a kinetic mode: its index in :data:`KINETIC_MODES`."""
    if mode not in KINETIC_MODES:
        raise ValueError(f"unknown kinetic mode {mode!r}")
    return KINETIC_MODES.index(mode)


@njit(cache=True, inline="always")
def kappa(de, mode):
    """Cost of a kinetic-energy change ``de`` (J), SPEC 3.

    ``mode`` is a :func:`mode_code`: 0 ``|dE|``, 1 ``max(dE, 0)``, 2 ``dE``. A NaN stays NaN in
    every mode (``max(NaN, 0)`` is NaN, as IEEE 754 ``maximum`` and ``np.maximum`` have it):
    an undefined energy must not turn into a cost of zero.
    """
    if mode == 0:
        return abs(de)
    if mode == 1:
        return 0.0 if de < 0.0 else de
    return de


@njit(cache=True, inline="always")
def path_length(d2, db, dc, kdl):
    """Eq 12: the length of a segment, m, from its squared tip-path length ``d2`` (m^2), its angle
    changes ``db``, ``dc`` (rad) and ``kdl`` (m/rad). The one copy of eq 12: the solver, the
    linearisation's block times, the re-pose moves and ``verify`` all call it."""
    return math.sqrt(d2 + kdl * kdl * (db * db + dc * dc))


@njit(cache=True, inline="always", error_model="numpy")
def segment(d2, db, dc, feed, kdl, jb, jc, mb, mc, keb, kec):
    """Eq 12-20 of one segment.

    Parameters
    ----------
    d2 : float
        Squared tip-path length, m^2.
    db, dc : float
        Angle changes, rad.
    feed : float
        Feed F, m/s.
    kdl, jb, jc, mb, mc, keb, kec : float
        k_dl (m/rad), J_B, J_Cz (kg m^2), M_Bmax, M_Cmax (N m), k_EB, k_EC (N m s/rad).

    Returns
    -------
    L, wb, wc, E, Wf : float
        Length (m, eq 12), signed angular speeds (rad/s, eq 13-14), kinetic energy (J, eq
        15-16), friction work (J, eq 18-20 with magnitudes).
    feasible : bool
        Both torques ``M_max - k_E |w|`` >= 0. A segment of zero length has all terms zero
        and is feasible.

    Notes
    -----
    Selects, not an early return: straight-line code, which LLVM vectorises where the solver
    inlines this over a 4 x 4 table. A segment of zero length divides by 1 instead (its terms
    are zeroed after): no division by zero, compiled or run as plain Python (cli/jit.py).
    """
    L = path_length(d2, db, dc, kdl)
    still = L <= 0.0
    q = 1.0 if still else L
    wb = feed * db / q
    wc = feed * dc / q
    e = 0.5 * jb * wb * wb + 0.5 * jc * wc * wc
    tb = mb - keb * abs(wb)
    tc = mc - kec * abs(wc)
    wf = tb * abs(db) + tc * abs(dc)
    return (L, 0.0 if still else wb, 0.0 if still else wc, 0.0 if still else e, 0.0 if still else wf,
            still | ((tb >= 0.0) & (tc >= 0.0)))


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
    code = mode_code(mode)
    B = np.ascontiguousarray(B, dtype=float)
    C = np.ascontiguousarray(C, dtype=float)
    n = len(B)
    kind = np.ascontiguousarray(kind)
    d2, feed, extra_time = column(d2, n), column(feed, n), column(extra_time, n)
    out = _evaluate_kernel(kind == CUT, d2, feed, extra_time, B, C, dyn.vector(), code)
    energy, friction, kinetic, time, wb, wc, db, dc, rapid, rapid_energy, feasible = out
    return Evaluation(energy=energy, friction=friction, kinetic=kinetic, time=time, wb=wb, wc=wc, db=db,
                      dc=dc, rapid=rapid, rapid_energy=rapid_energy, feasible=feasible)


@njit(cache=True, error_model="numpy")
def _evaluate_kernel(is_cut, d2, feed, extra_time, B, C, dyn, mode):
    """The loop of :func:`evaluate` (``dyn`` as :meth:`Dynamics.vector`; error model: see :func:`segment`)."""
    n = B.shape[0]
    kdl, jb, jc, mb, mc, keb, kec = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    db = np.zeros(n)
    dc = np.zeros(n)
    for i in range(1, n):
        db[i] = B[i] - B[i - 1]
        dc[i] = C[i] - C[i - 1]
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
    for i in range(1, n):
        L, wb, wc, e, wf, ok = segment(d2[i], db[i], dc[i], feed[i], kdl, jb, jc, mb, mc, keb, kec)
        t = L / feed[i]
        feasible[i] = ok
        friction[i] = wf
        wb_o[i] = wb
        wc_o[i] = wc
        if is_cut[i]:
            e_in[i] = e
            time[i] = t
        else:
            rapid[i] = True
            rk = kappa(e, mode) + kappa(-e, mode)
            kinetic[i] = rk         # the kappa(dE) term of point i is added below
            rapid_energy[i] = wf + rk
            time[i] = t + extra_time[i]
    for i in range(n):
        e_out = e_in[i + 1] if i + 1 < n else 0.0
        kin = kappa(e_out - e_in[i], mode)
        kinetic[i] = kin + kinetic[i]
        energy[i] = friction[i] + kinetic[i]
    return energy, friction, kinetic, time, wb_o, wc_o, db, dc, rapid, rapid_energy, feasible
