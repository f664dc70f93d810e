"""The fast paths stay honest: compiled code gives what the plain code gives.

* ``solver.global_kernel`` / ``local_kernel``: the energy (1e-9 relative) and the choices of a
  plain-Python pair-state dynamic programme written here from SPEC 3, 4 and 8, on random
  inputs with ragged candidate counts, rapid segments and infeasible segments.
* ``clcsv.parse_cl_csv_fast`` (polars): the result of the precise parser, bit for bit, or None (the
  precise parser then reads the file); its numbers are Python's ``float``, bit for bit.
* ``kinematics.inverse`` (compiled) and ``energy.evaluate`` (compiled): the numbers of their
  whole-array numpy versions, bit for bit, and the same errors.
"""

from __future__ import annotations

import itertools
import math
import random
import struct

import numpy as np
import pytest
import reference as ref
from energy_numpy import evaluate_numpy

from laserpose.core.energy import CUT, RAPID, Dynamics, evaluate
from laserpose.core.kinematics import _inverse_numpy, inverse
from laserpose.core.solver import global_kernel, local_kernel
from laserpose.errors import InputError, PointError
from laserpose.io import clcsv

MODES = ("absolute", "positive", "signed")


def rel_close(a, b, rel=1e-9):
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-12)


# ---------------------------------------------------------------------------------------------
# A plain-Python reference of the optimisation problem over plain arrays (SPEC 3, 4, 8).

def seg(d2, db, dc, feed, dyn):
    """(E, Wf, feasible) of one segment, eq 12-20 (``dyn``: a :meth:`reference.Dyn.of_si`)."""
    r = ref.segment(d2, db, dc, feed, dyn)
    return r["E"], r["Wf"], r["feasible"]


class Problem(ref.SequenceCost):
    """Nodes with ragged candidate lists; segment i arrives at node i (CUT or RAPID)."""

    def __init__(self, cands, kind, d2, feed, dyn):
        self.cands, self.kind, self.d2, self.feed, self.dyn = cands, kind, d2, feed, dyn
        self.n = len(cands)
        self._si = ref.Dyn.of_si(*dyn)

    def arrays(self):
        counts = [len(c) for c in self.cands]
        offsets = np.zeros(self.n + 1, dtype=np.int64)
        offsets[1:] = np.cumsum(counts)
        flat = [p for c in self.cands for p in c]
        cb = np.array([p[0] for p in flat], dtype=float)
        cc = np.array([p[1] for p in flat], dtype=float)
        return (offsets, cb, cc, np.array(self.kind, dtype=np.int8), np.array(self.d2, dtype=float),
                np.array(self.feed, dtype=float), np.array(self.dyn, dtype=float))

    def terms(self, i, a, b):
        pa, pb = self.cands[i - 1][a], self.cands[i][b]
        return seg(self.d2[i], pb[0] - pa[0], pb[1] - pa[1], self.feed[i], self._si)

    def e_in(self, i, a, b):
        """Kinetic energy the head has arriving at node i (0 at rest: node 0, after a rapid)."""
        if i == 0 or self.kind[i] != CUT:
            return 0.0
        return self.terms(i, a, b)[0]

    def arrival(self, i, a, b, mode):
        e, wf, _ = self.terms(i, a, b)
        return wf + (ref.kappa(e, mode) + ref.kappa(-e, mode) if self.kind[i] == RAPID else 0.0)

    def feasible(self, i, a, b):
        return self.terms(i, a, b)[2]

    def best(self, mode):
        """Least W_total by a pair-state dynamic programme (None: no feasible sequence)."""
        n = self.n
        if n == 1:
            return 0.0
        # V[(a, b)]: candidates a at i-1 and b at i; everything up to node i except kappa(dE_i).
        V = {}
        for a in range(len(self.cands[0])):
            for b in range(len(self.cands[1])):
                if self.terms(1, a, b)[2]:
                    V[(a, b)] = self.arrival(1, a, b, mode) + ref.kappa(self.e_in(1, a, b), mode)
        for i in range(2, n):
            W = {}
            for (z, a), v in V.items():
                e_prev = self.e_in(i - 1, z, a)
                for b in range(len(self.cands[i])):
                    if not self.terms(i, a, b)[2]:
                        continue
                    w = v + self.arrival(i, a, b, mode) + ref.kappa(self.e_in(i, a, b) - e_prev, mode)
                    if w < W.get((a, b), math.inf):
                        W[(a, b)] = w
            V = W
        if not V:
            return None
        return min(v + ref.kappa(-self.e_in(n - 1, a, b), mode) for (a, b), v in V.items())

    def brute(self, mode):
        vals = [self.total(seq, mode) for seq in itertools.product(*[range(len(c)) for c in self.cands])]
        vals = [v for v in vals if v is not None]
        return min(vals) if vals else None

    def local(self):
        """SPEC 4 ``local``: (choice, None) or (partial, failing node)."""
        deg = math.degrees
        first = self.cands[0]
        pool = [q for q in range(len(first)) if deg(first[q][0]) >= 0.0] or list(range(len(first)))
        start = pool[0]
        for q in pool:
            if abs(deg(first[q][1])) < abs(deg(first[start][1])):
                start = q
        choice = [start]
        for i in range(1, self.n):
            a = choice[-1]
            pa = self.cands[i - 1][a]
            best, arg = math.inf, None
            for b, pb in enumerate(self.cands[i]):
                if not self.terms(i, a, b)[2]:
                    continue
                v = abs(deg(pb[0]) - deg(pa[0])) + abs(deg(pb[1]) - deg(pa[1]))
                if v < best:
                    best, arg = v, b
            if arg is None:
                return choice, i
            choice.append(arg)
        return choice, None


