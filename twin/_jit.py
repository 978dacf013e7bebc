"""The project's one numba entry point: every compiled kernel is declared with :func:`njit`.

Kernels are plain Python functions over floats and preallocated float64 arrays; numba
compiles them on first call and keeps the machine code in its on-disk cache (``cache=True``,
next to the source in ``__pycache__``), so a second process starts without compiling.
Options, and why:

* ``error_model="numpy"``: a division by zero gives inf/NaN as numpy does (the kinematics
  document NaN as the answer where a pose has no solution), never ``ZeroDivisionError``.
* ``fastmath`` off: the kernels keep IEEE semantics and the operation order of the source,
  so results are reproducible bit for bit (the parity tests compare logs to golden ones).
* ``NUMBA_DISABLE_JIT=1`` (numba's own switch) runs every kernel as the plain Python it is
  written in: slow, but debuggable, and the tests run both ways where that is cheap.
"""

from __future__ import annotations

import os

import numba

__all__ = ["njit", "JIT_ENABLED"]

#: False when numba's JIT is switched off (``NUMBA_DISABLE_JIT=1``): kernels run as Python.
JIT_ENABLED = os.environ.get("NUMBA_DISABLE_JIT", "0") in ("", "0")


def njit(fn=None, **options):
    """``numba.njit`` with the project's options (cache, numpy error model, no fastmath)."""
    options.setdefault("cache", True)
    options.setdefault("error_model", "numpy")
    if fn is None:
        return lambda f: numba.njit(f, **options)
    return numba.njit(fn, **options)
