"""Run a command and wait for every process it starts, so that their CPU time is counted: the command's
worker processes outlive it (a fork server's), and an orphan's time is lost to whoever reaps it. This
process makes itself their reaper (Linux's child subreaper; elsewhere only the command's own waited-for
children count), so the one who waits for it gets the time of the whole tree (`resource.RUSAGE_CHILDREN`).

    python -m eval.results.reap COMMAND [ARG ...]    # exits with COMMAND's status
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time

import psutil

PR_SET_CHILD_SUBREAPER = 36  # linux/prctl.h
ORPHANS_WAIT_S = 60.0  # how long the processes the command left behind are waited for


def become_subreaper() -> bool:
    """Make the orphaned descendants of this process its children (Linux); False where that is not available."""
    if not sys.platform.startswith("linux"):
        return False
    return ctypes.CDLL(None, use_errno=True).prctl(PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) == 0


def tree_cpu_s(pid: int) -> float:
    """CPU seconds spent so far by process `pid` and its descendants, live ones and the ones waited for:
    a running command's time, for a record kept while it runs. 0 for a process that has gone."""
    try:
        tree = [psutil.Process(pid)]
        tree += tree[0].children(recursive=True)
    except psutil.Error:
        return 0.0
    total = 0.0
    for process in tree:
        try:
            times = process.cpu_times()
        except psutil.Error:  # ended between the listing and the reading: its parent counts it once waited for
            continue
        total += times.user + times.system + times.children_user + times.children_system
    return total


def reap_orphans(deadline: float) -> None:
    """Wait for every child left until none is left or the deadline passes."""
    while time.monotonic() < deadline:
        try:
            pid, _ = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            time.sleep(0.05)


def main(argv=None) -> int:
    command = list(sys.argv[1:] if argv is None else argv)
    if not command:
        print("error: give the command to run (python -m eval.results.reap COMMAND [ARG ...])", file=sys.stderr)
        return 2
    # An interrupt is the command's to handle (it gets it too); this process goes on waiting. The command
    # gets the interrupt's handling this process was given (an ignored one stays ignored).
    inherited = signal.signal(signal.SIGINT, signal.SIG_IGN)
    restore = None if inherited == signal.SIG_IGN else lambda: signal.signal(signal.SIGINT, signal.SIG_DFL)
    become_subreaper()
    code = subprocess.Popen(command, preexec_fn=restore).wait()
    reap_orphans(time.monotonic() + ORPHANS_WAIT_S)
    return code if code >= 0 else 128 - code  # killed by a signal: the shell's 128 + its number


if __name__ == "__main__":
    sys.exit(main())
