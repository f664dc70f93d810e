"""The pose equations (SPEC 2, eq 5-7) exist once, in core/kinematics.py, and are right.

Oracles: the rotation of the head (C about Z, then B about the rotated Y, SPEC 2) applied to the
tool axis +Z and to the tip's offset (0, L1, -L2) at B = C = 0, as matrices (numpy); the scalar
reference of tests/reference.py (written from the SPEC). The single copy is checked on the sources:
the distinctive products of the equations appear in core/kinematics.py and nowhere else.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import reference as ref

from laserpose.core.kinematics import axis_of, forward, pivot, pivot_of, plain, tip_of, trig

SRC = Path(__file__).resolve().parents[1] / "src" / "laserpose"
HOME = SRC / "core" / "kinematics.py"


def head_rotation(B, C):
    """Rz(C) @ Ry(B) (SPEC 2: C about Z, then B about the rotated Y)."""
    rz = np.array([[math.cos(C), -math.sin(C), 0.0], [math.sin(C), math.cos(C), 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[math.cos(B), 0.0, math.sin(B)], [0.0, 1.0, 0.0], [-math.sin(B), 0.0, math.cos(B)]])
    return rz @ ry


@pytest.fixture
def poses(rng):
    n = 300
    B = rng.uniform(-math.radians(135.0), math.radians(135.0), n)
    C = rng.uniform(-2 * math.pi, 2 * math.pi, n)
    B[:4] = (0.0, math.pi / 2, -math.pi / 2, 1e-12)       # the pole, horizontal axes, near the pole
    C[4:8] = (0.0, math.pi, -math.pi / 2, 2 * math.pi)
    xyz = rng.uniform(-2000.0, 2000.0, (n, 3))
    l1 = rng.uniform(-400.0, 400.0, n)
    l2 = rng.uniform(0.0, 1000.0, n)
    l1[:2] = 0.0
    return B, C, xyz, l1, l2


def test_helpers_are_the_rotated_head(poses):
    """Tip, axis and pivot from the helpers (compiled) against the rotation matrices."""
    B, C, xyz, l1, l2 = poses
    for b, c, p, a1, a2 in zip(B, C, xyz, l1, l2):
        R = head_rotation(b, c)
        want_axis = R @ np.array([0.0, 0.0, 1.0])
        want_off = R @ np.array([0.0, a1, -a2])          # tip - pivot
        sb, cb, sc, cc = trig(b, c)
        assert (sb, cb, sc, cc) == (math.sin(b), math.cos(b), math.sin(c), math.cos(c))
        np.testing.assert_allclose(axis_of(sb, cb, sc, cc), want_axis, rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.linalg.norm(axis_of(sb, cb, sc, cc)), 1.0, rtol=1e-15)
        np.testing.assert_allclose(tip_of(*p, sb, cb, sc, cc, a1, a2), p + want_off, rtol=0, atol=1e-9)
        np.testing.assert_allclose(pivot_of(*p, sb, cb, sc, cc, a1, a2), p - want_off, rtol=0, atol=1e-9)
        # the tip of the pivot is the point again (to rounding)
        back = tip_of(*pivot_of(*p, sb, cb, sc, cc, a1, a2), sb, cb, sc, cc, a1, a2)
        np.testing.assert_allclose(back, p, rtol=0, atol=1e-9)


def test_helpers_are_the_reference_bit_for_bit(poses):
    """The compiled helpers, their plain functions on arrays, forward and pivot give the scalar
    reference's numbers exactly (the same operations in the same order)."""
    B, C, xyz, l1, l2 = poses
    for b, c, p, a1, a2 in zip(B, C, xyz, l1, l2):
        tip, axis = ref.forward_tip_axis(*p, b, c, a1, a2)
        sb, cb, sc, cc = trig(b, c)
        assert tip_of(*p, sb, cb, sc, cc, a1, a2) == tip
        assert axis_of(sb, cb, sc, cc) == axis
        assert pivot_of(*p, sb, cb, sc, cc, a1, a2) == ref.pivot(*p, b, c, a1, a2)
    # whole arrays (one machine): the numpy functions built on the same helpers
    a1, a2 = 300.0, 800.0
    sb, cb, sc, cc = np.sin(B), np.cos(B), np.sin(C), np.cos(C)
    tip, axis = forward(xyz[:, 0], xyz[:, 1], xyz[:, 2], B, C, a1, a2)
    piv = np.column_stack(pivot(xyz, B, C, a1, a2))
    for q in range(len(B)):
        t, a = ref.forward_tip_axis(*xyz[q], B[q], C[q], a1, a2)
        assert tuple(tip[q]) == t and tuple(axis[q]) == a
        assert tuple(piv[q]) == ref.pivot(*xyz[q], B[q], C[q], a1, a2)
        assert tip_of(*xyz[q], sb[q], cb[q], sc[q], cc[q], a1, a2) == t
    np.testing.assert_array_equal(np.column_stack(plain(tip_of)(*xyz.T, sb, cb, sc, cc, a1, a2)), tip)