ESAMO = (0.15, 0.06, 0.4, 8.0, 18.0, 0.8, 1.8)
WEAK = (0.15, 0.06, 0.4, 0.8, 1.8, 0.8, 1.8)       # |w| > 1 rad/s is infeasible on both axes
HEAVY = (0.15, 4.0, 12.0, 0.3, 0.3, 0.01, 0.01)    # kinetic energy outweighs friction


def random_problem(rng: random.Random, n, kmax=5, dyn=None, rapid_share=0.2):
    dyn = dyn or rng.choice([ESAMO, WEAK, HEAVY])
    cands = []
    b, c = rng.uniform(-1, 1), rng.uniform(-3, 3)
    for _ in range(n):
        b += rng.gauss(0, 0.05)
        c += rng.gauss(0, 0.3)
        k = rng.randint(1, kmax)
        pts = sorted({(round(b + rng.choice([0, 0, 0.02, -0.4, 0.8]), 12),
                       round(c + rng.choice([0, 0.05, -2 * math.pi, 2 * math.pi, math.pi, 0.3]), 12))
                      for _ in range(k)}, key=lambda p: (-p[0], p[1]))
        cands.append(pts)
    kind = [RAPID] + [RAPID if rng.random() < rapid_share else CUT for _ in range(n - 1)]
    d2 = [0.0] + [rng.choice([0.0, 1e-8, 1e-6, 1e-4, 1e-3, 0.01]) * rng.random() for _ in range(n - 1)]
    feed = [0.3 if k == CUT else rng.choice([0.3, 1.0]) for k in kind]
    return Problem(cands, kind, d2, feed, dyn)


def run_kernel(pb: Problem, mode):
    offsets, cb, cc, kind, d2, feed, dyn = pb.arrays()
    choice, total, fail = global_kernel(offsets, cb, cc, kind, d2, feed, dyn, MODES.index(mode))
    return list(choice), total, fail


@pytest.mark.parametrize("mode", MODES)
def test_global_kernel_equals_brute_force(mode):
    rng = random.Random(1000 + MODES.index(mode))
    seen_infeasible = 0
    for _ in range(150):
        pb = random_problem(rng, rng.randint(1, 6), kmax=4)
        want = pb.brute(mode)
        assert (want is None) == (pb.best(mode) is None)
        if want is not None:
            assert rel_close(pb.best(mode), want)
        choice, total, fail = run_kernel(pb, mode)
        if want is None:
            assert fail >= 0
            seen_infeasible += 1
            continue
        assert fail == -1
        assert rel_close(total, want), (total, want)
        assert rel_close(pb.total(choice, mode), want)
    assert seen_infeasible > 0


