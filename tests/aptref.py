"""A small independent APT reader for the tests (SPEC 10): no code shared with laserpose.io.apt.

Plain Python, one statement at a time, written from the SPEC and the real
files alone. It gives what the tests compare with the real reader: the CL
points (mm, part frame), their kind (contour or via), the arcs and full
circles, so counts, coordinates and arc geometry can be checked.
"""

from __future__ import annotations

import math
import re

INCH = 25.4


def statements(text):
    """[(line, WORD, [args])]: `$` continues a statement or a `$$` comment; comments removed."""
    rows = text.replace("\r\n", "\n").split("\n")
    out, pending, first, comment_goes_on = [], "", 0, False
    for no, row in enumerate(rows, 1):
        if comment_goes_on:
            comment_goes_on = row.rstrip()[-1:] == "$"
            continue
        body, sep, comment = row.partition("$$")
        if sep:
            comment_goes_on = comment.rstrip()[-1:] == "$"
        body = body.strip()
        if not pending:
            first = no
        if body[-1:] == "$":
            pending += body[:-1] + " "
            continue
        full = (pending + body).strip()
        pending = ""
        if not full or re.fullmatch(r"Tool Path Listing has \d+ lines\.", full):
            continue
        rapid_goto = re.match(r"(?i)RAPID\s*,\s*(GOTO\s*/.*)", full)     # RAPID, GOTO/x,y,z
        if rapid_goto:
            out.append((first, "RAPID", []))
            full = rapid_goto.group(1)
        m = re.match(r"\s*([A-Za-z][A-Za-z0-9_\- ]*?)\s*(/|$)(.*)", full)
        word = m.group(1).upper() if m else full.split()[0].upper()
        rest = m.group(3) if m else ""
        if word.split(" ")[0] in ("PARTNO", "PPRINT", "INSERT"):
            word, rest = word.split(" ")[0], ""
        out.append((first, word, [a.strip() for a in rest.split(",")] if rest.strip() else []))
    return out


def _num(a):
    return float(a)


def _unit(v):
    n = math.sqrt(sum(c * c for c in v))
    return [c / n for c in v]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b))


def _helix_tangents(S, E, c, n, r, sweep):
    """Unit directions of travel at the start and end of the arc/helix from S to E (sweep signed)."""
    s0 = [S[q] - c[q] for q in range(3)]
    u = _unit([s0[q] - _dot(s0, n) * n[q] for q in range(3)])
    v = _cross(n, u)
    dh = _dot([E[q] - S[q] for q in range(3)], n)
    sg = 1.0 if sweep > 0 else -1.0
    out = []
    for th in (0.0, sweep):
        d = [sg * (r * (-math.sin(th) * u[q] + math.cos(th) * v[q]) + dh / sweep * n[q]) for q in range(3)]
        out.append(_unit(d))
    return out


def _sweep(S, E, c, n, ccw_sense, turns):
    s0 = [S[q] - c[q] for q in range(3)]
    u = _unit([s0[q] - _dot(s0, n) * n[q] for q in range(3)])
    vv = _cross(n, u)
    e0 = [E[q] - c[q] for q in range(3)]
    ang = math.atan2(_dot(e0, vv), _dot(e0, u))
    d = [E[q] - S[q] for q in range(3)]
    dp = [d[q] - _dot(d, n) * n[q] for q in range(3)]
    full = math.sqrt(_dot(dp, dp)) <= 1e-4
    ccw = 2 * math.pi if full else (ang if ang > 0 else ang + 2 * math.pi)
    cw = 2 * math.pi if full else 2 * math.pi - ccw
    base = ccw if ccw_sense else cw
    sweep = (base + 2 * math.pi * (turns - 1)) * (1 if ccw_sense else -1)
    return sweep, full, u, vv


def _nurbs_points(P, knots, tol):
    """Clamped cubic B-spline through scipy (oracle): points after the start, chords within tol."""
    from scipy.interpolate import BSpline
    m = len(P)
    if len(knots) == m - 3:
        t = [0.0] * 4 + list(knots[:-1]) + [knots[-1]] * 4
    else:
        t = list(knots)
    spl = BSpline(t, P, 3)
    d2 = spl.derivative(2)
    pts = []
    for j in range(3, m):
        a, b = t[j], t[j + 1]
        if not b > a:
            continue
        # coefficients of C'' whose support meets [a, b]: the bound of |C''| on the span
        tt, cc, kk = d2.t, d2.c, d2.k
        big = max(math.sqrt(sum(x * x for x in cc[i])) for i in range(len(cc))
                  if tt[i] <= a and tt[i + kk + 1] >= b)
        k = max(1, math.ceil((b - a) * math.sqrt(big / (8 * tol)) - 1e-12))
        for q in range(1, k + 1):
            pts.append([float(x) for x in spl(a + (b - a) * q / k)])
    pts[-1] = list(P[-1])
    return pts


