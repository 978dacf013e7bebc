"""Global isotropy index (2.2) and the task-dependent normalisation (2.4)-(2.10).

The GII of a design ``p`` over a workspace sample ``W`` (2.2) is

    GII(p) = min_{x0, x1 in W} sigma_min(G(p, x0)) / sigma_max(G(p, x1))
           = (min_x sigma_min(G(p, x))) / (max_x sigma_max(G(p, x)))

(the two positions are independent, so the double minimum splits).  It is 1 only if every
ellipse of the sample is the same circle, and 0 if the design is singular anywhere in W.

Which design matrix?  §2.2.2 takes the force map ``tau = J^-T f`` (2.3), §2.3 normalises
``J`` itself (2.10).  Their GIIs are equal: the singular values of ``J^-T`` are the
reciprocals of those of ``J``, so ``min 1/sigma_max(J) / max 1/sigma_min(J)`` is again
``min sigma_min(J) / max sigma_max(J)`` (``test_gii_is_invariant_under_inversion``).  The
same holds for the normalised matrix and its inverse.

Singular values of 2 x 2 and 3 x 3 matrices are computed in closed form (vectorised over any
leading shape) from the arithmetic operations and square roots only, plus one arc-cosine for
3 x 3, so an evaluation is cheap and bitwise reproducible; larger matrices go to LAPACK.
"""

from __future__ import annotations

import numpy as np

from twin._types import ArrayLike, FloatArray


def _as_matrix(name: str, A) -> np.ndarray:
    A = np.asarray(A, dtype=np.float64)
    if A.ndim < 2:
        raise ValueError(f"{name}: expected an array of matrices (..., m, n), got shape {A.shape}")
    return A


def sv2_extremes(a, b, c, d):
    """(sigma_min, sigma_max) of the 2 x 2 matrices [[a, b], [c, d]] (broadcast arrays).

    ``sigma_max = Q + R`` with ``Q = |((a + d), (c - b))| / 2``, ``R = |((a - d), (c + b))| / 2``
    (the matrix is a rotation-scaling ``Q`` plus a reflection-scaling ``R``; no cancellation),
    and ``sigma_min = |ad - bc| / sigma_max`` (exact product rule, accurate near rank 1, where
    the textbook ``|Q - R|`` cancels).  The zero matrix gives (0, 0).
    """
    e, f = 0.5 * (a + d), 0.5 * (a - d)
    g, h = 0.5 * (c + b), 0.5 * (c - b)
    smax = np.sqrt(e * e + h * h) + np.sqrt(f * f + g * g)
    det = a * d - b * c
    with np.errstate(divide="ignore", invalid="ignore"):
        smin = np.where(smax > 0.0, np.abs(det) / smax, 0.0)
    return smin, smax


def _sym3_isolated_eigval(B):
    """The best-conditioned eigenvalue of symmetric 3 x 3 matrices B (..., 3, 3), by Smith's
    (1961) trigonometric solution of the characteristic cubic, and whether it is the
    largest.  With ``r = det((B - qI)/p) / 2`` and ``phi = acos(r) / 3`` the roots are
    ``q + 2p cos(phi + 2 pi k / 3)``; ``d/dr`` of the largest root blows up as r -> -1 (two
    largest eigenvalues merging) and that of the smallest as r -> +1, so the largest is taken
    for r >= 0 and the smallest for r < 0: each is then the root isolated from the other
    two and is accurate to a few eps * ||B||."""
    b00, b11, b22 = B[..., 0, 0], B[..., 1, 1], B[..., 2, 2]
    b01, b02, b12 = B[..., 0, 1], B[..., 0, 2], B[..., 1, 2]
    p1 = b01 * b01 + b02 * b02 + b12 * b12
    q = (b00 + b11 + b22) / 3.0
    c00, c11, c22 = b00 - q, b11 - q, b22 - q
    p2 = c00 * c00 + c11 * c11 + c22 * c22 + 2.0 * p1
    p = np.sqrt(p2 / 6.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(p > 0.0, 1.0 / p, 0.0)
    d00, d11, d22 = c00 * inv, c11 * inv, c22 * inv
    d01, d02, d12 = b01 * inv, b02 * inv, b12 * inv
    detc = (d00 * (d11 * d22 - d12 * d12) - d01 * (d01 * d22 - d12 * d02)
            + d02 * (d01 * d12 - d11 * d02))
    r = np.clip(0.5 * detc, -1.0, 1.0)
    phi = np.arccos(r) / 3.0
    largest = r >= 0.0
    lam = np.where(largest, q + 2.0 * p * np.cos(phi),
                   q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0))
    return lam, largest


def _cross(a, b):
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
                     a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
                     a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], -1)


def _unit_perp(r):
    """A unit vector perpendicular to each r (..., 3) (e1 where r = 0)."""
    k = np.argmin(np.abs(r), axis=-1)
    e = np.eye(3)[k]
    c = _cross(r, e)
    n = np.linalg.norm(c, axis=-1, keepdims=True)
    return np.where(n > 0.0, c / np.where(n > 0.0, n, 1.0), np.eye(3)[0])