@pytest.mark.parametrize("mode", MODES)
def test_global_kernel_equals_plain_dp_on_long_ragged_paths(mode):
    rng = random.Random(2000 + MODES.index(mode))
    feasible = infeasible = 0
    for t in range(40):
        dyn = WEAK if t % 4 == 0 else (ESAMO, HEAVY)[t % 2]
        pb = random_problem(rng, rng.randint(20, 120), kmax=6, dyn=dyn, rapid_share=rng.choice([0.0, 0.05, 0.3]))
        want = pb.best(mode)
        choice, total, fail = run_kernel(pb, mode)
        if want is None:
            assert fail >= 0
            infeasible += 1
            continue
        feasible += 1
        assert fail == -1
        assert rel_close(total, want), (t, total, want)
        got = pb.total(choice, mode)
        assert got is not None and rel_close(got, want)
    assert feasible >= 20
    assert infeasible >= 1


def masked_problem(rng: random.Random, style):
    """A problem and an admissibility mask {(node, a, b): bool} over its cutting pairs: 4
    candidates everywhere (the kernel's 4 x 4 fast path), 1-8 (its general path) or both mixed;
    a candidate repeated now and then (equal states: the tie rule)."""
    n = rng.randint(2, 5) if style == 0 else rng.randint(2, 4)
    cands = []
    b, c = rng.uniform(-1, 1), rng.uniform(-3, 3)
    for _ in range(n):
        b += rng.gauss(0, 0.05)
        c += rng.gauss(0, 0.3)
        k = 4 if style == 0 or (style == 2 and rng.random() < 0.6) else rng.randint(1, 8)
        pts = [(b + rng.choice([0, 0.02, -0.4, 0.8]), c + rng.choice([0, 0.05, -2 * math.pi, math.pi, 0.3]))
               for _ in range(k)]
        if k > 1 and rng.random() < 0.3:
            pts[-1] = pts[0]
        cands.append(sorted(pts, key=lambda p: (-p[0], p[1])))
    kind = [RAPID] + [RAPID if rng.random() < 0.15 else CUT for _ in range(n - 1)]
    d2 = [0.0] + [rng.choice([0.0, 1e-6, 1e-4, 1e-3]) * rng.random() for _ in range(n - 1)]
    feed = [0.3 if k == CUT else 1.0 for k in kind]
    pb = Problem(cands, kind, d2, feed, rng.choice([ESAMO, WEAK, HEAVY]))
    p = rng.choice([1.0, 0.8, 0.5, 0.3])
    mask = {(i, a, b): rng.random() < p for i in range(1, n) if kind[i] == CUT
            for a in range(len(cands[i - 1])) for b in range(len(cands[i]))}
    return pb, mask


@pytest.mark.parametrize("mode", MODES)
def test_global_kernel_with_a_mask_equals_brute_force(mode):
    """With an admissibility mask (SPEC 9), on both paths of the kernel: its total is the least
    W_total of every sequence the mask admits, its choice is such a sequence of that cost, and where
    there is none it fails at the first node that no admitted, feasible prefix reaches."""
    rng = random.Random(4000 + MODES.index(mode))
    seen = {"fast": 0, "general": 0, "infeasible": 0}
    for t in range(150):
        pb, mask = masked_problem(rng, t % 3)
        offsets, cb, cc, kind, d2, feed, dyn = pb.arrays()
        aoff = np.zeros(pb.n, np.int64)
        adm = []
        for i in range(1, pb.n):
            aoff[i] = len(adm)
            if pb.kind[i] == CUT:
                adm += [mask[(i, a, b)] for a in range(len(pb.cands[i - 1])) for b in range(len(pb.cands[i]))]
        choice, total, fail = global_kernel(offsets, cb, cc, kind, d2, feed, dyn, MODES.index(mode),
                                            np.array(adm + [True], bool), aoff)

        def admitted(seq):
            return all(pb.kind[i] != CUT or mask[(i, seq[i - 1], seq[i])] for i in range(1, pb.n))
        costs = [pb.total(seq, mode) for seq in itertools.product(*[range(len(c)) for c in pb.cands])
                 if admitted(seq)]
        costs = [v for v in costs if v is not None]
        K = [len(c) for c in pb.cands]
        seen["fast" if any(K[i - 2:i + 1] == [4, 4, 4] for i in range(2, pb.n)) else "general"] += 1
        if not costs:
            seen["infeasible"] += 1
            reach, first = set(range(K[0])), None          # candidates an admitted, feasible prefix reaches
            for i in range(1, pb.n):
                reach = {c for c in range(K[i]) for b in reach
                         if pb.feasible(i, b, c) and (pb.kind[i] != CUT or mask[(i, b, c)])}
                if not reach:
                    first = i
                    break
            assert fail == first, (t, fail, first)
            continue
        want = min(costs)
        assert fail == -1, t
        assert rel_close(total, want), (t, total, want)
        assert admitted(list(choice)) and rel_close(pb.total(list(choice), mode), want), t
    assert min(seen.values()) >= 10, seen


