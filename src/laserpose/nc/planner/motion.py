"""A program's motion on the controller: the planner's input from the parsed blocks, its servo-period
poses, and the time, energy and deviation SPEC 11 defines on them."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from laserpose.core.jit import njit_always as njit   # (with the planner's kernels: compiled for small inputs too)
from laserpose.errors import InputError

#: Task latency of a command that waits for the motion queue to empty (an M code, a dwell), in
#: seconds: LinuxCNC's milltask goes on a task cycle or a few after the motion ends (measured on
#: the simulated machine: 1-4 servo periods, and spikes of 50-80 periods on a loaded host,
#: docs/linuxcnc.md). The model stands this long at every wait; the LinuxCNC tests compare the
#: motion without the standstills.
TASK_LATENCY_S = 0.004
#: M codes that do not wait for the motion queue (LinuxCNC's synchronised outputs M62-M65).
_NO_WAIT = (62, 63, 64, 65)


@dataclass
class PlanInput:
    """The blocks as the planner receives them (one row a block after the first motion block).

    ``pos`` (n + 1, 5): the first block's end pose, then each block's end pose (X Y Z mm, B C
    degrees, as written); ``line`` (n,): the block's source line; ``rapid``, ``g93``, ``feed``
    (1/min in G93, mm/min or deg/min in G94), ``term0`` and ``tol`` (the path control in force),
    ``wait`` and ``wait_s`` (the queue empties before the block: M codes and dwells; the time
    the planner stands), ``laser``, and ``programmed_s`` (the block's time at its F).
    """

    pos: np.ndarray
    line: np.ndarray
    rapid: np.ndarray
    g93: np.ndarray
    feed: np.ndarray
    term0: np.ndarray
    tol: np.ndarray
    wait: np.ndarray
    wait_s: np.ndarray
    atspeed: np.ndarray
    laser: np.ndarray
    programmed_s: np.ndarray
    start_line: int = 0


def plan_input(nc, machine, *, latency_s: float = TASK_LATENCY_S) -> PlanInput:
    """The planner's queue from a parsed program (:class:`~laserpose.nc.parser.NCProgram`).

    The head starts at rest at the end of the first motion block (the program's first rapid,
    SPEC 11). Blocks that move no axis are dropped (LinuxCNC queues none). Raises
    :class:`InputError` where no block sets all five axes.
    """
    from laserpose.nc.planner.linuxcnc29 import EXACT, PARABOLIC, STOP
    pose = np.ascontiguousarray(nc.pose, float)
    s = _first_full(pose)
    if s < 0:
        raise InputError("no motion block sets all of X, Y, Z, B and C: nothing to plan", path=nc.path)
    idx = s + np.flatnonzero(_moved(pose, s))
    pos = pose[idx]
    blk = idx[1:]
    line = np.asarray(nc.line, np.int64)
    bl = line[blk]
    # path control in force at each block (LinuxCNC starts in G64 without P)
    pl = np.asarray(getattr(nc, "path_line", np.zeros(0, np.int64)), np.int64)
    pt = np.asarray(getattr(nc, "path_tol", np.zeros(0)), float)
    k = np.searchsorted(pl, bl, side="right") - 1
    tolv = np.where(k >= 0, pt[np.maximum(k, 0)] if len(pt) else 0.0, 0.0)
    # G61 (exact path: LinuxCNC still joins tangent X/Y/Z-only blocks), G61.1 (exact stop)
    term0 = np.where(tolv < -1.5, STOP, np.where(tolv < 0.0, EXACT, PARABOLIC)).astype(np.int8)
    tol = np.maximum(tolv, 0.0)
    # the queue empties before a block when an M code or a dwell stands between it and the last
    prev = line[idx[:-1]]
    wait_s = np.zeros(len(blk))
    wait = np.zeros(len(blk), bool)
    m_line = np.asarray(nc.m_line, np.int64)
    m_code = np.asarray(nc.m_code, np.int64)
    waiting = m_line[~np.isin(m_code, _NO_WAIT)]
    for lines_, extra in ((waiting, np.zeros(len(waiting))),
                          (np.asarray(nc.dwell_line, np.int64), np.asarray(nc.dwell_s, float))):
        if len(lines_) == 0:
            continue
        j = np.searchsorted(bl, lines_, side="left")      # an M code on a block's line runs before it
        ok = (j < len(bl))
        j, lines_, extra = j[ok], lines_[ok], extra[ok]
        ok = lines_ > prev[j]
        np.logical_or.at(wait, j[ok], True)
        np.add.at(wait_s, j[ok], extra[ok])
    wait_s = wait_s + np.where(wait, latency_s, 0.0)
    # the first feed block after a spindle start waits for it at speed (LinuxCNC's atspeed)
    rapid = np.asarray(nc.motion, np.int8)[blk] == 0
    atspeed = np.zeros(len(blk), bool)
    starts = m_line[np.isin(m_code, (3, 4))]
    if len(starts) and len(blk):
        feed_idx = np.flatnonzero(~rapid)
        j = np.searchsorted(bl[feed_idx], starts, side="left")
        atspeed[feed_idx[j[j < len(feed_idx)]]] = True
    g93 = np.asarray(nc.feed_mode, np.int16)[blk] == 93
    feed = np.asarray(nc.feed, float)[blk].copy()
    inch = np.asarray(nc.inch, bool)[blk]
    lx, la = _lengths(pos)
    feed = np.where(~g93 & inch & (lx > 0), feed * 25.4, feed)
    with np.errstate(divide="ignore", invalid="ignore"):
        programmed = np.where(rapid, 0.0, np.where(g93, 60.0 / feed, 60.0 * np.where(lx > 0, lx, la) / feed))
    return PlanInput(pos=np.ascontiguousarray(pos), line=bl, rapid=rapid, g93=g93,
                     feed=np.nan_to_num(feed), term0=term0, tol=tol, wait=wait, wait_s=wait_s, atspeed=atspeed,
                     laser=np.asarray(nc.laser, bool)[blk], programmed_s=np.nan_to_num(programmed),
                     start_line=int(line[idx[0]]))


@njit(cache=True)
def _first_full(pose):
    """The first row of ``pose`` with all five axes set (finite), else -1."""
    for k in range(pose.shape[0]):
        ok = True
        for a in range(pose.shape[1]):
            if not np.isfinite(pose[k, a]):
                ok = False
        if ok:
            return k
    return -1


@njit(cache=True)
def _moved(pose, s):
    """Rows ``s ..``: True for the first and where any axis changed from the row before."""
    out = np.zeros(pose.shape[0] - s, np.bool_)
    if len(out):
        out[0] = True
    for k in range(s + 1, pose.shape[0]):
        for a in range(pose.shape[1]):
            if pose[k, a] - pose[k - 1, a] != 0.0:
                out[k - s] = True
                break
    return out


@njit(cache=True)
def _lengths(pos):
    """Each block's X/Y/Z length and B/C length (the norms of the rows' differences, summed in
    order as numpy's row sums do)."""
    n = pos.shape[0] - 1
    lx = np.empty(max(n, 0))
    la = np.empty(max(n, 0))
    for k in range(n):
        x = 0.0
        for a in range(3):
            d = pos[k + 1, a] - pos[k, a]
            x += d * d
        b = 0.0
        for a in range(3, 5):
            d = pos[k + 1, a] - pos[k, a]
            b += d * d
        lx[k] = math.sqrt(x)
        la[k] = math.sqrt(b)
    return lx, la


@dataclass
class Plan:
    """The planned motion (SPEC 11), from rest at the first block's start to rest at the end.

    ``cycles`` (n,): servo periods each block is the one reported (LinuxCNC's program line);
    ``friction_j``, ``kinetic_j`` (n,): the energy of the joint motion while the block is
    reported; ``first``, ``last`` (n,): its first and last period with joint motion (-1: none);
    ``samples`` (m, 5): the planner's pose at the end of each period (when asked for),
    ``seg_of`` (m,): the block reported then (-1 while the planner stands before a block).
    """

    inp: PlanInput
    period_s: float
    n_cycles: int
    cycles: np.ndarray
    friction_j: np.ndarray
    kinetic_j: np.ndarray
    first: np.ndarray
    last: np.ndarray
    samples: np.ndarray | None = None
    seg_of: np.ndarray | None = None
    extra: dict = field(default_factory=dict)

    @property
    def block_time_s(self) -> np.ndarray:
        """Each block's time on the controller (its reported periods), s."""
        return self.cycles * self.period_s

    def span_s(self, blocks: np.ndarray | slice | None = None) -> float:
        """Periods from the first to the last with joint motion among ``blocks`` (all: None)."""
        f = self.first if blocks is None else self.first[blocks]
        la = self.last if blocks is None else self.last[blocks]
        ok = f >= 0
        if not ok.any():
            return 0.0
        return float(la[ok].max() - f[ok].min() + 1) * self.period_s

    def blended(self) -> np.ndarray:
        """(n,) bool: the block blends parabolically with a neighbour (LinuxCNC's G64 join of a
        block that moves B or C), the joins where the planned motion can leave the block's own path."""
        from laserpose.nc.planner.linuxcnc29 import PARABOLIC
        term, blk = self.extra["term"], self.extra["block"]
        n = len(self.inp.rapid)
        end = np.zeros(n, bool)
        np.logical_or.at(end, blk, term == PARABOLIC)       # a join at the block's end
        out = end.copy()
        out[1:] |= end[:-1] & ~self.inp.wait[1:]           # ... or at its start
        return out

    @property
    def standstill_s(self) -> float:
        """The time the model stands at waits (task latency and dwells), inside ``time_s``."""
        return float(self.inp.wait_s.sum())

    @property
    def time_s(self) -> float:
        """SPEC 11 ``time_s``: from the head at its first pose to the end of the last motion."""
        return self.span_s()

    def contours(self) -> list[tuple[int, int]]:
        """(first, stop) block ranges of the laser-on runs, in order."""
        on = np.r_[False, self.inp.laser, False].astype(np.int8)
        d = np.diff(on)
        return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))

    @property
    def laser_on_s(self) -> float:
        """The laser-on time: each contour's span of joint motion, summed."""
        return float(sum(self.span_s(slice(a, b)) for a, b in self.contours()))

    @property
    def energy_j(self) -> float:
        """SPEC 11 ``energy_j``: eq 15-22 on the joint motion, period by period, over ``time_s``."""
        return float(self.friction_j.sum() + self.kinetic_j.sum())

    def lost(self, count: int = 10) -> list[dict]:
        """The blocks that lose the most time: controller time minus programmed time, largest first."""
        lost = self.block_time_s - self.inp.programmed_s
        order = np.argsort(-lost, kind="stable")[:count]
        return [{"line": int(self.inp.line[k]), "programmed_s": float(self.inp.programmed_s[k]),
                 "controller_s": float(self.block_time_s[k]), "lost_s": float(lost[k])} for k in order]

    def summary(self, deviations: dict | None = None) -> dict:
        """The summary JSON's ``controller`` block (SPEC 11); ``deviations`` from :func:`plan_on_path`."""
        out = {"planner": self.extra.get("planner", ""), "period_s": self.period_s,
               "time_s": self.time_s, "laser_on_s": self.laser_on_s, "energy_j": self.energy_j,
               "friction_energy_j": float(self.friction_j.sum()), "kinetic_energy_j": float(self.kinetic_j.sum()),
               "programmed_time_s": float(self.inp.programmed_s.sum()), "standstill_s": self.standstill_s}
        out.update(deviations or {"max_tip_deviation_mm": None, "max_axis_deviation_deg": None})
        out["lost"] = self.lost(10)
        out["contours"] = [{"index": q, "first_line": int(self.inp.line[a]), "last_line": int(self.inp.line[b - 1]),
                            "time_s": self.span_s(slice(a, b)),
                            "energy_j": float(self.friction_j[a:b].sum() + self.kinetic_j[a:b].sum())}
                           for q, (a, b) in enumerate(self.contours())]
        return out