# The products that make eq 5-7, whitespace and the math./np. prefixes taken out: L2 sinB times
# a sine or cosine of C (the X and Y of the tip and of the pivot), L1 times sin C or cos C added or
# subtracted (their L1 terms), and the axis's sinB cosC, sinB sinC side by side (eq 6).
_SINB = r"(?:sb|sin\(\w+\))"
_TRIGC = r"(?:(?:cc|sc|ccos)\b|sin\(\w+\)|cos\(\w+\))"
EQUATION_TERMS = {
    "L2 sinB cosC / sinC": re.compile(rf"l2\*{_SINB}\*{_TRIGC}"),
    "+- L1 sinC / cosC": re.compile(rf"[-+]l1\*{_TRIGC}"),
    "sinB cosC, sinB sinC": re.compile(rf"{_SINB}\*{_TRIGC},{_SINB}\*{_TRIGC}"),
}
#: how often each is in core/kinematics.py: X and Y of tip_of and of pivot_of, axis_of
AT_HOME = {"L2 sinB cosC / sinC": 4, "+- L1 sinC / cosC": 4, "sinB cosC, sinB sinC": 1}


def _normalised(path: Path) -> str:
    text = re.sub(r"\b(?:math|np|numpy)\.", "", path.read_text("utf-8"))
    return re.sub(r"\s+", "", text)


def test_pose_equations_are_written_once():
    home = _normalised(HOME)
    for name, pat in EQUATION_TERMS.items():
        assert len(pat.findall(home)) == AT_HOME[name], f"{name}: not once in core/kinematics.py"
    found = []
    for f in sorted(SRC.rglob("*.py")):
        if f == HOME:
            continue
        text = _normalised(f)
        found += [f"{f.relative_to(SRC)}: {name}" for name, pat in EQUATION_TERMS.items() if pat.search(text)]
    assert not found, "pose equations written outside core/kinematics.py (call its tip_of, axis_of, pivot_of):\n" \
        + "\n".join(found)


def test_the_source_check_sees_a_copy(tmp_path):
    """The patterns find the copies the helpers replaced (as they were written)."""
    for line in ("X = x + l2 * sb * cc + l1 * sc",
                 "tip[b, 1] = pose[b, 1] - l2 * sb * sc + l1 * cc",
                 "j[:, 0] += l2 * np.sin(b) * np.cos(c) + l1 * np.sin(c)",
                 "o = l2 * math.sin(bb) * ccos + l1 * sc",
                 "qy = xyz[cn, 1:2] - l1 * np.cos(cpool)",
                 "ax[b, 0], ax[b, 1], ax[b, 2] = sb * cc, sb * sc, cb"):
        p = tmp_path / "copy.py"
        p.write_text(line + "\n")
        assert any(pat.search(_normalised(p)) for pat in EQUATION_TERMS.values()), line
