"""The whole 6-DOF master as a design problem: GII of its normalised 7 x 6 Jacobian over the
dexterous box with its orientations, as a function of the lengths.

Design vector (m): ``l1..l5`` of the five-bars (both alike: the prototype's are, and the
box is symmetric), ``l6`` (half the distance between the five-bar planes, i.e. the bases at
``+-l6 j``; the issue's "distance between the five-bar planes" is ``2 l6``), ``l7`` (half
the stylus between the tip joints) and ``reach`` (where the box centre sits along ``k``;
the prototype's home, 179 mm, maximises its singularity margin, docs/kinematics.md).

**Jacobian** (the same maths as ``HapticMaster.jacobian``, written here for any lengths
and vectorised over designs x poses; ``test_design_master`` checks it against
``HapticMaster.jacobian`` at the prototype): ``qdot = J [v; w]`` (7 x 6); the tips
``O6 +- l7 j6`` relative to their bases ``+-l6 j``; each five-bar row block is
``[n / rho; J_planar [i; u]]`` applied to ``v -+ l7 S(j6) w`` (``planar.motor_jacobian``,
working mode elbows out); the roll row is ``r . (w - q1dot i - alpha3dot z3)`` with
``r = (z4 x z5) / (z3 . (z4 x z5))``, ``z3 = n(q1)`` of the top five-bar, ``z5 = z6`` and
``alpha3dot = (d3 x Pdot - q3dot (d3 . u3)) / l3^2`` the in-plane rate of its ``l3`` link.

**Normalisation** (2.10): ``J_hat = S_J J S_T^-T`` with ``S_J = diag`` of the motor torques
through the drives (``datasheet.DRIVE_TORQUE``: Table 4.2's motors within twin.hardware's
drive limits) and ``S_T = S'_R S'_T`` (2.9): the task axes are the stylus frame's
(``S'_R = diag(R6, R6)``), the task maxima ``S'_T = diag(F*, F*, F*, M*, M_roll, M*)`` --
forces ``F* = 2.5 N`` and moments perpendicular to the stylus ``M* = 0.25 N m``, the MPB
Freedom 6S's maximum force and torque (CHAI3D, ``datasheet.REFERENCES``: the 6-DOF
reference whose force the prototype matches), and about the stylus ``M_roll`` = the roll
motor's torque through its drive.  Only the roll motor can make that moment
(docs/kinematics.md), so no choice of lengths changes what it can give; asking the task for
``M*`` there would make the GII measure the roll motor (about 0.002 for every design)
instead of the lengths.  ``J_hat^T`` maps unit-bounded motor efforts to fractions of these
maxima.  The task is our choice (the thesis states none for the master).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin._types import ArrayLike, FloatArray
from twin.kinematics import DEXTEROUS_HALF_EXTENTS

from . import planar
from .grid import ParameterGrid, axis_values

NAMES = ("l1", "l2", "l3", "l4", "l5", "l6", "l7", "reach")
#: The prototype (Table 4.2; l6 = l7 = 80 mm, home reach 179 mm, docs/kinematics.md).
PROTOTYPE = (0.024, 0.170, 0.230, 0.230, 0.170, 0.080, 0.080, 0.179)
#: Task maxima of the normalisation (N, N m): MPB Freedom 6S, CHAI3D (datasheet.REFERENCES).
TASK_FORCE, TASK_MOMENT = 2.5, 0.25
#: Least five-bar singularity margin (reciprocal condition number of dO3/dq) over the box:
#: 0.2, the estimate of docs/design.md section 5 (force output within 5:1 over direction).
MARGIN = 0.2
#: Least clearance between the two five-bars' links (m): an estimate, the 30 mm radius of
#: the phi 60 mm waist motors of §4.2.2 (docs/design.md section 5).
CLEARANCE = 0.030


def poses(reach: float, n: int = 3, tilt_deg: float = 30.0) -> FloatArray:
    """The dexterous box (Table 4.2, n per axis) about ``(0, 0, reach)`` at the home
    orientation and tilted by +-tilt about x and z: ``HapticMaster.dexterous_box``'s set."""
    axes = [np.linspace(-h, h, n) for h in DEXTEROUS_HALF_EXTENTS]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    P[:, 2] += reach
    t = np.radians(tilt_deg)
    Rs = [np.eye(3)]
    for a in (t, -t):
        c, s = np.cos(a), np.sin(a)
        Rs.append(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]))
        Rs.append(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))
    T = np.zeros((len(Rs), len(P), 4, 4))
    for k, R in enumerate(Rs):
        T[k, :, :3, :3] = R
    T[..., :3, 3] = P
    T[..., 3, 3] = 1.0
    return T.reshape(-1, 4, 4)


