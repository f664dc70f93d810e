"""The ``laserpose`` program watches its run from a parent process (laserpose.cli.supervise,
issue 23): a signal ends the run within a second even inside a long compiled kernel, a run that
dies is reported, a memory limit is named (docs/errors.md)."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from laserpose.cli.supervise import GRACE_S
from lcnc_motion import _alive   # running and not a zombie

ROOT = Path(__file__).resolve().parents[1]


def _env(**extra):
    env = dict(os.environ)
    env.pop("LASERPOSE_DEBUG", None)
    env["PYTHONPATH"] = str(ROOT / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env.update(extra)
    return env


# A stand-in for the run's longest kernels (the planner model, a path check): one compiled loop
# that holds the main thread for a minute and never reaches a checkpoint. The journal records a
# temporary file and a folder first, as an output being written does.
_STUCK = textwrap.dedent("""
    import os, sys, math
    from laserpose.cli.signals import install_signal_handlers
    from laserpose.cli.supervise import supervise
    unblock = supervise()
    install_signal_handlers()
    unblock()
    from laserpose.io.files import AtomicOutputs
    import numba
    @numba.njit
    def spin(n):
        s = 0.0
        for i in range(n):
            s += math.sin(i * 1e-3)
        return s
    spin(10)
    outs = AtomicOutputs()
    outs.folder(os.path.join(sys.argv[1], "new", "deeper"))
    outs.write(os.path.join(sys.argv[1], "new", "deeper", "o.ngc"), b"G1 X1\\n" * 1000)
    outs._wait()
    open(os.path.join(sys.argv[1], "..", "ready"), "w").close()
    {action}
