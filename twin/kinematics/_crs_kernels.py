"""Compiled kernels of the CRS A465 kinematics (thesis Chapter 5): the one source of its maths.

:class:`twin.kinematics.crs_a465.CrsA465` calls these for a single pose and for batches;
other compiled code (the 1 kHz control loop) calls the per-pose kernels directly.  Frames,
angles and errata are those of :mod:`twin.kinematics.crs_a465`: Table-5.1 DH angles
theta1..theta6 in rad, transforms 0T6 of the tool frame {6} in the base {0}, metres.

Per-pose kernels (every array float64; results are written into the caller's arrays,
nothing is allocated, so they run inside a compiled loop at no allocation cost)::

    crs_forward(geom, q, T)                      q (6,) -> T (4, 4) = 0T6, eq. (5.7)
    crs_jacobian(geom, q, J)                     q (6,) -> J (6, 6), rows [v; w] in {0}
    crs_inverse(geom, T, Q) -> bool              T (4, 4) -> Q (8, 6); False (and Q all
                                                 NaN) when the wrist centre is out of reach
    crs_select(Q, q_prev, limits, weights, out) -> bool
                                                 Q (8, 6), q_prev (6,) -> out (6,); False
                                                 (and out all NaN) if no row is in limits
    crs_within_limits(q, limits) -> bool         q (6,)

``geom`` is ``[d1, a2, d4, d6]`` (m, Table 5.1), ``limits`` the (6, 2) ``[low, high]``
joint limits in Table-5.1 angles *without* the ``LIMIT_TOL`` slack (the kernels add it),
``weights`` the (6,) effort weights of the tie-break; ``CrsA465().kernel_geometry``,
``.kernel_limits`` and ``.kernel_weights`` give the three arrays.  ``crs_inverse`` does
not validate T (a proper rotation is assumed; :meth:`CrsA465.inverse` checks it).

Batch kernels loop over the per-pose ones, so a batch gives the same bits as one pose at a
time: ``crs_forward_batch(geom, q (N, 6), T (N, 4, 4))``, ``crs_jacobian_batch(geom, q,
J (N, 6, 6))``, ``crs_inverse_batch(geom, T (N, 4, 4), Q (N, 8, 6))``,
``crs_select_batch(Q (N, 8, 6), q_prev (N, 6), limits, weights, out (N, 6)) -> int`` (the
number of poses with a selection) and ``crs_within_limits_batch(q (N, 6), limits,
ok (N,) bool)``.

Bit-for-bit reproducibility: the expressions keep the operation order of the Python-float
implementation they replaced (the 1 kHz loop's golden logs were recorded with it), e.g.
``c4 * 0.0`` terms are kept, not simplified, because they decide the sign of a zero; numba
compiles them without fastmath and calls the C library's sin/cos/atan2 as Python's
``math`` does.  ``tests/test_crs_a465.py::test_kernels_reproduce_pre_kernel_reference``
checks this on ~14 000 recorded cases.  Keep every kernel plain Python (no numba-only
constructs): with ``NUMBA_DISABLE_JIT=1`` they run as written, for debugging.
"""

from __future__ import annotations

import math

import numpy as np

from twin._jit import njit
from twin.kinematics._validate import ROTATION_TOL

__all__ = [
    "LIMIT_TOL",
    "crs_forward",
    "crs_forward_batch",
    "crs_inverse",
    "crs_inverse_batch",
    "crs_jacobian",
    "crs_jacobian_batch",
    "crs_select",
    "crs_select_batch",
    "crs_within_limits",
    "crs_within_limits_batch",
]

_PI = math.pi
_TWO_PI = 2.0 * math.pi
#: Slack (rad) on joint limits so a solution lying exactly on a limit survives rounding.
LIMIT_TOL = 1e-9
#: |D| may exceed 1 by this much from rounding at the workspace boundary and still count.
_REACH_TOL = 1e-12
#: Below this |sin theta5| the wrist is singular and theta4 is set to 0 (theta6 absorbs it).
_WRIST_EPS = 1e-12
#: select() treats |sin theta5| below this as singular (theta4 there is noise of ~1e-16/|S5|).
_SELECT_WRIST_EPS = 1e-9
#: select(): distances, then efforts, within this (rad, resp. weighted rad) are ties.
_TIE = 1e-9

