"""What every local worker process of drake-pfl (campaign's, reproduce's) does first: leave
Ctrl-C to its parent, and end with the parent however the parent ends (a Ctrl-C, an error, a
kill -9), so that no worker outlives the command that started it."""

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time


class WorkerDied(RuntimeError):
    """A local worker process ended while work was still running on it (killed, out of memory,
    a crash): raised by the parent, one line for the command line."""


def _watch_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(0.5)
    os._exit(1)


def bind_to_parent(parent_pid: int) -> None:
    """Call first in a worker process started by `parent_pid`: ignores SIGINT (the parent stops
    its workers), asks Linux to kill this process when the parent dies (PR_SET_PDEATHSIG) and, as
    well and elsewhere, watches the parent from a thread; exits at once if the parent is already
    gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            PR_SET_PDEATHSIG = 1
            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent_pid:  # the parent died before the line above
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent_pid,), daemon=True).start()  # elsewhere than Linux


@contextlib.contextmanager
def sigint_held():
    """Around starting worker processes: they are born with SIGINT ignored (an ignored signal
    stays ignored across exec, and Python then installs no KeyboardInterrupt handler; a blocked
    mask does not survive multiprocessing's spawn), so that a Ctrl-C at the terminal cannot end
    one with a traceback before `bind_to_parent`. A SIGINT of this process during those few
    milliseconds is blocked: where the kernel keeps it pending (Linux does for a blocked signal)
    it is taken when the start is over, so that no worker is left half-started; otherwise it is
    lost, and a second Ctrl-C stops the command. Yields a list that is non-empty if a SIGINT was
    taken: the caller then stops what it started and raises KeyboardInterrupt. Outside the main
    thread it does nothing (signals are the main thread's)."""
    main = threading.current_thread() is threading.main_thread()
    caught = []
    if main:
        mask = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield caught
    finally:
        if main:
            if signal.SIGINT in signal.sigpending():
                signal.sigwait({signal.SIGINT})  # taken here, not lost
                caught.append(True)
            signal.signal(signal.SIGINT, handler)
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
