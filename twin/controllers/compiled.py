"""A numba-compiled controller of the user's own, called from inside the compiled block of
ticks (``twin.teleop.kernel.run_block_user``) instead of from Python between its halves.

:func:`c_callback` wraps the user's ``@numba.njit`` function, with the documented signature
(twin.controllers.interface), in a C callback (``numba.cfunc``) whose address the kernel
calls each tick.  The callback copies the observation (the controller's own copies, as on
the Python path), calls the function, checks what it returns and writes it out; it returns
a status the safety layer reads:

* :data:`OK`: the command is in ``out``;
* :data:`RAISED`: the function raised (numba returns 0 from a callback that raised, and
  prints the exception on stderr: its text never reaches the kernel);
* :data:`NONFINITE`: a value not finite;
* ``WRONG_SHAPE + n``: it returned ``n`` values, not the side's 7 or 6;
* ``WRONG_NDIM + d``: it returned a ``d``-dimensional array (a scalar: 0), not a vector.

A function whose types do not fit (it returns a tuple, takes other arguments) fails to
compile here: it then runs on the Python path, at Python speed, as before.
"""

from __future__ import annotations

import numba
import numpy as np
from numba import carray, types

from twin._jit import JIT_ENABLED

OK, RAISED, NONFINITE, WRONG_SHAPE, WRONG_NDIM = 1, 0, 3, 1000, 2000

#: master: (t, counts (7,), wrench (6,), out currents (7,)); slave: (t, T_cmd (4, 4),
#: q (6,), ft (6,), out torques (6,)); arrays by address.
_SIG = {"master": types.int64(types.float64, types.voidptr, types.voidptr, types.voidptr),
        "slave": types.int64(types.float64, types.voidptr, types.voidptr, types.voidptr,
                             types.voidptr)}


def is_compiled(fn) -> bool:
    """``fn`` is a numba dispatcher (``@numba.njit``) the kernel can call."""
    return JIT_ENABLED and isinstance(fn, numba.core.dispatcher.Dispatcher)


def c_callback(side: str, fn):
    """The C callback of ``fn`` for ``side`` (its ``.address`` is what the kernel calls),
    or None if ``fn`` does not compile with the side's argument types."""
    make = _master if side == "master" else _slave
    try:
        return numba.cfunc(_SIG[side])(make(fn))
    except Exception:  # numba's typing errors: the Python path takes it
        return None


def _master(fn):
    def callback(t, counts_p, wrench_p, out_p):
        counts = carray(counts_p, 7, np.float64).copy()
        wrench = carray(wrench_p, 6, np.float64).copy()
        out = carray(out_p, 7, np.float64)
        res = np.asarray(fn(t, counts, wrench), dtype=np.float64)
        if res.ndim != 1:
            return WRONG_NDIM + res.ndim
        return _write(res.ravel(), out)  # (a no-op on the vector: it types any ndim)
    return callback


def _slave(fn):
    def callback(t, T_p, q_p, ft_p, out_p):
        T = carray(T_p, (4, 4), np.float64).copy()
        q = carray(q_p, 6, np.float64).copy()
        ft = carray(ft_p, 6, np.float64).copy()
        out = carray(out_p, 6, np.float64)
        res = np.asarray(fn(t, T, q, ft), dtype=np.float64)
        if res.ndim != 1:
            return WRONG_NDIM + res.ndim
        return _write(res.ravel(), out)  # (a no-op on the vector: it types any ndim)
    return callback


@numba.njit
def _write(res, out):
    if res.size != out.size:
        return WRONG_SHAPE + res.size
    for i in range(out.size):
        if not np.isfinite(res[i]):
            return NONFINITE
    for i in range(out.size):
        out[i] = res[i]
    return OK


def status_text(status: int, side: str) -> str:
    """What a callback's status says went wrong (the event's words)."""
    n = 7 if side == "master" else 6
    if status == RAISED:
        return "raised (a compiled controller; its exception could not be read)"
    if status == NONFINITE:
        return "returned a non-finite value"
    if status >= WRONG_NDIM:
        return f"returned a {status - WRONG_NDIM}-d array, expected ({n},)"
    if status >= WRONG_SHAPE:
        return f"returned shape ({status - WRONG_SHAPE},), expected ({n},)"
    return f"failed (status {status})"
