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


def read(text, cl_frame="mcs", arc_tol=0.005, units=None):
    """Points [(x, y, z, i, j, k, kind, line)] with kind 'feed' | 'rapid' | 'via', arcs, full circles."""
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
    pts, arcs, fulls = [], [], []

    def out(p, a):
        q = [org[r] + sum(M[r][c] * p[c] * scale for c in range(3)) for r in range(3)]
        b = [sum(M[r][c] * a[c] for c in range(3)) for r in range(3)]
        return q, _unit(b)

    for line, w, args in st:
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
            v = [_num(a) for a in args]
            c, n = out(v[0:3], v[3:6])
            circle = (line, c, n, v[6] * scale if len(v) > 6 else None)
        elif w in ("GOTO", "FROM"):
            v = [_num(a) for a in args]
            if len(v) == 6 and w == "GOTO":
                last6 = v[3:6]
            a = v[3:6] if len(v) == 6 else (last6 if last6 is not None else zdef)
            p, ax = out(v[0:3], a)
            if w == "FROM":
                pts.append((*p, *ax, "via", line))
                rapid = False
            elif circle is not None:
                cline, c, n, r = circle
                circle = None
                s = pts[-1]
                S = [s[0] - c[0], s[1] - c[1], s[2] - c[2]]
                E = [p[0] - c[0], p[1] - c[1], p[2] - c[2]]
                if r is None:
                    r = math.sqrt(_dot(S, S) - _dot(S, n) ** 2)
                u = _unit([S[q] - _dot(S, n) * n[q] for q in range(3)])
                vv = _cross(n, u)
                ang = math.atan2(_dot(E, vv), _dot(E, u))
                full = math.dist(s[:3], p) <= 1e-4
                ccw = (ang if ang > 0 else ang + 2 * math.pi) if not full else 2 * math.pi
                sweep = -(2 * math.pi - ccw) if nx else ccw
                if full and nx:
                    sweep = -2 * math.pi
                step = 2 * math.acos(1 - arc_tol / r) if r > arc_tol else math.pi
                m = max(1, math.ceil(abs(sweep) / step - 1e-12))
                if full:
                    m = max(m, 3)
                for q in range(1, m):
                    t = sweep * q / m
                    pts.append((*[c[d] + r * (math.cos(t) * u[d] + math.sin(t) * vv[d]) for d in range(3)],
                                *ax, "feed", cline))
                pts.append((*p, *ax, "feed", line))
                arcs.append({"line": cline, "end_line": line, "centre": c, "normal": n, "radius": r,
                             "sweep": sweep, "points": m})
                if full:
                    fulls.append(arcs[-1])
                rapid = False
            elif cycle is not None:
                pts.append((*[p[d] + cycle * ax[d] for d in range(3)], *ax, "via", line))
                rapid = False
            else:
                pts.append((*p, *ax, "rapid" if rapid else "feed", line))
                rapid = False
    return pts, arcs, fulls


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
