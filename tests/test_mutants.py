"""benchmarks/mutate.py's mutants apply to the sources as they are: each one's line stands once in
its file (a line moved or rewritten, as eq 5-7 were into core/kinematics.py, would stop the run at
that mutant), its change changes it, and the tests it names exist."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _mutants():
    spec = importlib.util.spec_from_file_location("laserpose_mutate", ROOT / "benchmarks" / "mutate.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.MUTANTS


def test_every_mutant_applies_once():
    mutants = _mutants()
    assert len(mutants) >= 40                              # issue 24 item 7
    assert len({m[0] for m in mutants}) == len(mutants)    # names are the table's keys
    bad = []
    for name, rel, old, new, tests in mutants:
        text = (ROOT / "src" / "laserpose" / rel).read_text("utf-8")
        if text.count(old) != 1 or old == new:
            bad.append(f"{name}: {rel} holds its line {text.count(old)} times")
        for t in tests.split():
            if not (ROOT / t.split("::")[0]).is_file():
                bad.append(f"{name}: no {t}")
    assert not bad, "\n".join(bad)