def _limits(machine):
    vel, acc = machine.axis_limits()
    return np.array(vel, float), np.array(acc, float)


_KINETIC = {"absolute": 0, "positive": 1, "signed": 2}


def _cached(nc, machine, key, make, cl=None):
    """``make()``, once per parsed program, machine, CL data (the same objects) and ``key``: a
    program is planned by ``optimize`` (its exact stops), its summary, its report and ``verify``
    alike, and a plan costs up to a few hundred ns a servo period compiled, tens of us
    interpreted."""
    cache = nc.__dict__.setdefault("_plans", {})
    key = (id(machine), id(cl)) + key
    hit = cache.get(key)
    if hit is not None and hit[0] is machine and hit[1] is cl:
        return hit[2]
    out = make()
    cache[key] = (machine, cl, out)
    return out


def plan(nc, machine, *, samples: bool = False, latency_s: float = TASK_LATENCY_S,
         kinetic: str = "absolute") -> Plan:
    """Run the machine's planner model (``[controller] planner``) over a parsed program.

    Parameters
    ----------
    nc : NCProgram
    machine : Machine
        Its ``[axes]`` limits, ``[controller]`` settings and dynamics (for the energy).
    samples : bool
        Keep the planner's pose of every servo period (memory: 48 bytes a period).
    kinetic : str
        SPEC 3's κ: ``absolute``, ``positive`` or ``signed``.
    """
    if not samples:     # (a plan with samples keeps 48 bytes a period: made when asked)
        return _cached(nc, machine, ("plan", latency_s, kinetic),
                       lambda: _plan(nc, machine, False, latency_s, kinetic))
    return _plan(nc, machine, True, latency_s, kinetic)