# Branch table of the eight solutions, row k = 4*arm + 2*elbow + wrist (thesis numbering
# k + 1).  Per arm/elbow pair c = 2*arm + elbow: the sign of the radial coordinate of the
# wrist centre along x1 (arm 0 = right, theta1 = atan2(py, px)), theta1's offset (the left
# arm's atan2(-py, -px) = atan2(py, px) + pi) and the sign of cos(theta3).  Thesis (5.14)
# "-sqrt" inside atan2(., D) + pi/2 means cos(theta3) = +sqrt(1 - D^2); the right-arm
# elbow-up (5.14) and left-arm elbow-up (5.35) are mirror images, hence [+, -, -, +].
_ARM_SIGN = (1.0, 1.0, -1.0, -1.0)
_ARM_ANGLE = (0.0, 0.0, _PI, _PI)
_C3_SIGN = (1.0, -1.0, -1.0, 1.0)
# Wrist solution #1 has sin(theta5) <= 0 (5.18), #2 has sin(theta5) >= 0 (5.21).
_WRIST_SIGN = (-1.0, 1.0)


@njit
def _div(a, b):
    """a / b with IEEE results for b = 0 (inf or NaN) also when run as plain Python."""
    if b != 0.0:
        return a / b
    if a == 0.0 or a != a:
        return math.nan
    return math.copysign(math.inf, a) * math.copysign(1.0, b)


@njit
def _wrap(t):
    """Angle in (-3 pi, 3 pi] -> (-pi, pi]."""
    return t - _TWO_PI if t > _PI else (t + _TWO_PI if t <= -_PI else t)


@njit
def _comb(a, u, b, v):
    """a u + b v of 3-vectors u, v (tuples) and coefficients a, b."""
    return (a * u[0] + b * v[0], a * u[1] + b * v[1], a * u[2] + b * v[2])


# ------------------------------------------------------------------ forward, Jacobian
@njit
def _chain(geom, q):
    """Origins and axes of frames {2}..{6} in {0}: (o2, z2, z3, z4, z5, pc, x6, y6, p).

    Closed form of the product (5.1)-(5.6) (with d1 and a2*S2 restored, errata (5.1) and
    (5.2)): each frame's axes are rotated combinations of the previous ones.  z2 = z1
    (joints 2 and 3 are parallel), z6 = z5, pc = o4 = o5 is the wrist centre, p = o6.
    """
    d1, a2, d4, d6 = geom[0], geom[1], geom[2], geom[3]
    c1, c2, c3 = math.cos(q[0]), math.cos(q[1]), math.cos(q[2])
    c4, c5, c6 = math.cos(q[3]), math.cos(q[4]), math.cos(q[5])
    s1, s2, s3 = math.sin(q[0]), math.sin(q[1]), math.sin(q[2])
    s4, s5, s6 = math.sin(q[3]), math.sin(q[4]), math.sin(q[5])
    c23, s23 = c2 * c3 - s2 * s3, s2 * c3 + c2 * s3
    o2 = (a2 * c1 * c2, a2 * s1 * c2, d1 + a2 * s2)
    x3 = (c1 * c23, s1 * c23, s23)
    y3 = (s1, -c1, 0.0)  # = z1 = z2
    z3 = (c1 * s23, s1 * s23, -c23)  # forearm direction
    x4, z4 = _comb(c4, x3, s4, y3), _comb(c4, y3, -s4, x3)  # y4 = -z3
    x5, z5 = _comb(c5, x4, -s5, z3), _comb(s5, x4, c5, z3)  # y5 = z4
    x6, y6 = _comb(c6, x5, s6, z4), _comb(c6, z4, -s6, x5)  # z6 = z5
    pc = (o2[0] + d4 * z3[0], o2[1] + d4 * z3[1], o2[2] + d4 * z3[2])
    p = (pc[0] + d6 * z5[0], pc[1] + d6 * z5[1], pc[2] + d6 * z5[2])
    return o2, y3, z3, z4, z5, pc, x6, y6, p


