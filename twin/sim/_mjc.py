"""MuJoCo's C API for compiled kernels: function addresses and a ``ccall`` intrinsic.

A numba kernel cannot call the Python bindings, but it can call MuJoCo's C functions
directly: ``ccall(address, (arg, ...))`` emits a plain C call through a function pointer
given at run time.  Because the address is an argument, not a constant baked into the
machine code, kernels that use it stay in numba's on-disk cache across processes (whose
library addresses differ).  The addresses come from the same ``libmujoco`` that the Python
bindings loaded (``dlopen`` of the same file returns the same handle), so the C functions
act on the bindings' ``MjModel``/``MjData`` (``_address``) and share their global state.

Arguments: integers (pointers as ``uint64``, e.g. ``array.ctypes.data`` or ``data._address``)
and floats (double); every C prototype used here returns void or a value that is ignored.
On x86-64 (System V) an ``int`` parameter is read from the low 32 bits of its register, so
passing every integer as 64 bits is exact for the values used (ids, flags).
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
# isort: on

__all__ = ["ccall", "MJ", "CLOCK_MONOTONIC", "library_path", "cycles", "cycle_seconds",
           "profiler_timers"]

#: ``clock_gettime`` clock id (Linux <time.h>).
CLOCK_MONOTONIC = 1


def _call_codegen(argtys, returns_int):
    """The codegen of a call by address with ``argtys`` (ints widened to 64 bits, floats to
    doubles), returning void or a 64-bit integer."""
    def codegen(context, builder, signature, llargs):
        addr, tup = llargs
        vals, lltys = [], []
        for i, t in enumerate(argtys):
            v = builder.extract_value(tup, i)
            if isinstance(t, types.Float):
                if t.bitwidth != 64:
                    v = builder.fpext(v, ir.DoubleType())
                lltys.append(ir.DoubleType())
            else:
                if t.bitwidth < 64:
                    ext = builder.sext if t.signed else builder.zext
                    v = ext(v, ir.IntType(64))
                lltys.append(ir.IntType(64))
            vals.append(v)
        fnty = ir.FunctionType(ir.IntType(64) if returns_int else ir.VoidType(), lltys)
        ret = builder.call(builder.inttoptr(addr, fnty.as_pointer()), vals)
        return ret if returns_int else context.get_dummy_value()

    return codegen


def _scalar_args(fnaddr, args):
    """The argument types of a call by address, or None if it cannot be made."""
    if not isinstance(fnaddr, types.Integer) or not isinstance(args, types.BaseTuple):
        return None
    argtys = tuple(args)
    if not all(isinstance(t, types.Integer | types.Float) for t in argtys):
        return None
    return argtys


@intrinsic
def ccall(typingctx, fnaddr, args):
    """Call the C function at ``fnaddr`` (an integer) with the tuple ``args`` (ints, floats);
    the return value, if any, is discarded."""
    argtys = _scalar_args(fnaddr, args)
    if argtys is None:
        return None
    return types.void(fnaddr, args), _call_codegen(argtys, False)


@intrinsic
def ccall_i64(typingctx, fnaddr, args):
    """:func:`ccall` of a C function that returns a 64-bit integer, returned."""
    argtys = _scalar_args(fnaddr, args)
    if argtys is None:
        return None
    return types.int64(fnaddr, args), _call_codegen(argtys, True)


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


if not twin._jit.JIT_ENABLED:  # NUMBA_DISABLE_JIT=1: the same calls through ctypes

    def ccall(fnaddr, args):  # noqa: F811
        """Plain-Python ``ccall``: the C function at ``fnaddr`` called through ctypes."""
        types_ = [ctypes.c_double if isinstance(a, float) else ctypes.c_uint64 for a in args]
        fn = ctypes.CFUNCTYPE(None, *types_)(int(fnaddr))
        fn(*[float(a) if isinstance(a, float) else int(a) for a in args])

    def ccall_i64(fnaddr, args):  # noqa: F811
        """Plain-Python ``ccall_i64``."""
        types_ = [ctypes.c_double if isinstance(a, float) else ctypes.c_uint64 for a in args]
        fn = ctypes.CFUNCTYPE(ctypes.c_int64, *types_)(int(fnaddr))
        return fn(*[float(a) if isinstance(a, float) else int(a) for a in args])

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
