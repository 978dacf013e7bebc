"""Input checks shared by the kinematics: one-line ValueErrors that name the argument.

Every public function of ``twin.kinematics`` runs its array arguments through these
helpers, so a wrong shape, a NaN or a non-orthonormal rotation is reported where it
enters instead of surfacing later as a silently wrong pose.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from typing import TypeVar

import numpy as np

from ._types import ArrayLike, FloatArray

#: Tolerance on ||R^T R - I|| (max abs entry) and |det R - 1| for rotation inputs.
ROTATION_TOL = 1e-6

_T = TypeVar("_T")


def _shape_str(trailing: tuple[int, ...]) -> str:
    return "(..., " + ", ".join(str(n) for n in trailing) + ")"


def as_batch(name: str, value: ArrayLike, trailing: tuple[int, ...], *,
             finite: bool = True) -> FloatArray:
    """Return ``value`` as a float64 array whose last dimensions equal ``trailing``.

    Args:
        name: argument name used in the error message.
        value: array-like input.
        trailing: required trailing shape, e.g. ``(4, 4)``.
        finite: reject NaN and infinity.

    Raises:
        ValueError: wrong trailing shape, or non-finite values when ``finite``.
    """
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name}: expected a numeric array of shape {_shape_str(trailing)}"
        ) from exc
    k = len(trailing)
    if arr.ndim < k or arr.shape[arr.ndim - k :] != trailing:
        raise ValueError(
            f"{name}: expected shape {_shape_str(trailing)}, got {arr.shape}"
        )
    if arr.ndim == 1:  # one pose: the cheap check (this runs in the 1 kHz loop)
        if finite and not all(map(math.isfinite, arr.tolist())):
            raise ValueError(f"{name}: contains NaN or infinite values")
        return arr
    if finite and not np.isfinite(arr).all():
        raise ValueError(f"{name}: contains NaN or infinite values")
    return arr


def as_transform(name: str, value: ArrayLike) -> FloatArray:
    """Validate a batch of homogeneous transforms (..., 4, 4) with a proper rotation block."""
    T = as_batch(name, value, (4, 4))
    if not np.allclose(T[..., 3, :], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError(f"{name}: last row of a homogeneous transform must be [0, 0, 0, 1]")
    check_rotation(name, T[..., :3, :3])
    return T


def check_rotation(name: str, R: FloatArray, tol: float = ROTATION_TOL) -> None:
    """Raise if ``R`` (..., 3, 3) is not orthonormal with determinant +1 within ``tol``."""
    err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max(axis=(-2, -1), initial=0.0)
    det = np.linalg.det(R) if R.size else np.zeros(R.shape[:-2])
    if np.any(err > tol) or np.any(np.abs(det - 1.0) > tol):
        worst = float(np.max(err, initial=0.0))
        raise ValueError(
            f"{name}: rotation part is not orthonormal with det +1 "
            f"(max |R^T R - I| = {worst:.2e}, tolerance {tol:.0e})"
        )


def as_rotation(name: str, value: ArrayLike) -> FloatArray:
    """Validate a batch of rotation matrices (..., 3, 3)."""
    R = as_batch(name, value, (3, 3))
    check_rotation(name, R)
    return R


def choice(name: str, value: _T, allowed: Collection[_T]) -> _T:
    """Return ``value`` if it is one of ``allowed``, else raise listing the alternatives."""
    if value not in allowed:
        raise ValueError(f"{name}: {value!r} is not valid; choose one of {list(allowed)}")
    return value