@njit
def crs_forward(geom, q, T):
    """Tool frame {6} in {0}, eq. (5.7): writes the 4x4 homogeneous transform into T.

    Args:
        geom: (4,) [d1, a2, d4, d6], m.
        q: (6,) Table-5.1 angles, rad.
        T: (4, 4) output, 0T6 (columns x6, y6, z6, tool point; last row [0 0 0 1]).
    """
    _, _, _, _, z5, _, x6, y6, p = _chain(geom, q)
    for i in range(3):
        T[i, 0] = x6[i]
        T[i, 1] = y6[i]
        T[i, 2] = z5[i]
        T[i, 3] = p[i]
    T[3, 0] = 0.0
    T[3, 1] = 0.0
    T[3, 2] = 0.0
    T[3, 3] = 1.0


@njit
def _column(col, z, r):
    """A column (6,) of the Jacobian, [z x r; z]."""
    col[0] = z[1] * r[2] - z[2] * r[1]
    col[1] = z[2] * r[0] - z[0] * r[2]
    col[2] = z[0] * r[1] - z[1] * r[0]
    col[3] = z[0]
    col[4] = z[1]
    col[5] = z[2]


@njit
def crs_jacobian(geom, q, J):
    """Geometric Jacobian of the tool point: column i = [z_{i-1} x (p - o_{i-1}); z_{i-1}].

    Args:
        geom: (4,) [d1, a2, d4, d6], m.
        q: (6,) Table-5.1 angles, rad.
        J: (6, 6) output: rows [v; w] (linear velocity of the tool point, angular velocity
            of {6}, both in {0}) per unit joint rate; columns are joints 1..6.
    """
    o2, z2, z3, z4, z5, pc, _, _, p = _chain(geom, q)
    r1 = (p[0], p[1], p[2] - geom[0])  # p - o1 (o0 = 0, o1 = d1 z0)
    r2 = (p[0] - o2[0], p[1] - o2[1], p[2] - o2[2])  # p - o2, o3 = o2
    r4 = (p[0] - pc[0], p[1] - pc[1], p[2] - pc[2])  # p - o4, o5 = o4
    _column(J[:, 0], (0.0, 0.0, 1.0), p)
    _column(J[:, 1], z2, r1)
    _column(J[:, 2], z2, r2)
    _column(J[:, 3], z3, r2)
    _column(J[:, 4], z4, r4)
    _column(J[:, 5], z5, r4)


# ------------------------------------------------------------------ inverse
@njit
def _ik_centre(geom, z6, p):
    """(reach, (rho, h, D, atan2(py, px), ux, uy, |cos theta3|, a2 + d4 D)) of a pose."""
    d1, a2, d4, d6 = geom[0], geom[1], geom[2], geom[3]
    px, py, pz = p[0] - d6 * z6[0], p[1] - d6 * z6[1], p[2] - d6 * z6[2]  # (5.9)-(5.11)
    rho, h = math.sqrt(px * px + py * py), pz - d1
    # (5.13); a2 * a2 equals the a2**2 of the code this replaced for Table 5.1's values.
    D = (rho * rho + h * h - a2 * a2 - d4 * d4) / (2.0 * a2 * d4)
    reach = abs(D) <= 1.0 + _REACH_TOL
    D = -1.0 if D < -1.0 else (1.0 if D > 1.0 else D)  # NaN stays NaN
    on_axis = rho == 0.0  # shoulder singularity: any theta1 works, take 0 / pi
    # Unit vector towards the wrist centre (the right arm's x1) and cos(theta3) unsigned.
    ux = 1.0 if on_axis else px / rho
    uy = 0.0 if on_axis else py / rho
    return reach, (rho, h, D, math.atan2(py, px), ux, uy, math.sqrt(1.0 - D * D), a2 + d4 * D)