def test_global_kernel_routes_around_infeasible_segments():
    """On the WEAK machine the jumps between branches are infeasible but a smooth sequence is
    not: the kernel must route around the infeasible segments, not merely fail."""
    rng = random.Random(7)
    routed = 0
    for _ in range(40):
        pb = random_problem(rng, 40, kmax=5, dyn=WEAK, rapid_share=0.1)
        for i in range(pb.n):                      # a smooth branch at every node, small steps
            base = (0.3 + 0.001 * i, 0.5 + 0.01 * i)
            pb.cands[i] = sorted(set(pb.cands[i]) | {base}, key=lambda p: (-p[0], p[1]))
        pb.d2 = [0.0] + [max(d, 1e-3) for d in pb.d2[1:]]
        bad = sum(not pb.terms(i, a, b)[2] for i in range(1, pb.n)
                  for a in range(len(pb.cands[i - 1])) for b in range(len(pb.cands[i])))
        want = pb.best("absolute")
        assert want is not None
        if bad == 0:
            continue
        routed += 1
        choice, total, fail = run_kernel(pb, "absolute")
        assert fail == -1 and rel_close(total, want)
        assert pb.total(choice, "absolute") is not None
    assert routed >= 20


def test_local_kernel_equals_plain_reference():
    rng = random.Random(3)
    stuck = 0
    for _ in range(200):
        pb = random_problem(rng, rng.randint(1, 60), kmax=5)
        offsets, cb, cc, kind, d2, feed, dyn = pb.arrays()
        choice, fail = local_kernel(offsets, cb, cc, np.degrees(cb), np.degrees(cc), kind, d2, feed, dyn)
        want, wfail = pb.local()
        if wfail is not None:
            stuck += 1
            assert fail == wfail
            assert list(choice[:wfail]) == want
        else:
            assert fail == -1
            assert list(choice) == want
    assert stuck > 0


# ---------------------------------------------------------------------------------------------
# The CL CSV fast parser.

def _bits(x):
    return struct.pack("<d", x)


def _random_tokens(rng: random.Random, k):
    from decimal import Decimal
    fixed = ["", ".", "+", "-", "e5", "1e", "1e+", ".e1", "1.", ".5", "-.5e-3", "+1.E+2", "1..2", "1e5.5", "0",
             "-0", "-0.0e0", "00000000000000000000000001", "0.00000000000000000000000012345678901234567", "1_0",
             "inf", "nan", "1 2", "12345678901234567890", "1234567890123456789", "9999999999999999999",
             "18446744073709551615", "18446744073709551616", "9007199254740993", "9007199254740992.5",
             "4.9406564584124654e-324", "2.2250738585072014e-308", "1.7976931348623157e308",
             "1.7976931348623159e308", "1e308", "1e309", "1e400", "1e-342", "1e-343", "1e-400", "5e-324", "1e22",
             "1e23", "9e22", "8.5e22", "0x10", "1e99999999", "0.1", "0.2", "0.3", "2.675", "-2150.1234567890123"]
    out = list(fixed)
    for _ in range(k):
        r = rng.random()
        if r < 0.35:
            x = rng.choice([rng.uniform(-1, 1), rng.uniform(-5000, 5000), rng.gauss(0, 1e-3),
                            math.ldexp(rng.random(), rng.randint(-1074, 1023))])
            out.append(repr(x) if rng.random() < 0.6 else
                       format(x, rng.choice([".17g", ".16g", ".15g", ".19g", ".22g", ".3f", ".10e"])))
        elif r < 0.6:
            nd = rng.randint(1, 24)
            s = "".join(rng.choice("0123456789") for _ in range(nd))
            if rng.random() < 0.7:
                p = rng.randint(0, nd)
                s = s[:p] + "." + s[p:]
            if rng.random() < 0.4:
                s += rng.choice("eE") + rng.choice(["", "+", "-"]) + str(rng.randint(0, 400))
            out.append(rng.choice(["", "", "+", "-"]) + s)
        elif r < 0.8:   # exact midpoints between two doubles (ties to even), and beside them
            m = rng.randrange(2 ** 53 + 1, 2 ** 54, 2)
            s = format(Decimal(m) * Decimal(2) ** rng.randint(-3, 10), "f")
            if rng.random() < 0.3:
                s += rng.choice(["0", "1", "9", "00001"])
            out.append(s)
        else:
            out.append(str(rng.randint(0, 2 ** rng.randint(1, 64))) + "e" + str(rng.randint(-30, 30)))
    return out


