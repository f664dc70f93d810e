"""File helpers at the edge: reading with clear errors, outputs that appear all together or not at all.

Outputs never harm what they replace: only regular files are replaced (never a device or FIFO:
renaming onto ``/dev/null`` would replace it), a symbolic link's target is replaced (the link
stays), a replaced file keeps its mode, a read-only file is refused, and a batch of outputs is
committed all together or not at all, also when a rename fails. Signals are only noted (by
:mod:`laserpose.cli.signals`); :func:`checkpoint` turns a noted signal into :class:`Interrupted`
where the CLI can stop safely.
"""

from __future__ import annotations

import os
import re
import secrets
import stat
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


_journal_fd = -1


def set_journal(fd: int) -> None:
    """Tell the watching parent process (:mod:`laserpose.cli.supervise`) on file descriptor ``fd``
    what this run creates, from now on; ``-1``: no journal (library use, the default)."""
    global _journal_fd
    _journal_fd = fd


def journal(kind: bytes, what="") -> None:
    """One record for the watching parent, if there is one: ``T`` a temporary file (before it is
    made), ``D`` / ``d`` a folder made for outputs (before it is made) / not made after all, ``X`` /
    ``x`` a work folder to remove with its content / removed, ``G`` / ``g`` a process group started
    / ended, ``C`` / ``E`` / ``R`` the commit's start / end / undoing, ``Q`` the run has said that
    a signal interrupted it, ``Z`` the run ends by itself with this exit code."""
    if _journal_fd < 0:
        return
    try:
        os.write(_journal_fd, kind + os.fsencode(str(what)) + b"\0")
    except OSError:
        pass