def queue(inp: PlanInput, machine, mod):
    """The planner's queue of a program's blocks (the module's ``prepare`` and ``pack``), before
    any run: ``(geo, fs, fl, block, term, kind)``, the servo loop's arrays and each segment's block,
    term condition and kind."""
    period = float(machine.controller.period_s)
    vmax, amax = _limits(machine)
    v_limit = float(max(vmax[:3]))
    cap = 2 * len(inp.rapid) + 1
    G, F = mod.queue_arrays(cap)
    (spos, epos, arc, uvec), (target, reqvel, maxvel, maxacc, tol, finalvel) = mod.prepare_views(G, F)
    nominal = np.zeros(cap)
    kink = np.zeros(cap)
    block = np.zeros(cap, np.int64)
    kind = np.zeros(cap, np.int8)
    term = np.zeros(cap, np.int8)
    rotary = np.zeros(cap, np.bool_)
    blend_prev = np.zeros(cap, np.bool_)
    finalized = np.zeros(cap, np.bool_)
    seg_wait = np.zeros(cap, np.bool_)
    m = mod.prepare(inp.pos, inp.rapid, inp.g93, inp.feed, inp.term0, inp.tol, inp.wait, inp.atspeed, vmax, amax,
                    v_limit, period, spos, epos, block, kind, arc, target, nominal, reqvel, maxvel, maxacc, term, tol,
                    uvec, rotary, blend_prev, finalized, kink, finalvel, seg_wait)
    geo, fs, fl, blk = mod.pack(m, G, F, block, kind, term, rotary, blend_prev, finalized, inp.rapid, seg_wait,
                                period, v_limit)
    return geo, fs, fl, blk, term[:m].copy(), kind[:m].copy()