def _token_file(tokens):
    return "x,y,z,i,j,k\n" + "".join(f"{t},0,0,0,0,1\n" for t in tokens)


def test_fast_numbers_are_float_bit_for_bit():
    """Every finite number of the grammar, read by polars, is Python's float of it, bit for bit;
    a token out of the grammar (or not finite) leaves the file to the precise parser."""
    rng = random.Random(11)
    tokens = _random_tokens(rng, 60000)
    good = [t for t in tokens if clcsv._NUMBER.match(t) and math.isfinite(float(t)) and abs(float(t)) <= 1e9]
    fast = clcsv.parse_cl_csv_fast(_token_file(good), "n.csv")
    assert fast is not None and len(good) > 0.5 * len(tokens)
    assert [_bits(v) for v in fast.xyz[:, 0].tolist()] == [_bits(float(t)) for t in good]
    for t in sorted(set(tokens) - set(good), key=tokens.index)[:400]:
        text = _token_file(["1"] * 3 + [t] + ["2"])
        try:
            got = clcsv.parse_cl_csv_fast(text, "n.csv")
        except InputError as exc:       # only the precise parser's own range error
            assert "out of range" in str(exc), t
            continue
        if got is not None:
            assert_same_cl(got, clcsv.parse_cl_csv_precise(text, "n.csv"))


def test_polars_cast_reads_the_grammar_as_float():
    """The other polars number path (io.apt's bulk GOTO fields: strip, cast to Float64): a finite
    number of the grammar is float() bit for bit; anything else is null or not finite, which that
    path leaves to parse_number (and so to the one grammar, clcsv._NUMBER)."""
    import polars as pl
    tokens = _random_tokens(random.Random(12), 20000)
    got = pl.Series(tokens, dtype=pl.String).str.strip_chars().cast(pl.Float64, strict=False).to_list()
    for t, g in zip(tokens, got):
        if clcsv._NUMBER.match(t.strip()) and math.isfinite(float(t)):
            assert g is not None and _bits(g) == _bits(float(t)), t
        else:
            assert g is None or not math.isfinite(g), t


def _csv_text(rng: random.Random, n, *, header=True, comma=True, contour=False, extra=False, crlf=False,
              comments=True, spaces=False, precision=17):
    rows = []
    names = ["x", "y", "z", "i", "j", "k"]
    if contour:
        names.insert(rng.randint(0, 6), "contour")
    if extra:
        names.insert(rng.randint(0, len(names)), "note")
    sep = "," if comma else rng.choice([" ", "\t", "  "])
    if comments:
        rows.append("# made by test_fastpaths")
        rows.append("")
    if header:
        rows.append(sep.join(n.upper() if rng.random() < 0.2 else n for n in names))
    label = "A"
    for p in range(n):
        if contour and rng.random() < 0.05:
            label = f"c{p}"
        beta, az = rng.uniform(0, 0.6), rng.uniform(-math.pi, math.pi)
        vals = {"x": rng.uniform(100, 4000), "y": rng.uniform(100, 2000), "z": rng.uniform(0, 150),
                "i": math.sin(beta) * math.cos(az), "j": math.sin(beta) * math.sin(az), "k": math.cos(beta)}
        if rng.random() < 0.05:
            vals["k"] *= 1.0004       # normalised by the reader
        fields = []
        for name in names:
            if name == "contour":
                fields.append(label)
            elif name == "note":
                fields.append(rng.choice(["cut", "n-1", "#x", "a.b"]))
            else:
                v = vals[name]
                fields.append(repr(v) if precision == 17 else format(v, f".{precision}g"))
        if spaces:
            fields = [rng.choice(["", " ", "\t"]) + f + rng.choice(["", " "]) for f in fields]
        rows.append(sep.join(fields))
        if comments and rng.random() < 0.02:
            rows.append(rng.choice(["", "   ", "# note", "  # indented comment"]))
    nl = "\r\n" if crlf else "\n"
    return nl.join(rows) + (nl if rng.random() < 0.8 else "")