def _skew(a):
    z = np.zeros_like(a[..., 0])
    return np.stack([np.stack([z, -a[..., 2], a[..., 1]], -1),
                     np.stack([a[..., 2], z, -a[..., 0]], -1),
                     np.stack([-a[..., 1], a[..., 0], z], -1)], -2)


def _fivebar_rows(l1, l2, l3, l4, l5, p):
    """Rows [q1; q2; q3] (..., 3, 3) of ``qdot = J pdot`` at tip ``p`` (..., 3) in its base
    frame, plus what the roll row needs: n, u, rho, (d3, u3) in the plane, J_planar."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(y, z)
    with np.errstate(all="ignore"):
        u = np.stack([np.zeros_like(rho), y / rho, z / rho], -1)
        nrm = np.stack([np.zeros_like(rho), -z / rho, y / rho], -1)
        Jp = planar.motor_jacobian(l1, l2, l3, l4, l5, x, rho)  # rows q2, q3 on (x, rho)
        i_ = np.broadcast_to(np.array([1.0, 0, 0]), u.shape)
        IU = np.stack([i_, u], -2)  # (..., 2, 3): (x, rho) rates from pdot
        rows = np.concatenate([(nrm / rho[..., None])[..., None, :], Jp @ IU], -2)
        # the top five-bar's l3 link (shoulder +l1, proximal l2): elbow u3, distal d3
        d3x, d3y, _, u3x, u3y = planar._arm(l1, l2 * l2, l3 * l3, x, rho, -1.0)
    return rows, nrm, u, IU, (d3x, d3y, u3x, u3y)


def jacobian(design: ArrayLike, T: ArrayLike) -> FloatArray:
    """``qdot = J [v; w]`` (..., 7, 6) of the master with lengths ``design`` (..., 8)
    (``NAMES``; ``reach`` unused) at stylus poses ``T`` (..., 4, 4), broadcast.  NaN where a
    tip is out of reach."""
    d = np.asarray(design, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    l1, l2, l3, l4, l5, l6, l7 = (d[..., k] for k in range(7))
    o6, j6, z6 = T[..., :3, 3], T[..., :3, 1], T[..., :3, 2]
    jj = np.array([0.0, 1.0, 0.0])
    top = o6 + l7[..., None] * j6 - l6[..., None] * jj
    bot = o6 - l7[..., None] * j6 + l6[..., None] * jj
    S = l7[..., None, None] * _skew(j6)
    eye = np.broadcast_to(np.eye(3), S.shape)
    Vt = np.concatenate([eye, -S], -1)  # top tip velocity from [v; w]
    Vb = np.concatenate([eye, S], -1)
    Rt, n_t, _, IU_t, (d3x, d3y, u3x, u3y) = _fivebar_rows(l1, l2, l3, l4, l5, top)
    Rb, _, _, _, _ = _fivebar_rows(l1, l2, l3, l4, l5, bot)
    Jt, Jb = Rt @ Vt, Rb @ Vb  # (..., 3, 6)
    with np.errstate(all="ignore"):
        # roll row: r . (w - q1dot i - alpha3dot z3), z3 = n of the top five-bar
        z3 = n_t
        z4 = np.cross(z3, z6)
        w45 = np.cross(z4, z6)
        r = w45 / np.sum(z3 * w45, -1)[..., None]
        # alpha3dot = (d3 x Pdot - q3dot (d3 . u3)) / l3^2 ; Pdot = IU_t Vt [v; w]
        Pd = IU_t @ Vt  # (..., 2, 6)
        cross = d3x[..., None] * Pd[..., 1, :] - d3y[..., None] * Pd[..., 0, :]
        a3 = (cross - Jt[..., 2, :] * (d3x * u3x + d3y * u3y)[..., None]) / (l3 * l3)[..., None]
        wsel = np.concatenate([np.zeros(S.shape), np.broadcast_to(np.eye(3), S.shape)],
                              -1)  # (..., 3, 6): w from [v; w]
        i_ = np.array([1.0, 0.0, 0.0])
        w3 = Jt[..., 0, :, None] * i_ + a3[..., :, None] * z3[..., None, :]  # (..., 6, 3)
        roll = np.einsum("...k,...kc->...c", r, wsel) - np.einsum("...ck,...k->...c", w3, r)
    return np.concatenate([Jt, Jb, roll[..., None, :]], -2)


def task_maxima(s_joint: ArrayLike) -> FloatArray:
    """The diagonal of S'_T in the stylus frame (x6, j6, z6 forces, then moments): F* on
    the forces, M* on the moments perpendicular to the stylus, and on the moment about it
    the roll motor's own torque ``s_joint[6]`` (module docstring)."""
    return np.array([TASK_FORCE] * 3 + [TASK_MOMENT, float(np.asarray(s_joint)[6]),
                                        TASK_MOMENT])


