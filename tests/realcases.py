"""Where the real CAM files are: ``../shared/real-cases`` beside the repository (SPEC 10).

Looked up in order: ``$LASERPOSE_REAL_CASES``; ``shared/real-cases`` beside the repository or beside
any folder above it (a clone may sit deeper than the project's own checkout); ``/work/shared/real-cases``
(the project's workplace). ``None`` where none exists: the tests then skip, except under ``CI=true``.
"""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def real_cases_dir() -> Path | None:
    env = os.environ.get("LASERPOSE_REAL_CASES")
    candidates = [Path(env)] if env else []
    candidates += [p / "shared" / "real-cases" for p in ROOT.parents]
    candidates.append(Path("/work/shared/real-cases"))
    for c in candidates:
        if (c / "cl").is_dir():
            return c
    return None
