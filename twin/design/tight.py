"""``--bound tight``: branch and bound over boxes of five-bar designs, then exact culling.

The thesis's culling (2.11)-(2.21) evaluates every design at least once (at the first
candidate's ``x_lo``), so it can never save more than ``n_points`` times the exhaustive
work (21x on Table 3.1's path).  This bound culls whole *boxes* of the parameter grid
before any of their designs is evaluated.  The proof is in docs/design.md, section 2.

**Factorisation.** For the planar five-bar (``planar``) the design matrix ``G = J^-T`` has

    |det G| = A3 A4 / |sin psi|,     ||G||_F^2 = (A3^2 + A4^2) / sin^2 psi,

with ``A3 = |u3 x d3| / l3`` (= ``l2 |sin|`` of the elbow angle: the distance from the
``+l1`` shoulder to the line of its distal link), ``A4`` the same for the ``-l1`` arm, and
``psi`` the angle between the two distal links (from planar's ``c = u x d`` and
``X = d4 x d3``, ``|d| = l``).  ``A3`` and the direction ``phi3`` of ``d3`` depend on
(l1, l2, l3) and the point only; ``A4``, ``phi4`` on (l1, l5, l4).  So at a point, the
exact ranges of (A3, phi3) over a box of designs are the min / max of a table of the
1,815 arm designs (11 x 11 x 15 on Table 3.1), and ``sigma_min``, ``sigma_max`` of every
design of the box are bounded through the monotonicity of

    sigma_min^2 = (s - sqrt(s^2 - 4 d^2)) / 2,   sigma_max^2 = (s + sqrt(s^2 - 4 d^2)) / 2

in ``s = ||G||_F^2`` (sigma_min falls, sigma_max grows) and ``d = |det G|`` (the reverse).

**Search.** Boxes are the aligned blocks of ``2^k`` samples per axis (a min/max pyramid
of the arm tables per point).  From the root, level by level: every box gets
``ub(B) = min_x sigma_min_hi(B, x) / max_x sigma_max_lo(B, x)`` over its points (all of W
while ``boxes x points`` is small, else its parent's two extreme points and the
incumbent's ``x_lo``, ``x_hi``); the best box's centre design is evaluated exactly at every
point (a new incumbent if better); boxes with ``ub < s_hat (1 - margin)`` are pruned and
the rest split.  The designs of the surviving 2-blocks go to ``culling.cull`` with the
incumbent, so the optimum is the same value computed by the same function as in the
exhaustive search.

Counts: one box at one point is one *box evaluation* (a bound on the singular values of
up to ``2^5`` designs); one design at one point one *point evaluation*; their sum is the
``evaluations`` reported.  The arm tables (one two-circle intersection per arm design and
point, no singular values) are counted separately as ``arm_evaluations``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from twin._types import FloatArray

from . import culling
from .planar import PlanarFiveBarProblem, _arm

#: Relative safety margin of the pruning test (docs/design.md section 2: it covers the
#: rounding of the box bound and of the exact evaluation, both ~1e-14 relative at designs
#: whose GII is near the optimum's).
MARGIN = 1e-9


@dataclass
class TightResult:
    """Outcome of ``cull_tight``.

    Attributes:
        index, gii: the optimum design (flat index) and its GII.
        evaluations: ``box_evaluations + point_evaluations``.
        box_evaluations: boxes x points bounded.
        point_evaluations: designs x points evaluated exactly (incumbents and the final
            culling).
        arm_evaluations: arm designs x points tabulated (no singular values).
        iterations: candidates of the final culling.
        seconds: wall time.
        levels: per level (block size, boxes bounded, boxes kept, s_hat after it).
        survivors: designs handed to the final culling.
    """

    index: int
    gii: float
    evaluations: int
    box_evaluations: int
    point_evaluations: int
    arm_evaluations: int
    iterations: int
    seconds: float
    survivors: int
    levels: list[tuple[int, int, int, float]] = field(default_factory=list)


def _fold(a, axis, fn):
    """Pairwise reduction along ``axis`` (NaN-padded to even length, ``fn`` = fmin/fmax)."""
    n = a.shape[axis]
    if n % 2:
        pad = [(0, 0)] * a.ndim
        pad[axis] = (0, 1)
        a = np.pad(a, pad, constant_values=np.nan)
    shp = a.shape[:axis] + (a.shape[axis] // 2, 2) + a.shape[axis + 1:]
    return fn.reduce(a.reshape(shp), axis=axis + 1)


def _pyramid(a, fn, levels):
    """[a, fold(a), fold(fold(a)), ...] over the last three axes (point axis first)."""
    out = [a]
    for _ in range(levels):
        b = out[-1]
        for ax in (1, 2, 3):
            b = _fold(b, ax, fn)
        out.append(b)
    return out


def _abs_sin_range(lo, hi):
    """min and max of |sin| over [lo, hi] (elementwise; any width)."""
    wide = (hi - lo) >= np.pi
    sl, sh = np.abs(np.sin(lo)), np.abs(np.sin(hi))
    zero = wide | (np.floor(lo / np.pi) != np.floor(hi / np.pi)) | (sl == 0)
    half = np.pi / 2
    one = wide | (np.floor((lo - half) / np.pi) != np.floor((hi - half) / np.pi))
    return (np.where(zero, 0.0, np.minimum(sl, sh)), np.where(one, 1.0, np.maximum(sl, sh)))


def sv_bounds(A3lo, A3hi, f3lo, f3hi, A4lo, A4hi, f4lo, f4hi):
    """Upper bound of sigma_min and lower bound of sigma_max of every design whose arm
    quantities lie in the given ranges (A >= 0, phi in rad); see the module docstring.
    NaN ranges (no arm design reaches) give (0, inf)."""
    with np.errstate(all="ignore"):
        # 1e-12 rad covers the rounding of the differences of angles in (-pi, pi].
        s_lo_, s_hi_ = _abs_sin_range(f3lo - f4hi - 1e-12, f3hi - f4lo + 1e-12)
        d_hi = A3hi * A4hi / s_lo_
        s_lo = (A3lo * A3lo + A4lo * A4lo) / (s_hi_ * s_hi_)
        ok = s_lo >= 2.0 * d_hi
        root = np.sqrt(np.where(ok, s_lo * s_lo - 4.0 * d_hi * d_hi, 0.0))
        # sigma_min^2 <= g(s_lo, d_hi) if feasible, else <= d (sigma_min <= sqrt(|det|))
        smin2 = np.where(ok, 2.0 * d_hi * d_hi / (s_lo + root), d_hi)
        smax2 = np.where(ok, (s_lo + root) / 2.0, s_lo / 2.0)
        smin_hi, smax_lo = np.sqrt(smin2), np.sqrt(smax2)
        # J = diag(1/A4, 1/A3) [e4; e3] with unit rows e (J = G^-T, planar): its row norms
        # bound its singular values, so sigma_min(G) <= min(A3, A4), sigma_max(G) >= max.
        smin_hi = np.minimum(smin_hi, np.minimum(A3hi, A4hi))
        smax_lo = np.maximum(smax_lo, np.maximum(A3lo, A4lo))
    bad = np.isnan(A3hi) | np.isnan(A4hi)
    smin_hi = np.where(bad, 0.0, np.where(np.isnan(smin_hi), np.inf, smin_hi))
    smax_lo = np.where(bad, np.inf, np.where(np.isnan(smax_lo), 0.0, smax_lo))
    return smin_hi, smax_lo


class _Tables:
    """Min/max pyramids of (A, phi) of both arms at every point of W."""

    def __init__(self, problem: PlanarFiveBarProblem, levels: int):
        g = problem.grid
        l1, l2, l3, l4, l5 = g.axes
        x, y = problem.points[:, 0], problem.points[:, 1]
        sa, sb = problem.working_mode
        P = (slice(None), None, None, None)

        def arm(bx_sign, prox, dist, s):
            B = bx_sign * l1[None, :, None, None]
            a2 = (prox * prox)[None, None, :, None]
            b2 = (dist * dist)[None, None, None, :]
            with np.errstate(all="ignore"):
                dx, dy, c, _, _ = _arm(B, a2, b2, x[P], y[P], s)
                A = np.abs(c) / dist[None, None, None, :]
                phi = np.arctan2(dx, dy)  # from the y axis: no wrap for d pointing up
            shape = np.broadcast_shapes(A.shape, phi.shape)
            A, phi = np.broadcast_to(A, shape), np.broadcast_to(phi, shape)
            return [_pyramid(A, np.fmin, levels), _pyramid(A, np.fmax, levels),
                    _pyramid(phi, np.fmin, levels), _pyramid(phi, np.fmax, levels)]

        self.arm3 = arm(1.0, l2, l3, -float(sb))  # (point, l1, l2, l3)
        self.arm4 = arm(-1.0, l5, l4, float(sa))  # (point, l1, l5, l4)
        self.count = len(x) * l1.size * (l2.size * l3.size + l5.size * l4.size)
        self.waist = np.abs(y) if problem.include_waist else None

    def bound(self, level, blocks, pts):
        """(sigma_min_hi, sigma_max_lo) of the boxes ``blocks`` (nb, 5) block indices at
        ``level``, at points ``pts`` (nb, K)."""
        k1, k2, k3, k4, k5 = (blocks[:, i, None] for i in range(5))
        a3 = [t[level][pts, k1, k2, k3] for t in self.arm3]
        a4 = [t[level][pts, k1, k5, k4] for t in self.arm4]
        smin_hi, smax_lo = sv_bounds(*a3, *a4)
        if self.waist is not None:  # the waist's singular value rho joins the set
            rho = self.waist[pts]
            smin_hi, smax_lo = np.minimum(smin_hi, rho), np.maximum(smax_lo, rho)
        return smin_hi, smax_lo


def _children(blocks, level_shape):
    """The 2^5 children (block indices one level down) of each block, inside the grid."""
    offs = np.array(np.meshgrid(*[[0, 1]] * 5, indexing="ij")).reshape(5, -1).T
    ch = (2 * blocks[:, None, :] + offs[None, :, :]).reshape(-1, 5)
    parent = np.repeat(np.arange(blocks.shape[0]), offs.shape[0])
    ok = np.all(ch < np.asarray(level_shape)[None, :], axis=1)
    return ch[ok], parent[ok]


def cull_tight(problem: PlanarFiveBarProblem, *, margin: float = MARGIN,
               full_points: int = 20000, probes: int = 8) -> TightResult:
    """Global GII optimum of a planar five-bar problem by box bounds and exact culling.

    Args:
        problem: ``PlanarFiveBarProblem`` (grid l1..l5, plane points).
        margin: relative pruning margin (prune only if ``ub < s_hat (1 - margin)``).
        full_points: boxes are bounded at every point of W while ``boxes x points`` is
            at most this, else at four inherited points.
        probes: centre designs of the best boxes evaluated exactly per level (incumbents).

    Returns:
        ``TightResult``; ``index`` and ``gii`` equal ``culling.exhaustive``'s.
    """
    if not isinstance(problem, PlanarFiveBarProblem):
        raise TypeError("cull_tight: needs a PlanarFiveBarProblem (the bound uses the "
                        "five-bar's factorisation)")
    if not (0 <= margin < 1):
        raise ValueError(f"margin: must be in [0, 1), got {margin!r}")
    t0 = time.perf_counter()
    g = problem.grid
    shape = np.array(g.shape)
    N = problem.n_points
    L = int(np.ceil(np.log2(shape.max()))) if shape.max() > 1 else 0
    tables = _Tables(problem, L)
    all_pts = np.arange(N)
    point_evals = box_evals = 0

    def evaluate(design):
        smin, smax = problem.extremes(np.full(N, design), all_pts)
        gv = float(culling.gii_from_extremes(smin, smax))
        return gv, int(np.argmin(smin)), int(np.argmax(smax))

    def block_design(level, block):
        """The centre design of a block (clipped to the grid), flat index."""
        b = 1 << level
        sub = np.minimum(block * b + (b - 1) // 2, shape - 1)
        return int(np.ravel_multi_index(tuple(sub), g.shape))

    p_hat = g.centre()
    probed = {p_hat}
    s_hat, x_lo, x_hi = evaluate(p_hat)
    point_evals += N
    levels = []
    blocks = np.zeros((1, 5), dtype=np.int64)
    parent_pts = None  # (nb, 2) extreme points of each block's parent
    for level in range(L, 0, -1):
        nb = blocks.shape[0]
        if nb * N <= full_points or parent_pts is None:
            pts = np.broadcast_to(all_pts, (nb, N))
            valid = np.ones((nb, N), dtype=bool)
        else:
            pts = np.concatenate([parent_pts, np.broadcast_to([x_lo, x_hi], (nb, 2))], 1)
            valid = np.ones(pts.shape, dtype=bool)  # count each distinct point once
            for j in range(1, pts.shape[1]):
                valid[:, j] = np.all(pts[:, :j] != pts[:, j:j + 1], axis=1)
        smin_hi, smax_lo = tables.bound(level, blocks, pts)
        box_evals += int(valid.sum())
        lo = np.min(smin_hi, axis=1)
        hi = np.max(smax_lo, axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            ub = np.where(hi > 0, lo / hi, np.inf)
        ub = np.where(np.isnan(ub), np.inf, ub)
        ext = np.stack([pts[np.arange(nb), np.argmin(smin_hi, 1)],
                        pts[np.arange(nb), np.argmax(smax_lo, 1)]], 1)
        # better incumbents: the centre designs of the most promising boxes
        for k in np.argsort(-ub, kind="stable")[:probes]:
            d = block_design(level, blocks[k])
            if d in probed:
                continue
            probed.add(d)
            gd, xl, xh = evaluate(d)
            point_evals += N
            if gd > s_hat or (gd == s_hat and d < p_hat):
                s_hat, p_hat, x_lo, x_hi = gd, d, xl, xh
        keep = ~(ub < s_hat * (1.0 - margin))
        levels.append((1 << level, nb, int(keep.sum()), s_hat))
        blocks, ext = blocks[keep], ext[keep]
        level_shape = -(-shape // (1 << (level - 1)))
        blocks, parent = _children(blocks, level_shape)
        parent_pts = ext[parent]
    survivors = np.ravel_multi_index(tuple(blocks.T), g.shape) if blocks.size else \
        np.zeros(0, dtype=np.int64)
    res = culling.cull(problem, designs=survivors, incumbent=(p_hat, s_hat, x_lo, x_hi))
    point_evals += res.evaluations
    return TightResult(index=res.index, gii=res.gii, evaluations=box_evals + point_evals,
                       box_evaluations=box_evals, point_evaluations=point_evals,
                       arm_evaluations=tables.count, iterations=res.iterations,
                       seconds=time.perf_counter() - t0, survivors=int(survivors.size),
                       levels=levels)


def arm_quantities(problem: PlanarFiveBarProblem, designs, points) -> tuple[FloatArray, ...]:
    """(A3, phi3, A4, phi4) of designs at points (broadcast), for tests and plots."""
    l1, l2, l3, l4, l5 = (c[np.asarray(designs)] for c in problem.grid.columns())
    x, y = problem.points[np.asarray(points), 0], problem.points[np.asarray(points), 1]
    sa, sb = problem.working_mode
    with np.errstate(all="ignore"):
        d3x, d3y, c3, _, _ = _arm(l1, l2 * l2, l3 * l3, x, y, -float(sb))
        d4x, d4y, c4, _, _ = _arm(-l1, l5 * l5, l4 * l4, x, y, float(sa))
        return (np.abs(c3) / l3, np.arctan2(d3x, d3y), np.abs(c4) / l4,
                np.arctan2(d4x, d4y))