def _plan(nc, machine, samples, latency_s, kinetic) -> Plan:
    from laserpose.nc.planner.registry import PLANNERS
    mod = PLANNERS[machine.controller.planner]
    inp = plan_input(nc, machine, latency_s=latency_s)
    period = float(machine.controller.period_s)
    v_limit = float(max(_limits(machine)[0][:3]))
    n = len(inp.rapid)
    geo, fs, fl, blk, term, kind = queue(inp, machine, mod)
    m = len(blk)
    econst = np.array([machine.inertia_b_kgm2, machine.inertia_c_kgm2, machine.torque_b_max_nm,
                       machine.torque_c_max_nm, machine.k_e_b_nms, machine.k_e_c_nms], float)
    extra = {"planner": mod.NAME, "term": term, "kind": kind, "block": blk,
             "geo": geo, "fs": fs, "fl": fl, "mod": mod, "econst": econst, "v_limit": v_limit}
    cycles = np.zeros(n, np.int64)
    blk_e = np.zeros((n, 2))
    span = np.full((n, 2), -1, np.int64)
    kin = _KINETIC[kinetic]
    if samples:
        est = int(1.5 * (inp.programmed_s.sum() + inp.wait_s.sum()) / period) + 4 * n + 1000
        while True:
            buf = np.empty((est, 5))
            seg = np.empty(est, np.int64)
            mod.reset(fs, fl, 0, m, period)
            cycles[:] = 0
            blk_e[:] = 0.0
            span[:] = -1
            c = mod.run(geo, fs, fl, blk, 0, m, inp.wait_s, v_limit, period, buf, seg, cycles, econst, kin, blk_e,
                        span, 0)
            if c <= est:
                break
            est = c
        extra["starts"] = np.array([0, m], np.int64)
        return Plan(inp, period, c, cycles, blk_e[:, 0], blk_e[:, 1], span[:, 0], span[:, 1],
                    samples=buf[:c], seg_of=seg[:c], extra=extra)
    # stretches between waits long enough for the joint interpolator to settle, a few per core
    waits = np.flatnonzero(fl[:, mod.B_WAIT].astype(bool) & (inp.wait_s[blk] >= mod.SETTLE * period - 1e-12))
    waits = waits[waits > 0]
    parts = min(len(waits) + 1, 64)
    starts = np.unique(np.r_[0, waits[np.linspace(0, len(waits), parts, endpoint=False).astype(int)]
                             if len(waits) else [], m].astype(np.int64)) if m else np.zeros(1, np.int64)
    extra["starts"] = starts
    group_cycles = np.zeros(max(len(starts) - 1, 0), np.int64)
    mod.run_groups(geo, fs, fl, blk, starts, inp.wait_s, v_limit, period, cycles, econst, kin, blk_e, span,
                   group_cycles)
    # each stretch's spans from its own start: add the periods before it
    offs = np.r_[0, np.cumsum(group_cycles)[:-1]] if len(group_cycles) else np.zeros(0, np.int64)
    gidx = np.searchsorted(starts, np.arange(m), side="right") - 1
    blk_off = np.zeros(n, np.int64)
    blk_off[blk] = offs[gidx]
    span = np.where(span >= 0, span + blk_off[:, None], -1)
    c = int(group_cycles.sum())
    return Plan(inp, period, c, cycles, blk_e[:, 0], blk_e[:, 1], span[:, 0], span[:, 1], extra=extra)


