"""The command line: ``laserpose optimize | compare | demo | verify`` (:mod:`.commands`).

Importing this package changes nothing; :func:`main` (the ``laserpose`` script and
``python -m laserpose``) first turns numpy's transparent huge pages off.
"""

from __future__ import annotations

import os


def main(argv: list[str] | None = None) -> int:
    """Run the CLI on ``argv`` (default: ``sys.argv[1:]``); returns the exit code (SPEC 7)."""
    # Before numpy is imported: no transparent huge pages for numpy's big arrays. With the usual
    # kernel setting (THP "madvise", defrag "madvise") every 2 MiB fault may compact memory first,
    # which costs a large run more than 4 KiB pages do (benchmarks/README.md). A value the user has set is kept.
    os.environ.setdefault("NUMPY_MADVISE_HUGEPAGE", "0")
    from laserpose.cli.commands import main as run
    return run(argv)
