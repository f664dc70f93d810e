"""``laserpose compile``: compile every kernel a run uses into numba's cache, ahead of the first run.

A fresh install (a container image, a CI job) compiles laserpose's kernels at its first large run
(a cold numba cache). ``laserpose compile`` does it ahead of time: it runs the whole pipeline
compiled on the demo loop (:mod:`laserpose.core.demo`) in every mode that reaches other kernels
(both methods, every kinetic mode, both output modes, swings allowed or not, every dialect, the
summary's measured deviations, a program verified from its file), in two processes at once, one a part:

* ``core``: read the CL CSV, choose the poses, linearise, write the programs (kernels of
  ``core``, ``io`` and ``nc.post``);
* ``nc``: read and verify programs (``nc.lexer``, ``nc.parser``, ``nc.replay``, ``nc.matching``),
  on programs written first by the same pipeline run as plain Python (no compile).

The kernels go where numba caches them (:mod:`laserpose.core.jit`): later runs load them.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from laserpose.io.files import journal

PARTS = ("core", "nc")


def _configurations():
    """(machine changes, optimize keywords) of the warm-up runs."""
    yield {}, {}
    yield {}, {"method": "local", "output": "tcp", "dialect": "iso", "block_numbers": True}
    yield {"allow_swings": True}, {"dialect": "sinumerik", "measure": True}
    yield {"allow_swings": True}, {"method": "local", "output": "tcp", "rapid": "g0"}
    yield {}, {"kinetic": "positive"}        # one global kernel per kinetic mode
    yield {}, {"kinetic": "signed"}


def _programs(folder: str, configs=None) -> list[tuple[str, dict, dict]]:
    """Write the demo CL file and its programs of every configuration (default
    :func:`_configurations`) into ``folder``; returns (program path, machine changes, keywords)."""
    import laserpose.api as laserpose   # (the API by module: the package root is above the CLI's layer)
    from laserpose.core.demo import demo_csv_text
    cl_path = os.path.join(folder, "loop.csv")
    with open(cl_path, "w") as f:
        f.write(demo_csv_text())
    pole_path = os.path.join(folder, "pole.csv")
    with open(pole_path, "w") as f:
        f.write(_POLE_CSV)
    out = []
    for k, (mkw, okw) in enumerate(_configurations() if configs is None else configs):
        machine = laserpose.load_machine(**mkw)
        if k == 0:   # the singular points' kernels (a vertical tool axis), which the loop has none of
            laserpose.optimize(laserpose.read_cl(pole_path, machine), machine).nc_unchecked()
        cl = laserpose.read_cl(cl_path, machine)
        run = laserpose.optimize(cl, machine, **okw)
        path = os.path.join(folder, f"p{k}.nc")
        with open(path, "wb") as f:   # not verified here: verifying is the nc part's
            f.write(run.nc_unchecked())
        run.axes_csv()
        run.totals   # (not the summary: its controller block verifies and plans, the nc part's work)
        out.append((path, mkw, okw))
    return out


#: A short CL path whose middle point has the vertical tool axis (SPEC eq 4's singular point), the
#: others the same tilted one.
_POLE_CSV = "x,y,z,i,j,k\n0,0,0,0.2,0,0.9797958971132712\n5,0,0,0,0,1\n10,0,0,0.2,0,0.9797958971132712\n"


_CHILD = "import json, sys; from laserpose.cli.warm import {0}; {0}(sys.argv[1], sys.argv[2], json.loads(sys.argv[3]))"


def warm(part: str, folder: str, configs=None) -> None:
    """Compile the kernels of ``part`` (one of :data:`PARTS`) in this process, on the
    configurations ``configs`` (a list of (machine changes, optimize keywords); default
    :func:`_configurations`)."""
    if part not in PARTS:
        raise ValueError(f"laserpose compile: no part {part!r} (one of {', '.join(PARTS)})")
    import laserpose.api as laserpose
    configs = list(_configurations()) if configs is None else configs
    if part == "core":
        _programs(folder, configs)
        return
    # the programs, written as plain Python in a child (nothing compiled there)
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    subprocess.run([sys.executable, "-c", "import json, sys; from laserpose.cli.warm import _programs; "
                    "_programs(sys.argv[1], json.loads(sys.argv[2]))", folder, json.dumps(configs)],
                   env=env, check=True, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    cl_path = os.path.join(folder, "loop.csv")
    for k, (mkw, okw) in enumerate(configs):
        path = os.path.join(folder, f"p{k}.nc")
        machine = laserpose.load_machine(**mkw)
        cl = laserpose.read_cl(cl_path, machine)
        # (its report is not looked at: the program is unchecked, without the exact stops that
        # optimize's final program has where the blended motion would leave the cut, SPEC 11, so
        # with swings allowed the planner's check of it fails; the kernels ran all the same)
        laserpose.verify(path, cl, machine, output=okw.get("output"), dialect=okw.get("dialect"))
        # the controller block of optimize's summary: the plan without the path too (SPEC 11)
        laserpose.estimate(path, machine, output=okw.get("output"), dialect=okw.get("dialect") or "auto",
                           kinetic=okw.get("kinetic", "absolute"))


def _spawn(part: str, folder: str, configs, **popen) -> subprocess.Popen:
    """A child process that runs :func:`warm` (its own session: ending it ends its own child)."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_DISABLE_JIT"}
    p = subprocess.Popen([sys.executable, "-c", _CHILD.format("warm"), part, folder, json.dumps(configs)],
                         env=env, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True,
                         **popen)
    journal(b"G", p.pid)   # (its own session: the watching parent ends it with this run)
    return p


