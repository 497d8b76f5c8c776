"""Worker processes: how many, and that they end with the process that started them.

Used by the detection pool (``import``, ``solve``, ``detect``) and the bootstrap; numpy and
OpenCV only, so a pool that only decodes and detects loads no solver.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time


def default_workers() -> int:
    """Worker processes for detection and the bootstrap: the cores this process may run on
    (its CPU affinity, e.g. a container's or taskset's limit), at most 8."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return max(1, min(8, cores or 1))


def exit_with_parent(parent_pid: int) -> None:
    """Make this worker process end when its parent ``parent_pid`` ends, however it ends (a
    SIGKILLed solve must not leave workers computing): the kernel's parent-death signal on
    Linux, and a watchdog thread that polls the parent everywhere."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(0.5)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def init_quiet_worker(parent_pid: int) -> None:
    """Pool initializer: end with the parent (:func:`exit_with_parent`) and leave Ctrl-C to
    it (a terminal's SIGINT reaches the whole process group; the parent stops the work and
    reports once, the workers print no tracebacks)."""
    exit_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
