"""File helpers at the edge: reading with clear errors, atomic writes."""

from __future__ import annotations

import os
import secrets
import threading
from contextlib import contextmanager

from laserpose.errors import InputError


def read_bytes_file(path: str, what: str = "file", hint: str = "") -> bytes:
    """Read a whole file; missing files, directories and permissions give an InputError."""
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except FileNotFoundError:
        extra = f" ({hint})" if hint else ""
        raise InputError(f"{what} not found{extra}", path=path) from None
    except IsADirectoryError:
        raise InputError(f"{what} is a directory", path=path) from None
    except PermissionError:
        raise InputError(f"no permission to read the {what}", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read the {what}: {exc.strerror}", path=path) from None


def decode_utf8(data: bytes, path: str) -> str:
    """UTF-8 text (a BOM is dropped); other encodings are refused with the line."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        col = exc.start - (data.rfind(b"\n", 0, exc.start) + 1) + 1
        raise InputError(f"not UTF-8 text (byte 0x{data[exc.start]:02x}); save the file as UTF-8",
                         path=path, line=line, column=col) from None


def read_text_file(path: str, what: str = "file", hint: str = "") -> str:
    """Read a UTF-8 text file (see :func:`read_bytes_file` and :func:`decode_utf8`)."""
    return decode_utf8(read_bytes_file(path, what, hint), path)


def check_output_path(path: str, inputs: list[str]) -> None:
    """Refuse an output path whose folder is missing, or that would overwrite an input."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise InputError("output folder does not exist", path=path)
    if os.path.isdir(path):
        raise InputError("output path is a directory", path=path)
    for inp in inputs:
        try:
            if os.path.exists(path) and os.path.samefile(path, inp):
                raise InputError("output would overwrite the input file", path=path)
        except OSError:
            pass


class AtomicOutputs:
    """Collects outputs and moves them into place only when all are complete.

    Each output is written to a temporary file in its own folder, on a thread
    of its own (file writes release the GIL: a 100 MB file goes to disk while
    the next output is computed); ``commit`` waits for every write, then
    renames them all; anything else (an error, SIGINT, SIGTERM) waits for the
    writes and removes the temporary files.
    """

    def __init__(self):
        self._pending: list[tuple[str, str]] = []
        self._writers: list[threading.Thread] = []
        self._errors: list[InputError] = []

    def write(self, path: str, data: bytes) -> str:
        """Start writing ``data`` to a temporary file beside ``path``; returns the temporary path.

        A write that fails raises :class:`InputError` at the next ``write`` or at ``commit``.
        """
        self._raise_failed()
        folder = os.path.dirname(os.path.abspath(path)) or "."
        # The name is recorded before the file exists, so that a signal in between leaves nothing;
        # mode 0o666 lets the umask decide, as for any new file.
        while True:
            tmp = os.path.join(folder, f".laserpose-{secrets.token_hex(6)}.tmp")
            self._pending.append((tmp, path))
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                break
            except FileExistsError:
                self._pending.pop()
            except OSError as exc:
                self._pending.pop()
                raise InputError(f"cannot write the output: {exc.strerror}", path=path) from None
        writer = threading.Thread(target=self._write_fd, args=(fd, data, path), daemon=True)
        try:
            writer.start()
        finally:
            self._writers.append(writer)
        return tmp

    def _write_fd(self, fd: int, data: bytes, path: str) -> None:
        try:
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
        except OSError as exc:
            self._errors.append(InputError(f"cannot write the output: {exc.strerror}", path=path))

    def _wait(self) -> None:
        while self._writers:
            try:
                self._writers[0].join()
            except RuntimeError:   # a signal inside start(): it never ran, or writes a file about to go
                pass
            self._writers.pop(0)

    def _raise_failed(self) -> None:
        if self._errors:
            raise self._errors[0]

    def commit(self) -> None:
        self._wait()
        self._raise_failed()
        for tmp, path in self._pending:
            try:
                os.replace(tmp, path)
            except OSError as exc:
                raise InputError(f"cannot move the output into place: {exc.strerror}", path=path) from None
        self._pending.clear()

    def discard(self) -> None:
        # Wait for the writes still running, so that every file is closed before it is removed;
        # a second signal while waiting must not stop the removal.
        while True:
            try:
                self._wait()
                break
            except KeyboardInterrupt:
                continue
        for tmp, _ in self._pending:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        self._pending.clear()


_interrupted: list[int] = []


def interrupted() -> bool:
    """True once SIGINT or SIGTERM arrived (even where the KeyboardInterrupt was swallowed)."""
    return bool(_interrupted)


def mark_interrupted(signum: int) -> None:
    """Record a signal: no batch of outputs is committed after it (set by :mod:`laserpose.cli.signals`)."""
    _interrupted.append(signum)


def clear_interrupted() -> None:
    """Forget earlier signals (at the start of a CLI run)."""
    _interrupted.clear()


@contextmanager
def atomic_outputs():
    """Context giving an :class:`AtomicOutputs`: all outputs are moved into place at its end,
    unless an error or a signal (SIGINT, SIGTERM) came first; then none is."""
    outs = AtomicOutputs()
    try:
        yield outs
        if interrupted():
            raise KeyboardInterrupt
        outs.commit()
    finally:
        outs.discard()
