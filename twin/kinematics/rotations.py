"""Rotation representations of thesis Appendix A.2: matrices, ZYZ Euler angles, quaternions, RPY.

Vectorised over leading batch dims, float64, radians; bad input raises a one-line ValueError
naming the argument. Matrices are active, acting on column vectors (``p_0 = R @ p_1``).

* ZYZ Euler angles (A.2.1): ``[phi, theta, psi]``, ``R = Rz(phi) Ry(theta) Rz(psi)``.
  Thesis erratum: the printed middle factor has bottom-right entry ``S_theta``; it must be
  ``C_theta`` (the product printed after it is correct and is what is implemented).
* Quaternions (A.2.3) are Hamilton, **scalar-first** ``[w, x, y, z]`` (the thesis's
  ``[v0, v1, v2, v3]``). Foxglove/ROS messages use ``[x, y, z, w]``: convert with
  :func:`quat_wxyz_to_xyzw` / :func:`quat_xyzw_to_wxyz`.
* **Roll / pitch / yaw follow the thesis figure captions (Figs. 6.5-6.7, 6.11-6.13) and the
  Spong-Hutchinson-Vidyasagar "roll-pitch-yaw" convention, NOT aerospace usage:**
  ``rpy = [roll phi (about z), pitch theta (about y), yaw psi (about x)]`` and
  ``R = Rz(phi) Ry(theta) Rx(psi)``: yaw about the fixed x-axis first, then pitch about the
  fixed y-axis, then roll about the fixed z-axis. (In aerospace "roll" is about x; here the
  x-angle is called *yaw*.) This equals SciPy ``Rotation.from_euler("xyz", [psi, theta, phi])``.

Singular sets (ZYZ ``theta in {0, pi}``, RPY ``|pitch| = pi/2``): the inverse maps return
``psi = 0`` / ``yaw = 0`` with the whole angle in ``phi`` / roll, and always reproduce ``R``.
"""

from __future__ import annotations

import numpy as np

from twin.kinematics._types import ArrayLike, FloatArray
from twin.kinematics._validate import as_batch, as_rotation

#: |sin theta| (ZYZ) or |cos pitch| (RPY) at or below which the decomposition is treated as
#: exactly singular; the reconstruction error this causes is below SINGULAR_TOL.
SINGULAR_TOL = 1e-15
#: Quaternions with a norm below this are rejected.
QUAT_MIN_NORM = 1e-12


def _wrap(a: FloatArray) -> FloatArray:  # to [-pi, pi)
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def _axis_rot(a: ArrayLike, i: int, j: int) -> FloatArray:
    a = as_batch("a", a, ())
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    R[..., 3 - i - j, 3 - i - j] = 1.0
    R[..., i, i], R[..., j, j] = c, c
    R[..., i, j], R[..., j, i] = -s, s
    return R


def rotx(a: ArrayLike) -> FloatArray:
    """Rotation by ``a`` (...) radians about x. Returns (..., 3, 3)."""
    return _axis_rot(a, 1, 2)


def roty(a: ArrayLike) -> FloatArray:
    """Rotation by ``a`` (...) radians about y. Returns (..., 3, 3)."""
    return _axis_rot(a, 2, 0)


def rotz(a: ArrayLike) -> FloatArray:
    """Rotation by ``a`` (...) radians about z. Returns (..., 3, 3)."""
    return _axis_rot(a, 0, 1)


def euler_zyz_to_matrix(angles: ArrayLike) -> FloatArray:
    """ZYZ Euler angles to a rotation matrix (thesis A.2.1, with the C_theta erratum fixed).

    Args:
        angles: (..., 3) ``[phi, theta, psi]``; ``R = Rz(phi) Ry(theta) Rz(psi)``.

    Returns:
        (..., 3, 3) rotation matrices.
    """
    a = as_batch("angles", angles, (3,))
    return rotz(a[..., 0]) @ roty(a[..., 1]) @ rotz(a[..., 2])


def matrix_to_euler_zyz(R: ArrayLike) -> FloatArray:
    """Rotation matrix to ZYZ Euler angles ``[phi, theta, psi]`` (A.2.1), ``theta in [0, pi]``.

    At ``sin(theta) <= SINGULAR_TOL`` only ``phi + psi`` (theta = 0) or ``phi - psi``
    (theta = pi) is defined; then ``psi = 0`` and the angle goes into ``phi``.

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) angles with ``phi, psi in [-pi, pi)``.
    """
    R = as_rotation("R", R)
    s_th = np.hypot(R[..., 0, 2], R[..., 1, 2])
    theta = np.arctan2(s_th, R[..., 2, 2])
    # phi + psi scales with (1 + C_theta), phi - psi with (1 - C_theta): use the larger one.
    total = np.arctan2(R[..., 1, 0] - R[..., 0, 1], R[..., 0, 0] + R[..., 1, 1])
    diff = np.arctan2(-(R[..., 0, 1] + R[..., 1, 0]), R[..., 1, 1] - R[..., 0, 0])
    upper = R[..., 2, 2] >= 0.0
    singular = s_th <= SINGULAR_TOL
    phi = np.where(singular, np.where(upper, total, diff), np.arctan2(R[..., 1, 2], R[..., 0, 2]))
    psi = np.where(singular, 0.0, np.where(upper, total - phi, phi - diff))
    return np.stack([_wrap(phi), theta, _wrap(psi)], axis=-1)