@njit
def _ik_arm(d4, x6, z6, c, arm_sign, arm_angle, c3_sign):
    """theta1, theta2 of an arm/elbow pair and the wrist quantities, (5.12)-(5.16)
    corrected (theta3 = atan2(D, C3) depends on the sign of C3 only: the caller has it).

    Returns (theta1, theta2, singular wrist, C4, S4, C5, S5, theta6 atan2 arguments y and
    x, R31); theta1, theta2 not yet wrapped.
    """
    rho, h, D, t1, ux, uy, sq, A = c
    # (5.12) swaps atan2's arguments: the right arm has x1 horizontal towards the wrist
    # centre, the left arm x1 away from it.
    t1 = t1 + arm_angle
    c1, s1 = arm_sign * ux, arm_sign * uy
    c3 = c3_sign * sq
    # Arm plane: (r, h) = (A C2 + B S2, A S2 - B C2) with A = a2 + d4 S3, B = d4 C3 and
    # r the wrist-centre radius signed by arm.  Solving for (C2, S2) is (5.15) for the
    # right arm and also holds for the left, unlike (5.36).
    r, B = arm_sign * rho, d4 * c3
    cn, sn = A * r - B * h, A * h + B * r
    n2 = math.sqrt(cn * cn + sn * sn)
    c2, s2 = _div(cn, n2), _div(sn, n2)
    t2 = math.atan2(sn, cn)
    c23, s23 = c2 * c3 - s2 * D, s2 * c3 + c2 * D
    # 3R6 = 0R3^T 0R6 (5.16), columns 3 and 1, with the axes of 0R3 from _chain.
    xx, xy, xz = x6
    zx, zy, zz = z6
    u6x, u6z = c1 * xx + s1 * xy, c1 * zx + s1 * zy
    r11, r21, r31 = c23 * u6x + s23 * xz, s1 * xx - c1 * xy, s23 * u6x - c23 * xz
    r13, r23, r33 = c23 * u6z + s23 * zz, s1 * zx - c1 * zy, s23 * u6z - c23 * zz
    # 3R6 column 3 = (C4 S5, S4 S5, C5): (5.17)/(5.18) for #1 (S5 <= 0), (5.20)/(5.21)
    # for #2; |(R13, R23)| replaces sqrt(1 - R33^2) as it stays accurate near R33 = +-1.
    hyp2 = r13 * r13 + r23 * r23
    hyp = math.sqrt(hyp2)
    deg = hyp <= _WRIST_EPS
    c4 = 1.0 if deg else r13 / hyp
    s4 = 0.0 if deg else r23 / hyp
    n5 = math.sqrt(hyp2 + r33 * r33)
    c5, s5 = _div(r33, n5), _div(hyp, n5)
    # theta6 from 5R6 = (3R4 4R5)^T 3R6 instead of (5.19)/(5.22), which become
    # atan2(0, 0) at the singularity; elsewhere they agree (tests/test_crs_a465.py).
    # Its arguments are computed for wrist #2 without singularity, (C4, S4, S5) >= 0:
    # the wrist sign flips them exactly (a product by -1 only changes the sign).
    t6y, t6x = c4 * r21 - s4 * r11, c5 * (c4 * r11 + s4 * r21)
    return t1, t2, deg, c4, s4, c5, s5, t6y, t6x, r31


