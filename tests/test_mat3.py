"""The written-out 3x3 products of the compiled tick (twin.kinematics._mat3) against numpy's
``@``, compiled and as plain Python (``py_func``): the same products up to the rounding of
three-term sums (no fused multiply-adds here, BLAS's kernels fuse them), on contiguous and
strided operands, and a matrix-vector product may write over its own vector."""

from __future__ import annotations

import numpy as np
import pytest

from twin.kinematics import _mat3 as M3

EPS = np.finfo(float).eps
CASES = {  # kernel: (what it computes from A and B, B's shape)
    "mat3_mul": (lambda A, B: A @ B, (3, 3)),
    "mat3_mul_at": (lambda A, B: A.T @ B, (3, 3)),
    "mat3_mul_bt": (lambda A, B: A @ B.T, (3, 3)),
    "mat3_vec": (lambda A, x: A @ x, (3,)),
    "mat3t_vec": (lambda A, x: A.T @ x, (3,)),
}


def _variants(name):
    fn = getattr(M3, name)
    return [fn, getattr(fn, "py_func", fn)]


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("strided", [False, True])
def test_products_equal_numpy_to_rounding(name, strided):
    want_of, shape = CASES[name]
    rng = np.random.default_rng(3)
    for fn in _variants(name):
        for _ in range(50):
            A = rng.normal(size=(3, 3)) * 10.0 ** rng.integers(-3, 4)
            B = rng.normal(size=shape)
            if strided:  # blocks of 4x4 poses and slices of wrenches, as the tick passes them
                A4 = np.zeros((4, 4))
                A4[:3, :3] = A
                A = A4[:3, :3]
                B = np.repeat(B, 2)[::2].reshape(shape) if B.ndim == 1 else B.T.copy().T
            out = np.full(shape if B.ndim == 2 else 3, np.nan)
            fn(A, B, out)
            want = want_of(A, B)
            # |error| <= 3 eps sum_k |a_ik b_kj| (three products, two additions)
            bound = 3 * EPS * want_of(np.abs(A), np.abs(B))
            assert np.all(np.abs(out - want) <= bound), name


@pytest.mark.parametrize("name", ["mat3_vec", "mat3t_vec"])
def test_matrix_vector_may_overwrite_its_vector(name):
    want_of, _ = CASES[name]
    A = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    for fn in _variants(name):
        x = np.array([0.1, -0.2, 0.3])
        want = want_of(A, x.copy())
        fn(A, x, x)
        np.testing.assert_array_equal(x, want)  # a signed permutation: exact


@pytest.mark.parametrize("fn", _variants("mat_view"))
def test_mat_view_is_the_reshape_and_a_view(fn):
    """``mat_view(a, start, r, c)`` holds what ``a[start:start + r * c].reshape((r, c))``
    holds, for a row of a matrix (MuJoCo's ``site_xmat``) and for a strided vector, and
    writes through it reach ``a``; a vector too short there is refused, not read past."""
    rng = np.random.default_rng(3)
    xmat = rng.standard_normal((4, 9))
    v = fn(xmat[2], 0, 3, 3)
    np.testing.assert_array_equal(v, xmat[2].reshape((3, 3)))
    v[1, 2] = 7.0
    assert xmat[2, 5] == 7.0
    ns = rng.standard_normal(40)
    np.testing.assert_array_equal(fn(ns, 21, 4, 4), ns[21:37].reshape((4, 4)))
    every_other = ns[::2]
    np.testing.assert_array_equal(fn(every_other, 2, 3, 3),
                                  every_other[2:11].copy().reshape((3, 3)))
    fn(every_other, 2, 3, 3)[0, 1] = -1.0
    assert ns[6] == -1.0
    with pytest.raises(IndexError, match="fewer than rows"):
        fn(ns, 30, 4, 4)
    with pytest.raises(IndexError, match="start must be >= 0"):
        fn(ns, -16, 4, 4)  # (a slice from -16 would be the last 16: not what is meant)
