"""Checks of what laserpose writes, run before a file is moved into place."""

from __future__ import annotations

from laserpose.errors import VerifyError


def check_written_program(data: bytes, res, out_path: str) -> None:
    """Parse the program text and replay forward kinematics against the CL data.

    Raises
    ------
    VerifyError
        If the program does not reproduce the CL points within the verifier's
        default tolerances (an internal fault: nothing is written).
    """
    try:
        from laserpose.ncparse import parse_nc
        from laserpose.verify import verify_program
    except ImportError:  # pragma: no cover - until the verifier lands
        return
    prog = parse_nc(data.decode("utf-8"), out_path)
    rep = verify_program(prog, res.cl, res.machine)
    if not rep.ok:
        raise VerifyError(f"{out_path}: the written program fails verification: " + "; ".join(rep.problems[:3]))