""")


def _start(tmp_path, action, preexec_fn=None, **env):
    work = tmp_path / "w"
    work.mkdir()
    script = tmp_path / "run.py"
    script.write_text(_STUCK.format(action=action))
    proc = subprocess.Popen([sys.executable, str(script), str(work)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(**env), preexec_fn=preexec_fn)
    deadline = time.monotonic() + 120
    while not (tmp_path / "ready").exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline
        time.sleep(0.005)
    return proc, work


def _children(pid: int) -> list[int]:
    try:
        return [int(c) for c in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]
    except OSError:
        return []


# case: `interrupt-in-kernel`
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=["SIGINT", "SIGTERM", "SIGHUP"])
def test_a_signal_ends_a_long_kernel_within_a_second(tmp_path, sig):
    """Inside a one-minute compiled loop the run only notes the signal; the parent ends it after
    ``GRACE_S`` and removes the temporary file and the folders the run had made."""
    proc, work = _start(tmp_path, "spin(60_000_000_000)")
    assert (work / "new" / "deeper").is_dir() and len(os.listdir(work / "new" / "deeper")) == 1
    time.sleep(0.3)
    t = time.monotonic()
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    took = time.monotonic() - t
    assert proc.returncode == 128 + sig, err
    assert err.splitlines() == [f"laserpose: interrupted ({signal.Signals(sig).name}); no output written"]
    assert GRACE_S <= took < 1.0, took
    assert os.listdir(work) == []


def test_without_the_parent_the_kernel_runs_on(tmp_path):
    """The counter-check: with ``LASERPOSE_SUPERVISE=0`` the same signal waits for the loop (which
    is what the parent is for)."""
    proc, work = _start(tmp_path, "spin(60_000_000_000)", LASERPOSE_SUPERVISE="0")
    proc.send_signal(signal.SIGTERM)
    with pytest.raises(subprocess.TimeoutExpired):
        proc.communicate(timeout=2.0)
    proc.kill()
    proc.communicate()


# case: `run-crash`
def test_a_run_that_crashes_is_reported_and_cleaned_up(tmp_path):
    """A run that dies of SIGSEGV (no memory limit): one line, exit 1, nothing left."""
    proc, work = _start(tmp_path, "os.kill(os.getpid(), __import__('signal').SIGSEGV)")
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err
    assert err.splitlines() == ["laserpose: internal error: the run died of SIGSEGV; no output written"]
    assert os.listdir(work) == []


# case: `run-crash`
@pytest.mark.parametrize("limited", [False, True], ids=["no-limit", "memory-limit"])
def test_a_run_that_exits_before_it_finished_is_reported(tmp_path, limited):
    """glibc's loader ends a process that cannot allocate a new thread's memory with exit code 127
    and its own line ("cannot allocate memory for thread-local data: ABORT"), under ``ulimit -v``
    (stop 30's CI: exit 127 passed on as the program's). An exit the run did not announce is now
    reported: under a memory limit (here one far above what the run uses) exit 2 naming it, else
    exit 1; what the run had begun to write is removed."""
    proc, work = _start(tmp_path, "os._exit(127)", preexec_fn=_limited(2 ** 20) if limited else None)
    out, err = proc.communicate(timeout=30)
    if limited:
        assert proc.returncode == 2, err
        last, = err.splitlines()
        assert last.startswith("laserpose: error: the run stopped (exit code 127), under this process's "
                               "memory limit of 1,048,576 MiB"), last
        assert last.endswith("raise the limit; no output written"), last
    else:
        assert proc.returncode == 1, err
        assert err.splitlines() == ["laserpose: internal error: the run ended with exit code 127 before it "
                                    "finished; no output written"]
    assert os.listdir(work) == []


# case: `interrupt-parent-killed`
def test_the_run_dies_with_the_program(tmp_path):
    """``kill -9`` of the program (the parent) takes its run with it (PR_SET_PDEATHSIG): no run
    goes on computing, and writing outputs, after the program is gone."""
    proc, work = _start(tmp_path, "spin(60_000_000_000)")
    kids = _children(proc.pid)
    assert len(kids) == 1
    proc.kill()
    proc.communicate(timeout=30)
    deadline = time.monotonic() + 5
    while _alive(kids[0]) and time.monotonic() < deadline:
        time.sleep(0.01)
    alive = _alive(kids[0])
    assert not alive, "the run outlived the program"


@pytest.fixture(scope="module")
def mid_csv(tmp_path_factory):
    from laserpose.core.demo import demo_csv_text
    p = tmp_path_factory.mktemp("mid") / "MID.csv"
    p.write_text(demo_csv_text(20_000))
    return p


def _limited(mib):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_AS, (mib * 2 ** 20, mib * 2 ** 20))
    return set_limit


# case: `memory-limit`
@pytest.mark.parametrize("mib", [200, 300, 400, 500, 800, 1200, 1600])
def test_a_memory_limit_is_named(tmp_path, mid_csv, mib):
    """Under ``ulimit -v`` the run failed in every way (a traceback at the imports, ``NameError``
    from polars, ``internal error: MemoryError``, jemalloc's abort, exit 134). Now: either the run
    succeeds, or one error line names the limit (exit 2), with nothing left behind."""
    work = tmp_path / "w"
    work.mkdir()
    proc = subprocess.run([sys.executable, "-m", "laserpose", "optimize", str(mid_csv), "--nc", "o.ngc",
                           "--axes-csv", "a.csv"], cwd=work, capture_output=True, text=True,
                          env=_env(RUST_BACKTRACE="0"), preexec_fn=_limited(mib), timeout=600)
    err = proc.stderr
    assert "Traceback" not in err and "internal error" not in err, err
    if proc.returncode == 0:
        assert sorted(os.listdir(work)) == ["a.csv", "o.ngc"]
        return
    assert proc.returncode == 2, err
    last = err.splitlines()[-1]
    assert last.startswith("laserpose: error: ") and f"memory limit of {mib:,} MiB" in last, err
    assert last.endswith("raise the limit; no output written"), last
    assert os.listdir(work) == []


class _Panic(BaseException):
    """As pyo3's ``PanicException`` (a Rust panic in polars): a BaseException, not an Exception."""


# case: `memory-limit`
@pytest.mark.parametrize("limited", [False, True], ids=["no-limit", "memory-limit"])
def test_a_panic_of_a_library_is_one_line(monkeypatch, capsys, limited):
    """Under ``ulimit -v`` of 800 MiB polars panicked ("OS can't spawn worker thread", pyo3's
    PanicException, no Exception) in the CSV reader: a traceback and exit 1 (the final check of
    4e67975). Now one line: exit 2 naming the limit, else exit 1 ``internal error``."""
    from laserpose.cli import commands, supervise

    def panic(args):
        raise _Panic("OS can't spawn worker thread: Resource temporarily unavailable (os error 11)")
    monkeypatch.setitem(commands.COMMANDS, "optimize", panic)
    monkeypatch.setattr(supervise, "memory_limit", lambda: 800 * 2 ** 20 if limited else None)
    monkeypatch.delenv("LASERPOSE_DEBUG", raising=False)
    code = commands.run(["optimize", "x.csv"])
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    if limited:
        assert code == 2
        assert err.startswith("laserpose: error: the run failed (_Panic: OS can't spawn worker thread") and \
            "memory limit of 800 MiB" in err, err
    else:
        assert code == 1
        assert err.startswith("laserpose: internal error: _Panic: OS can't spawn worker thread"), err
