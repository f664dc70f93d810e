"""Running the CLI in the test process, for the tests that check exit codes and messages."""

from __future__ import annotations

from laserpose.cli import main


def run_main(capsys, *argv):
    """Run ``laserpose.cli.main``; returns (exit code, stdout, stderr). Usage errors exit via SystemExit."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err