def read(text, cl_frame="mcs", arc_tol=0.005, units=None):
    """Points [(x, y, z, i, j, k, kind, line)] with kind 'feed' | 'rapid' | 'via', arcs, full circles.

    Arcs and helices take the sense that alone joins the move before or after them within 5 deg of
    tangent, else the system's rule (NX clockwise, others counter-clockwise about (i, j, k)); they
    are expanded after the whole file is read, when the moves after them are known.
    """
    st = statements(text)
    words = {w for _, w, _ in st}
    nx = bool(words & {"TOOL PATH", "TLDATA", "MSYS", "END-OF-PATH", "PAINT"})
    has_units = bool(words & {"UNITS", "UNIT"})
    feeds = [a for _, w, args in st if w == "FEDRAT" for a in args]
    inch_feeds = any(a.upper() in ("IPM", "IPR") for a in feeds)
    mm_feeds = any(a.upper() in ("MMPM", "MMPR") for a in feeds)
    scale = INCH if (not has_units and inch_feeds and not mm_feeds) else 1.0
    if units:
        scale = INCH if units == "inch" else 1.0
    # frame: p_out = org + M p ; z_default: axis of 3-value GOTOs in values
    org, M, zdef = [0.0, 0.0, 0.0], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, 1.0]
    world = False
    last6 = None
    rapid = False
    circle = None
    cycle = None
    home = None
    curve = None
    items = []   # ("pt", point) | ("arc", record) | ("curve", [points], tangent in, tangent out)

    def out(p, a):
        q = [org[r] + sum(M[r][c] * p[c] * scale for c in range(3)) for r in range(3)]
        b = [sum(M[r][c] * a[c] for c in range(3)) for r in range(3)]
        return q, _unit(b)

    def last_point():
        it = items[-1]
        return it[1][:3] if it[0] == "pt" else (it[1]["end"] if it[0] == "arc" else it[1][-1][:3])

    def close_curve():
        P = [last_point()] + curve["ctrl"]
        ax = items[-1][1][3:6] if items[-1][0] == "pt" else (
            items[-1][1]["axis"] if items[-1][0] == "arc" else items[-1][1][-1][3:6])
        cp = _nurbs_points(P, curve["knots"], arc_tol)
        t_in = _unit([P[1][q] - P[0][q] for q in range(3)])
        far = next(x for x in reversed(P[:-1]) if math.dist(x, P[-1]) > 1e-9)
        t_out = _unit([P[-1][q] - far[q] for q in range(3)])
        lines = [curve["line"]] * (len(cp) - 1) + [curve["last"]]
        items.append(("curve", [(*p, *ax, "feed", ln) for p, ln in zip(cp, lines)], t_in, t_out))

    for line, w, args in st:
        if curve is not None and w not in ("KNOT", "CNTRL"):
            close_curve()
            curve = None
        if w in ("UNITS", "UNIT") and not units:
            scale = INCH if args[0].upper().startswith("IN") else 1.0
        elif w == "TRNTYP":
            world = args[0].upper() == "WORLD"
        elif w in ("MSYS", "CSYS"):
            v = [_num(a) for a in args]
            if w == "MSYS":
                o, x, y = v[0:3], v[3:6], v[6:9]
            else:
                o, x, y = [v[3], v[7], v[11]], [v[0], v[4], v[8]], [v[1], v[5], v[9]]
            x = _unit(x)
            y = _unit([y[q] - _dot(y, x) * x[q] for q in range(3)])
            z = _cross(x, y)
            last6 = None
            if w == "CSYS" and world:
                org, M, zdef = [0.0, 0.0, 0.0], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], z
            elif cl_frame == "absolute":
                org = [c * scale for c in o]
                M = [[x[r], y[r], z[r]] for r in range(3)]
                zdef = [0.0, 0.0, 1.0]
            else:
                org, M, zdef = [0.0, 0.0, 0.0], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, 1.0]
        elif w in ("LOADTL",) or (w == "LOAD" and args and args[0].upper() == "TOOL") or \
                (w == "MULTAX" and args and args[0].upper() == "OFF"):
            last6 = None
        elif w == "TLAXIS":
            last6 = [_num(a) for a in args]
        elif w == "RAPID":
            rapid = True
        elif w == "CYCLE":
            kind = args[0].upper()
            if kind == "OFF":
                cycle = None
            elif kind != "INIT":
                up = [a.upper() for a in args]
                key = "RTRCTO" if "RTRCTO" in up else ("RAPTO" if "RAPTO" in up else None)
                cycle = _num(args[up.index(key) + 1]) * scale if key else 0.0
        elif w == "CIRCLE":
            up = [a.upper() for a in args]
            turns = 1
            if "TIMES" in up:
                q = up.index("TIMES")
                turns = int(float(args[q + 1]))
                args = args[:q] + args[q + 2:]
            v = [_num(a) for a in args]
            c, n = out(v[0:3], v[3:6])
            circle = (line, c, n, v[6] * scale if len(v) > 6 else None, turns)
        elif w == "GOHOME":
            items.append(("pt", (*home[0], *home[1], "via", line)))
            rapid = False
        elif w == "NURBS":
            curve = {"line": line, "knots": [], "ctrl": []}
        elif w == "KNOT":
            curve["knots"] += [_num(a) for a in args]
        elif w == "CNTRL":
            v = [_num(a) for a in args]
            if len(v) == 6:
                last6 = v[3:6]
            curve["ctrl"].append(out(v[0:3], [0, 0, 1])[0])
            curve["last"] = line
        elif w in ("GOTO", "FROM"):
            v = [_num(a) for a in args]
            if len(v) == 6 and w == "GOTO":
                last6 = v[3:6]
            a = v[3:6] if len(v) == 6 else (last6 if last6 is not None else zdef)
            p, ax = out(v[0:3], a)
            if w == "FROM":
                items.append(("pt", (*p, *ax, "via", line)))
                home = (p, ax)
                rapid = False
            elif circle is not None:
                cline, c, n, r, turns = circle
                circle = None
                S = last_point()
                s0 = [S[q] - c[q] for q in range(3)]
                if r is None:
                    r = math.sqrt(_dot(s0, s0) - _dot(s0, n) ** 2)
                items.append(("arc", {"line": cline, "end_line": line, "start": S, "end": p, "centre": c,
                                      "normal": n, "radius": r, "turns": turns, "axis": ax}))
                rapid = False
            elif cycle is not None:
                items.append(("pt", (*[p[d] + cycle * ax[d] for d in range(3)], *ax, "via", line)))
                rapid = False
            else:
                items.append(("pt", (*p, *ax, "rapid" if rapid else "feed", line)))
                rapid = False
    if curve is not None:
        close_curve()

    # expand in order: the direction before a move is known once everything before it is
    pts, arcs, fulls = [], [], []
    before = None
    for q, it in enumerate(items):
        if it[0] == "pt":
            p = it[1]
            if pts and math.dist(pts[-1][:3], p[:3]) > 1e-9:
                before = _unit([p[d] - pts[-1][d] for d in range(3)])
            pts.append(p)
            continue
        if it[0] == "curve":
            pts.extend(it[1])
            before = it[3]
            continue
        A = it[1]
        nxt = items[q + 1] if q + 1 < len(items) else None
        after = None
        if nxt is not None and nxt[0] == "pt" and math.dist(nxt[1][:3], A["end"]) > 1e-9:
            after = _unit([nxt[1][d] - A["end"][d] for d in range(3)])
        elif nxt is not None and nxt[0] == "curve":
            after = nxt[2]
        S, E, c, n, r = A["start"], A["end"], A["centre"], A["normal"], A["radius"]
        options = []
        for ccw in ((False, True) if nx else (True, False)):       # the rule first
            sweep, full, u, vv = _sweep(S, E, c, n, ccw, A["turns"])
            t0, t1 = _helix_tangents(S, E, c, n, r, sweep)
            ok = (before is not None and _dot(before, t0) >= math.cos(math.radians(5))) or \
                 (after is not None and _dot(after, t1) >= math.cos(math.radians(5)))
            options.append((sweep, full, u, vv, t1, ok))
        sweep, full, u, vv, t1, _ = options[1] if (options[1][5] and not options[0][5]) else options[0]
        step = 2 * math.acos(1 - arc_tol / r) if r > arc_tol else math.pi
        m = max(1, math.ceil(abs(sweep) / step - 1e-12))
        if full:
            m = max(m, 3)
        h0 = _dot([S[d] - c[d] for d in range(3)], n)
        h1 = _dot([E[d] - c[d] for d in range(3)], n)
        a0, a1 = pts[-1][3:6], A["axis"]
        for k in range(1, m):
            t = sweep * k / m
            h = h0 + (h1 - h0) * k / m
            pts.append((*[c[d] + r * (math.cos(t) * u[d] + math.sin(t) * vv[d]) + h * n[d] for d in range(3)],
                        *_slerp(a0, a1, k / m), "feed", A["line"]))
        pts.append((*E, *a1, "feed", A["end_line"]))
        rec = dict(A, sweep=sweep, points=m, helix=A["turns"] > 1 or abs(h1 - h0) > 0.01)
        arcs.append(rec)
        if full:
            fulls.append(rec)
        before = t1
    return pts, arcs, fulls


def _slerp(a0, a1, u):
    d = max(-1.0, min(1.0, _dot(a0, a1)))
    om = math.acos(d)
    if om < 1e-12:
        return list(a1)
    s = math.sin(om)
    return [(math.sin((1 - u) * om) * a0[q] + math.sin(u * om) * a1[q]) / s for q in range(3)]


def counts(pts, arcs):
    """(points, contours, via points, arcs) by SPEC 8 and 10."""
    kinds = [p[6] for p in pts]
    contours = via = 0
    inside = False
    for q, k in enumerate(kinds):
        nxt = kinds[q + 1] if q + 1 < len(kinds) else None
        if k == "rapid":
            if nxt == "feed":
                contours += 1
                inside = True
            else:
                via += 1
                inside = False
        elif k == "via":
            via += 1
            inside = False
        else:
            if not inside:
                contours += 1
                inside = True
    return len(pts), contours, via, len(arcs)