def _end(p: subprocess.Popen) -> None:
    """End a child of :func:`_spawn` and what it started, if it still runs."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except OSError:
            p.terminate()
    p.wait()
    journal(b"g", p.pid)


def _wait(p: subprocess.Popen) -> None:
    """Wait for ``p``, stopping at a signal the CLI noted (:func:`laserpose.io.files.checkpoint`)."""
    from laserpose.io.files import checkpoint
    while True:
        try:
            p.wait(timeout=0.25)
            return
        except subprocess.TimeoutExpired:
            checkpoint()


def run_compile(parts=PARTS, stream=None) -> int:
    """Compile every part, each in a process of its own, all at once; returns the exit code."""
    stream = sys.stderr if stream is None else stream
    t0 = time.perf_counter()
    configs = list(_configurations())
    with tempfile.TemporaryDirectory(prefix="laserpose-compile-") as tmp:
        journal(b"X", tmp)
        procs = []
        try:
            for part in parts:
                folder = os.path.join(tmp, part)
                os.makedirs(folder)
                procs.append((part, _spawn(part, folder, configs, stderr=subprocess.PIPE)))
            bad = 0
            for part, p in procs:
                _wait(p)
                if p.returncode != 0:
                    bad = p.returncode
                    err = p.stderr.read().decode(errors="replace")
                    stream.write(f"laserpose: compile: part {part} failed (exit {p.returncode}):\n{err[-2000:]}\n")
        finally:
            for _, p in procs:
                _end(p)
                p.stderr.close()
    if bad:
        return 1
    stream.write(f"laserpose: compiled the kernels into numba's cache in {time.perf_counter() - t0:.1f} s\n")
    return 0


def _cold(kernel) -> bool:
    """Whether numba's cache holds nothing for ``kernel`` (a dispatcher), as after an install."""
    cache = getattr(getattr(kernel, "_cache", None), "_cache_file", None)
    if cache is None:
        return False
    try:
        return not cache._load_index()
    except Exception:   # (a private API: where it differs, no helper)
        return False


class NCHelper:
    """For a compiled ``optimize`` on a cold cache: a process that compiles the verifier's and the
    planner model's kernels (:data:`PARTS` ``nc``, on the demo loop written as this run will write
    its program) while this one compiles the rest, both cores at once. :meth:`join` waits for it
    before the program is verified and planned (those kernels are then loaded from the cache);
    leaving the ``with`` block ends it if it still runs (a failed or stopped run)."""

    def __init__(self):
        self.proc = None
        self.folder = None

    def start(self, machine, args) -> None:
        """Start it for ``args`` (optimize's) on ``machine``, unless the kernels run as plain Python
        or the cache holds the verifier's already."""
        from laserpose.core import jit
        if jit.INTERPRETED or os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
            return
        from laserpose.nc.replay import _replay_kernel
        if not _cold(_replay_kernel):
            return
        okw = {"method": args.method, "kinetic": args.kinetic, "output": args.output or machine.nc.output,
               "dialect": args.dialect or machine.nc.dialect, "rapid": args.rapid,
               "block_numbers": bool(args.block_numbers)}
        from laserpose.cli.progress import compile_split
        self.folder = tempfile.mkdtemp(prefix="laserpose-compile-")
        journal(b"X", self.folder)
        self.proc = _spawn("nc", self.folder, [({"allow_swings": bool(machine.cut.allow_swings)}, okw)],
                           stderr=subprocess.DEVNULL)
        compile_split(True)

    def join(self) -> None:
        """Wait for it (nothing if none was started) and clean up after it."""
        if self.proc is not None:
            try:
                _wait(self.proc)
            finally:
                self._clean()

    def _clean(self) -> None:
        from laserpose.cli.progress import compile_split
        compile_split(False)
        _end(self.proc)
        self.proc = None
        shutil.rmtree(self.folder, ignore_errors=True)
        journal(b"x", self.folder)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc is not None:
            self._clean()
        return False


def compile_into_build() -> int:
    """``python -m laserpose.cli.warm --into-build``, the wheel build's step (``setup.py``): compile
    every kernel into numba's in-tree cache of this copy of the package (``__pycache__`` beside
    each module) and record what they were compiled with (:data:`laserpose.core.jit.SHIPPED`);
    returns the exit code."""
    from laserpose.core import jit
    code = run_compile()
    if code == 0:
        with open(jit.shipped_path(), "w") as f:
            json.dump(jit.kernel_versions(), f, sort_keys=True)
            f.write("\n")
    return code


if __name__ == "__main__":
    if sys.argv[1:] != ["--into-build"]:
        sys.exit("usage: python -m laserpose.cli.warm --into-build   (the wheel build's step; else: laserpose compile)")
    for k in [k for k in os.environ if k.startswith("NUMBA_")]:
        sys.exit(f"laserpose.cli.warm --into-build: {k} is set; the kernels must go to numba's in-tree cache")
    sys.exit(compile_into_build())