@njit
def crs_inverse(geom, T, Q):
    """All eight inverse-kinematics solutions, thesis §5.3 (5.9)-(5.52), corrected.

    Args:
        geom: (4,) [d1, a2, d4, d6], m.
        T: (4, 4) desired 0T6 (tool point); its rotation is assumed proper (not checked).
        Q: (8, 6) output, Table-5.1 angles in (-pi, pi]; row k is thesis solution k + 1
            (k = 4*arm + 2*elbow + wrist).  At a wrist singularity (sin theta5 = 0)
            theta4 = 0 and theta6 carries the whole rotation about the tool axis.

    Returns:
        False, with every row NaN, where the wrist centre is out of reach (|D| > 1).
    """
    x6 = (T[0, 0], T[1, 0], T[2, 0])
    z6 = (T[0, 2], T[1, 2], T[2, 2])
    p = (T[0, 3], T[1, 3], T[2, 3])
    reach, c = _ik_centre(geom, z6, p)
    if not reach:
        for k in range(8):
            for j in range(6):
                Q[k, j] = math.nan
        return False
    # sin theta3 = D; atan2(D, C3) equals (5.14)/(5.24) up to 2*pi.  Two of the four pairs
    # share each sign of C3 (the same call, so the same bits: computed once).
    D, sq = c[2], c[6]
    t3_pos, t3_neg = _wrap(math.atan2(D, sq)), _wrap(math.atan2(D, -sq))
    for pair in range(4):
        c3_sign = _C3_SIGN[pair]
        t1, t2, deg, c4, s4, c5, s5, t6y, t6x, r31 = _ik_arm(
            geom[2], x6, z6, c, _ARM_SIGN[pair], _ARM_ANGLE[pair], c3_sign)
        t1, t2 = _wrap(t1), _wrap(t2)
        t3 = t3_pos if c3_sign > 0.0 else t3_neg
        for wrist in range(2):
            ws = _WRIST_SIGN[wrist]
            sw = 1.0 if deg else ws  # at the singularity theta4 = 0 for both wrists
            s5w = ws * s5
            k = 2 * pair + wrist
            Q[k, 0] = t1
            Q[k, 1] = t2
            Q[k, 2] = t3
            Q[k, 3] = _wrap(math.atan2(sw * s4, sw * c4))
            Q[k, 4] = _wrap(math.atan2(s5w, c5))
            Q[k, 5] = _wrap(math.atan2(sw * t6y, sw * t6x - s5w * r31))
    return True


@njit
def _transform_ok(T):
    """True if the float checks clearly accept T as a homogeneous transform.

    The tests of ``_validate.as_transform`` (finite; last row [0 0 0 1] as ``np.allclose``
    with atol 1e-9, rtol 1e-5; R^T R = I and det R = 1 within ``ROTATION_TOL``) in floats,
    with a 1e-12 margin for the rounding differences to numpy's matmul and LU determinant.
    False sends the caller to ``as_transform`` itself, so what is accepted and every error
    message stay identical.
    """
    for i in range(4):
        for j in range(4):
            if not math.isfinite(T[i, j]):
                return False
    if not (abs(T[3, 0]) <= 1e-9 and abs(T[3, 1]) <= 1e-9 and abs(T[3, 2]) <= 1e-9
            and abs(T[3, 3] - 1.0) <= 1e-9 + 1e-5):
        return False
    a, b, c = T[0, 0], T[0, 1], T[0, 2]
    d, e, f = T[1, 0], T[1, 1], T[1, 2]
    g, h, i = T[2, 0], T[2, 1], T[2, 2]
    tol = ROTATION_TOL - 1e-12
    det = a * (e * i - f * h) - d * (b * i - c * h) + g * (b * f - c * e)
    return (abs(a * a + d * d + g * g - 1.0) <= tol and abs(b * b + e * e + h * h - 1.0) <= tol
            and abs(c * c + f * f + i * i - 1.0) <= tol and abs(a * b + d * e + g * h) <= tol
            and abs(a * c + d * f + g * i) <= tol and abs(b * c + e * f + h * i) <= tol
            and abs(det - 1.0) <= tol)