def joint_filter(samples: np.ndarray, rest: np.ndarray | None = None) -> np.ndarray:
    """LinuxCNC's joint interpolation of the planner's poses: command k is
    ``(p[k-3] + 4 p[k-2] + p[k-1]) / 6`` (measured, docs/linuxcnc.md); before the first pose the
    head stands at ``rest`` (default: the first pose)."""
    first = samples[:1] if rest is None else np.asarray(rest, float).reshape(1, -1)
    p = np.concatenate([np.repeat(first, 3, axis=0), samples])
    return (p[:-3] + 4.0 * p[1:-2] + p[2:-1]) / 6.0


def plan_on_path(nc, machine, cl, output: str, *, latency_s: float = TASK_LATENCY_S,
                 kinetic: str = "absolute", known: dict | None = None) -> tuple[Plan, dict, np.ndarray, np.ndarray]:
    """:func:`plan`, and the planned motion's deviation from the CL path, laser on (SPEC 11).

    The stretches between waits run one after the other with their servo-period poses (memory for
    the longest only), through LinuxCNC's joint interpolation and the machine's kinematics.

    ``known`` (a dict, for the plans of one program's versions against the same CL data, machine
    and output: ``optimize``'s exact-stop rounds) keeps each stretch's deviations under the bytes
    of everything its run reads; a stretch met again is not run again (each one is planned apart,
    from rest to rest, so its motion is those bytes' alone).

    Returns
    -------
    plan : Plan
    deviations : dict
        ``max_tip_deviation_mm``, ``max_axis_deviation_deg`` (laser on), and the line of the
        block where each is largest.
    block_tip_mm, block_axis_deg : (n,) float64
        The largest deviation while each block is the reported one (0: laser off).
    """
    return _cached(nc, machine, ("path", output, latency_s, kinetic),
                   lambda: _plan_on_path(nc, machine, cl, output, latency_s, kinetic, known), cl)


