"""numba kernels of the haptic master's and the five-bars' kinematics (one source of the maths).

``HapticMaster`` and the five-bars call these for one pose and for batches; other compiled
code (the 1 kHz control loop) calls the per-pose kernels directly inside its own kernels.
Every kernel is declared with :func:`twin._jit.njit` (on-disk cache, numpy error model, no
fastmath): results are IEEE double arithmetic in the order written here, which is the
order of the component-wise float code they replaced (commit 563e1c4), and the math
functions are the C library's (glibc libm), as Python's ``math`` module calls them, so a
one-pose result equals that code's bit for bit.  ``math.hypot`` is the exception: CPython
computes it itself (``vector_norm``), and so does :func:`_hypot` here.  With
``NUMBA_DISABLE_JIT=1`` the kernels run as the plain Python they are (inputs are read with
``float()`` and divisions, square roots and arc-cosines go through guards, so that Python
floats neither raise nor warn where IEEE arithmetic gives inf or NaN).

Frames: five-bar kernels work in the five-bar's base {b} (waist axis x; see
``twin.kinematics.fivebar``); master kernels in the master's base {B} (see
``twin.kinematics.master``).  Units: m, rad, N, N m.

Geometry array ``geom`` (float64, C-contiguous, ``GEOMETRY_SIZE`` entries; indices are the
module constants):

====  ===========  ================================================================
 idx  name         meaning
====  ===========  ================================================================
 0    KIND         five-bar type: 0 general (§3.10), 1 modified (§3.4, l1 = 0: the
                   general equations), 2 extended-l3 (§3.7)
 1-5  L1..L5       link lengths l1..l5 (m); extended: l1 = 0, l4 = l2
 6    ASSEMBLY     assembly mode +-1 (1 for the extended five-bar)
 7    WM_A         working mode of the arm at -l1 (shoulder q2); extended: its mode
 8    WM_B         working mode of the arm at +l1 (shoulder q3); 1 for extended
 9    L6           master: half the distance between the two five-bar bases (m)
 10   L7           master: half the stylus length between the tip joints (m)
====  ===========  ================================================================

Get it from ``HapticMaster().kernel_geometry`` or ``FiveBar(...).kernel_geometry`` (a
five-bar's has NaN for L6, L7; every five-bar kernel also accepts a master's array).

Per-pose kernels (arrays float64, C-contiguous; outputs preallocated and written in full):

* ``master_forward(geom, q, T) -> residual``: q (7,) motor angles A1..A7 (rad); writes
  T (4, 4) = T_B_6, the stylus frame {6} in {B} (NaN where a five-bar cannot close);
  returns the closure residual |top - bottom| - 2 l7 (m).
* ``master_tips(geom, q, top, bottom) -> residual``: writes the five-bar tips (3,) in {B}.
* ``master_jacobian(geom, q, J)``: writes J (7, 6), ``qdot = J [v; w]`` of O6 in {B}.
* ``master_joint_torques(geom, q, wrench, tau)``: writes tau (7,) (N m), the minimum-norm
  solution of J^T tau = wrench [f; m] (N, N m) at O6 in {B}; NaN where J is not finite or
  J^T J is not positive definite.
* ``master_joint_torques_many(geom, q, W, tau)``: one pose, wrenches W (K, 6), tau (K, 7).
* ``master_inverse(geom, T, q)``: T (4, 4) = T_B_6; writes q (7,), all NaN if unreachable.
* ``master_wrist_angles(geom, q, out)``: writes [theta4, theta5, theta6] (3,) (rad).
* ``master_fivebar_distance(geom, q)``, ``master_wrist_distance(geom, q)``,
  ``master_singularity_distance(geom, q)`` -> float in [0, 1].
* ``fivebar_forward(geom, q, p)``: q (3,) [q1, q2, q3], writes O3 p (3,) in {b}.
* ``fivebar_inverse(geom, p, q)``: writes q (3,), all NaN where unreachable.
* ``fivebar_jacobian(geom, q, J)`` (qdot = J pdot) and ``fivebar_inverse_jacobian(geom, q,
  Ji)`` (pdot = Ji qdot): (3, 3).
* ``fivebar_distal_frame(geom, q, R)``: rotation of frame {3} in {b} (3, 3).
* ``fivebar_elbows(geom, q, o2, o4)``: elbows O2, O4 (3,) in {b} (general five-bars).
* ``fivebar_singularity_distance(geom, q) -> float``: reciprocal condition number of Ji.
* ``min_norm_solve(J, w, tau, A)``: tau = J (J^T J)^-1 w for J (m, n), w (n,), tau (m,),
  with scratch A (n + 1, n); returns False (tau NaN) where J is not finite or J^T J is not
  positive definite.

Batched kernels take the same geometry and arrays with a leading pose axis N and call the
per-pose kernels in a loop (one source of the maths; a batch equals the one-pose calls bit
for bit):

* ``master_forward_batch(geom, Q, T, residual)``: Q (N, 7), T (N, 4, 4), residual (N,);
* ``master_tips_batch(geom, Q, top, bottom, residual)``: top, bottom (N, 3);
* ``master_jacobian_batch(geom, Q, J)``: J (N, 7, 6);
* ``master_joint_torques_batch(geom, Q, W, tau)``: one wrench per pose, W (N, 6), tau (N, 7);
* ``master_inverse_batch(geom, T, Q)``; ``master_wrist_angles_batch(geom, Q, out)`` (N, 3);
* ``master_fivebar_distance_batch``, ``master_wrist_distance_batch``,
  ``master_singularity_distance_batch`` ``(geom, Q, out)``: out (N,);
* ``fivebar_{forward, inverse, jacobian, inverse_jacobian, distal_frame,
  singularity_distance}_batch(geom, X, out)`` and ``fivebar_elbows_batch(geom, Q, O2, O4)``;
  ``fivebar_plane_batch(geom, q2, q3, out)``: plane coordinates out (N, 2) = [x, rho];
* ``min_norm_solve_batch(J, W, tau)``: J (N, m, n), W (N, n), tau (N, m).

The ``api_*`` kernels are per-pose kernels with the public API's input checks folded in
(they return a status instead of computing on a non-finite input or a pose the validator
must see), for the Python wrappers only.

Callers compiled in other files embed these kernels in their own machine code; numba's
own cache would not notice an edit here, which is why ``twin._jit`` names the cache
directory by a hash of the package's sources.
"""