def rpy_to_matrix(rpy: ArrayLike) -> FloatArray:
    """Roll-pitch-yaw (thesis figure convention, see module docstring) to a rotation matrix.

    Args:
        rpy: (..., 3) ``[roll phi (z), pitch theta (y), yaw psi (x)]``.

    Returns:
        (..., 3, 3) ``Rz(phi) Ry(theta) Rx(psi)``.
    """
    a = as_batch("rpy", rpy, (3,))
    return rotz(a[..., 0]) @ roty(a[..., 1]) @ rotx(a[..., 2])


def matrix_to_rpy(R: ArrayLike) -> FloatArray:
    """Rotation matrix to ``[roll (z), pitch (y), yaw (x)]`` with pitch in [-pi/2, pi/2].

    At gimbal lock (``cos(pitch) <= SINGULAR_TOL``) yaw is set to 0 and roll carries
    ``roll - yaw`` (pitch = +pi/2) or ``roll + yaw`` (pitch = -pi/2).

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 3) angles, roll and yaw in [-pi, pi).
    """
    R = as_rotation("R", R)
    c_th = np.hypot(R[..., 0, 0], R[..., 1, 0])
    pitch = np.arctan2(-R[..., 2, 0], c_th)
    # roll - yaw scales with (1 + S_theta), roll + yaw with (1 - S_theta).
    diff = np.arctan2(R[..., 1, 2] - R[..., 0, 1], R[..., 1, 1] + R[..., 0, 2])
    total = np.arctan2(-(R[..., 1, 2] + R[..., 0, 1]), R[..., 1, 1] - R[..., 0, 2])
    up = R[..., 2, 0] <= 0.0  # sin(pitch) >= 0
    lock = c_th <= SINGULAR_TOL
    roll = np.where(lock, np.where(up, diff, total), np.arctan2(R[..., 1, 0], R[..., 0, 0]))
    yaw = np.where(lock, 0.0, np.where(up, roll - diff, total - roll))
    return np.stack([_wrap(roll), pitch, _wrap(yaw)], axis=-1)


def quat_to_matrix(q: ArrayLike) -> FloatArray:
    """Unit quaternion to rotation matrix (thesis A.2.3 formulas).

    Args:
        q: (..., 4) scalar-first ``[w, x, y, z]``; normalised here.

    Returns:
        (..., 3, 3) rotation matrices.

    Raises:
        ValueError: wrong shape, non-finite entries or norm below ``QUAT_MIN_NORM``.
    """
    q = as_batch("q", q, (4,))
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < QUAT_MIN_NORM):
        raise ValueError(f"q: zero-norm quaternion (norm < {QUAT_MIN_NORM:.0e}) has no rotation")
    w, x, y, z = np.moveaxis(q / n, -1, 0)
    rows = [
        [w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z],
    ]
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quat(R: ArrayLike) -> FloatArray:
    """Rotation matrix to unit quaternion ``[w, x, y, z]``, ``w >= 0``, by Shepperd's method.

    The thesis's inverse (A.2.3) divides by ``4 v0`` and fails as ``v0 = w -> 0`` (rotation by
    pi); here the branch of the largest of ``w^2, x^2, y^2, z^2`` is used. If ``w == 0`` the
    sign makes the largest vector component positive.

    Args:
        R: (..., 3, 3) rotation matrices.

    Returns:
        (..., 4) unit quaternions, scalar first.
    """
    R = as_rotation("R", R)
    d = np.diagonal(R, axis1=-2, axis2=-1)
    tr = np.sum(d, axis=-1, keepdims=True)
    t = np.concatenate([1.0 + tr, 1.0 + 2.0 * d - tr], axis=-1)  # t_k = 4 q_k^2
    # cand[k] = 4 q_k q: antisymmetric part gives 4 w v, symmetric part 4 v_i v_j.
    cand = np.empty(R.shape[:-2] + (4, 4))
    cand[..., 0, 1:] = cand[..., 1:, 0] = _vee2(R)
    cand[..., 1:, 1:] = R + np.swapaxes(R, -1, -2)
    cand[..., np.arange(4), np.arange(4)] = t
    k = np.argmax(t, axis=-1)[..., None, None]
    q = np.take_along_axis(cand, k, axis=-2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0.0, -q, q)


