"""Whole-array numpy versions of eq 12-22, the references of the compiled helpers and loop of
:mod:`laserpose.core.energy` (same operations in the same order, so the same bits)."""

from __future__ import annotations

import numpy as np

from laserpose.core.energy import CUT, Dynamics, Evaluation


def kappa(de, mode: str):
    """SPEC 3 over arrays: ``|dE|``, ``max(dE, 0)`` (NaN stays NaN) or ``dE``."""
    de = np.asarray(de, dtype=float)
    if mode == "absolute":
        return np.abs(de)
    if mode == "positive":
        return np.maximum(de, 0.0)
    if mode == "signed":
        return de
    raise ValueError(f"unknown kinetic mode {mode!r}")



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


def evaluate_numpy(kind, d2, feed, extra_time, B, C, dyn: Dynamics, mode: str = "absolute") -> Evaluation:
    """:func:`laserpose.core.energy.evaluate` in whole-array numpy (the reference of its compiled loop)."""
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