from __future__ import annotations

import math

import numpy as np

from twin._jit import njit

# -- geometry layout ------------------------------------------------------------------------
KIND, L1, L2, L3, L4, L5, ASSEMBLY, WM_A, WM_B, L6, L7 = range(11)
GEOMETRY_SIZE = 11
GENERAL, MODIFIED, EXTENDED = 0.0, 1.0, 2.0

NAN = math.nan
INF = math.inf
#: Rotation tolerance of twin.kinematics._validate (ROTATION_TOL): the inverse's fast input
#: check accepts only poses well inside it and leaves the rest to the exact validator.
_ROT_FAST = 0.25e-6
#: Jacobi sweeps for the 3x3 singular values (quadratic convergence: 4-6 are used).
_SWEEPS = 30
_EPS = 2.220446049250313e-16


# -- scalar helpers (IEEE semantics, also as plain Python) ----------------------------------
@njit
def _div(a, b):
    # IEEE a / b written out: as plain Python a / 0.0 raises instead of giving inf or NaN.
    if b != 0.0:
        return a / b
    if a == 0.0 or a != a:
        return NAN
    return math.copysign(INF, a) * math.copysign(1.0, b)


@njit
def _sqrt(x):
    return math.sqrt(x) if x >= 0.0 else NAN


@njit
def _acos(x):
    return math.acos(x) if (x >= -1.0 and x <= 1.0) else NAN


@njit
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return NAN


@njit
def _hypot(x, y):
    """Python 3.11's ``math.hypot(x, y)`` (CPython's ``vector_norm``), bit for bit.

    CPython does not call the C library's hypot: it scales by a power of two, squares and
    sums without loss (Veltkamp-Dekker splitting, three compensation terms) and corrects
    the square root once; glibc's hypot differs from it in the last bit for ~0.3 % of
    inputs.
    """
    t27 = 134217729.0  # 2**27 + 1, the Veltkamp splitter
    ax, ay = abs(x), abs(y)
    found_nan = ax != ax or ay != ay
    mx = 0.0
    if ax > mx:
        mx = ax
    if ay > mx:
        mx = ay
    if mx == INF:
        return mx
    if found_nan:
        return NAN
    if mx == 0.0:
        return mx
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    max_e = math.frexp(mx)[1]
    if max_e < -1023:  # largest component subnormal: divide by it instead of scaling
        for v in (ax, ay):
            s = v / mx
            s = s * s
            old = csum
            csum += s
            frac1 += (old - csum) + s
        return mx * math.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    for v in (ax, ay):
        s = v * scale
        t = s * t27
        hi = t - (t - s)
        lo = s - hi
        s = hi * hi
        old = csum
        csum += s
        frac1 += (old - csum) + s
        s = 2.0 * hi * lo
        old = csum
        csum += s
        frac2 += (old - csum) + s
        frac3 += lo * lo
    h = math.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * t27
    hi = t - (t - h)
    lo = h - hi
    s = -hi * hi
    old = csum
    csum += s
    frac1 += (old - csum) + s
    s = -2.0 * hi * lo
    old = csum
    csum += s
    frac2 += (old - csum) + s
    s = -lo * lo
    old = csum
    csum += s
    frac3 += (old - csum) + s
    s = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + s / (2.0 * h)) / scale


