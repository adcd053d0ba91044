"""What every local worker process of drake-pfl (campaign's, reproduce's) does first: leave
Ctrl-C to its parent, and end with the parent however the parent ends (a Ctrl-C, an error, a
kill -9), so that no worker outlives the command that started it; and, for workers that will
need every compiled kernel (reproduce's), compile their share of them (`compile_share`)."""

import contextlib
import ctypes
import os
import signal
import sys
import threading
import time

# The numba kernels (their getters, by module under drake_pfl), as chains that compile in order (a
# kernel after those it links), with their compile times from scratch on the 2-core machine of
# docs/performance.md [s]. A worker that compiles a chain writes it to numba's on-disk cache; the
# others load it from there (about 0.1 s a kernel) instead of compiling it too. The chain model's
# kernels come first with the controller's (mass_bias: every task's 30 s run takes its kernels up
# at its first sample) and the estimator's model;
# its Jacobian basis, which links four of them, is a chain of its own that `kernel_shares` puts
# last in its worker's share, so that on two workers the other worker compiles it once those four
# are in the cache.
KERNEL_CHAINS = (
    (("systems.chain_model", "compiled_actuation"), ("systems.chain_model", "compiled_chain_terms"),
     ("systems.chain_model", "compiled_cholesky"), ("systems.chain_model", "compiled_solve"),
     ("systems.chain_model", "compiled_mass_bias_kernel"), ("systems.chain_model", "compiled_model_kernel"),
     ("systems.chain_model", "compiled_predict_kernel")),
    (("systems.state_estimator", "compiled_ekf_kernel"),),
    (("systems.chain_model", "compiled_drag_kernel"),),
    (("systems.pfl_controller", "compiled_kernel_3_2"),),
    (("systems.thrusters", "compiled_closed_form"),),
    (("studies.simulate", "compiled_within"),),  # the watch's test of a sample
    (("systems.chain_model", "compiled_basis_kernel"),),
    # links mass_bias (above, on its worker) and kernel_3_2 and closed_form (compiled again here if
    # the other worker has not cached them yet: a duplicate on a fresh install, never a wrong kernel)
    (("systems.pfl_controller", "compiled_sample_kernel"),),
)  # fmt: skip
KERNEL_CHAIN_SECONDS = (9.4, 2.8, 2.1, 2.1, 0.9, 0.3, 1.7, 0.8)


def kernel_shares(count: int) -> list[list[int]]:
    """The chains of KERNEL_CHAINS (indices) for each of `count` workers: the longest first, each
    to the worker with the least so far; each share in the order of KERNEL_CHAINS (a chain that
    links another's kernels after it)."""
    shares, loads = [[] for _ in range(count)], [0.0] * count
    for chain in sorted(range(len(KERNEL_CHAINS)), key=lambda i: -KERNEL_CHAIN_SECONDS[i]):
        worker = loads.index(min(loads))
        shares[worker].append(chain)
        loads[worker] += KERNEL_CHAIN_SECONDS[chain]
    return [sorted(share) for share in shares]


def compile_share(worker: int, count: int) -> None:
    """Compiles (or loads from numba's cache) worker `worker`'s share of the kernels, of `count`
    workers that will each need them all: on a fresh install each kernel is then compiled by one
    worker instead of by every one (22 s of CPU each). Without numba, or with DRAKE_PFL_NO_NUMBA,
    it does nothing (the getters return None)."""
    import importlib

    for chain in kernel_shares(count)[worker % count]:
        for module, getter in KERNEL_CHAINS[chain]:
            getattr(importlib.import_module(f"drake_pfl.{module}"), getter)()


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
