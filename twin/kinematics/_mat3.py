"""3x3 products and small copies for the compiled tick, written out.

numba's ``np.dot`` on matrices calls BLAS (``dgemm``/``dgemv`` through scipy's OpenBLAS):
~0.27 us a 3x3 product, against ~0.02 us written out, and a new array each time.  The tick
made ~20 of them (the map, the F/T transform, the operator, the logged poses): ~5 us of a
45 us tick (benchmarks/loop_profile.py).  The sums run in index order, ``(a0 b0 + a1 b1) +
a2 b2``, without fused multiply-adds (BLAS's kernels fuse them): results differ from
numpy's ``@`` by the rounding of a three-term sum, at most 3 eps sum_k |a_ik b_kj|
(tests/test_mat3.py); through the loop's dynamics the goldens moved by up to 9.9e-13
relative (tests/golden/record.py).

:func:`pose_copy` is ``dst[:, :] = src`` for 4x4 poses without numba's array assignment,
whose overlap check and temporary copy are ~3000 instructions (against ~150) at each place
it is written: the compiled tick runs from L2 once MuJoCo's step has been through the
instruction cache, and a function's in-loop cost grows with its machine code (master_twist
took 0.57 us in the loop against 0.12 us alone, 0.33 us with its two copies written out).

:func:`mat_view` is ``a[start:start + rows * cols].reshape((rows, cols))`` without numba's
reshape, which calls a C helper (``numba_attempt_nocopy_reshape``, 32 ns a call against 1 ns,
measured in a loop here) at each of the tick's ten or so reshapes of MuJoCo's flat rotation
rows and the network state's pose slots.

``out`` must not be a matrix input (nor a view of one); the matrix-vector products may
write over their vector (``mat3_vec(A, x, x)``: they read it first).  Inputs may be any
float64 arrays of the shapes (strided views included); frames are the callers' to state.
"""

from __future__ import annotations

from numpy.lib.stride_tricks import as_strided

from twin._jit import njit


@njit
def mat3_mul(A, B, out):
    """``out = A B`` (3x3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]


@njit
def mat3_mul_at(A, B, out):
    """``out = A^T B`` (3x3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[0, i] * B[0, j] + A[1, i] * B[1, j] + A[2, i] * B[2, j]


@njit
def mat3_mul_bt(A, B, out):
    """``out = A B^T`` (3x3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[j, 0] + A[i, 1] * B[j, 1] + A[i, 2] * B[j, 2]


@njit
def mat3_vec(A, x, out):
    """``out = A x`` (3x3 by 3)."""
    x0, x1, x2 = x[0], x[1], x[2]
    for i in range(3):
        out[i] = A[i, 0] * x0 + A[i, 1] * x1 + A[i, 2] * x2


@njit
def mat3t_vec(A, x, out):
    """``out = A^T x`` (3x3 by 3)."""
    x0, x1, x2 = x[0], x[1], x[2]
    for i in range(3):
        out[i] = A[0, i] * x0 + A[1, i] * x1 + A[2, i] * x2


@njit
def pose_copy(dst, src):
    """``dst[:, :] = src`` for 4x4 arrays (``src`` not a view of ``dst``); fixed bounds, so
    the compiled copy is 16 loads and stores, not a loop nest with its aliasing checks."""
    for i in range(4):
        for j in range(4):
            dst[i, j] = src[i, j]


@njit
def mat_view(a, start, rows, cols):
    """The ``rows`` x ``cols`` C-order view of the vector ``a[start:start + rows * cols]``
    (any stride; ``start`` >= 0), as ``reshape`` gives it: writes through it reach ``a``."""
    if start < 0:
        raise IndexError("mat_view: start must be >= 0")
    s = a[start:start + rows * cols]
    if s.size != rows * cols:
        raise IndexError("mat_view: the vector holds fewer than rows * cols values there")
    st = s.strides[0]
    return as_strided(s, shape=(rows, cols), strides=(cols * st, st))