_KINDS = ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
          (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def output_target(path: str) -> str:
    """The file an output path names: symbolic links followed (a link's target is replaced)."""
    return os.path.realpath(path)


def check_output_path(path: str, inputs: list[str], option: str | None = None) -> None:
    """Refuse an output path that laserpose must not or cannot replace (docs/errors.md).

    Refused: an empty path, a path ending in a slash, a missing folder, a directory, anything
    but a regular file (device, FIFO, socket: renaming onto ``/dev/null`` would replace it), a
    file without write permission, a symbolic link loop, and any input file (by identity, so
    other spellings, symbolic and hard links count). A symbolic link is followed: its target is
    the output.
    """
    if path == "":
        raise InputError(f"{option or 'output'}: empty path (leave the option out to skip this output)")
    if path.endswith(("/", os.sep)):
        raise InputError("output path ends with '/': it names a folder, not a file", path=path)
    try:
        followed = os.stat(path)
    except FileNotFoundError:
        followed = None
    except OSError as exc:   # ELOOP, ENOTDIR (a file used as a folder in the path), ...
        raise InputError(f"cannot use the output path: {exc.strerror}", path=path) from None
    if followed is not None and not (stat.S_ISREG(followed.st_mode) or stat.S_ISDIR(followed.st_mode)):
        # (before the link is resolved: /dev/stdout into a pipe is a link to "pipe:[N]", no path)
        _refuse_kind(followed, path)
    target = output_target(path)
    if not os.path.isdir(os.path.dirname(target)):
        raise InputError("output folder does not exist", path=path)
    st = _lstat(target)
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise InputError("output path is a directory", path=path)
        if not stat.S_ISREG(st.st_mode):
            _refuse_kind(st, path)
        if not os.access(target, os.W_OK):
            raise InputError("no permission to write the output (the file is read-only)", path=path)
    for inp in inputs:
        try:
            if st is not None and os.path.samefile(target, inp):
                raise InputError("output would overwrite the input file", path=path)
        except OSError:
            pass


def _refuse_kind(st, path: str) -> None:
    kind = next((k for test, k in _KINDS if test(st.st_mode)), "not a regular file")
    raise InputError(f"output is {kind}, not a regular file: laserpose replaces regular files "
                     "only (leave the option out to skip this output)", path=path)


def _lstat(path: str):
    try:
        return os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise InputError(f"cannot use the output path: {exc.strerror}", path=path) from None


def _temp_name(folder: str, suffix: str = "tmp") -> str:
    return os.path.join(folder, f".laserpose-{secrets.token_hex(6)}.{suffix}")


class AtomicOutputs:
    """Collects outputs and moves them into place together, only when all are complete.

    Each output is written to a temporary file beside the file it replaces (a symbolic link's
    target), with that file's mode (a new file: 0666 less the umask), on a thread of its own
    (file writes release the GIL). :meth:`commit` waits for every write, checks every destination
    again, then renames them one after the other; if a rename fails, the ones already done are
    undone (each replaced file was kept as a hard link, renamed back), so the outputs appear all
    together or not at all. :meth:`discard` removes what is left: temporary files, and folders
    that :meth:`folder` created.
    """

    def __init__(self):
        self._pending: list[tuple[str, str, str]] = []   # (temporary, target, path as given)
        self._writers: list[threading.Thread] = []
        self._errors: list[tuple[int, InputError]] = []   # (rank of the write, its error)
        self._started = 0
        self._made: list[str] = []     # folders created for this batch, parents first
        self._lock = threading.Lock()

    def folder(self, path: str) -> str:
        """Make sure folder ``path`` exists; the levels made here are removed again on discard."""
        missing = []
        p = os.path.abspath(path)
        while not os.path.isdir(p):
            missing.append(p)
            p = os.path.dirname(p)
        for d in reversed(missing):
            journal(b"D", d)
            try:
                os.mkdir(d)
            except FileExistsError:
                journal(b"d", d)
                if not os.path.isdir(d):
                    raise InputError("output path exists and is not a folder", path=path) from None
                continue
            except OSError as exc:
                journal(b"d", d)
                raise InputError(f"cannot create the output folder: {exc.strerror}", path=path) from None
            self._made.append(d)
        return path

    def write(self, path: str, data, rank: int | None = None) -> str:
        """Start writing ``data`` to a temporary file for ``path``; returns the temporary path.

        ``data`` is bytes, or a function ``fill(temporary_path)`` that writes the (created, empty)
        file itself on the writer's thread: a writer that streams, such as polars' ``write_csv``,
        then never holds the whole text in memory. A write that fails (an ``OSError``) raises
        :class:`InputError` at ``commit``; a signal noted before raises
        :class:`Interrupted` (each output is a checkpoint). Where several writes fail, the error
        is that of the lowest ``rank`` (default: the order of the calls).
        """
        checkpoint()
        target = output_target(path)
        folder = os.path.dirname(target)
        st = _lstat(target)
        # The name is recorded before the file exists, so that a signal in between leaves nothing;
        # mode 0o666 lets the umask decide for a new file.
        while True:
            tmp = _temp_name(folder)
            self._pending.append((tmp, target, path))
            journal(b"T", tmp)
            try:
                fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                break
            except FileExistsError:
                self._pending.pop()
            except OSError as exc:
                self._pending.pop()
                raise InputError(f"cannot write the output: {exc.strerror}", path=path) from None
        if st is not None and stat.S_ISREG(st.st_mode):
            _keep_mode(fd, st)
        writer = threading.Thread(target=self._write_fd, args=(fd, tmp, data, path, self._started if rank is None else rank), daemon=True)
        self._started += 1
        try:
            writer.start()
        finally:
            self._writers.append(writer)
        return tmp

    def _write_fd(self, fd: int, tmp: str, data, path: str, order: int) -> None:
        try:
            if callable(data):
                os.close(fd)
                data(tmp)
            else:
                with os.fdopen(fd, "wb") as fh:
                    fh.write(data)
        except OSError as exc:
            # (polars gives no strerror: "File too large (os error 27)")
            why = exc.strerror or re.sub(r" \(os error \d+\)$", "", str(exc))
            self._errors.append((order, InputError(f"cannot write the output: {why}", path=path)))
        except BaseException as exc:   # noqa: BLE001 - a thread must not print a traceback
            # polars' streaming writer raises KeyboardInterrupt on its thread when it sees SIGINT;
            # the signal is noted for the main thread too, which stops at its next checkpoint
            why = "interrupted" if isinstance(exc, KeyboardInterrupt) else f"{type(exc).__name__}: {exc}"
            self._errors.append((order, InputError(f"cannot write the output: {why}", path=path)))

    def _wait(self) -> None:
        while self._writers:
            try:
                self._writers[0].join()
            except RuntimeError:   # never started
                pass
            self._writers.pop(0)

    def _raise_failed(self) -> None:
        # of the writes that failed, the one of the lowest rank (writes run at once: which one
        # fails first in time is chance, the message must not be)
        if self._errors:
            raise min(self._errors, key=lambda e: e[0])[1]

    def commit(self, last_check=None) -> None:
        """Wait for the writes, then move every output into place, or none.

        ``last_check`` (no arguments) runs after the writes and before the first rename: the point
        of no return (the CLI's signal checkpoint).
        """
        self._wait()
        self._raise_failed()
        if last_check is not None:
            last_check()
        for tmp, target, path in self._pending:   # every destination, before any rename
            st = _lstat(target)
            if st is not None and not stat.S_ISREG(st.st_mode):
                raise InputError("output is no longer a regular file", path=path)
        done: list[tuple[str, str | None]] = []
        journal(b"C")   # from here the watching parent lets the run finish
        try:
            for tmp, target, path in self._pending:
                backup = _hard_link_backup(target)
                try:
                    os.replace(tmp, target)
                except OSError as exc:
                    if backup is not None:
                        os.unlink(backup)
                    raise InputError(f"cannot move the output into place: {exc.strerror}", path=path) from None
                done.append((target, backup))
        except BaseException:
            for target, backup in reversed(done):   # undo: every output as it was
                try:
                    if backup is not None:
                        os.replace(backup, target)
                    else:
                        os.unlink(target)
                except OSError:
                    pass
            journal(b"R")
            raise
        journal(b"E")
        for _, backup in done:
            if backup is not None:
                try:
                    os.unlink(backup)
                except OSError:
                    pass
        self._pending.clear()
        self._made.clear()

    def discard(self) -> None:
        """Remove the temporary files and the folders made for this batch (after the writes end)."""
        self._wait()
        for tmp, _, _ in self._pending:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        self._pending.clear()
        for d in reversed(self._made):
            try:
                os.rmdir(d)
            except OSError:
                pass
        self._made.clear()


def _keep_mode(fd: int, st: os.stat_result) -> None:
    """Give a replacement the mode (and, where allowed, owner and group) of the file it replaces."""
    try:
        os.fchmod(fd, stat.S_IMODE(st.st_mode))
    except OSError:
        pass
    try:
        os.fchown(fd, st.st_uid, st.st_gid)
    except OSError:
        pass


def _hard_link_backup(target: str) -> str | None:
    """A hard link to the file about to be replaced, to undo the rename; None if there is none."""
    if not os.path.lexists(target):
        return None
    while True:
        bak = _temp_name(os.path.dirname(target), "bak")
        try:
            os.link(target, bak)
            return bak
        except FileExistsError:
            continue
        except OSError:
            return None    # no hard links here: the checks before the first rename must do


_signals: list[int] = []


def interrupted() -> bool:
    """True once a signal arrived since :func:`clear_interrupted` (see :mod:`laserpose.cli.signals`)."""
    return bool(_signals)


def interrupting_signal() -> int:
    """The first signal that arrived, or 0."""
    return _signals[0] if _signals else 0


def mark_interrupted(signum: int) -> None:
    """Record a signal: the next :func:`checkpoint` raises, no batch of outputs is committed after it."""
    _signals.append(signum)


def clear_interrupted() -> None:
    """Forget earlier signals (at the start of a CLI run)."""
    _signals.clear()


class Interrupted(KeyboardInterrupt):
    """A signal arrived: raised at a :func:`checkpoint`. ``signum`` is the signal's number."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)


def checkpoint() -> None:
    """Raise :class:`Interrupted` if a signal arrived; called where stopping is safe (between stages)."""
    if _signals:
        raise Interrupted(_signals[0])


@contextmanager
def atomic_outputs():
    """Context giving an :class:`AtomicOutputs`: all outputs are moved into place at its end,
    unless an error or a signal came first; then none is (and nothing is left behind)."""
    outs = AtomicOutputs()
    try:
        yield outs
        outs.commit(checkpoint)
    finally:
        outs.discard()
