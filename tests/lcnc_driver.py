"""Headless LinuxCNC "display" for tests/lcnc_motion.py (runs under /usr/bin/python3).

The ``linuxcnc`` script starts this as the ``[DISPLAY]`` program once task,
motion and HAL are up, and shuts everything down when it exits.  It brings the
machine on, homes every joint at once (``HOME_SEARCH_VEL = 0``), then runs each
program in turn: its MDI commands (the controller's modal settings), open, start ``halsampler`` (one sample per servo cycle),
``AUTO_RUN``, wait until the interpreter is idle and motion has stopped, stop
sampling.  Everything the error channel says is recorded per program.  Needs
only the ``linuxcnc`` module (no numpy): the samples are analysed by the test.

Environment: ``LP_LCNC_RUNDIR`` (the run folder: ``programs.json`` in,
``samples-<n>.txt`` and ``driver.json`` out; each program comes with the MDI
commands to run before it), ``LP_LCNC_TIMEOUT`` (seconds per
program run).
"""

import json
import os
import signal
import subprocess
import sys
import time

import linuxcnc

RUNDIR = os.environ["LP_LCNC_RUNDIR"]
TIMEOUT = float(os.environ.get("LP_LCNC_TIMEOUT", "60"))

result = {"programs": [], "errors": [], "stage": "start"}


class Stopped(Exception):
    pass


def halcmd(*args):
    r = subprocess.run(["halcmd"] + list(args), capture_output=True, text=True, timeout=20, check=False)
    if r.returncode != 0:
        raise RuntimeError("halcmd {}: {}".format(" ".join(args), r.stderr.strip()))
    return r.stdout.strip()


def main():
    with open(os.path.join(RUNDIR, "driver.pid"), "w") as f:
        f.write(str(os.getpid()))
    with open(os.path.join(RUNDIR, "programs.json")) as f:
        programs = json.load(f)
    s = linuxcnc.stat()
    c = linuxcnc.command()
    e = linuxcnc.error_channel()
    sink = result["errors"]          # where error-channel messages go now

    def drain(messages=None):
        while True:
            m = e.poll()
            if not m:
                return
            kind, text = m
            if kind in (linuxcnc.NML_ERROR, linuxcnc.OPERATOR_ERROR):
                sink.append(text)
            elif messages is not None:
                messages.append(text)

    def wait_for(pred, timeout, what):
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            s.poll()
            drain()
            if pred():
                return
            time.sleep(0.01)
        raise RuntimeError(f"timeout ({timeout:.0f} s) waiting for {what}")

    wait_for(lambda: True, 1, "stat")
    njoints = s.joints
    result["stage"] = "machine on"
    c.state(linuxcnc.STATE_ESTOP_RESET)
    c.wait_complete(5)
    c.state(linuxcnc.STATE_ON)
    c.wait_complete(5)
    wait_for(lambda: s.task_state == linuxcnc.STATE_ON, 5, "machine on")
    result["stage"] = "homing"
    c.mode(linuxcnc.MODE_MANUAL)
    c.wait_complete(5)
    c.home(-1)
    c.wait_complete(5)
    wait_for(lambda: all(s.homed[j] for j in range(njoints)), 10, "all joints homed")

    for n, (program, mdi) in enumerate(programs):
        run = {"program": program, "errors": [], "messages": [], "finished": False}
        result["programs"].append(run)
        result["stage"] = f"program {n}"
        sink = run["errors"]
        drain(run["messages"])
        # the controller's modal state before the program (motion keeps a
        # G64 P of the program before otherwise)
        c.mode(linuxcnc.MODE_MDI)
        c.wait_complete(5)
        for cmd in mdi:
            c.mdi(cmd)
            c.wait_complete(10)
            wait_for(lambda: s.interp_state == linuxcnc.INTERP_IDLE, 10, "MDI " + cmd)
        c.mode(linuxcnc.MODE_AUTO)
        c.wait_complete(5)
        wait_for(lambda: s.task_mode == linuxcnc.MODE_AUTO, 5, "auto mode")
        c.program_open(program)
        c.wait_complete(10)
        drain(run["messages"])
        if run["errors"]:
            continue
        path = os.path.join(RUNDIR, f"samples-{n}.txt")
        with open(path, "w") as out:
            sampler = subprocess.Popen(["halsampler", "-t", "-c", "0"], stdout=out,
                                       stderr=subprocess.PIPE, text=True)
            try:
                time.sleep(0.2)                 # halsampler is reading the FIFO
                halcmd("sets", "lp-sample", "1")
                time.sleep(0.02)
                t0 = time.monotonic()
                c.auto(linuxcnc.AUTO_RUN, 0)
                started = False
                while True:
                    s.poll()
                    drain(run["messages"])
                    if s.interp_state != linuxcnc.INTERP_IDLE:
                        started = True
                    elif started or run["errors"]:
                        break
                    now = time.monotonic()
                    if not started and now - t0 > 30:     # a busy machine
                        raise RuntimeError(f"program {n} did not start within 30 s")
                    if s.task_state != linuxcnc.STATE_ON:
                        raise RuntimeError(f"machine left STATE_ON during program {n}")
                    if now - t0 > TIMEOUT:
                        c.abort()
                        c.wait_complete(5)
                        run["errors"].append(f"driver: program run timed out after {TIMEOUT:.0f} s")
                        break
                    time.sleep(0.002)
                run["wall_run_s"] = time.monotonic() - t0
                if run["errors"]:
                    c.abort()               # a soft-limit error may leave motion queued
                    c.wait_complete(5)
                wait_for(lambda: s.queue == 0 and s.inpos, 10, "motion to stop")
                run["finished"] = started and not run["errors"]
                time.sleep(0.02)            # a few still samples after the end
                halcmd("sets", "lp-sample", "0")
                for _ in range(250):        # let halsampler empty the FIFO
                    if int(halcmd("getp", "sampler.0.curr-depth")) == 0:
                        break
                    time.sleep(0.02)
                time.sleep(0.1)
                run["sampler_overruns"] = int(halcmd("getp", "sampler.0.overruns"))
            finally:
                sampler.terminate()
                try:
                    sampler.wait(5)
                except subprocess.TimeoutExpired:
                    sampler.kill()
                    sampler.wait(5)
        run["samples"] = path
        drain(run["messages"])
    sink = result["errors"]
    result["stage"] = "done"
    c.state(linuxcnc.STATE_ESTOP)
    c.wait_complete(5)


def on_term(signum, frame):
    raise Stopped(f"driver stopped by signal {signum} (harness timeout)")


if __name__ == "__main__":
    signal.signal(signal.SIGTERM, on_term)
    rc = 0
    try:
        main()
    except Exception as ex:             # record, then let linuxcnc shut down
        result["errors"].append("driver: {}: {} (stage {})".format(type(ex).__name__, ex, result["stage"]))
        rc = 1
    with open(os.path.join(RUNDIR, "driver.json"), "w") as f:
        json.dump(result, f, indent=1)
    sys.exit(rc)