def assert_same_cl(a, b):
    for f in ("xyz", "axis", "contour", "lines"):
        x, y = getattr(a, f), getattr(b, f)
        assert x.dtype == y.dtype and x.shape == y.shape, f
        assert np.array_equal(x.view(np.uint8), y.view(np.uint8)), f
    assert a.labels == b.labels
    assert a.normalized_axes == b.normalized_axes
    assert a.path == b.path


FORMS = [dict(), dict(comma=False), dict(header=False), dict(header=False, comma=False), dict(contour=True),
         dict(contour=True, comma=False), dict(extra=True, contour=True), dict(crlf=True), dict(spaces=True),
         dict(comments=False, precision=6), dict(precision=3, contour=True, crlf=True), dict(precision=22)]


def _fast_form(form, text):
    """The forms the fast parser reads itself: commas, no padded fields, no indented lines."""
    f = FORMS[form]
    return f.get("comma", True) and not f.get("spaces") and not any(
        ln[:1] in (" ", "\t") for ln in text.split("\n"))


@pytest.mark.parametrize("form", range(len(FORMS)))
def test_fast_csv_equals_precise(form):
    rng = random.Random(100 + form)
    for n in (1, 7, 300):
        text = _csv_text(rng, n, **FORMS[form])
        fast = clcsv.parse_cl_csv_fast(text, "p.csv")
        if fast is None:
            assert not _fast_form(form, text), "the fast parser must read the common forms itself"
            continue
        assert_same_cl(fast, clcsv.parse_cl_csv_precise(text, "p.csv"))
        assert_same_cl(clcsv.parse_cl_csv(text, "p.csv"), fast)


def test_fast_csv_with_comments_blank_lines_and_long_numbers():
    """Lines polars skips (comments) or gives null rows (empty ones) keep their line numbers."""
    lines = BASE.split("\n")
    text = "\n".join(ln if k % 97 else "# c\n\n\r\n" + ln.replace(",0.1,", ",0.1000000000000000000001,")
                     for k, ln in enumerate(lines)) + "\n\n"
    fast = clcsv.parse_cl_csv_fast(text, "p.csv")
    assert fast is not None and fast.n == 4000
    assert_same_cl(fast, clcsv.parse_cl_csv_precise(text, "p.csv"))


def _errors_alike(text):
    """parse_cl_csv (fast path tried) and the precise parser agree: same data or same message."""
    def run(f):
        try:
            return f(text, "p.csv"), None
        except InputError as exc:
            return None, str(exc)
    fast, ferr = run(clcsv.parse_cl_csv_fast)
    precise, perr = run(clcsv.parse_cl_csv_precise)
    if fast is not None:
        assert precise is not None
        assert_same_cl(fast, precise)
    if ferr is not None:
        assert ferr == perr
    assert (fast is None and ferr is None) or (ferr is None) == (perr is None)
    full, err = run(clcsv.parse_cl_csv)
    assert err == perr
    if full is not None:
        assert_same_cl(full, precise)
    return fast, ferr, perr


BASE = "x,y,z,i,j,k\n" + "".join(f"{2000 + p},{1200 + p % 7},{p % 3},0.1,0.2,0.9746794344808963\n"
                                  for p in range(4000))


