"""MuJoCo's C API for compiled kernels: function addresses for ``twin._ccall.ccall``.

A numba kernel cannot call the Python bindings, but it can call MuJoCo's C functions
directly through ``ccall`` (twin._ccall: a C call by an address given at run time, so the
kernels stay in numba's on-disk cache).  The addresses come from the same ``libmujoco``
that the Python bindings loaded (``dlopen`` of the same file returns the same handle), so
the C functions act on the bindings' ``MjModel``/``MjData`` (``_address``) and share their
global state.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import platform
import time

import mujoco

# isort: off
import twin._jit  # noqa: F401  (sets numba's cache directory before numba is imported)
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic

from twin._ccall import ccall, ccall_i64  # noqa: F401  (re-exported for the kernels)
# isort: on

__all__ = ["ccall", "MJ", "CLOCK_MONOTONIC", "library_path", "cycles", "cycle_seconds",
           "profiler_timers"]

#: ``clock_gettime`` clock id (Linux <time.h>).
CLOCK_MONOTONIC = 1


@intrinsic
def cycles(typingctx):
    """The CPU's time-stamp counter (int64; ``llvm.readcyclecounter``, ``rdtsc`` on x86-64):
    a few nanoseconds a read, an instruction inline, where ``clock_gettime`` is a call into
    the vDSO, whose code and data are cold in the loop after the physics (docs/teleop.md,
    Speed).  Use only where :func:`cycle_seconds` is not 0."""
    def codegen(context, builder, signature, llargs):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])

    return types.int64(), codegen


def _invariant_tsc() -> bool:
    """An x86-64 Linux whose kernel keeps time by the TSC (so it found the TSC constant-rate
    and stable across cores and sleeps) and whose CPU says so (constant_tsc, nonstop_tsc)."""
    if platform.system() != "Linux" or platform.machine() not in ("x86_64", "AMD64"):
        return False
    try:
        with open("/sys/devices/system/clocksource/clocksource0/current_clocksource") as f:
            if f.read().strip() != "tsc":
                return False
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return {"constant_tsc", "nonstop_tsc"} <= flags
    except OSError:
        return False
    return False


def cycle_seconds() -> float:
    """Seconds per count of :func:`cycles` (calibrated once a process, :func:`_calibrated`),
    or 0.0 where the counter is not an invariant TSC now (checked at each call: a kernel
    that stops trusting its TSC switches clocksource), and the kernels read clock_gettime.
    With numba's JIT off :func:`cycles` is ``perf_counter_ns``: 1e-9."""
    if not twin._jit.JIT_ENABLED:
        return 1e-9
    if not _invariant_tsc():
        return 0.0
    return _calibrated()


@functools.cache
def _calibrated() -> float:
    """The TSC's count length against ``perf_counter_ns`` over 20 ms.  At each end the read
    bracketed most tightly by two ``perf_counter_ns`` of 7 (the gaps are 0.2 us but a
    preemption makes one tens of us): the error is about (gap / 20 ms), at most 2.9e-6 in
    20 calls against the kernel's own 2445.406 MHz here, where one read at each end was off
    by up to 4e-4 (40 calls, idle and under load)."""
    read = read_cycles

    def sample() -> tuple[int, int]:
        best = None
        for _ in range(7):
            p0 = time.perf_counter_ns()
            c = read()
            p1 = time.perf_counter_ns()
            if best is None or p1 - p0 < best[0]:
                best = (p1 - p0, c, (p0 + p1) // 2)
        return best[1], best[2]

    read()  # compiled (or loaded) before the timing
    c0, p0 = sample()
    time.sleep(0.02)
    c1, p1 = sample()
    if c1 <= c0 or p1 <= p0:
        return 0.0
    return (p1 - p0) * 1e-9 / (c1 - c0)


@twin._jit.njit
def read_cycles():
    """:func:`cycles` from Python (a compiled call)."""
    return cycles()


if not twin._jit.JIT_ENABLED:  # NUMBA_DISABLE_JIT=1

    def cycles():  # noqa: F811
        """Plain-Python ``cycles``: ``perf_counter_ns`` (:func:`cycle_seconds` says 1e-9)."""
        return time.perf_counter_ns()


def library_path() -> str:
    """The ``libmujoco`` shared library inside the installed ``mujoco`` package."""
    here = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(here, "libmujoco.so*")))
    if not found:
        raise FileNotFoundError(f"libmujoco.so*: not found in {here} (the mujoco package)")
    return found[-1]


class _Addresses:
    """Addresses (ints) of the C functions the kernels call, resolved once per process."""

    NAMES = ("mj_step1", "mj_step2", "mj_kinematics", "mj_comPos", "mj_rne", "mj_jac",
             "mj_objectVelocity", "mju_mat2Quat", "mju_quat2Vel")

    def __init__(self):
        lib = ctypes.CDLL(library_path())
        for name in self.NAMES:
            setattr(self, name, ctypes.cast(getattr(lib, name), ctypes.c_void_p).value)
        libc = ctypes.CDLL(None)
        self.clock_gettime = ctypes.cast(libc.clock_gettime, ctypes.c_void_p).value

    def table(self):
        """The addresses as a tuple in ``NAMES`` order, then ``clock_gettime``."""
        return tuple(getattr(self, n) for n in self.NAMES) + (self.clock_gettime,)


MJ = _Addresses()


@functools.cache
def _timer_slot() -> ctypes.c_void_p:
    """MuJoCo's global ``mjcb_time`` (a pointer in libmujoco)."""
    return ctypes.c_void_p.in_dll(ctypes.CDLL(library_path()), "mjcb_time")


def profiler_timers(on: bool) -> None:
    """MuJoCo's profiler timers (``mjData.timer``) on or off, for the whole process.

    The mujoco Python package installs a steady-clock ``mjcb_time``, which MuJoCo calls
    at the start and end of every timed stage of a step: 0.73 us of a 17.1 us ``mj_step``
    of the twin's scene here, measured under load (benchmarks/loop.py prints both, e.g.
    16.9 and 16.2 us on a quiet machine).  The twin reads no timer, so its scenes switch
    them off (:meth:`twin.sim.scene.Scene.load`); no physics value changes; the times in
    ``d.timer`` stop advancing (0 in data made since).  A timer installed from C (not
    through ``mujoco.set_mjcb_time``) is not seen, and is cleared.  ``on`` puts back the
    package's own timer (``mujoco.set_mjcb_time(None)`` does that).  A timer of the user's
    own (``mujoco.set_mjcb_time(f)``) is left alone either way."""
    if mujoco.get_mjcb_time() is not None:
        return
    if on:
        mujoco.set_mjcb_time(None)
    else:
        _timer_slot().value = None


#: Positions of the C functions in ``MJ.table()``, for the kernels (module constants, so
#: numba compiles them in).
(F_STEP1, F_STEP2, F_KINEMATICS, F_COMPOS, F_RNE, F_JAC, F_OBJECT_VELOCITY, F_MAT2QUAT,
 F_QUAT2VEL, F_CLOCK) = range(len(_Addresses.NAMES) + 1)
