"""From CL data and a machine to the solver's nodes and back (SPEC 2, 3, 8).

A *node* is one point for the optimisation: consecutive identical CL points
of one contour (all six values equal) share a node. Node i carries its
candidate poses and the segment arriving at it: CUT inside a contour, RAPID
between contours and via points.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from laserpose.core.jit import njit

from laserpose.core.admissible import admissible_kernel
from laserpose.core.cone import ConeData, cone_admissible, cone_candidates
from laserpose.core.energy import CUT, RAPID, Dynamics, Evaluation, mode_code, segment
from laserpose.core.kinematics import Candidates, inverse
from laserpose.core.model import METHODS, CLData, segment_feeds
from laserpose.core.reconfigure import (Reconfigurations, evaluate_with, reconfigurations, repose_node, repose_table,
                                        solve_lex)
from laserpose.core.solver import solve_global, solve_local
from laserpose.core.why import why_text
from laserpose.errors import InfeasibleError, InputError, PointError

if TYPE_CHECKING:  # the core takes any object with a Machine's attributes; it imports no edge
    from laserpose.machine import Machine


@dataclass
class Plan:
    """The optimisation problem of one program.

    Attributes
    ----------
    node_of_point : ndarray, shape (n_points,)
        Node of every CL point.
    first_point : ndarray, shape (n_nodes,)
        First CL point of every node.
    kind, d2, feed, extra_time : ndarray, shape (n_nodes,)
        Arriving segment: CUT/RAPID, squared tip-path length (m^2), feed (m/s),
        retract and approach time (s).
    cands : Candidates
    xyz, axis : ndarray, shape (n_nodes, 3)
        CL point (mm) and unit tool axis of every node.
    cone : ConeData or None
        The beam's tolerance cone (SPEC 12): every candidate's own tool axis; None: the CL axes.
    """

    node_of_point: np.ndarray
    first_point: np.ndarray
    kind: np.ndarray
    d2: np.ndarray
    feed: np.ndarray
    extra_time: np.ndarray
    cands: Candidates
    xyz: np.ndarray
    axis: np.ndarray
    cone: ConeData | None = None

    @property
    def n_nodes(self) -> int:
        return len(self.first_point)


@njit(cache=True)
def _repeats(xyz, axis, contour):
    """Points equal to the previous one in all six values, in the same contour."""
    n = xyz.shape[0]
    same = np.zeros(n, np.bool_)
    for p in range(1, n):
        if contour[p] != contour[p - 1]:
            continue
        eq = True
        for q in range(3):
            if xyz[p, q] != xyz[p - 1, q] or axis[p, q] != axis[p - 1, q]:
                eq = False
                break
        same[p] = eq
    return same


@njit(cache=True)
def _step_d2(xyz):
    """Squared tip-path length (m^2) of each step, 0 for point 0: the numpy
    ``np.sum((np.diff(xyz, axis=0) / 1000.0) ** 2, axis=1)`` in one pass."""
    n = xyz.shape[0]
    d2 = np.zeros(n)
    for p in range(1, n):
        dx = (xyz[p, 0] - xyz[p - 1, 0]) / 1000.0
        dy = (xyz[p, 1] - xyz[p - 1, 1]) / 1000.0
        dz = (xyz[p, 2] - xyz[p - 1, 2]) / 1000.0
        d2[p] = dx * dx + dy * dy + dz * dz
    return d2


def _line_error(cl: CLData, point: int, message: str) -> InputError:
    return InputError(message, path=cl.path, line=int(cl.lines[point]))


def _placement_hint(xyz, axis, group, machine) -> str:
    """The end of a travel error without a work offset: the CL data is in the part frame (SPEC 10a)."""
    from laserpose.core.placement import work_offset_for
    off = work_offset_for(xyz, axis, group, machine)
    head = "; no work offset is set and CL data is in the part frame: "
    if off is None:
        return head + ("no single work offset puts every pose inside the X/Y/Z travel (--work-offset X,Y,Z "
                       "or [work] offset_mm places the part)")
    text = ",".join(f"{v:g}" for v in off)
    return head + (f"e.g. --work-offset {text} puts every pose of the file inside the X/Y/Z travel "
                   "(or [work] offset_mm in the machine file)")


def build_plan(cl: CLData, machine: Machine) -> Plan:
    """Nodes, segments and candidates of a program (SPEC 2, 3 and 8).

    Raises
    ------
    InputError
        For a point no pose reaches, naming file, line and the limit in the way.
    """
    n = cl.n
    if n == 0:
        raise InputError("no CL points", path=cl.path)
    same = _repeats(np.ascontiguousarray(cl.xyz, dtype=float), np.ascontiguousarray(cl.axis, dtype=float),
                    np.ascontiguousarray(cl.contour, dtype=np.int64))
    if same.any():
        new = ~same
        node_of_point = np.cumsum(new) - 1
        first_point = np.flatnonzero(new)
        xyz = cl.xyz[first_point]
        axis = cl.axis[first_point]
        contour = cl.contour[first_point]
    else:                             # no repeated point: one node a point (arrays only read)
        node_of_point = np.arange(n, dtype=np.int64)
        first_point = np.arange(n, dtype=np.int64)
        xyz = cl.xyz
        axis = cl.axis
        contour = cl.contour
    m = len(first_point)

    # Group for the singular-point rule: the contour, or a run of via points.
    group = contour.copy()
    via = contour < 0
    if via.any():
        run_start = via & np.r_[True, ~via[:-1] | (contour[1:] != contour[:-1])]
        group[via] = -np.cumsum(run_start)[via]

    kind = np.full(m, RAPID, dtype=np.int8)
    if m > 1:
        kind[1:] = np.where((contour[1:] == contour[:-1]) & (contour[1:] >= 0), CUT, RAPID)
    kind[0] = RAPID
    r = machine.nc.retract_mm
    extra = np.zeros(m)
    if m > 1 and r > 0:
        rapid_in = np.zeros(m, dtype=bool)
        rapid_in[1:] = kind[1:] == RAPID
        rapid_out = np.r_[rapid_in[1:], False]
        leave = rapid_out & ~via      # contour end leaving by a retract
        arrive = rapid_in & ~via      # contour start reached by an approach
        tip_from = xyz + np.where(leave[:, None], r * axis, 0.0)
        tip_to = xyz + np.where(arrive[:, None], r * axis, 0.0)
        delta = np.zeros((m, 3))
        delta[1:] = tip_to[1:] - tip_from[:-1]
        t_one = r / machine.rapid_mm_min * 60.0
        extra[1:] = t_one * (leave[:-1].astype(float) + arrive[1:].astype(float))
        d2 = np.sum((delta / 1000.0) ** 2, axis=1)
        d2[0] = 0.0
    else:
        d2 = _step_d2(np.ascontiguousarray(xyz, dtype=float))
    feed = np.where(kind == CUT, segment_feeds(cl, machine, first_point), machine.rapid_si)

    rad = np.radians
    try:
        x_lim, y_lim, z_lim = machine.part_limits     # travel checked at part + work offset (SPEC 10)
        cands = inverse(xyz, axis, group, machine.l1_mm, machine.l2_mm, x_lim, y_lim,
                        z_lim, tuple(rad(machine.model_b_deg)), tuple(rad(machine.model_c_deg)),
                        rad(machine.singular_tol_deg))
    except PointError as exc:
        msg = exc.message
        if any(machine.work_offset_mm) and "travel" in msg:
            msg += (" (travel in the part frame: the machine's limits minus the work offset "
                    f"({', '.join(f'{v:g}' for v in machine.work_offset_mm)}) mm)")
        elif "travel" in msg:                         # SPEC 10a: where the part is
            msg += _placement_hint(xyz, axis, group, machine)
        raise _line_error(cl, int(first_point[exc.index]), msg) from None
    return Plan(node_of_point, first_point, kind, d2, feed, extra, cands, np.ascontiguousarray(xyz, dtype=float),
                np.ascontiguousarray(axis, dtype=float))


@dataclass
class Result:
    """Poses and energies of one program by one method, per CL point.

    ``X, Y, Z`` in mm, ``B, C`` in degrees, energies in J, times in s; all
    arrays in input order. ``rapid`` marks points arrived at by a rapid move,
    ``repeat`` points that repeat the previous one (no NC block).
    """

    method: str
    mode: str
    machine: Machine
    cl: CLData
    plan: Plan
    choice: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    Z: np.ndarray
    B: np.ndarray
    C: np.ndarray
    energy: np.ndarray
    friction: np.ndarray
    kinetic: np.ndarray
    time: np.ndarray
    rapid: np.ndarray
    repeat: np.ndarray
    rapid_energy: np.ndarray
    wb: np.ndarray
    wc: np.ndarray
    db: np.ndarray
    dc: np.ndarray
    evaluation: Evaluation
    reconf: Reconfigurations
    nominal_axis: np.ndarray | None = None   # the CL axes where a cone tilted them (``cl.axis``: the used ones)

    def release_candidates(self) -> None:
        """Let go of the poses of every candidate (``plan.cands`` b, c, x, y, z: 160 MB for 1e6
        points of 4 candidates) once only the chosen ones are needed, as in ``laserpose optimize``
        without a report; ``offsets`` and ``singular`` stay. Anything that reads the candidates'
        poses afterwards fails (empty arrays), rather than reading stale ones."""
        c = self.plan.cands
        gone = np.empty(0)
        self.plan.cands = Candidates(c.offsets, gone, gone, gone, gone, gone, c.singular)


def node_error(cl: CLData, plan: Plan, exc: InfeasibleError, admissible: bool = False,
               machine: Machine | None = None) -> InputError:
    """An InputError naming the contour and the last CL line reached (``admissible``: the
    methods used admissible pairs and reconfigurations, SPEC 9); with ``machine``, also what
    stops the steps into the point where the last candidate was lost (SPEC 10a)."""
    node = exc.index
    p = int(plan.first_point[node])
    reached = int(plan.first_point[node - 1]) if node > 0 else p
    k = int(cl.contour[p])
    where = f"contour {cl.labels[k]!r}" if k >= 0 else "a rapid move"
    if plan.kind[node] == RAPID and k >= 0:
        where = f"the rapid move into contour {cl.labels[k]!r}"
    cause = detail = ""
    if machine is not None and node >= 1:
        cause, detail = why_text(plan, machine, exc, admissible, int(cl.lines[reached]), int(cl.lines[p]))
    if admissible and plan.kind[node] == CUT:
        why = ("is a swing with the laser on (not admissible by SPEC 9: the tracked pose misses it, or it "
               "leaves the B, C or X/Y/Z limits between the points) or needs a torque M_max - k_E*|w| "
               "below zero")
        if exc.method == "local":
            again = ("another start pose for the contour" if getattr(exc, "restart", False) else
                     "a reconfiguration at the point before")
            what = (f"local: no admissible, feasible step in {where}, even with {again}: "
                    + (f"stopped by {cause}" if cause else f"every step into this point {why}"))
        else:
            what = (f"global: no admissible, feasible candidate sequence in {where}, even with "
                    f"reconfigurations: " + (f"stopped by {cause}" if cause else
                                             f"every pose sequence has a segment that {why}"))
        what += " (--allow-swings is the paper's model)"
    elif exc.method == "local":
        what = (f"local: no feasible step in {where}: from the pose the baseline chose at the last line "
                f"reached, every candidate of this point needs a segment whose torque M_max - k_E*|w| is "
                f"below zero (the global method may still find a sequence)")
    else:
        what = (f"global: no feasible candidate sequence in {where}: every pose sequence needs a "
                f"segment whose torque M_max - k_E*|w| is below zero")
    if cause and not (admissible and plan.kind[node] == CUT):
        what += f": stopped by {cause}"
    return InputError(f"{what} (last CL line reached: {cl.lines[reached]}, stuck at line {cl.lines[p]}, where the "
                      f"last candidate was lost{detail})", path=cl.path, line=int(cl.lines[p]))


def _limits(machine: Machine):
    """X, Y, Z travel (mm, 6 values) and B, C limits (rad) as the kernels take them."""
    x_lim, y_lim, z_lim = machine.part_limits     # travel in the part frame (SPEC 10)
    lim = np.array([*x_lim, *y_lim, *z_lim], dtype=float)
    return (lim, np.radians(np.array(machine.model_b_deg, dtype=float)),
            np.radians(np.array(machine.model_c_deg, dtype=float)))


def admissible_pairs(plan: Plan, machine: Machine):
    """``(adm, aoff)``: the admissible cutting pairs of the plan (SPEC 9, and 12 with a cone), as the
    solvers take them."""
    lim, blim, clim = _limits(machine)
    if plan.cone is not None:
        return cone_admissible(plan.cands, plan.cone, plan.kind, plan.xyz, plan.axis,
                               np.radians(machine.singular_tol_deg), machine.l1_mm, machine.l2_mm, lim, blim, clim)
    adm, aoff, _ = admissible_kernel(plan.cands.offsets, plan.cands.b, plan.cands.c, plan.kind.astype(np.int8),
                                     plan.xyz, plan.axis, np.radians(machine.singular_tol_deg), machine.l1_mm,
                                     machine.l2_mm, lim, blim, clim)
    return adm, aoff


def interior_nodes(plan: Plan) -> np.ndarray:
    """Nodes inside a contour (arrived at and left by a cutting segment): where the head may
    reconfigure (SPEC 9)."""
    inner = np.zeros(plan.n_nodes, dtype=bool)
    inner[:-1] = (plan.kind[:-1] == CUT) & (plan.kind[1:] == CUT)
    return inner


def _repose_table(plan: Plan, machine: Machine, mode: str):
    lim, blim, _ = _limits(machine)
    inner = interior_nodes(plan)
    if plan.cone is not None:
        inner &= ~plan.cone.node     # a cone point's candidates have several axes: no re-pose there (choices.md)
    return repose_table(plan.cands.offsets, plan.cands.b, plan.cands.c, plan.xyz, plan.axis, inner,
                        machine.reconfigure_mm, machine.l1_mm, machine.l2_mm, lim, blim, machine.rapid_si,
                        Dynamics.of(machine).vector(), mode_code(mode))


def choose(plan: Plan, machine: Machine, method: str = "global", mode: str = "absolute"):
    """Chosen candidates by ``method`` (raises InfeasibleError).

    Unless ``machine.cut.allow_swings`` (the paper's model), cutting segments take admissible
    pairs only and the head may reconfigure (SPEC 9): ``global`` first solves without a
    reconfiguration (0 is the fewest), and only where that fails minimises (count, W_total).

    Returns
    -------
    choice : ndarray of int64
        Candidate index per node (after a reconfiguration there).
    pre : ndarray of int64 or None
        Candidate before a reconfiguration (-1 where none); None when there is none.
    """
    dyn = Dynamics.of(machine)
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}")
    if machine.cut.allow_swings:
        if method == "global":
            return solve_global(plan.cands, plan.kind, plan.d2, plan.feed, dyn, mode)[0], None
        return solve_local(plan.cands, plan.kind, plan.d2, plan.feed, dyn)[0], None
    adm, aoff = admissible_pairs(plan, machine)
    if method == "global":
        try:
            return solve_global(plan.cands, plan.kind, plan.d2, plan.feed, dyn, mode, adm, aoff)[0], None
        except InfeasibleError:
            pass
        roff, rw = _repose_table(plan, machine, mode)
        try:
            choice, pre, _, _ = solve_lex(plan.cands, plan.kind, plan.d2, plan.feed, dyn, mode, adm, aoff, roff, rw)
        except InfeasibleError as exc:
            exc.tables = (adm, aoff, roff, rw)      # for what stopped it (core.why)
            raise
    else:
        # local's re-poses are chosen by |C| alone; the table, made only where the rule needs it,
        # says which are possible
        roff = np.where(interior_nodes(plan), -2, -1).astype(np.int64)

        lim, blim, _ = _limits(machine)

        def fill(j):
            return repose_node(plan.cands.offsets, plan.cands.b, plan.cands.c, plan.xyz, plan.axis, j,
                               machine.reconfigure_mm, machine.l1_mm, machine.l2_mm, lim, blim, machine.rapid_si,
                               dyn.vector(), 0)

        try:
            choice, pre = solve_local(plan.cands, plan.kind, plan.d2, plan.feed, dyn, adm, aoff, roff, np.empty(0),
                                      fill)
        except InfeasibleError as exc:
            j = exc.index - 1                        # the poses local's rule tried there (core.why)
            kp = int(plan.cands.offsets[j + 1] - plan.cands.offsets[j]) if j >= 0 else 0
            if j >= 1 and interior_nodes(plan)[j]:
                rw = fill(j).reshape(kp, kp)
                from_ = [int(exc.choice[j])] + ([int(exc.pre[j])] if exc.pre[j] >= 0 else [])
                exc.reposed = sorted({int(b2) for b in from_ for b2 in np.flatnonzero(rw[b] < np.inf)})
            elif j >= 0 and plan.kind[j] != CUT and plan.kind[j + 1] == CUT:
                # node j starts its contour: the rule chose its start pose again, among those a feasible
                # rapid move from the pose before reaches (every one at node 0)
                exc.restart = True
                exc.reposed = [p for p in range(kp) if j == 0 or _rapid_ok(plan, dyn, j, int(exc.choice[j - 1]), p)]
            raise
    return choice, (pre if (pre >= 0).any() else None)


def _rapid_ok(plan: Plan, dyn: Dynamics, j: int, a: int, p: int) -> bool:
    """Whether the segment into node ``j`` from candidate ``a`` of node j - 1 to candidate ``p`` of
    node j is feasible (SPEC 3's torque), as local's start rule takes it."""
    o = plan.cands.offsets
    qa, qp = int(o[j - 1]) + a, int(o[j]) + p
    return bool(segment(float(plan.d2[j]), float(plan.cands.b[qp] - plan.cands.b[qa]),
                        float(plan.cands.c[qp] - plan.cands.c[qa]), float(plan.feed[j]), *dyn.vector())[5])


def result_of(cl: CLData, plan: Plan, machine: Machine, choice: np.ndarray, method: str,
              mode: str, pre: np.ndarray | None = None) -> Result:
    """Expand a node choice (and the candidates before reconfigurations, ``pre``, see
    :func:`choose`) to per-point poses and energies."""
    idx = plan.cands.offsets[:-1] + choice
    cb, cc = plan.cands.b[idx], plan.cands.c[idx]
    dyn = Dynamics.of(machine)
    if pre is None:
        rc = Reconfigurations.none()
    else:
        lim, blim, _ = _limits(machine)
        rc = reconfigurations(plan.cands, plan.first_point, plan.xyz, plan.axis, pre, choice,
                              machine.reconfigure_mm, machine.l1_mm, machine.l2_mm, lim, blim, machine.rapid_si,
                              dyn, mode)
    ev = evaluate_with(plan.kind, plan.d2, plan.feed, plan.extra_time, cb, cc, dyn, mode, rc)
    nop = plan.node_of_point
    repeat = np.ones(cl.n, dtype=bool)
    repeat[plan.first_point] = False

    any_repeat = plan.n_nodes < cl.n

    def per_point(a):
        if not any_repeat:            # one node a point: the evaluation's own array
            return a
        out = a[nop]
        out[repeat] = 0.0
        return out

    return Result(
        method=method, mode=mode, machine=machine, cl=cl, plan=plan, choice=choice,
        X=plan.cands.x[idx][nop] if any_repeat else plan.cands.x[idx],
        Y=plan.cands.y[idx][nop] if any_repeat else plan.cands.y[idx],
        Z=plan.cands.z[idx][nop] if any_repeat else plan.cands.z[idx],
        B=np.degrees(cb)[nop] if any_repeat else np.degrees(cb),
        C=np.degrees(cc)[nop] if any_repeat else np.degrees(cc),
        energy=per_point(ev.energy), friction=per_point(ev.friction), kinetic=per_point(ev.kinetic),
        time=per_point(ev.time), rapid=(ev.rapid[nop] & ~repeat) if any_repeat else ev.rapid,
        repeat=repeat,
        rapid_energy=per_point(ev.rapid_energy), wb=per_point(ev.wb), wc=per_point(ev.wc),
        db=per_point(np.degrees(ev.db)), dc=per_point(np.degrees(ev.dc)), evaluation=ev, reconf=rc)


def cone_plan(plan: Plan, cl: CLData, machine: Machine) -> Plan:
    """The plan with SPEC 12's candidates at the points whose cone opens (``[cut] cone_deg``)."""
    rad = np.radians
    x_lim, y_lim, z_lim = machine.part_limits
    contour = np.asarray(cl.contour)[plan.first_point]
    cands, cone = cone_candidates(plan.cands, plan.kind, plan.xyz, plan.axis, contour, rad(machine.cut.cone_deg),
                                  machine.l1_mm, machine.l2_mm, x_lim, y_lim, z_lim, tuple(rad(machine.model_b_deg)),
                                  tuple(rad(machine.model_c_deg)), rad(machine.singular_tol_deg))
    return replace(plan, cands=cands, cone=cone)


def _reconfigured(pre) -> int:
    return 0 if pre is None else int((pre >= 0).sum())


def _with_cone(cl: CLData, plan: Plan, cplan: Plan, machine: Machine, mode: str) -> Result:
    """``global`` over SPEC 12's candidates (``cplan``, from ``plan``); the result's ``cl`` holds the
    tool axes used (the reference of SPEC 9 between the points), ``nominal_axis`` the CL file's."""
    try:
        choice, pre = choose(cplan, machine, "global", mode)
    except InfeasibleError:
        choice = None
    if choice is None or pre is not None:
        # a cone point never re-poses: where the program reconfigures, the nominal plan may need
        # fewer (then it is the lexicographic optimum over both; choices.md)
        try:
            nchoice, npre = choose(plan, machine, "global", mode)
        except InfeasibleError as exc:
            if choice is None:
                raise node_error(cl, plan, exc, not machine.cut.allow_swings, machine) from None
            nchoice = None
        if nchoice is not None:
            nom = result_of(cl, plan, machine, nchoice, "global", mode, npre)
            if choice is None:
                return nom
            res = result_of(cl, cplan, machine, choice, "global", mode, pre)
            if (_reconfigured(npre), float(nom.energy.sum())) <= (_reconfigured(pre), float(res.energy.sum())):
                return nom
    res = result_of(cl, cplan, machine, choice, "global", mode, pre)
    idx = cplan.cands.offsets[:-1] + choice
    used = cplan.cone.cax[idx][plan.node_of_point]
    res.nominal_axis = cl.axis
    res.cl = replace(cl, axis=used)
    return res


def optimize(cl: CLData, machine: Machine, method: str = "global", mode: str = "absolute",
             plan: Plan | None = None) -> Result:
    """Poses for a whole program by ``method`` (SPEC 4 and 8; ``global`` over the cone of SPEC 12
    where ``[cut] cone_deg`` > 0, ``local`` keeps the CL axes).

    Raises
    ------
    InputError
        For unreachable points or a program with no feasible sequence.
    """
    if plan is None:
        plan = build_plan(cl, machine)
    if method == "global" and machine.cut.cone_deg > 0:
        cplan = cone_plan(plan, cl, machine)
        if cplan.cone is not None:        # else no point is near the pole: the CL axes alone
            return _with_cone(cl, plan, cplan, machine, mode)
    try:
        choice, pre = choose(plan, machine, method, mode)
    except InfeasibleError as exc:
        raise node_error(cl, plan, exc, not machine.cut.allow_swings, machine) from None
    return result_of(cl, plan, machine, choice, method, mode, pre)