def quat_multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a * b`` of scalar-first quaternions (..., 4); batch dims broadcast.

    ``quat_to_matrix(quat_multiply(a, b)) == quat_to_matrix(a) @ quat_to_matrix(b)``.
    """
    a, b = as_batch("a", a, (4,)), as_batch("b", b, (4,))
    w1, v1, w2, v2 = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    w = w1 * w2 - np.sum(v1 * v2, axis=-1, keepdims=True)
    return np.concatenate([w, w1 * v2 + w2 * v1 + np.cross(v1, v2)], axis=-1)


def quat_wxyz_to_xyzw(q: ArrayLike) -> FloatArray:
    """Reorder scalar-first ``[w, x, y, z]`` to scalar-last ``[x, y, z, w]`` (Foxglove/ROS)."""
    return np.roll(as_batch("q", q, (4,)), -1, axis=-1)


def quat_xyzw_to_wxyz(q: ArrayLike) -> FloatArray:
    """Reorder scalar-last ``[x, y, z, w]`` (Foxglove/ROS) to scalar-first ``[w, x, y, z]``."""
    return np.roll(as_batch("q", q, (4,)), 1, axis=-1)


def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrix: ``skew(v) @ u == cross(v, u)``. (..., 3) -> (..., 3, 3)."""
    v = as_batch("v", v, (3,))
    x, y, z = np.moveaxis(v, -1, 0)
    o = np.zeros_like(x)
    return np.stack([np.stack(r, -1) for r in ([o, -z, y], [z, o, -x], [-y, x, o])], -2)


def _vee2(R: FloatArray) -> FloatArray:
    """vee(R - R^T) = 2 sin(angle) axis."""
    A = R - np.swapaxes(R, -1, -2)
    return np.stack([A[..., 2, 1], A[..., 0, 2], A[..., 1, 0]], axis=-1)


def _angle(R: FloatArray) -> FloatArray:
    s = 0.5 * np.linalg.norm(_vee2(R), axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)


def rotation_angle(R: ArrayLike) -> FloatArray:
    """Angle in [0, pi] of (..., 3, 3) ``R``, ``atan2(|vee(R - R^T)|/2, (tr R - 1)/2)``.

    Unlike ``arccos((tr R - 1)/2)`` this is accurate near 0 and near pi.
    """
    return _angle(as_rotation("R", R))


def orientation_error(R_a: ArrayLike, R_b: ArrayLike) -> FloatArray:
    """Angle in [0, pi] of the relative rotation ``R_a^T R_b``; batch dims broadcast."""
    R_a, R_b = as_rotation("R_a", R_a), as_rotation("R_b", R_b)
    return _angle(np.swapaxes(R_a, -1, -2) @ R_b)


def exp_so3(w: ArrayLike) -> FloatArray:
    """Rotation vector (..., 3) to rotation matrix (..., 3, 3) by Rodrigues' formula.

    ``R = I + A K + B K^2`` with ``K = skew(w)``, ``A = sin t / t``, ``B = (1 - cos t) / t^2``;
    Taylor series below ``t = 1e-6``.
    """
    w = as_batch("w", w, (3,))
    t = np.linalg.norm(w, axis=-1)[..., None, None]
    small = t < 1e-6
    ts = np.where(small, 1.0, t)
    A = np.where(small, 1.0 - t**2 / 6.0, np.sin(ts) / ts)
    B = np.where(small, 0.5 - t**2 / 24.0, 2.0 * np.sin(0.5 * ts) ** 2 / ts**2)
    K = skew(w)
    return np.eye(3) + A * K + B * (K @ K)


def log_so3(R: ArrayLike) -> FloatArray:
    """Rotation matrix (..., 3, 3) to rotation vector ``angle * axis`` (..., 3), angle in [0, pi].

    For angles above pi/2 the axis comes from the symmetric part
    ``(R + R^T)/2 = cos t I + (1 - cos t) a a^T`` (well-conditioned up to and at pi) and its
    sign from ``vee(R - R^T)``; at exactly pi either sign is a valid answer.
    """
    R = as_rotation("R", R)
    v = _vee2(R)
    t = _angle(R)[..., None]
    big, small = t > 0.5 * np.pi, t < 1e-6
    safe = np.where(small | big, 1.0, t)
    generic = v * np.where(small, 0.5 + t**2 / 12.0, safe / (2.0 * np.sin(safe)))
    c = np.where(big, np.cos(t), 0.0)[..., None]
    aat = (0.5 * (R + np.swapaxes(R, -1, -2)) - c * np.eye(3)) / (1.0 - c)
    k = np.argmax(np.diagonal(aat, axis1=-2, axis2=-1), axis=-1)[..., None, None]
    axis = np.take_along_axis(aat, k, axis=-1)[..., 0]
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(np.sum(axis * v, axis=-1, keepdims=True) < 0.0, -axis, axis)
    return np.where(big, t * axis, generic)
