"""The parser's block kernels (laserpose.nc.parser) against a plain-Python line-by-line reader, and
the checks they took over from whole-array passes on programs large enough for every chunk.

The reference runs the modal state line by line (``scan_line`` for the words): on each line the G
codes first (G93/G94 reset the feed to 0, as LinuxCNC), then F, then the M codes, then the axis
words (X Y Z in inches under G20); a line with an axis word is a block.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from laserpose.errors import InputError
from laserpose.nc.parser import parse_nc, scan_line

AXES = "XYZBC"


def reference(text: str, on: int = 3, off: int = 5) -> dict:
    """The blocks of a valid program of G0/G1/G80, G93/G94, G20/G21, F, M and axis words."""
    motion, fm, inch, feed, laser = -2, 94, False, np.nan, False
    ax = [np.nan] * 5
    rows, m_line, m_code = [], [], []
    lines = text.split("\n")
    end = 0
    for ln, s in enumerate(lines):
        toks, marker, _ = scan_line(s.rstrip("\r"))
        words = {}
        for letter, value, _, _ in toks:
            words.setdefault(letter, []).append(value)
        for g in words.get("G", []):
            if g in (0, 1):
                motion = int(g)
            elif g == 80:
                motion = -1
            elif g in (93, 94):
                fm, feed = int(g), 0.0
            elif g in (20, 21):
                inch = g == 20
        if "F" in words:
            feed = words["F"][0]
        for mc in words.get("M", []):
            m_line.append(ln + 1)
            m_code.append(int(mc))
            if mc == on:
                laser = True
            elif mc == off:
                laser = False
        if any(a in words for a in AXES):
            for c, a in enumerate(AXES):
                if a in words:
                    ax[c] = words[a][0] * (25.4 if inch and c < 3 else 1.0)
            rows.append((ln + 1, motion, fm, feed, list(ax), laser, marker, inch))
        if any(mc in (2, 30) for mc in words.get("M", [])):
            end = ln + 1
            break
    n = end or len(lines)
    cols = list(zip(*rows)) if rows else [[]] * 8
    return {"line": np.array(cols[0], np.int64), "motion": np.array(cols[1], np.int8),
            "feed_mode": np.array(cols[2], np.int16), "feed": np.array(cols[3], float),
            "pose": np.array(cols[4], float).reshape(-1, 5), "laser": np.array(cols[5], bool),
            "marker": np.array(cols[6], bool), "inch": np.array(cols[7], bool),
            "m_line": np.array(m_line, np.int64), "m_code": np.array(m_code, np.int64), "n_lines": n,
            "end_line": end}


def assert_same(nc, ref):
    for k, want in ref.items():
        got = getattr(nc, k)
        if isinstance(want, np.ndarray):
            assert got.dtype == want.dtype, k
            assert np.array_equal(got, want, equal_nan=want.dtype.kind == "f"), k
        else:
            assert got == want, k


_num = st.builds(lambda v, d: f"{v / 10 ** d:.{d}f}", st.integers(-99999, 99999), st.integers(0, 4))


@st.composite
def line_words(draw):
    words = []
    for g in draw(st.lists(st.sampled_from(["G0", "G1", "G80", "G93", "G94", "G20", "G21", "G90", "G17"]),
                           max_size=2)):
        words.append(g)
    for a in draw(st.lists(st.sampled_from(AXES), unique=True, max_size=5)):
        words.append(a + draw(_num))
    if draw(st.booleans()):
        words.append("F" + draw(st.sampled_from(["0", "60", "1500.5", "0.25"])))
    if draw(st.integers(0, 4)) == 0:
        words.append(draw(st.sampled_from(["M3", "M5", "M8", "M3 M8"])))
    if draw(st.integers(0, 6)) == 0:
        words.append(draw(st.sampled_from(["(retract)", "(cut)", "; approach"])))
    draw(st.randoms()).shuffle(words)
    return " ".join(words)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(line_words(), max_size=30), st.booleans())
def test_blocks_match_the_line_by_line_reference(lines, end):
    text = "\n".join(["G0 X0 Y0 Z0 B0 C0"] + lines + (["M2", "G0 X9"] if end else []))
    try:
        nc = parse_nc(text, "p.ngc")
    except InputError:   # two G codes of one group, G1 without feed, ...: the reference reads valid text
        return
    assert_same(nc, reference(text))


def _big_program(n: int, seed: int) -> list[str]:
    """A laserpose-style program of ``n`` G93 blocks, every axis on every line (a few lines
    without some), with M codes and comments between."""
    rng = np.random.default_rng(seed)
    lines = ["G17 G40 G49 G80 G90 G94 G21", "G0 X1 Y2 Z3 B4 C5", "G93", "M3"]
    v = rng.uniform(-500, 500, (n, 5))
    for k in range(n):
        skip = rng.integers(0, 5) if k % 97 == 3 else -1
        words = [f"{a}{v[k, c]:.4f}" for c, a in enumerate(AXES) if c != skip]
        lines.append("G1 " + " ".join(words) + f" F{1000 + k % 7}.5")
        if k % 5000 == 17:
            lines.append(rng.choice(["M5", "M3", "(retract)", "G94", "G93"]))
    return lines + ["M5", "G94", "M2"]


def test_large_program_matches_the_reference():
    """Every chunk of the tokenizer and of the block kernels (CHUNKS of each) against the reference."""
    lines = _big_program(40_000, 1)
    text = "\n".join(lines) + "\n"
    ref = reference(text)
    for data in (text, text.encode(), np.frombuffer(text.encode(), np.uint8)):
        assert_same(parse_nc(data, "big.ngc"), ref)


@pytest.mark.parametrize("where", [0.001, 0.13, 0.37, 0.5, 0.74, 0.999])
@pytest.mark.parametrize("letter", list("XYZBCF"))
def test_repeated_word_found_in_any_chunk(letter, where):
    """Two words of one letter on a line deep in a large program (found by the pose and block
    passes, chunk by chunk): the error names that line and the second word."""
    lines = _big_program(20_000, 2)
    k = 4 + int(where * (len(lines) - 8))
    while not (lines[k].startswith("G1 ") and f" {letter}" in lines[k]):
        k += 1
    lines[k] = lines[k] + f" {letter}7.25"
    with pytest.raises(InputError) as exc:
        parse_nc("\n".join(lines) + "\n", "r.ngc")
    col = len(lines[k]) - len(f"{letter}7.25") + 1
    assert str(exc.value) == f"r.ngc:{k + 1}:{col}: more than one {letter} word in one block"


def test_repeated_f_after_the_last_block():
    """F words after the last block are read by no block; their repeat is still an error."""
    text = "G0 X1 Y2 Z3 B4 C5\nG1 X2 F100\nM5\nF1 F2\nM2\n"
    with pytest.raises(InputError, match=r"r.ngc:4:4: more than one F word in one block"):
        parse_nc(text, "r.ngc")


def test_repeat_wins_over_a_later_check_at_the_same_word():
    """'X1 X1' with no motion mode: both errors point at the first X; the repeat is checked first."""
    with pytest.raises(InputError, match=r"^r.ngc:2:1: more than one X word in one block$"):
        parse_nc("G21\nX1 X1 F0\n", "r.ngc")


def test_non_ascii_bytes_anywhere_are_decoded():
    """A non-ASCII comment deep in a large program (bytes or a uint8 buffer): its line's message
    counts characters; bytes that are no UTF-8 raise UnicodeDecodeError, as a decode of the whole
    text does, wherever they stand (also after the program end)."""
    lines = _big_program(20_000, 3)
    k = len(lines) // 2
    lines[k] = "(Ä ö) " + lines[k] + " A1"
    raw = ("\n".join(lines) + "\n").encode()
    for data in (raw, np.frombuffer(raw, np.uint8)):
        with pytest.raises(InputError, match=rf"^b.ngc:{k + 1}:{len(lines[k]) - 1}: A word A1: the machine has no A axis"):
            parse_nc(data, "b.ngc")
    good = "\n".join(_big_program(20_000, 3)) + "\n"
    for bad in (good.replace("M2\n", "M2\n(\xff)\n"), good[:len(good) // 3] + "(\x80)\n" + good[len(good) // 3:]):
        raw = bad.encode("latin-1")
        for data in (raw, np.frombuffer(raw, np.uint8)):
            with pytest.raises(UnicodeDecodeError):
                parse_nc(data, "b.ngc")


def test_the_programs_own_buffer_reads_as_bytes_do_one_compiled_tokenizer():
    """The uint8 buffer that ``optimize`` writes and checks is read as the file's bytes are, read
    only: numba compiles (and caches) the tokenizer for one array type, not a second time for a
    writable buffer (a first run in a child under RLIMIT_FSIZE failed writing that second cache
    file)."""
    from laserpose.nc import parser
    text = b"G21 G90 G94\nG1 X1 Y2 Z3 B4 C5 F100\nX2\nM2\n"
    buf = np.frombuffer(text, dtype=np.uint8).copy()
    assert buf.flags.writeable
    a = parse_nc(text, "a.ngc")
    b = parse_nc(buf, "a.ngc")
    assert buf.flags.writeable            # the caller's array is left as it was
    assert np.array_equal(a.pose, b.pose) and np.array_equal(a.line, b.line)
    kernel = parser._lex_kernel
    if hasattr(kernel, "signatures"):     # compiled (not NUMBA_DISABLE_JIT)
        assert kernel.signatures and all(not sig[0].mutable for sig in kernel.signatures), kernel.signatures
