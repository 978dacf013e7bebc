"""Appendix A.1's block inversion is the Schur-complement inverse: exact where A11 is regular."""

import numpy as np
import pytest

from twin.kinematics import HapticMaster, block_inverse


def test_block_inverse_equals_numpy_inverse_on_master_normal_matrices():
    dev = HapticMaster()
    rng = np.random.default_rng(0)
    q = dev.home + rng.normal(scale=0.05, size=(200, 7))
    J = dev.jacobian(q)
    A = np.swapaxes(J, -1, -2) @ J  # the J^T J that A.1 inverts
    np.testing.assert_allclose(block_inverse(A, 3), np.linalg.inv(A), rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("n, k", [(6, 3), (6, 2), (7, 4), (2, 1)])
def test_block_inverse_general_square(n, k):
    A = np.random.default_rng(n * 10 + k).normal(size=(50, n, n)) + 3 * np.eye(n)
    np.testing.assert_allclose(block_inverse(A, k) @ A, np.broadcast_to(np.eye(n), A.shape),
                               atol=1e-10)


def test_block_inverse_fails_where_a11_is_singular():
    """A limitation A.1 does not state: A is regular, but its leading block is not."""
    A = np.array([[0.0, 1.0], [1.0, 0.0]])
    with pytest.raises(np.linalg.LinAlgError):
        block_inverse(A, 1)
    np.testing.assert_allclose(np.linalg.inv(A), A)


@pytest.mark.parametrize("A, split, match", [
    (np.zeros((3, 4)), None, "A: expected square"),
    (np.full((2, 2), np.nan), None, "A: contains NaN"),
    (np.eye(4), 4, "split: must be between 1 and 3"),
])
def test_block_inverse_bad_input(A, split, match):
    with pytest.raises(ValueError, match=match):
        block_inverse(A, split)


def test_kernel_cholesky_solve_equals_the_block_inverse():
    """The joint torques' kernel (Cholesky of J^T J) and A.1's block inverse agree."""
    from twin.kinematics import min_norm_torques

    dev = HapticMaster()
    rng = np.random.default_rng(1)
    q = dev.home + rng.normal(scale=0.05, size=(200, 7))
    J = dev.jacobian(q)
    w = rng.normal(size=(200, 6))
    A = np.swapaxes(J, -1, -2) @ J
    ref = np.einsum("nij,nj->ni", J, np.einsum("nij,nj->ni", block_inverse(A, 3), w))
    np.testing.assert_allclose(min_norm_torques(J, w), ref, rtol=1e-9, atol=1e-12)
    np.testing.assert_array_equal(dev.joint_torques(q, w), min_norm_torques(J, w))