def normalised(J: ArrayLike, s_joint: ArrayLike, R6: ArrayLike) -> FloatArray:
    """``J_hat = S_J J S_T^-T`` (2.10), ``S_T = S'_R S'_T`` (2.9) with ``S'_R =
    diag(R6, R6)`` (the task axes are the stylus frame's) and ``S'_T = task_maxima``:
    ``S_T^-T = S'_R S'_T^-1`` since ``S'_R`` is orthonormal."""
    J = np.asarray(J, dtype=np.float64)
    R6 = np.asarray(R6, dtype=np.float64)
    st = task_maxima(s_joint)
    Jv = (J[..., :3] @ R6) / st[:3]
    Jw = (J[..., 3:] @ R6) / st[3:]
    return np.asarray(s_joint)[:, None] * np.concatenate([Jv, Jw], -1)


def extremes(Jhat: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(sigma_min, sigma_max) of (..., 7, 6) matrices; (0, inf) where not finite."""
    Jhat = np.asarray(Jhat)
    ok = np.all(np.isfinite(Jhat), axis=(-2, -1))
    M = np.where(ok[..., None, None], Jhat, 0.0)
    ev = np.linalg.eigvalsh(np.swapaxes(M, -1, -2) @ M)
    smin = np.sqrt(np.maximum(ev[..., 0], 0.0))
    smax = np.sqrt(ev[..., -1])
    return np.where(ok, smin, 0.0), np.where(ok, smax, np.inf)


def _seg_dist(p1, q1, p2, q2):
    """Distance between segments [p1, q1] and [p2, q2] (..., 3), vectorised (clamped
    closest points of the two lines; the standard parametric solution)."""
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a, e, f = np.sum(d1 * d1, -1), np.sum(d2 * d2, -1), np.sum(d2 * r, -1)
    b, c = np.sum(d1 * d2, -1), np.sum(d1 * r, -1)
    den = a * e - b * b
    with np.errstate(all="ignore"):
        s = np.where(den > 1e-18, np.clip((b * f - c * e) / den, 0, 1), 0.0)
        t = (b * s + f) / e
        t = np.clip(t, 0, 1)
        s = np.where(t == 0, np.clip(-c / a, 0, 1), np.where(t == 1, np.clip((b - c) / a, 0, 1), s))
    return np.linalg.norm(p1 + d1 * s[..., None] - p2 - d2 * t[..., None], axis=-1)


def _links(l1, l2, l3, l4, l5, p, base):
    """The five links of a five-bar as segments (shoulder line, l2, l3, l4, l5) in {B}."""
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    rho = np.hypot(y, z)
    with np.errstate(all="ignore"):
        u = np.stack([np.zeros_like(rho), y / rho, z / rho], -1)
        (e2x, e2y), (e4x, e4y) = planar.elbows(l1, l2, l3, l4, l5, x, rho)
    i_ = np.array([1.0, 0.0, 0.0])

    def at(px, py):
        return base + px[..., None] * i_ + py[..., None] * u

    zero = np.zeros_like(x)
    s3, s4 = at(l1 + zero, zero), at(-l1 + zero, zero)
    E2, E4, P = at(e2x, e2y), at(e4x, e4y), base + p
    return [(s4, s3), (s3, E2), (E2, P), (P, E4), (E4, s4)]


def clearance(design: ArrayLike, T: ArrayLike) -> FloatArray:
    """Least distance (m) between any link of the top five-bar and any of the bottom one
    (..., broadcast); NaN where a tip is out of reach.  Links are segments (no thickness:
    compare with ``CLEARANCE``)."""
    d = np.asarray(design, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    l1, l2, l3, l4, l5, l6, l7 = (d[..., k] for k in range(7))
    o6, j6 = T[..., :3, 3], T[..., :3, 1]
    jj = np.array([0.0, 1.0, 0.0])
    bt, bb = l6[..., None] * jj, -l6[..., None] * jj
    top = o6 + l7[..., None] * j6 - bt
    bot = o6 - l7[..., None] * j6 - bb
    A = _links(l1, l2, l3, l4, l5, top, bt)
    B = _links(l1, l2, l3, l4, l5, bot, bb)
    out = None
    for p1, q1 in A:
        for p2, q2 in B:
            dd = _seg_dist(p1, q1, p2, q2)
            out = dd if out is None else np.fmin(out, dd)
    return out


class MasterProblem:
    """GII of the normalised master Jacobian over the dexterous box, per design of a grid.

    A point is a pose of the dexterous box *relative* to the design's own reach
    (``poses(0)`` shifted by each design's ``reach``).  A (design, pose) that violates a
    constraint -- a tip out of reach, a five-bar margin below ``MARGIN``, the two
    five-bars' links closer than ``CLEARANCE`` -- has the value (0, inf), so the design's
    GII is 0 exactly when some pose of the box violates one: the constraints need no
    separate pass and the culling stays exact (each value depends on its design and pose
    only).
    """

    def __init__(self, grid: ParameterGrid, n: int = 3, tilt_deg: float = 30.0,
                 s_joint: ArrayLike | None = None, chunk: int = 50000) -> None:
        from .datasheet import DRIVE_TORQUE

        if grid.names != NAMES:
            raise ValueError(f"grid: expected parameters {NAMES}, got {grid.names}")
        self.grid = grid
        self.T0 = poses(0.0, n, tilt_deg)
        self.n_designs = grid.size
        self.n_points = self.T0.shape[0]
        self.s_joint = DRIVE_TORQUE if s_joint is None else np.asarray(s_joint, float)
        self._cols = np.stack(grid.columns(), -1)
        self.chunk = int(chunk)

    def _T(self, designs, points):
        T = self.T0[points].copy()
        T[..., 2, 3] += self._cols[designs, 7]
        return T

    def extremes(self, designs: ArrayLike, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        designs, points = np.broadcast_arrays(np.asarray(designs), np.asarray(points))
        shape = designs.shape
        D, P = designs.ravel(), points.ravel()
        smin, smax = np.zeros(D.size), np.full(D.size, np.inf)
        for a in range(0, D.size, self.chunk):
            d, p = D[a:a + self.chunk], P[a:a + self.chunk]
            dv, T = self._cols[d], self._T(d, p)
            lo, hi = extremes(normalised(jacobian(dv, T), self.s_joint, T[..., :3, :3]))
            ok = (lo > 0) & _margin_ok(dv, T)
            if ok.any():
                ok[ok] = clearance(dv[ok], T[ok]) >= CLEARANCE
            smin[a:a + d.size] = np.where(ok, lo, 0.0)
            smax[a:a + d.size] = np.where(ok, hi, np.inf)
        return smin.reshape(shape), smax.reshape(shape)


def _margin_ok(dv, T):
    """Five-bar margin (reciprocal condition of dO3/dq: {rho} and the planar sv(G)) of
    both tips >= MARGIN; False where out of reach."""
    l1, l2, l3, l4, l5, l6, l7 = (dv[..., k] for k in range(7))
    o6, j6 = T[..., :3, 3], T[..., :3, 1]
    jj = np.array([0.0, 1.0, 0.0])
    res = np.ones(o6.shape[:-1], dtype=bool)
    for sign in (1.0, -1.0):
        p = o6 + sign * (l7[..., None] * j6 - l6[..., None] * jj)
        rho = np.hypot(p[..., 1], p[..., 2])
        smin, smax = planar.extremes(l1, l2, l3, l4, l5, p[..., 0], rho, include_waist=True)
        with np.errstate(invalid="ignore"):
            res &= (smin / smax) >= MARGIN
    return res


#: The search space (m): name -> (min, max, step).  Estimates of what can be made and fitted
#: around the prototype (about -35 % / +35 % of its sizes, which are grid points): l1
#: 0-48 mm, l2, l5 110-230 mm, l3, l4 170-290 mm, l6, l7 40-120 mm, reach 149-269 mm;
#: 3 x 5^7 = 234,375 designs.
BOUNDS = dict(l1=(0.0, 0.048, 0.024), l2=(0.11, 0.23, 0.03), l3=(0.17, 0.29, 0.03),
              l4=(0.17, 0.29, 0.03), l5=(0.11, 0.23, 0.03), l6=(0.04, 0.12, 0.02),
              l7=(0.04, 0.12, 0.02), reach=(0.149, 0.269, 0.03))


def design_grid(bounds: dict[str, tuple[float, float, float]] | None = None) -> ParameterGrid:
    """The grid of ``BOUNDS`` (or ``bounds``: name -> (min, max, step), m)."""
    b = dict(BOUNDS)
    if bounds:
        b.update(bounds)
    return ParameterGrid(NAMES, [axis_values(*b[n]) for n in NAMES])


def prototype_gii(n: int = 3, tilt_deg: float = 30.0) -> float:
    """GII of the prototype's lengths (``PROTOTYPE``) in ``MasterProblem``."""
    g = ParameterGrid(NAMES, [[v] for v in PROTOTYPE])
    prob = MasterProblem(g, n, tilt_deg)
    smin, smax = prob.extremes(np.zeros(prob.n_points, dtype=int), np.arange(prob.n_points))
    from .gii import gii_from_extremes

    return float(gii_from_extremes(smin, smax))


def as_dict(values: ArrayLike) -> dict[str, Any]:
    """Design vector -> {name: value (m)}."""
    return {k: float(v) for k, v in zip(NAMES, np.asarray(values), strict=True)}


# -- the datasheet of any design -----------------------------------------------------------------
def _fivebar_columns(dv, T):
    """Tips in their base frames, the 3 x 3 ``dtip/dq`` of each five-bar (top, bottom) and
    the top five-bar's rows/arm vectors, for ``pose_derivative``."""
    l1, l2, l3, l4, l5, l6, l7 = (dv[..., k] for k in range(7))
    o6, j6 = T[..., :3, 3], T[..., :3, 1]
    jj = np.array([0.0, 1.0, 0.0])
    top = o6 + l7[..., None] * j6 - l6[..., None] * jj
    bot = o6 - l7[..., None] * j6 + l6[..., None] * jj
    Rt, n_t, _, IU_t, arm = _fivebar_rows(l1, l2, l3, l4, l5, top)
    Rb = _fivebar_rows(l1, l2, l3, l4, l5, bot)[0]
    return np.linalg.inv(Rt), np.linalg.inv(Rb), Rt, n_t, IU_t, arm


def pose_derivative(design: ArrayLike, T: ArrayLike) -> FloatArray:
    """``D = d [O6; rotation] / dq`` (..., 6, 7) of the forward map that fits the tips
    (``O6`` their midpoint, ``j6`` along their difference, the roll from theta4 on the top
    l3 link: ``HapticMaster.forward``), in closed form: ``O6dot = (Ct qt + Cb qb) / 2``,
    ``w_perp = j6 x (I - j6 j6^T)(Ct qt - Cb qb) / (2 l7)``, and the component along j6 from
    the roll row ``q7dot = r . (w - w3)``.  ``D J = I`` (test_design_master)."""
    dv = np.asarray(design, dtype=np.float64)
    T = np.asarray(T, dtype=np.float64)
    dv = np.broadcast_to(dv, T.shape[:-2] + dv.shape[-1:])
    l3, l7 = dv[..., 2], dv[..., 6]
    j6, z6 = T[..., :3, 1], T[..., :3, 2]
    Ct, Cb, Rt, z3, IU_t, (d3x, d3y, u3x, u3y) = _fivebar_columns(dv, T)
    lead = T.shape[:-2]
    Dq_top = np.zeros(lead + (3, 7))
    Dq_top[..., :, 0:3] = Ct  # top tip rate per motor rate
    Dq_bot = np.zeros(lead + (3, 7))
    Dq_bot[..., :, 3:6] = Cb
    dO6 = 0.5 * (Dq_top + Dq_bot)
    P = np.eye(3) - j6[..., :, None] * j6[..., None, :]
    dj6 = P @ (Dq_top - Dq_bot) / (2.0 * l7)[..., None, None]
    w_perp = np.cross(j6[..., :, None], dj6, axis=-2)
    # roll: w = w_perp + a j6 with r . (w - w3) = q7dot
    z4 = np.cross(z3, z6)
    w45 = np.cross(z4, z6)
    r = w45 / np.sum(z3 * w45, -1)[..., None]
    Pd = IU_t @ Dq_top  # in-plane rates of the top tip per motor rate (..., 2, 7)
    q3dot = np.zeros(lead + (7,))
    q3dot[..., 2] = 1.0
    q1dot = np.zeros(lead + (7,))
    q1dot[..., 0] = 1.0
    a3 = ((d3x[..., None] * Pd[..., 1, :] - d3y[..., None] * Pd[..., 0, :])
          - q3dot * (d3x * u3x + d3y * u3y)[..., None]) / (l3 * l3)[..., None]
    i_ = np.array([1.0, 0.0, 0.0])
    w3 = q1dot[..., None, :] * i_[:, None] + z3[..., :, None] * a3[..., None, :]
    q7 = np.zeros(lead + (7,))
    q7[..., 6] = 1.0
    rw3 = np.einsum("...k,...kc->...c", r, w3)
    rwp = np.einsum("...k,...kc->...c", r, w_perp)
    a = (q7 + rw3 - rwp) / np.sum(r * j6, -1)[..., None]
    w = w_perp + j6[..., :, None] * a[..., None, :]
    return np.concatenate([dO6, w], -2)


def design_datasheet(design: ArrayLike, n: int = 5, tilt_deg: float = 30.0) -> dict[str, Any]:
    """Guaranteed force and torque (through the drives, continuous and peak), resolution and
    GII of a design over its dexterous box (n per axis, +-tilt), the quantities of
    ``datasheet.compute`` for any lengths (``HapticMaster`` has the prototype's five-bars
    only).  Raises ValueError if a pose is out of reach."""
    from .datasheet import (
        CONTINUOUS_TORQUE,
        DRIVE_TORQUE,
        MOTOR_NAMES,
        STALL_TORQUE,
        guaranteed,
        resolution,
    )
    from .gii import gii_from_extremes

    dv = np.asarray(design, dtype=np.float64)
    T = poses(float(dv[7]), n, tilt_deg)
    J = jacobian(dv, T)
    if not np.all(np.isfinite(J)):
        raise ValueError("design: part of the dexterous box is out of reach")
    A = J @ np.linalg.inv(np.swapaxes(J, -1, -2) @ J)  # tau = A w (minimum norm)
    Af, Am = A[..., :3], A[..., 3:]
    R = T[:, :3, :3]
    perp = np.stack([R[:, :, 0], R[:, :, 2]], -1)
    out: dict[str, Any] = {}
    for name, lim in (("drives", DRIVE_TORQUE), ("continuous", CONTINUOUS_TORQUE),
                      ("peak", STALL_TORQUE)):
        f, fm = guaranteed(Af, lim)
        m, mm = guaranteed(Am, lim)
        mt, _ = guaranteed(Am @ perp, lim)
        out[name] = dict(force=float(f.min()), torque=float(m.min()),
                         torque_transverse=float(mt.min()),
                         force_binding_motor=MOTOR_NAMES[int(fm[np.argmin(f)])],
                         torque_binding_motor=MOTOR_NAMES[int(mm[np.argmin(m)])])
    pos, rot = resolution(pose_derivative(dv, T))
    smin, smax = extremes(normalised(J, DRIVE_TORQUE, R))
    out["resolution"] = dict(position=float(pos.max()), orientation=float(rot.max()))
    out["gii"] = float(gii_from_extremes(smin, smax))
    out["poses"] = int(T.shape[0])
    return out


def box_scale(design: ArrayLike, n: int = 5, tilt_deg: float = 30.0, hi: float = 4.0) -> float:
    """The largest scale s of the dexterous box (about the design's reach, +-tilt) whose
    poses (n per axis, faces included) all satisfy the constraints of ``MasterProblem``
    (reach, five-bar margin, clearance); bisected to 0.1 %."""
    dv = np.asarray(design, dtype=np.float64)

    def ok(s):
        T = poses(float(dv[7]), n, tilt_deg)
        T[:, :3, 3] = (T[:, :3, 3] - [0, 0, dv[7]]) * s + [0, 0, dv[7]]
        J = jacobian(dv, T)
        good = np.all(np.isfinite(J), axis=(-2, -1)) & _margin_ok(dv, T)
        if not good.all():
            return False
        return bool(np.all(clearance(dv, T) >= CLEARANCE))

    if not ok(1e-6):
        return 0.0
    lo_s, hi_s = 1e-6, hi
    if ok(hi_s):
        return hi_s
    while hi_s - lo_s > 1e-3 * hi_s:
        mid = 0.5 * (lo_s + hi_s)
        lo_s, hi_s = (mid, hi_s) if ok(mid) else (lo_s, mid)
    return lo_s


def optimise(grid: ParameterGrid | None = None, *, refine: bool = True, n: int = 3,
             tilt_deg: float = 30.0) -> dict[str, Any]:
    """Cull (2.21) the master problem on ``grid`` (default ``design_grid()``), then, if
    ``refine``, on the half-step grid within one step of the optimum (clipped to the
    bounds).  Returns the JSON-able report of ``twin design optimize --device master``."""
    import time

    from . import culling

    grid = design_grid() if grid is None else grid
    t0 = time.perf_counter()
    stages = []
    prob = MasterProblem(grid, n, tilt_deg)
    try:
        start = grid.index_of(PROTOTYPE)
    except ValueError:
        start = None
    res = culling.cull(prob, start=start)
    best, best_gii = grid.values(res.index), res.gii
    stages.append(dict(grid=dict(zip(NAMES, grid.shape, strict=True)), designs=grid.size,
                       evaluations=res.evaluations, exhaustive=grid.size * prob.n_points,
                       optimum=as_dict(best), gii=res.gii))
    if refine:
        axes = []
        for a, v in zip(grid.axes, best, strict=True):
            step = (a[1] - a[0]) if a.size > 1 else 0.0
            if step == 0:
                axes.append(np.array([v]))
                continue
            vals = v + 0.5 * step * np.arange(-2, 3)
            axes.append(np.round(vals[(vals >= a[0] - 1e-12) & (vals <= a[-1] + 1e-12)], 12))
        g2 = ParameterGrid(NAMES, axes)
        p2 = MasterProblem(g2, n, tilt_deg)
        r2 = culling.cull(p2, start=g2.index_of(best))
        stages.append(dict(grid=dict(zip(NAMES, g2.shape, strict=True)), designs=g2.size,
                           evaluations=r2.evaluations, exhaustive=g2.size * p2.n_points,
                           optimum=as_dict(g2.values(r2.index)), gii=r2.gii))
        if r2.gii > best_gii:
            best, best_gii = g2.values(r2.index), r2.gii
    seconds = time.perf_counter() - t0
    proto_gii = prototype_gii(n, tilt_deg)
    sheet_opt = design_datasheet(best)
    sheet_proto = design_datasheet(np.array(PROTOTYPE))
    from .datasheet import REFERENCES

    out = dict(
        optimum=as_dict(best),
        gii=float(best_gii),
        prototype=dict(lengths=as_dict(PROTOTYPE), gii=proto_gii),
        normalisation=dict(s_joint="datasheet.DRIVE_TORQUE (Table 4.2 motors through the "
                                   "drives)", task_force=TASK_FORCE, task_moment=TASK_MOMENT,
                           task_roll="the roll motor's torque through its drive",
                           task_axes="stylus frame"),
        constraints=dict(margin=MARGIN, clearance=CLEARANCE, bounds=BOUNDS,
                         poses=int(poses(0.0, n, tilt_deg).shape[0]), tilt_deg=tilt_deg),
        stages=stages,
        evaluations=dict(culling=int(sum(s["evaluations"] for s in stages)),
                         exhaustive=int(sum(s["exhaustive"] for s in stages))),
        seconds=seconds,
        datasheet=dict(optimum=sheet_opt, prototype=sheet_proto),
        box_scale=dict(optimum=box_scale(best), prototype=box_scale(np.array(PROTOTYPE))),
        rows=[dict(device="optimum (computed)", force=sheet_opt["peak"]["force"],
                   torque=sheet_opt["peak"]["torque"], source="this study"),
              dict(device="this prototype (computed)", force=sheet_proto["peak"]["force"],
                   torque=sheet_proto["peak"]["torque"], source="Table 4.2 through J")]
        + [dict(r) for r in REFERENCES],
    )
    return out