def _stretch_key(geo, fs, fl, blk, inp, blocks, a, b, first, period, v_limit, econst) -> bytes:
    """The bytes a stretch's run reads: its rows of the queue after the reset (and the geometry of
    their neighbours), its blocks' waits and laser, the constants."""
    import hashlib
    lo, hi = max(a - 1, 0), min(b + 1, len(blk))
    h = hashlib.blake2b(digest_size=32)
    for x in (geo[lo:hi], fs[a:b], fl[a:b], blk[lo:hi], inp.wait_s[blocks], inp.laser[blocks],
              np.array([a, b, first, period], float), np.asarray(v_limit, float), np.asarray(econst, float)):
        h.update(np.ascontiguousarray(x).tobytes())
    return h.digest()


def _add_maxima(btip, baxis, b0, t_max, a_max) -> None:
    """A stretch's per-block maxima (from block ``b0`` on) into the program's."""
    np.maximum(btip[b0:b0 + len(t_max)], t_max, out=btip[b0:b0 + len(t_max)])
    np.maximum(baxis[b0:b0 + len(a_max)], a_max, out=baxis[b0:b0 + len(a_max)])


def _plan_on_path(nc, machine, cl, output, latency_s, kinetic, known=None):
    from laserpose.nc.planner.deviation import cut_path, joints_of, path_deviation
    p = plan(nc, machine, latency_s=latency_s, kinetic=kinetic)
    ex = p.extra
    mod, geo, blk = ex["mod"], ex["geo"], ex["block"]
    fs, fl = ex["fs"], ex["fl"]         # (the run's state: each stretch is reset before it runs)
    inp = p.inp
    n = len(inp.rapid)
    m = len(blk)
    # every stretch between waits alone (the memory of the longest), as plan() splits them
    waits = np.flatnonzero(fl[:, mod.B_WAIT].astype(bool) & (inp.wait_s[blk] >= mod.SETTLE * p.period_s - 1e-12))
    starts = np.unique(np.r_[0, waits[waits > 0], m]).astype(np.int64) if m else np.zeros(1, np.int64)
    btip = np.zeros(n)
    baxis = np.zeros(n)
    econst, period, v_limit = ex["econst"], p.period_s, ex["v_limit"]
    # (what the runs count and sum again here: the plan has it; made once, not once a stretch)
    cycles, blk_e, span = np.zeros(n, np.int64), np.zeros((n, 2)), np.full((n, 2), -1, np.int64)
    path = cut_path(cl)   # (the chords once, not once a stretch)
    for q in range(len(starts) - 1):
        a, b = int(starts[q]), int(starts[q + 1])
        blocks = np.unique(blk[a:b])
        est = int(1.5 * (inp.programmed_s[blocks].sum() + inp.wait_s[blocks].sum()) / period) + 8 * (b - a) + 100
        first = mod.SETTLE if q > 0 else 0
        key = None
        if known is not None:
            mod.reset(fs, fl, a, b, period)
            key = _stretch_key(geo, fs, fl, blk, inp, blocks, a, b, first, period, v_limit, econst)
            if key in known:
                _add_maxima(btip, baxis, *known[key])
                continue
        while True:
            buf = np.empty((est, 5))
            seg = np.empty(est, np.int64)
            mod.reset(fs, fl, a, b, period)
            c = mod.run(geo, fs, fl, blk, a, b, inp.wait_s, v_limit, period, buf, seg, cycles, econst, 0, blk_e,
                        span, first)
            if c <= est:
                break
            est = c
        joints = joints_of(joint_filter(buf[:c], geo[a, :5]), machine, output)
        # the joint command lags the planner by two periods: its block is the one reported then
        rep = np.r_[np.full(2, -1, np.int64), seg[:c - 2]] if c > 2 else np.full(c, -1, np.int64)
        on = (rep >= 0) & inp.laser[np.maximum(rep, 0)]
        t, ax, _ = path_deviation(joints, on, cl, machine, path=path)
        k = np.flatnonzero(on)
        # this stretch's own maxima, block by block (max is exact in any order: the same bits)
        b0 = int(rep[k].min()) if len(k) else 0
        t_max = np.zeros(int(rep[k].max()) + 1 - b0 if len(k) else 0)
        a_max = np.zeros(len(t_max))
        np.maximum.at(t_max, rep[k] - b0, t[k])
        np.maximum.at(a_max, rep[k] - b0, ax[k])
        if key is not None:
            known[key] = (b0, t_max, a_max)
        _add_maxima(btip, baxis, b0, t_max, a_max)
    it, ia = int(np.argmax(btip)) if n else 0, int(np.argmax(baxis)) if n else 0
    dev = {"max_tip_deviation_mm": float(btip.max()) if n else 0.0,
           "max_axis_deviation_deg": float(baxis.max()) if n else 0.0,
           "max_tip_deviation_line": int(inp.line[it]) if n else 0,
           "max_axis_deviation_line": int(inp.line[ia]) if n else 0}
    return p, dev, btip, baxis