EDITS = [
    lambda t: t.replace("2010,", "2010;", 1),                 # malformed number
    lambda t: t.replace("2011,", "nan,", 1),
    lambda t: t.replace("2012,", "inf,", 1),
    lambda t: t.replace("2013,", ",", 1),                     # too few columns
    lambda t: t.replace("2014,", "2014,5,", 1),                # too many
    lambda t: t.replace(",0.1,0.2,0.9746794344808963\n", ",0,0,0\n", 1),       # zero axis
    lambda t: t.replace(",0.1,0.2,0.9746794344808963\n", ",0.1,0.2,0.99\n", 1),  # axis length
    lambda t: t.replace("2015,", "2015\x0c,", 1),              # form feed
    lambda t: t.replace("2016,", "2016\r,", 1),                # lone CR
    lambda t: t.replace("2017,", "2017\u00a0,", 1),            # non-ASCII space
    lambda t: t.replace("2018,", "\u0662018,", 1),             # Arabic-Indic digit
    lambda t: "\ufeff" + t,
    lambda t: t.replace("2019,", "20_19,", 1),
    lambda t: t.replace("2020,", "1e400,", 1),                 # left to float(), accepted there
    lambda t: t.replace("2021,", "2021.0000000000000000000001,", 1),
    lambda t: t.replace("2022,", "4.9e-324,", 1),
    lambda t: t.replace("x,y,z,i,j,k\n", "x,y,z,i,j\n", 1),    # header lacks k
    lambda t: t.replace("x,y,z,i,j,k\n", "x,y,z,i,j,k,x\n", 1),
    lambda t: t.replace("x,y,z,i,j,k\n", "# only a comment\n", 1),
    lambda t: t.replace("\n", "\r\n"),
    lambda t: t.replace("\n", "\n\n").replace("2030,", "   # 2030,", 1),
    lambda t: t.replace("\n", "\x1c", 3),
    lambda t: t + "\x00",
    lambda t: "x y z i j k\n" + t.split("\n", 1)[1].replace(",", " "),
    lambda t: "x y z i j k\n" + t.split("\n", 1)[1].replace(",", " ").replace(" ", ", ", 2),
    lambda t: "",
    lambda t: "\n\n# nothing\n",
]


@pytest.mark.parametrize("edit", EDITS)
def test_fast_csv_errors_and_doubts_are_the_precise_parsers(edit):
    text = edit(BASE)
    _errors_alike(text)


def test_contour_labels_contiguity_message():
    lines = ["x,y,z,i,j,k,contour"]
    for p in range(3000):
        lab = "A" if p < 1000 or p >= 2000 else " B "
        lines.append(f"{1000 + p},{1000},{10},0,0.6,0.8,{lab}")
    text = "\n".join(lines) + "\n"
    fast, ferr, perr = _errors_alike(text)
    assert perr is not None and "not contiguous" in perr and ":2002:" in perr
    assert ferr == perr
    fast, ferr, _ = _errors_alike("\n".join(lines[:2001]) + "\n")
    assert fast is not None and fast.labels == ["A", "B"]


def test_random_texts_fast_or_same():
    rng = random.Random(5)
    glitches = ["\x0c", "\r", "\t", " ", ",", ";", "#", "e", ".", "-", "\u00e9", "nan", "1e999", "\x1f", "0" * 25]
    for t in range(150):
        text = _csv_text(rng, rng.randint(1, 40), **FORMS[t % len(FORMS)])
        for _ in range(rng.randint(0, 3)):
            p = rng.randint(0, len(text))
            text = text[:p] + rng.choice(glitches) + text[p:]
        _errors_alike(text)


def test_large_file_takes_the_fast_path(monkeypatch):
    rng = random.Random(9)
    text = _csv_text(rng, 5000, contour=True)
    text = "\n".join(ln for ln in text.split("\n") if ln[:1] not in (" ", "\t"))   # (indented: precise)
    assert len(text) >= clcsv.FAST_MIN_CHARS and "\n# note\n" in text and "\n\n" in text
    want = clcsv.parse_cl_csv_precise(text, "big.csv")

    def refuse(*a):
        raise AssertionError("the precise parser was used")
    monkeypatch.setattr(clcsv, "parse_cl_csv_precise", refuse)
    assert_same_cl(clcsv.parse_cl_csv(text, "big.csv"), want)


# ---------------------------------------------------------------------------------------------
# Compiled inverse kinematics and evaluate: the numpy versions' numbers, bit for bit.

