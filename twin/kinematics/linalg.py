"""Appendix A.1's block ("Strassen") inversion, kept to show it is exact, not needed.

A.1 claims a 6x6 inverse "can not be done with standard numerical methods" and inverts
J^T J by 3x3 blocks.  The claim is wrong: a Cholesky factorisation solves it in well under a
microsecond (the master's joint torques and ``master.min_norm_torques`` use one, written out
in the numba kernel ``_master_kernels.min_norm_solve``; LAPACK's LU or Cholesky would do as
well).  The block formula itself is the Schur-complement inverse and is correct whenever the
leading block A11 is invertible.  ``tests/test_linalg.py`` shows it equals
``numpy.linalg.inv``.
"""

from __future__ import annotations

import numpy as np

from ._types import ArrayLike, FloatArray
from ._validate import as_batch


def block_inverse(A: ArrayLike, split: int | None = None) -> FloatArray:
    """Inverse of square matrices (..., n, n) by the block steps R1..R7 of Appendix A.1.

    With A = [[A11, A12], [A21, A22]] split after row/column ``split`` (default n // 2):
    R1 = inv(A11), R2 = A21 R1, R3 = R1 A12, R4 = A21 R3, R5 = R4 - A22, R6 = inv(R5),
    C12 = R3 R6, C21 = R6 R2, R7 = R3 C21, C11 = R1 - R7, C22 = -R6.
    R5 is minus the Schur complement of A11, so the formula fails (NaN/inf) where A11 is
    singular even if A is not, a limitation A.1 does not mention.
    """
    A = np.asarray(A, dtype=float)
    if A.ndim < 2 or A.shape[-1] != A.shape[-2]:
        raise ValueError(f"A: expected square matrices of shape (..., n, n), got {A.shape}")
    n = A.shape[-1]
    A = as_batch("A", A, (n, n))
    k = n // 2 if split is None else int(split)
    if not 0 < k < n:
        raise ValueError(f"split: must be between 1 and {n - 1}, got {split!r}")
    A11, A12 = A[..., :k, :k], A[..., :k, k:]
    A21, A22 = A[..., k:, :k], A[..., k:, k:]
    R1 = np.linalg.inv(A11)
    R2 = A21 @ R1
    R3 = R1 @ A12
    R4 = A21 @ R3
    R5 = R4 - A22
    R6 = np.linalg.inv(R5)
    C12 = R3 @ R6
    C21 = R6 @ R2
    R7 = R3 @ C21
    C11 = R1 - R7
    C22 = -R6
    top = np.concatenate([C11, C12], axis=-1)
    bottom = np.concatenate([C21, C22], axis=-1)
    return np.concatenate([top, bottom], axis=-2)
