"""Checks of what laserpose writes, run before a file is moved into place."""

from __future__ import annotations

from laserpose.errors import VerifyError


def check_written_program(data, res, out_path: str, dialect: str, output: str = "joint",
                          tip_tol: float | None = None, axis_tol: float | None = None):
    """Parse the program text and replay forward kinematics against the CL data.

    Parameters
    ----------
    data : bytes or ndarray of uint8
        The program as it will be written (UTF-8); parsed as it is, without a
        copy.
    res : laserpose.core.program.Result
        The optimisation result: CL data and machine.
    out_path : str
        Where the program goes, for messages.
    dialect : str
        The program's dialect (``linuxcnc``, ``iso``, ``sinumerik``).
    output, tip_tol, axis_tol
        The program's mode and the tolerances it was linearised to (SPEC 9): every laser-on
        block is checked between its ends too.

    Returns
    -------
    NCProgram
        The parsed program (the planner model reads it, SPEC 11).

    Raises
    ------
    VerifyError
        If the program does not reproduce the CL points within the verifier's
        default tolerances (an internal fault: nothing is written).
    """
    from laserpose.nc.parser import parse_nc, tcp_lines
    from laserpose.nc.verify import verify_program
    m = res.machine
    prog = parse_nc(data, out_path, dialect=dialect, laser_on=m.nc.laser_on,
                    laser_off=m.nc.laser_off, tcp_lines=tcp_lines(m.nc))
    rep = verify_program(prog, res.cl, m, tol_deg=0.001, output=output,
                         tip_tol=tip_tol, axis_tol=axis_tol)
    if not rep.ok:
        raise VerifyError(f"{out_path}: the written program fails verification: " + "; ".join(rep.problems[:3]))
    return prog