# ------------------------------------------------------------------ selection
@njit
def _candidate(row, q_prev, limits, V):
    """A row (6,) of Q as select() sees it: its distance to q_prev (NaN if it has no
    in-limit equivalent), V its angles.

    At a wrist singularity (|sin theta5| < 1e-9) only theta4 + theta6 (theta4 - theta6 at
    cos theta5 < 0) is defined and inverse() returns theta4 = 0: theta4 of q_prev is kept
    and the rest of the rotation about the tool axis moved into theta6, so that a path
    through the singularity does not spin the wrist.  Then each joint becomes its 2 pi
    equivalent within [low - LIMIT_TOL, high + LIMIT_TOL] nearest q_prev: every range is at
    most 2 pi wide, so the candidates are v0, the lowest one >= low, if v0 <= high, and
    v0 + 2 pi for a range of exactly 2 pi (J4, J6 at +-180 deg).  A NaN angle has none.
    """
    t4, t6 = row[3], row[5]
    if abs(math.sin(row[4])) < _SELECT_WRIST_EPS:
        shift = t4 - q_prev[3]
        t4 = t4 - shift
        t6 = t6 + shift * (1.0 if math.cos(row[4]) >= 0.0 else -1.0)
    for j in range(6):
        v = t4 if j == 3 else (t6 if j == 5 else row[j])
        lo, hi = limits[j, 0] - LIMIT_TOL, limits[j, 1] + LIMIT_TOL
        x = (v - lo) / _TWO_PI
        if 0.0 <= x < 1.0:  # floor(x) = 0: v itself (the common case)
            v0 = v
        elif x == x:
            v0 = v - _TWO_PI * np.floor(x)
        else:  # NaN
            return math.nan
        if v0 > hi:
            return math.nan
        v1 = v0 + _TWO_PI
        vp = q_prev[j]
        V[j] = v1 if v1 <= hi and abs(v1 - vp) < abs(v0 - vp) else v0
    d0, d1, d2 = V[0] - q_prev[0], V[1] - q_prev[1], V[2] - q_prev[2]
    d3, d4, d5 = V[3] - q_prev[3], V[4] - q_prev[4], V[5] - q_prev[5]
    # The summation order of np.linalg.norm, as the batch code this replaced had.
    return math.sqrt(d0 * d0 + (d1 * d1 + d2 * d2 + d3 * d3 + d4 * d4 + d5 * d5))


@njit
def _effort(V, q_prev, weights):
    """sum_i w_i |V_i - q_prev_i|, summed left to right as Python 3.11's ``sum()`` in the
    one-pose code this replaced (3.12's ``sum()`` is compensated; the effort only breaks
    ties in distance, see docs/crs_a465_notes.md)."""
    e = 0.0
    for j in range(6):
        e += weights[j] * abs(V[j] - q_prev[j])
    return e


@njit
def crs_select(Q, q_prev, limits, weights, out):
    """Pick the solution nearest ``q_prev`` within joint limits (thesis §5.3 last para).

    Each candidate row becomes its in-limit 2 pi equivalent nearest q_prev (see
    :func:`_candidate`, also for the wrist singularity).  Among candidates that are finite
    and within limits the smallest Euclidean distance to q_prev wins; ties (1e-9 rad) go
    to the lower effort sum_i w_i |dq_i|, then to the lower index.  Nothing is allocated:
    the angles of a candidate are recomputed into ``out`` when they are needed again.

    Args:
        Q: (8, 6) candidates, e.g. from :func:`crs_inverse` (NaN rows allowed, no inf).
        q_prev: (6,) previous Table-5.1 joint angles, rad, finite.
        limits: (6, 2) [low, high] joint limits, rad, without the LIMIT_TOL slack.
        weights: (6,) effort weights.
        out: (6,) output: the chosen angles (not wrapped: the in-limit equivalents).

    Returns:
        False, with ``out`` all NaN, if no candidate is within limits.
    """
    # Every candidate once, written out (a tuple of the eight distances, NaN where a row
    # has no in-limit equivalent: no array is allocated, q_prev is finite).
    d0 = _candidate(Q[0], q_prev, limits, out)
    d1 = _candidate(Q[1], q_prev, limits, out)
    d2 = _candidate(Q[2], q_prev, limits, out)
    d3 = _candidate(Q[3], q_prev, limits, out)
    d4 = _candidate(Q[4], q_prev, limits, out)
    d5 = _candidate(Q[5], q_prev, limits, out)
    d6 = _candidate(Q[6], q_prev, limits, out)
    d7 = _candidate(Q[7], q_prev, limits, out)
    dist = (d0, d1, d2, d3, d4, d5, d6, d7)
    n_valid, nearest = 0, math.inf
    for k in range(8):
        if dist[k] == dist[k]:
            if n_valid == 0 or dist[k] < nearest:
                nearest = dist[k]
            n_valid += 1
    if n_valid == 0:
        for j in range(6):
            out[j] = math.nan
        return False
    near = nearest + _TIE
    n_near, first = 0, 0
    for k in range(8):
        if dist[k] <= near:
            if n_near == 0:
                first = k
            n_near += 1
    if n_near > 1:  # a tie in distance: the first candidate of least effort
        least = math.inf
        for k in range(first, 8):
            if dist[k] <= near:
                _candidate(Q[k], q_prev, limits, out)
                e = _effort(out, q_prev, weights)
                if k == first or e < least:
                    least = e
        least = least + _TIE
        for k in range(first, 8):
            if dist[k] <= near:
                _candidate(Q[k], q_prev, limits, out)
                if _effort(out, q_prev, weights) <= least:
                    return True
    _candidate(Q[first], q_prev, limits, out)
    return True