def motion_time(joints: np.ndarray, period: float, mask: np.ndarray | None = None) -> float:
    """Periods from the first to the last in which a joint command changes (where ``mask``)."""
    moving = np.r_[False, np.any(np.abs(np.diff(joints, axis=0)) > 1e-9, axis=1)]
    if mask is not None:
        moving &= mask
    k = np.flatnonzero(moving)
    return 0.0 if len(k) == 0 else (k[-1] - k[0] + 1) * period


def step_energy(bc_deg: np.ndarray, period: float, machine, kinetic: str = "absolute") -> tuple[float, float]:
    """Friction and kinetic energy of a sampled B/C motion, step by step (SPEC 11 on eq 15-22).

    ``bc_deg`` (m, 2): B and C at each period. Between consecutive samples ω = Δθ / period;
    friction ``(M_max - k_E |ω|) |Δθ|``; kinetic κ(ΔE) between consecutive steps, from rest and
    back to rest. Returns (friction J, kinetic J).
    """
    th = np.radians(np.asarray(bc_deg, float))
    d = np.diff(th, axis=0)
    w = d / period
    fr = ((machine.torque_b_max_nm - machine.k_e_b_nms * np.abs(w[:, 0])) * np.abs(d[:, 0])
          + (machine.torque_c_max_nm - machine.k_e_c_nms * np.abs(w[:, 1])) * np.abs(d[:, 1])).sum()
    e = 0.5 * machine.inertia_b_kgm2 * w[:, 0] ** 2 + 0.5 * machine.inertia_c_kgm2 * w[:, 1] ** 2
    de = np.diff(np.r_[0.0, e, 0.0])
    if kinetic == "positive":
        kin = np.maximum(de, 0.0).sum()
    elif kinetic == "signed":
        kin = de.sum()
    else:
        kin = np.abs(de).sum()
    return float(fr), float(kin)