@njit
def _finite(a):
    """All entries of a 1-D array finite."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


# -- 3-vectors as tuples ----------------------------------------------------------------------
@njit
def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@njit
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit
def _scale(s, a):
    return (s * a[0], s * a[1], s * a[2])


@njit
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@njit
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@njit
def _unit(a):
    n = _sqrt(_dot(a, a))
    return (_div(a[0], n), _div(a[1], n), _div(a[2], n))


# -- five-bar, in its plane (x along the waist axis, rho radial) ------------------------------
@njit
def _plane(g, q2, q3):
    """Plane coordinates (x, rho) of O3 from the shoulder angles; NaN where the loop cannot
    close."""
    if g[KIND] == EXTENDED:
        # Parallelogram (§3.7): O3 = l2 e(q3) + l3 e(q2).
        l2, l3 = float(g[L2]), float(g[L3])
        return (l2 * math.cos(q3) + l3 * math.cos(q2), l2 * math.sin(q3) + l3 * math.sin(q2))
    l1, l2, l3, l4, l5 = float(g[L1]), float(g[L2]), float(g[L3]), float(g[L4]), float(g[L5])
    # Circle-circle intersection |O3-O4| = l4, |O3-O2| = l3 (replaces (3.133)-(3.137)).
    o2x, o2y = l1 + l2 * math.cos(q3), l2 * math.sin(q3)
    o4x, o4y = -l1 + l5 * math.cos(q2), l5 * math.sin(q2)
    ex, ey = o2x - o4x, o2y - o4y
    d2 = ex * ex + ey * ey
    a = _div(l4 * l4 - l3 * l3 + d2, 2.0 * _sqrt(d2))
    h = float(g[ASSEMBLY]) * _sqrt(l4 * l4 - a * a)
    d = _sqrt(d2)
    # (ex, ey)/d is the unit vector O4 -> O2; its left normal is (-ey, ex)/d.
    return o4x + _div(a * ex - h * ey, d), o4y + _div(a * ey + h * ex, d)


@njit
def _plane_inverse(g, x, rho):
    """Shoulder angles (q2, q3) placing O3 at (x, rho); NaN where unreachable."""
    if g[KIND] == EXTENDED:
        # Two-link inverse of l2, l3 (replaces (3.96)-(3.108), erratum E7).
        l2, l3 = float(g[L2]), float(g[L3])
        cpsi = (x * x + rho * rho - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        psi = float(g[WM_A]) * _acos(cpsi)
        q3 = math.atan2(rho, x) - math.atan2(l3 * math.sin(psi), l2 + l3 * math.cos(psi))
        return q3 + psi, q3
    l1, l2, l3, l4, l5 = float(g[L1]), float(g[L2]), float(g[L3]), float(g[L4]), float(g[L5])
    sa, sb = float(g[WM_A]), float(g[WM_B])
    # Arm at -l1 (q2): (3.139), (3.141), (3.143) with atan2/acos, not tan^-1 (erratum E5).
    dxa = x + l1
    da2 = dxa * dxa + rho * rho
    beta = _acos(_div(l5 * l5 + da2 - l4 * l4, 2.0 * l5 * _sqrt(da2)))
    # Arm at +l1 (q3): (3.140), (3.142), (3.144).
    dxb = x - l1
    db2 = dxb * dxb + rho * rho
    gamma = _acos(_div(l2 * l2 + db2 - l3 * l3, 2.0 * l2 * _sqrt(db2)))
    return math.atan2(rho, dxa) + sa * beta, math.atan2(rho, dxb) - sb * gamma


@njit
def _rates(g, q2, q3, x, rho):
    """(Jp, Jpi) flattened row-major: [q2dot, q3dot] = Jp [xdot, rhodot], Jpi its inverse."""
    if g[KIND] == EXTENDED:
        # v = l3 e_perp(q2) q2dot + l2 e_perp(q3) q3dot.
        l2, l3 = float(g[L2]), float(g[L3])
        ax, ay = -l3 * math.sin(q2), l3 * math.cos(q2)
        bx, by = -l2 * math.sin(q3), l2 * math.cos(q3)
        det = ax * by - ay * bx  # l2 l3 sin(q3 - q2)
        return ((_div(by, det), _div(-bx, det), _div(-ay, det), _div(ax, det)),
                (ax, bx, ay, by))
    l1, l2, l5 = float(g[L1]), float(g[L2]), float(g[L5])
    # Differentiate |O3-O2|^2 = l3^2 and |O3-O4|^2 = l4^2 (replaces (3.150)-(3.163)):
    #   d3 . (v - O2dot) = 0 with O2dot = q3dot l2 e_perp(q3); likewise d4 with l5, q2.
    c2, s2, c3, s3 = math.cos(q2), math.sin(q2), math.cos(q3), math.sin(q3)
    d3x, d3y = x - (l1 + l2 * c3), rho - l2 * s3
    d4x, d4y = x - (-l1 + l5 * c2), rho - l5 * s2
    b3 = l2 * (d3y * c3 - d3x * s3)  # 0 at a serial singularity of arm l2-l3
    b2 = l5 * (d4y * c2 - d4x * s2)  # ... of arm l5-l4
    det = d4x * d3y - d4y * d3x  # 0 at a parallel singularity (distal links aligned)
    return ((_div(d4x, b2), _div(d4y, b2), _div(d3x, b3), _div(d3y, b3)),
            (_div(d3y * b2, det), _div(-d4y * b3, det), _div(-d3x * b2, det),
             _div(d4x * b3, det)))


@njit
def _distal_angle(g, q2, q3, x, rho):
    """In-plane angle alpha3 of link l3 (theta2 + theta3 of (3.132))."""
    if g[KIND] == EXTENDED:
        return q2 + 0.0 * q3  # l3 stays parallel to l5 (3.95)
    l1, l2 = float(g[L1]), float(g[L2])
    return math.atan2(rho - l2 * math.sin(q3), x - (l1 + l2 * math.cos(q3)))


@njit
def _distal_grad(g, q2, q3, x, rho, jp):
    """d alpha3 / d(x, rho) at fixed waist (jp: the flattened Jp of ``_rates``)."""
    if g[KIND] == EXTENDED:
        return jp[0], jp[1]
    l1, l2, l3 = float(g[L1]), float(g[L2]), float(g[L3])
    # alpha3dot = (d3 x (v - O2dot)) / l3^2 with O2dot = (Jp[1] . v) l2 e_perp(q3).
    c3, s3 = math.cos(q3), math.sin(q3)
    d3x, d3y = x - (l1 + l2 * c3), rho - l2 * s3
    k = l2 * (d3x * c3 + d3y * s3)
    ll = l3 * l3
    return (-d3y - k * jp[2]) / ll, (d3x - k * jp[3]) / ll


@njit
def _fb_jacobian(g, q1, q2, q3):
    """Rows of ``qdot = J pdot`` (3x3 as a 9-tuple, row-major)."""
    x, rho = _plane(g, q2, q3)
    jp, _ = _rates(g, q2, q3, x, rho)
    c1, s1 = math.cos(q1), math.sin(q1)
    return (0.0, _div(-s1, rho), _div(c1, rho),
            jp[0], jp[1] * c1, jp[1] * s1,
            jp[2], jp[3] * c1, jp[3] * s1)


@njit
def _fb_inverse_jacobian(g, q1, q2, q3):
    """``pdot = Ji qdot`` (3x3 as a 9-tuple, row-major); column k is dO3/dq_k."""
    x, rho = _plane(g, q2, q3)
    _, jpi = _rates(g, q2, q3, x, rho)
    c1, s1 = math.cos(q1), math.sin(q1)
    # columns (0, -rho s1, rho c1), (Jpi00, Jpi10 c1, Jpi10 s1), (Jpi01, Jpi11 c1, Jpi11 s1)
    return (0.0, jpi[0], jpi[1],
            -rho * s1, jpi[2] * c1, jpi[3] * c1,
            rho * c1, jpi[2] * s1, jpi[3] * s1)


@njit
def _jacobi_pair(u, v):
    """One one-sided Jacobi rotation making columns u, v orthogonal: (u', v', rotated)."""
    alpha, beta, gamma = _dot(u, u), _dot(v, v), _dot(u, v)
    if abs(gamma) <= _EPS * math.sqrt(alpha * beta):
        return u, v, False
    zeta = (beta - alpha) / (2.0 * gamma)
    if abs(zeta) > 1e150:  # 1 + zeta^2 would overflow: t -> 1 / (2 zeta)
        t = 0.5 / zeta
    else:
        t = math.copysign(1.0, zeta) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
    c = 1.0 / math.sqrt(1.0 + t * t)
    s = c * t
    return _sub(_scale(c, u), _scale(s, v)), _add(_scale(s, u), _scale(c, v)), True


@njit
def _rcond3(m):
    """s_min / s_max of a 3x3 matrix (9-tuple, row-major), by one-sided Jacobi (Hestenes).

    The columns are orthogonalised by plane rotations; the singular values are then their
    norms, to a few ulps of s_max (LAPACK's SVD agrees to ~1e-16 on the ratio).  NaN for the
    zero matrix (0/0), as numpy's SVD ratio.
    """
    a = (m[0], m[3], m[6])
    b = (m[1], m[4], m[7])
    c = (m[2], m[5], m[8])
    for _ in range(_SWEEPS):
        a, b, r1 = _jacobi_pair(a, b)
        a, c, r2 = _jacobi_pair(a, c)
        b, c, r3 = _jacobi_pair(b, c)
        if not (r1 or r2 or r3):
            break
    sa, sb, sc = _sqrt(_dot(a, a)), _sqrt(_dot(b, b)), _sqrt(_dot(c, c))
    return _div(min(sa, sb, sc), max(sa, sb, sc))


@njit
def _fb_rcond(g, q1, q2, q3):
    """Reciprocal condition number of the inverse Jacobian; 0 where it is not finite."""
    m = _fb_inverse_jacobian(g, q1, q2, q3)
    for v in m:
        if not math.isfinite(v):
            return 0.0
    return _rcond3(m)


# -- five-bar kernels ---------------------------------------------------------------------------
@njit
def fivebar_forward(geom, q, p):
    """End point O3 p (3,) in {b} (m) from q (3,) = [q1, q2, q3] (rad); NaN if unclosable."""
    q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
    x, rho = _plane(geom, q2, q3)
    p[0] = x
    p[1] = rho * math.cos(q1)
    p[2] = rho * math.sin(q1)


@njit
def fivebar_inverse(geom, p, q):
    """Motor angles q (3,) placing O3 at p (3,) in {b}; all NaN where unreachable.  The waist
    keeps O3 on the positive radial side: q1 = atan2(z, y)."""
    x, y, z = float(p[0]), float(p[1]), float(p[2])
    q2, q3 = _plane_inverse(geom, x, _hypot(y, z))
    q1 = math.atan2(z, y)
    if q1 != q1 or q2 != q2 or q3 != q3:
        q1 = q2 = q3 = NAN
    q[0] = q1
    q[1] = q2
    q[2] = q3


@njit
def _write3x3(m, out):
    for i in range(3):
        for k in range(3):
            out[i, k] = m[3 * i + k]


@njit
def fivebar_jacobian(geom, q, J):
    """``qdot = J pdot`` (3, 3): rows q1, q2, q3, columns the {b} axes (rad/m)."""
    _write3x3(_fb_jacobian(geom, float(q[0]), float(q[1]), float(q[2])), J)


@njit
def fivebar_inverse_jacobian(geom, q, Ji):
    """``pdot = Ji qdot`` (3, 3) (3.146): column k is dO3/dq_k in {b} (m/rad)."""
    _write3x3(_fb_inverse_jacobian(geom, float(q[0]), float(q[1]), float(q[2])), Ji)


@njit
def fivebar_distal_frame(geom, q, R):
    """Rotation of frame {3} in {b} (3, 3): x3 along l3, z3 the plane normal (3.132)."""
    q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
    x, rho = _plane(geom, q2, q3)
    a = _distal_angle(geom, q2, q3, x, rho)
    ca, sa, c1, s1 = math.cos(a), math.sin(a), math.cos(q1), math.sin(q1)
    _write3x3((ca, -sa, 0.0, sa * c1, ca * c1, -s1, sa * s1, ca * s1, c1), R)


@njit
def fivebar_elbows(geom, q, o2, o4):
    """Elbows O2 (end of l2) and O4 (end of l5) in {b}, each (3,), of a general five-bar."""
    q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
    l1, l2, l5 = float(geom[L1]), float(geom[L2]), float(geom[L5])
    c1, s1 = math.cos(q1), math.sin(q1)
    r2, r4 = l2 * math.sin(q3), l5 * math.sin(q2)
    o2[0] = l1 + l2 * math.cos(q3)
    o2[1] = r2 * c1
    o2[2] = r2 * s1
    o4[0] = -l1 + l5 * math.cos(q2)
    o4[1] = r4 * c1
    o4[2] = r4 * s1


@njit
def fivebar_singularity_distance(geom, q):
    """Reciprocal condition number of the inverse Jacobian in [0, 1]; 0 where not finite."""
    return _fb_rcond(geom, float(q[0]), float(q[1]), float(q[2]))


@njit
def fivebar_plane_batch(geom, q2, q3, out):
    """Plane coordinates out (N, 2) = [x, rho] of O3 for shoulder angles q2, q3 (N,)."""
    for i in range(q2.shape[0]):
        x, rho = _plane(geom, float(q2[i]), float(q3[i]))
        out[i, 0] = x
        out[i, 1] = rho


@njit
def fivebar_forward_batch(geom, Q, P):
    for i in range(Q.shape[0]):
        fivebar_forward(geom, Q[i], P[i])


@njit
def fivebar_inverse_batch(geom, P, Q):
    for i in range(P.shape[0]):
        fivebar_inverse(geom, P[i], Q[i])


@njit
def fivebar_jacobian_batch(geom, Q, J):
    for i in range(Q.shape[0]):
        fivebar_jacobian(geom, Q[i], J[i])


@njit
def fivebar_inverse_jacobian_batch(geom, Q, Ji):
    for i in range(Q.shape[0]):
        fivebar_inverse_jacobian(geom, Q[i], Ji[i])


@njit
def fivebar_distal_frame_batch(geom, Q, R):
    for i in range(Q.shape[0]):
        fivebar_distal_frame(geom, Q[i], R[i])


@njit
def fivebar_elbows_batch(geom, Q, O2, O4):
    for i in range(Q.shape[0]):
        fivebar_elbows(geom, Q[i], O2[i], O4[i])


@njit
def fivebar_singularity_distance_batch(geom, Q, out):
    for i in range(Q.shape[0]):
        out[i] = fivebar_singularity_distance(geom, Q[i])


# -- master -------------------------------------------------------------------------------------
@njit
def _frame(g, q):
    """Tips, stylus frame and top distal frame of motor angles q (7,) (see master.py).

    Returns (top, bot, dist, j6, z6, x6, o6, x3, y3, z3, z4, top plane, bottom plane), the
    vectors as 3-tuples in {B}, a plane as (x, rho, cos q1, sin q1).
    """
    l6 = float(g[L6])
    q1t, q2t, q3t = float(q[0]), float(q[1]), float(q[2])
    q1b, q2b, q3b, th4 = float(q[3]), float(q[4]), float(q[5]), float(q[6])
    xt, rt = _plane(g, q2t, q3t)
    xb, rb = _plane(g, q2b, q3b)
    c1t, s1t, c1b, s1b = math.cos(q1t), math.sin(q1t), math.cos(q1b), math.sin(q1b)
    top = (xt, l6 + rt * c1t, rt * s1t)
    bot = (xb, -l6 + rb * c1b, rb * s1b)
    diff = _sub(top, bot)
    dist = _sqrt(_dot(diff, diff))
    j6 = (_div(diff[0], dist), _div(diff[1], dist), _div(diff[2], dist))
    a3 = _distal_angle(g, q2t, q3t, xt, rt)
    ca, sa, c4, s4 = math.cos(a3), math.sin(a3), math.cos(th4), math.sin(th4)
    x3 = (ca, sa * c1t, sa * s1t)
    y3 = (-sa, ca * c1t, ca * s1t)
    z3 = (0.0 * ca, -s1t, c1t)
    z4 = _add(_scale(-s4, x3), _scale(c4, y3))  # (3.166)
    z6 = _unit(_cross(j6, z4))  # (3.172): z5 = z6 on the |theta6| < 90 deg branch
    x6 = _cross(j6, z6)
    o6 = _scale(0.5, _add(top, bot))
    return (top, bot, dist, j6, z6, x6, o6, x3, y3, z3, z4, (xt, rt, c1t, s1t),
            (xb, rb, c1b, s1b))


@njit
def master_forward(geom, q, T):
    """Stylus frame T (4, 4) = T_B_6 from motor angles q (7,); returns the closure residual.

    Readings that do not close are fitted in least squares: O6 = (top + bottom) / 2 and
    j6 = unit(top - bottom); the roll follows from theta4 = A7 on the top distal link.
    """
    f = _frame(geom, q)
    x6, j6, z6, o6 = f[5], f[3], f[4], f[6]
    for i in range(3):
        T[i, 0] = x6[i]
        T[i, 1] = j6[i]
        T[i, 2] = z6[i]
        T[i, 3] = o6[i]
    T[3, 0] = 0.0
    T[3, 1] = 0.0
    T[3, 2] = 0.0
    T[3, 3] = 1.0
    return f[2] - 2.0 * float(geom[L7])


@njit
def master_tips(geom, q, top, bottom):
    """Top and bottom five-bar tips (3,) in {B}; returns the closure residual (m)."""
    f = _frame(geom, q)
    for i in range(3):
        top[i] = f[0][i]
        bottom[i] = f[1][i]
    return f[2] - 2.0 * float(geom[L7])


@njit
def master_jacobian(geom, q, J):
    """``qdot = J [v; w]`` J (7, 6): v, w of O6 / the stylus in {B}.

    Tip velocities (3.71)-(3.72) with the wrist at the top: top = v - l7 S(j6) w, bottom =
    v + l7 S(j6) w, each through its five-bar Jacobian (3.73)-(3.76).  The roll row solves
    w - w3 = [z3 z4 z5][th4dot th5dot th6dot] for th4dot (3.79)-(3.84).
    """
    l7 = float(geom[L7])
    f = _frame(geom, q)
    j6, z6, z3, z4 = f[3], f[4], f[9], f[10]
    jp_top = (0.0, 0.0, 0.0, 0.0)
    r_top0 = (0.0, 0.0, 0.0)
    for k in range(2):
        sign = -1.0 if k == 0 else 1.0
        x, rho, c1, s1 = f[11] if k == 0 else f[12]
        jp, _ = _rates(geom, float(q[3 * k + 1]), float(q[3 * k + 2]), x, rho)
        r0 = (0.0, _div(-s1, rho), _div(c1, rho))
        r1 = (jp[0], jp[1] * c1, jp[1] * s1)
        r2 = (jp[2], jp[3] * c1, jp[3] * s1)
        if k == 0:
            jp_top, r_top0 = jp, r0
        for i in range(3):
            rk = r0 if i == 0 else (r1 if i == 1 else r2)
            wk = _scale(sign * l7, _cross(rk, j6))
            row = 3 * k + i
            for c in range(3):
                J[row, c] = rk[c]
                J[row, 3 + c] = wk[c]
    # Roll row: th4dot = rw . (w - w3), rw = (z4 x z5) / (z3 . (z4 x z5)),
    # w3 = i (row_q1 . pt) + z3 (g . pt) with pt = v - l7 S(j6) w the top-tip velocity.
    xt, rt, c1t, s1t = f[11]
    w45 = _cross(z4, z6)
    rw = _scale(_div(1.0, _dot(z3, w45)), w45)
    gx, gr = _distal_grad(geom, float(q[1]), float(q[2]), xt, rt, jp_top)
    gvec = (gx, gr * c1t, gr * s1t)
    cvec = _add(_scale(rw[0], r_top0), _scale(_dot(rw, z3), gvec))
    vpart = _scale(-1.0, cvec)
    wpart = _add(rw, _scale(l7, _cross(cvec, j6)))
    for c in range(3):
        J[6, c] = vpart[c]
        J[6, 3 + c] = wpart[c]


@njit
def min_norm_solve(J, w, tau, A):
    """tau = J (J^T J)^-1 w (m,): the minimum-norm solution of J^T tau = w (n,).

    J^T J is factored as U^T U by Cholesky, column by column in LAPACK dpotf2's order, and
    solved by two triangular substitutions.  ``A`` (n + 1, n) is scratch: U in its upper
    triangle, the solution y of J^T J y = w in its last row.  Returns False and writes NaN
    where J is not finite or J^T J is not positive definite (a pivot <= 0 or NaN: dpotf2's
    test, as LAPACK's dposv reports it).
    """
    m, n = J.shape[0], J.shape[1]
    ok = True
    for i in range(m):
        for k in range(n):
            if not math.isfinite(J[i, k]):
                ok = False
    if ok:
        for a in range(n):
            for b in range(a, n):
                s = 0.0
                for k in range(m):
                    s += J[k, a] * J[k, b]
                A[a, b] = s
        for j in range(n):
            s = 0.0
            for k in range(j):
                s += A[k, j] * A[k, j]
            d = A[j, j] - s
            if not d > 0.0:
                ok = False
                break
            d = math.sqrt(d)
            A[j, j] = d
            for i in range(j + 1, n):
                s = 0.0
                for k in range(j):
                    s += A[k, j] * A[k, i]
                A[j, i] = (A[j, i] - s) / d
    if not ok:
        for i in range(m):
            tau[i] = NAN
        return False
    y = A[n]
    for i in range(n):  # U^T z = w
        s = 0.0
        for k in range(i):
            s += A[k, i] * y[k]
        y[i] = (w[i] - s) / A[i, i]
    for i in range(n - 1, -1, -1):  # U y = z
        s = 0.0
        for k in range(i + 1, n):
            s += A[i, k] * y[k]
        y[i] = (y[i] - s) / A[i, i]
    for i in range(m):  # tau = J y
        s = 0.0
        for k in range(n):
            s += J[i, k] * y[k]
        tau[i] = s
    return True


@njit
def master_joint_torques(geom, q, wrench, tau):
    """Motor torques tau (7,) (N m) rendering wrench (6,) = [f; m] at O6 in {B} (N, N m):
    the minimum-norm solution of J^T tau = wrench; NaN where J^T J is singular."""
    J = np.empty((7, 6))
    A = np.empty((7, 6))
    master_jacobian(geom, q, J)
    min_norm_solve(J, wrench, tau, A)


@njit
def master_joint_torques_many(geom, q, W, tau):
    """One pose q (7,), wrenches W (K, 6): tau (K, 7); one Jacobian for all of them."""
    J = np.empty((7, 6))
    A = np.empty((7, 6))
    master_jacobian(geom, q, J)
    for i in range(W.shape[0]):
        min_norm_solve(J, W[i], tau[i], A)


@njit
def master_inverse(geom, T, q):
    """Motor angles q (7,) for the stylus pose T (4, 4) = T_B_6; all NaN where a tip is out
    of reach or z3 is parallel to z6 (wrist singularity).

    Tips at O6 +- l7 j6 ((3.175)-(3.176)), each five-bar by its inverse, then z4 = unit(z3 x
    z6) (3.177) and theta4 from y3 to z4 about z3 ((3.178) with atan2), on the
    |theta6| < 90 deg branch of the wrist.
    """
    l6, l7 = float(geom[L6]), float(geom[L7])
    p = (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]))
    j6 = (float(T[0, 1]), float(T[1, 1]), float(T[2, 1]))
    z6 = (float(T[0, 2]), float(T[1, 2]), float(T[2, 2]))
    top = _add(p, _scale(l7, j6))
    bot = _sub(p, _scale(l7, j6))
    q1t, q1b = math.atan2(top[2], top[1] - l6), math.atan2(bot[2], bot[1] + l6)
    rt, rb = _hypot(top[1] - l6, top[2]), _hypot(bot[1] + l6, bot[2])
    q2t, q3t = _plane_inverse(geom, top[0], rt)
    q2b, q3b = _plane_inverse(geom, bot[0], rb)
    a3 = _distal_angle(geom, q2t, q3t, top[0], rt)
    ca, sa, c1, s1 = math.cos(a3), math.sin(a3), math.cos(q1t), math.sin(q1t)
    x3, y3, z3 = (ca, sa * c1, sa * s1), (-sa, ca * c1, ca * s1), (0.0 * ca, -s1, c1)
    c = _cross(z3, z6)
    n = _sqrt(_dot(c, c))
    # Keep the |theta6| < 90 deg branch: (j6 x z4) . z6 = cos(theta6) > 0.
    sgn = _sign(_dot(_cross(j6, c), z6))
    z4 = _scale(_div(sgn, n), c)
    th4 = math.atan2(-_dot(z4, x3), _dot(z4, y3))
    out = (q1t, q2t, q3t, q1b, q2b, q3b, th4)
    finite = True
    for v in out:
        if not math.isfinite(v):
            finite = False
    for i in range(7):
        q[i] = out[i] if finite else NAN


@njit
def master_wrist_angles(geom, q, out):
    """Wrist joint angles [theta4, theta5, theta6] (3,) (rad): theta5 turns x4 into z5
    about z4, theta6 turns y5 into j6 about z5 ((3.173)-(3.174) with atan2)."""
    f = _frame(geom, q)
    j6, z5, x3, y3, z3 = f[3], f[4], f[7], f[8], f[9]
    th4 = float(q[6])
    c4, s4 = math.cos(th4), math.sin(th4)
    x4 = _add(_scale(c4, x3), _scale(s4, y3))
    y4 = _scale(-1.0, z3)
    th5 = math.atan2(_dot(z5, y4), _dot(z5, x4))  # z5 = C5 x4 + S5 y4
    y5 = _add(_scale(-math.sin(th5), x4), _scale(math.cos(th5), y4))
    x5 = _cross(y5, z5)
    th6 = math.atan2(-_dot(j6, x5), _dot(j6, y5))  # y6 = -S6 x5 + C6 y5
    out[0] = th4 + 0.0 * th5
    out[1] = th5
    out[2] = th6


@njit
def _nan_min(a, b):
    # numpy's minimum: NaN if either is NaN.
    if a != a or b != b:
        return NAN
    return b if b < a else a


@njit
def master_fivebar_distance(geom, q):
    """Smaller of the two five-bars' reciprocal condition numbers, in [0, 1]."""
    top = _fb_rcond(geom, float(q[0]), float(q[1]), float(q[2]))
    bot = _fb_rcond(geom, float(q[3]), float(q[4]), float(q[5]))
    return _nan_min(top, bot)


@njit
def master_wrist_distance(geom, q):
    """Smaller of the wrist margins |j6 x z4| (theta6 at 90 deg) and |z3 x z6| (the roll axis
    along z6), in [0, 1]; 0 where not finite."""
    f = _frame(geom, q)
    c = _cross(f[3], f[10])
    d = _cross(f[9], f[4])
    w = _nan_min(_sqrt(_dot(c, c)), _sqrt(_dot(d, d)))
    return w if math.isfinite(w) else 0.0


@njit
def master_singularity_distance(geom, q):
    """min(fivebar_distance, wrist_distance), in [0, 1]; 0 at any singularity."""
    return _nan_min(master_fivebar_distance(geom, q), master_wrist_distance(geom, q))


# -- master, batched ----------------------------------------------------------------------------
@njit
def master_forward_batch(geom, Q, T, residual):
    for i in range(Q.shape[0]):
        residual[i] = master_forward(geom, Q[i], T[i])


@njit
def master_tips_batch(geom, Q, top, bottom, residual):
    for i in range(Q.shape[0]):
        residual[i] = master_tips(geom, Q[i], top[i], bottom[i])


@njit
def master_jacobian_batch(geom, Q, J):
    for i in range(Q.shape[0]):
        master_jacobian(geom, Q[i], J[i])


@njit
def master_joint_torques_batch(geom, Q, W, tau):
    """Poses Q (N, 7), one wrench per pose W (N, 6): tau (N, 7)."""
    J = np.empty((7, 6))
    A = np.empty((7, 6))
    for i in range(Q.shape[0]):
        master_jacobian(geom, Q[i], J)
        min_norm_solve(J, W[i], tau[i], A)


@njit
def min_norm_solve_batch(J, W, tau):
    """min_norm_solve over J (N, m, n), W (N, n): tau (N, m)."""
    A = np.empty((J.shape[2] + 1, J.shape[2]))
    for i in range(J.shape[0]):
        min_norm_solve(J[i], W[i], tau[i], A)


@njit
def master_inverse_batch(geom, T, Q):
    for i in range(T.shape[0]):
        master_inverse(geom, T[i], Q[i])


@njit
def master_wrist_angles_batch(geom, Q, out):
    for i in range(Q.shape[0]):
        master_wrist_angles(geom, Q[i], out[i])


@njit
def master_fivebar_distance_batch(geom, Q, out):
    for i in range(Q.shape[0]):
        out[i] = master_fivebar_distance(geom, Q[i])


@njit
def master_wrist_distance_batch(geom, Q, out):
    for i in range(Q.shape[0]):
        out[i] = master_wrist_distance(geom, Q[i])


@njit
def master_singularity_distance_batch(geom, Q, out):
    for i in range(Q.shape[0]):
        out[i] = master_singularity_distance(geom, Q[i])


# -- per-pose kernels with the public API's input checks (Python wrappers only) -----------------
@njit
def api_master_forward(geom, q, T):
    """(ok, residual): ok False, nothing computed, when q has a non-finite entry."""
    if not _finite(q):
        return False, NAN
    return True, master_forward(geom, q, T)


@njit
def api_master_jacobian(geom, q, J):
    if not _finite(q):
        return False
    master_jacobian(geom, q, J)
    return True


@njit
def api_master_joint_torques(geom, q, wrench, tau):
    """0 done, 1 wrench not finite, 2 q not finite (checked in the API's order)."""
    if not _finite(wrench):
        return 1
    if not _finite(q):
        return 2
    master_joint_torques(geom, q, wrench, tau)
    return 0


@njit
def _transform_well_inside(T):
    """T finite, last row exactly [0, 0, 0, 1] and its rotation orthonormal with det +1 to
    well within the validator's tolerance; anything else goes to the exact validator."""
    for i in range(4):
        for k in range(4):
            if not math.isfinite(T[i, k]):
                return False
    if T[3, 0] != 0.0 or T[3, 1] != 0.0 or T[3, 2] != 0.0 or T[3, 3] != 1.0:
        return False
    for i in range(3):
        for k in range(3):
            s = T[0, i] * T[0, k] + T[1, i] * T[1, k] + T[2, i] * T[2, k]
            if abs(s - (1.0 if i == k else 0.0)) > _ROT_FAST:
                return False
    det = (T[0, 0] * (T[1, 1] * T[2, 2] - T[1, 2] * T[2, 1])
           - T[0, 1] * (T[1, 0] * T[2, 2] - T[1, 2] * T[2, 0])
           + T[0, 2] * (T[1, 0] * T[2, 1] - T[1, 1] * T[2, 0]))
    return abs(det - 1.0) <= _ROT_FAST


@njit
def api_master_inverse(geom, T, q):
    """True and q written when T passes the fast input check; False (nothing computed)
    otherwise, and the API validates T exactly before calling master_inverse."""
    if not _transform_well_inside(T):
        return False
    master_inverse(geom, T, q)
    return True


@njit
def api_master_inverse_batch(geom, T, Q):
    """master_inverse_batch when every pose of T (N, 4, 4) passes the fast input check;
    False (nothing computed) otherwise."""
    for i in range(T.shape[0]):
        if not _transform_well_inside(T[i]):
            return False
    master_inverse_batch(geom, T, Q)
    return True


@njit
def api_master_tips(geom, q, top, bottom):
    if not _finite(q):
        return False, NAN
    return True, master_tips(geom, q, top, bottom)


@njit
def api_master_wrist_angles(geom, q, out):
    if not _finite(q):
        return False
    master_wrist_angles(geom, q, out)
    return True
