"""Errors that reach the user as one clear line (SPEC section 7)."""

from __future__ import annotations


class InputError(Exception):
    """Bad input or usage: the CLI prints ``str(err)`` and exits 2.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str, optional
        The file concerned.
    line : int, optional
        1-based line number in that file.
    column : int, optional
        1-based column (field number) on that line.
    key : str, optional
        The key concerned (machine files).
    """

    exit_code = 2

    def __init__(self, message: str, path: str | None = None, line: int | None = None,
                 column: int | None = None, key: str | None = None):
        super().__init__(message)
        self.message = message
        self.path = path
        self.line = line
        self.column = column
        self.key = key

    def __str__(self) -> str:
        where = ""
        if self.path is not None:
            where = str(self.path)
            if self.line is not None:
                where += f":{self.line}"
                if self.column is not None:
                    where += f":{self.column}"
            where += ": "
        key = f"key '{self.key}': " if self.key else ""
        return f"{where}{key}{self.message}"


class VerifyError(Exception):
    """A program that ``verify`` finds out of tolerance (exit 3)."""

    exit_code = 3


class PointError(Exception):
    """Raised by the core for one point (index into the arrays it was given).

    The edges turn it into an :class:`InputError` naming the file and line.
    """

    def __init__(self, index: int, message: str):
        super().__init__(message)
        self.index = int(index)
        self.message = message


class InfeasibleError(Exception):
    """No feasible candidate sequence reaches node ``index`` (SPEC 3).

    ``index`` is the first node that no feasible sequence reaches; the core's
    caller names the contour and the CL line of node ``index - 1``.
    """

    def __init__(self, index: int, method: str):
        super().__init__(f"{method}: no feasible candidate sequence reaches node {index}")
        self.index = int(index)
        self.method = method
