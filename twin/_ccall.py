"""C calls and atomic loads and stores for compiled kernels (numba intrinsics).

* ``ccall(address, (arg, ...))`` emits a plain C call through a function pointer given at
  run time.  Because the address is an argument, not a constant baked into the machine
  code, kernels that use it stay in numba's on-disk cache across processes (whose library
  addresses differ).  Arguments: integers (pointers as ``uint64``, e.g.
  ``array.ctypes.data``) and floats (double); the prototypes used return void or a value
  that is ignored (``ccall``) or read as a 64-bit integer (``ccall_i64``).  On x86-64
  (System V) an ``int`` parameter is read from the low 32 bits of its register, so passing
  every integer as 64 bits is exact for the values used (ids, flags, descriptors).
* ``load_acquire(a, i)`` / ``store_release(a, i, v)``: an element of a float64 array read
  or written as one atomic 64-bit access, ordered against the accesses before (a store) or
  after (a load): what a kernel and another thread use to pass a buffer between them
  (twin.log.handoff).  The compiler may neither drop nor move them, as it may a plain
  access of an array that it believes nothing else touches.

MuJoCo's functions for ``ccall`` are in twin.sim._mjc.  With numba's JIT off the same calls
go through ctypes and the accesses are plain indexing (under the GIL).
"""

from __future__ import annotations

import ctypes

# isort: off
import twin._jit  # noqa: F401  (sets numba's cache directory before numba is imported)
from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.core.extending import intrinsic
# isort: on

__all__ = ["ccall", "ccall_i64", "load_acquire", "store_release", "libc_address"]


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



def _element_i64(context, builder, aryty, ary, idx):
    """A pointer to element ``idx`` of a 1-D float64 array, as ``i64*``."""
    arr = context.make_array(aryty)(context, builder, ary)
    ptr = cgutils.get_item_pointer(context, builder, aryty, arr, [idx], wraparound=False)
    return builder.bitcast(ptr, ir.IntType(64).as_pointer())


def _f64_array(a, i):
    return (isinstance(a, types.Array) and a.ndim == 1 and a.dtype == types.float64
            and isinstance(i, types.Integer))


@intrinsic
def load_acquire(typingctx, a, i):
    """``a[i]`` (float64) read atomically with acquire ordering: nothing after it is read
    before it."""
    if not _f64_array(a, i):
        return None

    def codegen(context, builder, signature, llargs):
        ptr = _element_i64(context, builder, signature.args[0], llargs[0], llargs[1])
        bits = builder.load_atomic(ptr, "acquire", 8)
        return builder.bitcast(bits, ir.DoubleType())

    return types.float64(a, i), codegen


@intrinsic
def store_release(typingctx, a, i, v):
    """``a[i] = v`` (float64) written atomically with release ordering: everything written
    before it is visible to a thread that reads it with acquire."""
    if not _f64_array(a, i) or not isinstance(v, types.Float):
        return None

    def codegen(context, builder, signature, llargs):
        ptr = _element_i64(context, builder, signature.args[0], llargs[0], llargs[1])
        val = llargs[2]
        if signature.args[2].bitwidth != 64:
            val = builder.fpext(val, ir.DoubleType())
        builder.store_atomic(builder.bitcast(val, ir.IntType(64)), ptr, "release", 8)
        return context.get_dummy_value()

    return types.void(a, i, v), codegen


def libc_address(name: str) -> int:
    """The address of the C library's function ``name`` in this process (for ``ccall``)."""
    return ctypes.cast(getattr(ctypes.CDLL(None), name), ctypes.c_void_p).value


if not twin._jit.JIT_ENABLED:  # NUMBA_DISABLE_JIT=1: ctypes calls, plain indexing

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

    def load_acquire(a, i):  # noqa: F811
        """Plain-Python ``load_acquire``: ``a[i]`` (the GIL orders it)."""
        return float(a[i])

    def store_release(a, i, v):  # noqa: F811
        """Plain-Python ``store_release``: ``a[i] = v``."""
        a[i] = v
