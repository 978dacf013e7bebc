"""Input checks of the device models: one-line ValueErrors that name the argument.

The models' arithmetic runs in compiled kernels (``_kernels``), which also check their array
inputs for NaN and infinity and report it by a status code (:func:`raise_for`).  What is left
here is what needs Python: the shape and type of an argument, converted once to a float64
array.  The per-tick case, a float64 array of the right shape, passes through untouched.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import DTypeLike

from twin._types import AnyArray, ArrayLike, FloatArray

from . import _kernels as _k

F64 = np.dtype(np.float64)


def array(name: str, value: ArrayLike, n: int) -> FloatArray:
    """``value`` as a float64 array of shape ``(n,)`` or ``(..., n)`` (values not checked).

    Raises:
        ValueError: not numeric, or the last axis is not of length ``n``.
    """
    if type(value) is np.ndarray and value.dtype is F64 and value.shape[-1:] == (n,):
        return value
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a numeric array of shape (..., {n})") from exc
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ValueError(f"{name}: expected shape ({n},) or (..., {n}), got {arr.shape}")
    return arr


def one(name: str, value: ArrayLike, n: int) -> FloatArray:
    """Like :func:`array` but for exactly one sample: shape ``(n,)`` only."""
    arr = array(name, value, n)
    if arr.ndim != 1:
        if not np.isfinite(arr).all():  # reported before the shape, as it always was
            raise ValueError(f"{name}: contains NaN or infinite values")
        raise ValueError(f"{name}: expected shape ({n},), got {arr.shape}")
    return arr


def rows(arr: FloatArray, n: int) -> FloatArray:
    """A batch ``(..., n)`` as the C-contiguous ``(m, n)`` array the ``*_rows`` kernels take."""
    return np.ascontiguousarray(arr.reshape(-1, n))


#: The message of each kernel error code, after the argument's name.
_MESSAGES = {
    _k.ERR_NONFINITE: "contains NaN or infinite values",
    _k.ERR_RANGE: "beyond the 24-bit counter range (+-2**23 counts)",
    _k.ERR_NOT_WHOLE: "must be whole numbers",
}


def raise_for(name: str, status: int) -> None:
    """Raise the ValueError of a kernel's negative ``status`` for argument ``name``."""
    raise ValueError(f"{name}: {_MESSAGES.get(status, f'invalid (kernel status {status})')}")


def samples(name: str, value: ArrayLike, n: int) -> FloatArray:
    """Validate ``value`` as finite samples of ``n`` numbers: shape ``(n,)`` or ``(..., n)``.

    Raises:
        ValueError: not numeric, wrong shape, or NaN or infinite values.
    """
    arr = array(name, value, n)
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr


def spec(name: str, value: ArrayLike, n: int | None = None, *, positive: bool = False,
         nonnegative: bool = False) -> FloatArray:
    """Validate a constructor parameter: a finite 1-D float array (length ``n`` if given).

    A scalar is broadcast to length ``n``.
    """
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected numbers, got {value!r}") from exc
    if arr.ndim == 0 and n is not None:
        arr = np.full(n, float(arr))
    if arr.ndim != 1 or arr.size == 0 or (n is not None and arr.size != n):
        want = f"({n},)" if n is not None else "(n,), n >= 1"
        raise ValueError(f"{name}: expected shape {want}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    if positive and not (arr > 0).all():
        raise ValueError(f"{name}: every entry must be > 0, got {arr.tolist()}")
    if nonnegative and not (arr >= 0).all():
        raise ValueError(f"{name}: every entry must be >= 0, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def finite_scalar(name: str, value: float, *, positive: bool = False) -> float:
    """A finite float (``> 0`` if ``positive``)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name}: must be finite, got {v!r}")
    if positive and not v > 0:
        raise ValueError(f"{name}: must be > 0, got {v!r}")
    return v


def frozen(values: ArrayLike, dtype: DTypeLike = np.float64) -> AnyArray:
    """A read-only array (results handed out as attributes must not be edited in place)."""
    arr = np.array(values, dtype=dtype)
    arr.setflags(write=False)
    return arr