def _sv3(A):
    """Singular values (..., 3) of 3 x 3 matrices in closed form.

    1. The isolated eigenvalue ``lambda`` of ``B = A^T A`` (the largest or the smallest,
       ``_sym3_isolated_eigval``).
    2. Its eigenvector ``v`` is the largest cross product of two rows of ``B - lambda I``
       (a column of the adjugate; perpendicular to both rows, so it stays in the eigenspace
       even when that is degenerate), and ``sigma = |A v|``.
    3. With ``w1, w2`` completing an orthonormal basis, ``M = A [w1 w2]`` (3 x 2) holds the
       other two singular values; its R factor ``[[|m1|, m1.m2/|m1|], [0, |m1 x m2| / |m1|]]``
       goes through ``sv2_extremes``.

    Squaring into B costs accuracy only in ``v``, and an error there perturbs ``A v`` and
    ``M`` by about eps sigma_1, so every singular value is within a few eps sigma_1 (Weyl), as
    with LAPACK; the textbook route (all three roots of the cubic) loses sigma_3 to
    sqrt(eps) sigma_1 and the clustered pair to eps / sqrt(1 - r^2).
    """
    B = np.swapaxes(A, -1, -2) @ A
    lam, largest = _sym3_isolated_eigval(B)
    C = B - lam[..., None, None] * np.eye(3)
    r0, r1, r2 = C[..., 0, :], C[..., 1, :], C[..., 2, :]
    cands = np.stack([_cross(r0, r1), _cross(r0, r2), _cross(r1, r2)], -2)
    norms = np.linalg.norm(cands, axis=-1)
    k = np.argmax(norms, axis=-1)
    v = np.take_along_axis(cands, k[..., None, None], axis=-2)[..., 0, :]
    nv = np.take_along_axis(norms, k[..., None], axis=-1)
    # exactly zero adjugate: C has rank <= 1; any vector perpendicular to its largest row
    rows = np.stack([r0, r1, r2], -2)
    rk = np.argmax(np.linalg.norm(rows, axis=-1), axis=-1)
    rmax = np.take_along_axis(rows, rk[..., None, None], axis=-2)[..., 0, :]
    v = np.where(nv > 0.0, v / np.where(nv > 0.0, nv, 1.0), _unit_perp(rmax))
    w1 = _unit_perp(v)
    w2 = _cross(v, w1)
    s_iso = np.linalg.norm(np.einsum("...ij,...j->...i", A, v), axis=-1)
    m1 = np.einsum("...ij,...j->...i", A, w1)
    m2 = np.einsum("...ij,...j->...i", A, w2)
    a = np.linalg.norm(m1, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        b = np.where(a > 0.0, np.einsum("...i,...i->...", m1, m2) / a, 0.0)
        d = np.where(a > 0.0, np.linalg.norm(_cross(m1, m2), axis=-1) / a,
                     np.linalg.norm(m2, axis=-1))
    s_lo, s_hi = sv2_extremes(a, b, 0.0 * a, d)
    top = np.stack([np.maximum(s_iso, s_hi), s_hi, s_lo], axis=-1)
    bottom = np.stack([s_hi, s_lo, np.minimum(s_iso, s_lo)], axis=-1)
    return np.where(largest[..., None], top, bottom)

def singular_values(A: ArrayLike) -> FloatArray:
    """Singular values (..., k), descending, k = min(m, n), of matrices A (..., m, n).

    2 x 2: ``sv2_extremes``.  3 x 3: ``_sv3`` (largest eigenvalue of ``A^T A`` in closed
    form, deflation, then the 2 x 2 formula).  Both are accurate to a few eps times
    sigma_max, like LAPACK.  Other shapes: ``numpy.linalg.svd``.  Non-finite matrices give
    NaN.
    """
    A = _as_matrix("A", A)
    m, n = A.shape[-2:]
    if (m, n) == (2, 2):
        smin, smax = sv2_extremes(A[..., 0, 0], A[..., 0, 1], A[..., 1, 0], A[..., 1, 1])
        return np.stack([smax, smin], axis=-1)
    if (m, n) == (3, 3):
        return _sv3(A)
    if not np.all(np.isfinite(A)):
        out = np.full(A.shape[:-2] + (min(m, n),), np.nan)
        ok = np.all(np.isfinite(A), axis=(-2, -1))
        if np.any(ok):
            out[ok] = np.linalg.svd(A[ok], compute_uv=False)
        return out
    return np.linalg.svd(A, compute_uv=False)


def sv_extremes(A: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(sigma_min, sigma_max) of matrices A (..., m, n), each (...,).

    Non-finite matrices (a point the design cannot reach, or the exact pole of a closed-form
    Jacobian) get (0, inf): the design is singular there, so its GII is 0.
    """
    s = singular_values(A)
    smin, smax = s[..., -1], s[..., 0]
    bad = ~(np.isfinite(smin) & np.isfinite(smax))
    return np.where(bad, 0.0, smin), np.where(bad, np.inf, smax)


def gii_from_extremes(smin: ArrayLike, smax: ArrayLike, axis: int = -1) -> FloatArray:
    """GII (2.2) from per-point extremes: ``min(smin) / max(smax)`` along ``axis`` (the
    workspace sample).  Returns 0 where the design is singular or unreachable anywhere."""
    lo = np.min(smin, axis=axis)
    hi = np.max(smax, axis=axis)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where((hi > 0.0) & np.isfinite(hi), lo / hi, 0.0)
    return g


def gii(G: ArrayLike, axis: int = -3) -> FloatArray:
    """GII (2.2) of design matrices G (..., N, m, n) over the workspace axis (default: the
    one before the matrix dimensions)."""
    G = _as_matrix("G", G)
    if G.ndim < 3:
        raise ValueError(f"G: expected (..., N, m, n) with a workspace axis, got {G.shape}")
    smin, smax = sv_extremes(G)
    ax = axis + 2 if axis < 0 else axis  # the matrix dimensions are gone
    return gii_from_extremes(smin, smax, axis=ax)


def condition_number(G: ArrayLike) -> FloatArray:
    """Local condition number K (2.1) = sigma_max / sigma_min (..., ); inf where singular."""
    smin, smax = sv_extremes(_as_matrix("G", G))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(smin > 0.0, smax / smin, np.inf)


def task_scaling(s_task: ArrayLike, rotation: ArrayLike | None = None) -> FloatArray:
    """``S_T = S'_R S'_T`` (2.9), (n, n): the task maxima ``s_task`` (n,) on the diagonal of
    ``S'_T``, rotated into the design matrix's task frame by ``S'_R`` (n, n, orthonormal;
    default identity).  Units of each ``s_task`` entry: those of the task-space force/torque
    component (N or N m)."""
    s = np.asarray(s_task, dtype=np.float64)
    if s.ndim != 1 or s.size == 0 or not np.all(np.isfinite(s)) or np.any(s <= 0.0):
        raise ValueError(f"s_task: expected a 1-D array of positive finite maxima, got {s!r}")
    if rotation is None:
        return np.diag(s)
    R = np.asarray(rotation, dtype=np.float64)
    if R.shape != (s.size, s.size) or not np.all(np.isfinite(R)):
        raise ValueError(f"rotation: expected a finite ({s.size}, {s.size}) matrix, got shape "
                         f"{R.shape}")
    if np.abs(R.T @ R - np.eye(s.size)).max() > 1e-9:
        raise ValueError("rotation: S'_R must be orthonormal (max |R^T R - I| > 1e-9)")
    return R @ np.diag(s)


def normalise(J: ArrayLike, s_joint: ArrayLike, s_task: ArrayLike,
              rotation: ArrayLike | None = None) -> FloatArray:
    """Task-dependent normalised design matrix ``J_hat = S_J J S_T^-T`` (2.10).

    Here ``J`` (..., m, n) is the Jacobian of (2.4), ``f = J^T tau``: m actuators, n task
    coordinates (``qdot = J xdot``), square or not.  Forces and torques are written as
    fractions of their maxima, ``f = S_T df`` (2.5), (2.9), ``tau = S_J dtau`` (2.6), which
    turns (2.4) into ``df = J_hat^T dtau`` (2.8): a unit-free map from unit-bounded actuator
    effort to unit-bounded task effort.  Changing the units of lengths, forces or torques
    rescales ``J``, ``S_J`` and ``S_T`` together and leaves ``J_hat`` unchanged.

    Args:
        J: Jacobian (..., m, n), entries in (actuator unit)/(task unit) of velocity, e.g.
            rad/m, rad/rad, m/m.
        s_joint: actuator maxima (m,), the diagonal of S_J (N m for revolute, N for prismatic
            actuators).
        s_task: task maxima (n,), the diagonal of S'_T (N for forces, N m for moments).
        rotation: S'_R (n, n), orthonormal: the directions of the task maxima in the task
            frame of J (optional; default identity).

    Returns:
        J_hat (..., m, n), dimensionless.
    """
    J = _as_matrix("J", J)
    m, n = J.shape[-2:]
    sj = np.asarray(s_joint, dtype=np.float64)
    if sj.shape != (m,) or not np.all(np.isfinite(sj)) or np.any(sj <= 0.0):
        raise ValueError(f"s_joint: expected {m} positive finite actuator maxima, got {sj!r}")
    ST = task_scaling(s_task, rotation)
    if ST.shape != (n, n):
        raise ValueError(f"s_task: expected {n} task maxima for J with {n} columns, got "
                         f"{ST.shape[0]}")
    # S_T^-T = (S'_R S'_T)^-T = S'_R^-T S'_T^-1 = S'_R diag(1/s)  (S'_R orthonormal)
    ST_invT = np.linalg.inv(ST).T
    return sj[:, None] * J @ ST_invT