@njit
def crs_within_limits(q, limits):
    """True if every joint of ``q`` (6,) is within ``limits`` (6, 2) +- LIMIT_TOL."""
    for j in range(6):
        if not (q[j] >= limits[j, 0] - LIMIT_TOL and q[j] <= limits[j, 1] + LIMIT_TOL):
            return False
    return True


# ------------------------------------------------------------------ batches
@njit
def crs_forward_batch(geom, q, T):
    """:func:`crs_forward` of q (N, 6) into T (N, 4, 4)."""
    for n in range(q.shape[0]):
        crs_forward(geom, q[n], T[n])


@njit
def crs_jacobian_batch(geom, q, J):
    """:func:`crs_jacobian` of q (N, 6) into J (N, 6, 6)."""
    for n in range(q.shape[0]):
        crs_jacobian(geom, q[n], J[n])


@njit
def crs_inverse_batch(geom, T, Q):
    """:func:`crs_inverse` of T (N, 4, 4) into Q (N, 8, 6)."""
    for n in range(T.shape[0]):
        crs_inverse(geom, T[n], Q[n])


@njit
def crs_select_batch(Q, q_prev, limits, weights, out):
    """:func:`crs_select` of Q (N, 8, 6), q_prev (N, 6) into out (N, 6); the number of
    poses with a selection."""
    found = 0
    for n in range(Q.shape[0]):
        if crs_select(Q[n], q_prev[n], limits, weights, out[n]):
            found += 1
    return found


@njit
def crs_within_limits_batch(q, limits, ok):
    """:func:`crs_within_limits` of q (N, 6) into the bool array ok (N,)."""
    for n in range(q.shape[0]):
        ok[n] = crs_within_limits(q[n], limits)


# ------------------------------------------------------------------ CrsA465's entry points
# One compiled call per public call: validation of the input and the kernel together.
@njit
def _all_finite(x):
    for v in x.flat:  # (ravel: a reshape, a C helper call of ~30 ns)
        if not math.isfinite(v):
            return False
    return True


@njit
def _forward_checked(geom, q, T):
    """crs_forward if q is finite (False otherwise, T untouched)."""
    if not _all_finite(q):
        return False
    crs_forward(geom, q, T)
    return True


@njit
def _jacobian_checked(geom, q, J):
    """crs_jacobian if q is finite (False otherwise, J untouched)."""
    if not _all_finite(q):
        return False
    crs_jacobian(geom, q, J)
    return True


@njit
def _inverse_checked(geom, T, Q):
    """crs_inverse if :func:`_transform_ok` accepts T (False otherwise, Q untouched)."""
    if not _transform_ok(T):
        return False
    crs_inverse(geom, T, Q)
    return True


@njit
def _inverse_batch_checked(geom, T, Q):
    """crs_inverse_batch if :func:`_transform_ok` accepts every T (False otherwise, Q
    untouched)."""
    for n in range(T.shape[0]):
        if not _transform_ok(T[n]):
            return False
    crs_inverse_batch(geom, T, Q)
    return True


@njit
def _within_limits_checked(q, limits):
    """crs_within_limits if q is finite: 1 or 0; -1 if q is not finite."""
    if not _all_finite(q):
        return -1
    return 1 if crs_within_limits(q, limits) else 0


@njit
def _select_checked(Q, q_prev, limits, weights, out):
    """crs_select after select()'s input checks: 1 if Q holds an infinity, 2 if q_prev is
    not finite (out untouched), else 0."""
    for v in Q.flat:
        if math.isinf(v):
            return 1
    if not _all_finite(q_prev):
        return 2
    crs_select(Q, q_prev, limits, weights, out)
    return 0