def _random_cl(rng: np.random.Generator, n):
    xyz = np.column_stack([rng.uniform(-200, 4700, n), rng.uniform(-200, 2700, n), rng.uniform(-300, 400, n)])
    beta = np.radians(rng.choice([0.0, 1e-4, 0.0009, 0.5, 10.0, 45.0, 90.0, 134.0, 136.0, 179.0], n)
                      * rng.choice([1.0, 1.0, 0.5], n))
    az = rng.uniform(-np.pi, np.pi, n)
    az[rng.random(n) < 0.15] = 0.0
    az[rng.random(n) < 0.05] = np.pi
    axis = np.column_stack([np.sin(beta) * np.cos(az), np.sin(beta) * np.sin(az), np.cos(beta)])
    axis[rng.random(n) < 0.1] = (0.0, 0.0, 1.0)
    group = np.cumsum(rng.random(n) < 0.1) - (rng.random(n) < 0.05) * 1000
    return xyz, axis, group


LIMITS = [((0, 4500), (0, 2500), (0, 1000), (-135, 135), (-360, 360)),
          ((-math.inf, math.inf),) * 3 + ((-135, 135), (-360, 360)),
          ((-math.inf, math.inf),) * 3 + ((-179, 179), (-720, 720)),
          ((0, 4500), (-math.inf, math.inf), (-math.inf, math.inf), (-90, 90), (-200, 100)),
          ((-math.inf, math.inf),) * 3 + ((10, 135), (-360, 360)),
          ((-1e9, 1e9),) * 3 + ((-135, 135), (0, 0))]


def test_compiled_inverse_is_the_numpy_inverse():
    rng = np.random.default_rng(17)
    same = errors = 0
    for t in range(600):
        xyz, axis, group = _random_cl(rng, int(rng.integers(1, 30)))
        lim = LIMITS[t % len(LIMITS)]
        args = (xyz, axis, group, 300.0, 800.0, lim[0], lim[1], lim[2], tuple(np.radians(lim[3])),
                tuple(np.radians(lim[4])), math.radians(0.001))
        try:
            want, werr = _inverse_numpy(*args), None
        except PointError as exc:
            want, werr = None, (exc.index, exc.message)
        try:
            got, gerr = inverse(*args), None
        except PointError as exc:
            got, gerr = None, (exc.index, exc.message)
        assert gerr == werr
        if werr is not None:
            errors += 1
            continue
        same += 1
        for f in ("offsets", "b", "c", "x", "y", "z", "singular"):
            a, b = getattr(want, f), getattr(got, f)
            assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8)), (t, f)
    assert same > 100 and errors > 50


@pytest.mark.parametrize("mode", MODES)
def test_compiled_evaluate_is_the_numpy_evaluate(mode):
    rng = np.random.default_rng(23)
    dyn = Dynamics(*ESAMO)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        kind = (rng.random(n) < 0.2).astype(np.int8)
        d2 = rng.choice([0.0, 1e-6, 1e-3, 0.1], n) * rng.random(n)
        B = np.cumsum(rng.normal(0, 0.3, n) * (rng.random(n) < 0.7))
        C = np.cumsum(rng.normal(0, 1.0, n) * (rng.random(n) < 0.7))
        feed = np.where(kind == CUT, 0.3, 1.0)
        extra = rng.random(n) * (kind == RAPID)
        want = evaluate_numpy(kind, d2, feed, extra, B, C, dyn, mode)
        got = evaluate(kind, d2, feed, extra, B, C, dyn, mode)
        for f in ("energy", "friction", "kinetic", "time", "wb", "wc", "db", "dc", "rapid", "rapid_energy",
                  "feasible"):
            a, b = getattr(want, f), getattr(got, f)
            assert a.dtype == b.dtype and np.array_equal(a.view(np.uint8), b.view(np.uint8)), f


def test_compiled_step_lengths_are_numpy_s():
    from laserpose.core.program import _step_d2
    rng = np.random.default_rng(29)
    for n in (1, 2, 3, 1000):
        xyz = rng.uniform(-5000, 5000, (n, 3)) * rng.choice([1.0, 1e-6, 1e3], (n, 1))
        delta = np.zeros_like(xyz)
        delta[1:] = np.diff(xyz, axis=0)
        want = np.sum((delta / 1000.0) ** 2, axis=1)
        want[0] = 0.0
        assert np.array_equal(want.view(np.uint8), _step_d2(xyz).view(np.uint8))
