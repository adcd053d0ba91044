"""numba-compiled kernels of the float paths (the PFL law, the thrust allocation, the EKF's
update): one way to compile, cache and fall back, shared by the systems that have them.

Each kernel is a plain Python function that its system also runs uncompiled or mirrors in its
reference path (tested equal). `compiled(cache, key, function, warm_up_args, ...)` compiles it
once per process with `numba.njit(cache=True)` (loaded from numba's on-disk cache after the
first compile of an installation) and runs it once on `warm_up_args()`, so that the loop never
pays the compile; it returns None, and the system stays on its Python path, when numba is not
installed, when DRAKE_PFL_NO_NUMBA is set, or when the compile fails (with one warning).

A system takes its kernel up after COMPILE_AFTER_CALLS calls of its Python path: numba's import
and the kernel's load cost about a second once per process (a compile from scratch several
seconds, once per installation), which a short run (or a `Linearize`) would not win back. A run
long enough for a countdown to run out within it would take that kernel up anyway, so it does
at its start (`use_compiled_kernels`, which `drake_pfl.studies.simulate.advance` calls for the
stretch it runs) rather than after COMPILE_AFTER_CALLS calls on the Python path. The
compiled and the Python paths agree to rounding, not to the bit (the chain model's M and h
against Drake's), so where a run takes its kernels up moves its numbers by rounding only. Over
3.5 s of ten shipped scenarios, taken up at the first sample against after 500: 1e-14 of their
size or less on the true state; up to 1e-11 (`case_a_estimated`) and 6e-10 (`uncertain`) on
estimated state, whose filter grows the rounding in its first samples (docs/performance.md).
"""

import os
import types
import warnings

COMPILE_AFTER_CALLS = 500  # 0.5 s of a 1 kHz loop; about 0.17 s of the exact drag (three calls per RK3 step)


def use_compiled_kernels(diagram, within: int) -> list[str]:
    """Takes up now the compiled kernel of every system of `diagram` (and of its sub-diagrams)
    whose countdown (its `kernel_countdown()`: the controller with its allocation, the
    estimator, the wind's drag, a separate allocation) would run out within `within` calls; a
    countdown set longer (say, to keep a path uncompiled) is left alone. The names of the
    systems that run their compiled kernels (`evaluates_compiled()`), taken up now or before."""
    from pydrake.systems.framework import Diagram

    running = []
    for system in diagram.GetSystems():
        if isinstance(system, Diagram):
            running += use_compiled_kernels(system, within)
            continue
        if not hasattr(system, "kernel_countdown"):
            continue
        countdown = system.kernel_countdown()
        if countdown is not None and countdown.left <= within:
            system.use_compiled_kernel()
        if system.evaluates_compiled():
            running.append(system.get_name())
    return running


class Countdown:
    """The calls of a system's Python path left before it takes up its compiled kernel: `due()`
    counts one call and is True at the call that reaches zero (the system then takes the kernel
    up and drops its countdown)."""

    __slots__ = ("left",)

    def __init__(self, calls: int = COMPILE_AFTER_CALLS):
        self.left = calls

    def due(self) -> bool:
        self.left -= 1
        return self.left == 0


def compiled(
    cache: dict,
    key: str,
    function,
    warm_up_args,
    *,
    what: str,
    fallback: str,
    helpers=(),
    linked=None,
    foreign_verified: bool = False,
    **options,
):
    """The compiled `function` (numba.njit(cache=True, **options)), kept in `cache[key]` (the
    owning module's dict), or None (see the module's docstring). `warm_up_args()`: arguments of
    the types the system calls it with. `what` and `fallback` name it in the warning, e.g.
    "PflController: the compiled kernel" and "Python". `helpers`: plain functions of the same
    module that `function` (or another helper) calls; they are compiled with it (the module's
    own functions stay plain Python for its uncompiled path). `linked`: {name: kernel} already
    compiled by this module (from `compiled`) that `function` calls under that name, so that they
    are compiled once. `foreign_verified`: `linked` may hold kernels of other modules, because
    the caller checks the compiled `function` against those kernels called one by one, to the
    bit, before it uses it (an edit of their module, which numba's cache of `function` does not
    see, then shows as a mismatch: PflController's sample kernel)."""
    if key not in cache:
        cache[key] = _compile(function, warm_up_args, what, fallback, helpers, linked or {}, options, foreign_verified)
    return cache[key]


def _compile(function, warm_up_args, what, fallback, helpers, linked, options, foreign_verified=False):
    if os.environ.get("DRAKE_PFL_NO_NUMBA"):
        return None
    try:
        import numba
    except ImportError:
        return None
    # numba's cache checks the timestamp of the kernel's own source file only: helpers and linked
    # kernels from another module would go stale in it after an edit there (unless the caller
    # verifies the result against them: foreign_verified, linked kernels only).
    for f in (*helpers, *(() if foreign_verified else (k.py_func for k in linked.values()))):
        if f.__module__ != function.__module__:
            raise ValueError(f"{what}: {f.__name__} is not in {function.__module__}, the kernel's module")
    try:  # compiles (or loads) it for the argument types of the system's calls
        if helpers or linked:  # the same code, seeing compiled helpers (which see each other) under their names
            scope = dict(function.__globals__)
            scope.update(linked)
            for h in helpers:
                scope[h.__name__] = numba.njit(types.FunctionType(h.__code__, scope, h.__name__, h.__defaults__))
            function = types.FunctionType(function.__code__, scope, function.__name__, function.__defaults__)
        kernel = numba.njit(cache=True, **options)(function)
        kernel(*warm_up_args())
    except Exception as e:  # e.g. no writable cache
        warnings.warn(f"{what} is not available ({e}); using {fallback}", stacklevel=4)
        return None
    return kernel
