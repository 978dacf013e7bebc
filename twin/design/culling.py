"""GII culling optimiser (2.11)-(2.21) of Stocco et al., and the exhaustive search it must equal.

A *design problem* is any object with ``n_designs``, ``n_points`` and
``extremes(designs, points) -> (sigma_min, sigma_max)`` (integer index arrays, broadcast),
e.g. ``planar.PlanarFiveBarProblem`` or ``MatrixProblem`` below.  One design at one point is
one *singular-value evaluation*; both searches count them.

The culling loop, vectorised over the surviving designs (``P_i``):

1. (2.14) Evaluate the candidate ``p_i`` at every workspace point it has not been seen at;
   its GII is exact.  ``x_lo``/``x_hi`` = where its smallest / largest singular value occurs.
2. (2.15) It replaces the incumbent ``p_hat`` if its GII is larger (ties: the lower index,
   which is the design ``numpy.argmax`` picks, so culling and exhaustive agree even on ties).
3. (2.16) or, by default, (2.21): every survivor is evaluated at ``x_lo`` and the bounds
   ``Sigma_lo(p) >= min_x sigma_min``, ``Sigma_hi(p) <= max_x sigma_max`` are updated --
   with (2.21) both singular values at the point, with (2.16) only the one the point was
   chosen for; the survivors whose bound ratio no longer beats ``s_hat`` are culled (2.17);
   then the same at ``x_hi`` on the remaining survivors.  Culling between the two points is
   the thesis's remark that updates may be omitted for designs already culled.  ``x_lo``
   goes first by default: the point of a design's smallest singular value is usually near a
   reach limit or a singularity, where neighbouring designs are nearly singular too (the
   premise of §2.4.1), so it should cull the most and leave fewer designs to evaluate at
   ``x_hi``.  On the Table 3.1 runs the order turned out not to matter with (2.21): each
   iteration there had at most one point not yet broadcast (benchmarks/design.py measures
   both orders and both bounds).
4. (2.18) The survivor with the largest bound ratio is the next candidate.  (2.20) stops
   when no survivor other than the incumbent is left.

Nothing is evaluated twice: a point already broadcast to the survivors of an earlier
iteration has been evaluated for every design still alive (the survivors only shrink), so
a candidate is evaluated only at the points it has not seen (its bounds already hold the
rest) and a point is broadcast at most once per bound.  The result is exact: a design is
culled only when an upper bound of its GII, built from values computed by the same
function, is no better than a GII actually attained.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from twin._types import ArrayLike, FloatArray, IntArray

from .gii import gii_from_extremes, sv_extremes

BOUNDS = ("2.21", "2.16")
#: --bound choices of ``twin design optimize``: the thesis's two and ours (``tight``).
CLI_BOUNDS = BOUNDS + ("tight",)
ORDERS = ("min-first", "max-first")


class DesignProblem(Protocol):
    """A design problem (module docstring): its sizes and the extremes of its design
    matrix for design and point indices (broadcast together)."""

    n_designs: int
    n_points: int

    def extremes(self, designs: IntArray, points: IntArray
                 ) -> tuple[FloatArray, FloatArray]: ...


@dataclass
class CullingResult:
    """Outcome of ``cull``.

    Attributes:
        index: flat index of the optimum design.
        gii: its GII (2.2).
        evaluations: singular-value evaluations (one design at one point each).
        iterations: candidates fully evaluated (loops of (2.14)-(2.19)).
        seconds: wall time.
        history: per iteration (candidate, its GII, incumbent GII, survivors after culling).
    """

    index: int
    gii: float
    evaluations: int
    iterations: int
    seconds: float
    history: list[tuple[int, float, float, int]] = field(default_factory=list, repr=False)


@dataclass
class ExhaustiveResult:
    """Outcome of ``exhaustive``: the optimum, its GII, every design's GII, the count."""

    index: int
    gii: float
    evaluations: int
    seconds: float
    all_gii: FloatArray = field(repr=False)


def _check_problem(problem):
    for attr in ("n_designs", "n_points", "extremes"):
        if not hasattr(problem, attr):
            raise TypeError(f"problem: missing attribute {attr!r}")
    if problem.n_designs < 1 or problem.n_points < 1:
        raise ValueError("problem: needs at least one design and one workspace point")


def _ratio(lo, hi):
    with np.errstate(divide="ignore", invalid="ignore"):
        r = lo / hi
    return np.where(np.isnan(r), 0.0, r)


def _beats(ratio, idx, s_hat, p_hat):
    """Survives (2.17): bound ratio better than the incumbent's GII, or equal with a lower
    index (the tie rule of (2.15))."""
    return (ratio > s_hat) | ((ratio == s_hat) & (idx < p_hat))


def _at_point(problem, designs, x, chunk):
    """Extremes of many designs at one point, in chunks of ``chunk`` designs (memory)."""
    if designs.size <= chunk:
        return problem.extremes(designs, np.full(designs.size, x))
    smin, smax = np.empty(designs.size), np.empty(designs.size)
    for a in range(0, designs.size, chunk):
        d = designs[a:a + chunk]
        smin[a:a + d.size], smax[a:a + d.size] = problem.extremes(d, np.full(d.size, x))
    return smin, smax


def cull(problem: DesignProblem, *, start: int | None = None, bound: str = "2.21",
         order: str = "min-first", chunk: int = 1 << 20, designs: ArrayLike | None = None,
         incumbent: tuple[int, float, int, int] | None = None) -> CullingResult:
    """Global GII optimum of ``problem`` by culling (2.11)-(2.20), bounds (2.16) or (2.21).

    Args:
        problem: design problem (see module docstring).
        start: the initial candidate ``p_0`` (2.13); default the middle design index.  The
            optimum does not depend on it, only the work does.
        bound: "2.21" (both singular values at both points, the thesis's improvement) or
            "2.16" (sigma_min at x_lo, sigma_max at x_hi only).
        order: "min-first" (broadcast x_lo, cull, then x_hi) or "max-first".
        chunk: designs evaluated per vectorised call when broadcasting a point (memory).
        designs: cull only these design indices (default all); the others are taken as
            already excluded (``tight.cull_tight`` passes the survivors of its box bound).
        incumbent: ``(index, gii, x_lo, x_hi)`` of a design already evaluated at every
            point (by the caller, who counts those evaluations): it is the first
            ``p_hat``, and its ``x_lo``, ``x_hi`` are broadcast first instead of a start
            candidate's.  ``start`` is then ignored.

    Returns:
        ``CullingResult``.
    """
    _check_problem(problem)
    if bound not in BOUNDS:
        raise ValueError(f"bound: {bound!r} is not valid; choose one of {list(BOUNDS)}")
    if order not in ORDERS:
        raise ValueError(f"order: {order!r} is not valid; choose one of {list(ORDERS)}")
    n, N = int(problem.n_designs), int(problem.n_points)
    t0 = time.perf_counter()
    # Survivors not yet fully evaluated, with their bounds (2.12): Sigma_lo = inf, Sigma_hi = 0.
    S = np.arange(n) if designs is None else np.unique(np.asarray(designs, dtype=np.int64))
    if S.size and not (0 <= S[0] and S[-1] < n):
        raise ValueError(f"designs: indices outside [0, {n})")
    s_hat, p_hat = 0.0, n  # (2.11); p_hat = n: "no incumbent" loses every index tie
    cand = pos = -1
    if incumbent is not None:
        p_hat, s_hat = int(incumbent[0]), float(incumbent[1])
        S = S[S != p_hat]
    else:
        if start is None:
            start = n // 2 if designs is None else int(S[S.size // 2]) if S.size else 0
        if not 0 <= int(start) < n:
            raise ValueError(f"start: design index {start} outside [0, {n})")
        cand = int(start)
        if designs is not None and cand not in S:
            raise ValueError(f"start: design {cand} is not among the designs")
        pos = int(np.searchsorted(S, cand))  # position of the candidate in S
    all_points = np.arange(N)
    S_lo = np.full(S.size, np.inf)
    S_hi = np.zeros(S.size)
    used_lo = np.zeros(N, dtype=bool)  # points whose sigma_min every survivor has seen
    used_hi = np.zeros(N, dtype=bool)  # ... whose sigma_max
    evaluations = 0
    history = []
    while True:
        if cand < 0:  # the caller's incumbent, evaluated everywhere already
            g, x_lo, x_hi, cand = s_hat, int(incumbent[2]), int(incumbent[3]), p_hat
            if S.size == 0:
                history.append((cand, g, s_hat, 0))
                break
        else:
            # (2.14): the candidate at every point not already folded into its bounds.
            need = ~(used_lo & used_hi)
            pts = all_points[need]
            lo_c, hi_c = S_lo[pos], S_hi[pos]
            x_lo = x_hi = -1
            if pts.size:
                smin, smax = problem.extremes(np.full(pts.size, cand), pts)
                evaluations += pts.size
                k_lo, k_hi = int(np.argmin(smin)), int(np.argmax(smax))
                if smin[k_lo] < lo_c:
                    lo_c, x_lo = smin[k_lo], int(pts[k_lo])
                if smax[k_hi] > hi_c:
                    hi_c, x_hi = smax[k_hi], int(pts[k_hi])
            g = float(gii_from_extremes(np.array([lo_c]), np.array([hi_c])))
            # (2.15): new incumbent?
            if g > s_hat or (g == s_hat and cand < p_hat):
                s_hat, p_hat = g, cand
            keep = np.ones(S.size, dtype=bool)
            keep[pos] = False  # fully evaluated: out of the candidate pool
            S, S_lo, S_hi = S[keep], S_lo[keep], S_hi[keep]
        # (2.17) with the new s_hat
        alive = _beats(_ratio(S_lo, S_hi), S, s_hat, p_hat)
        S, S_lo, S_hi = S[alive], S_lo[alive], S_hi[alive]
        # (2.16)/(2.21), one point at a time, culling after each.
        steps = [("lo", x_lo), ("hi", x_hi)]
        if order == "max-first":
            steps.reverse()
        for kind, x in steps:
            if x < 0 or S.size == 0:
                continue
            if bound == "2.21":
                if used_lo[x] and used_hi[x]:
                    continue
            elif (kind == "lo" and used_lo[x]) or (kind == "hi" and used_hi[x]):
                continue
            smin, smax = _at_point(problem, S, x, chunk)
            evaluations += S.size
            if bound == "2.21" or kind == "lo":
                S_lo = np.minimum(S_lo, smin)
                used_lo[x] = True
            if bound == "2.21" or kind == "hi":
                S_hi = np.maximum(S_hi, smax)
                used_hi[x] = True
            alive = _beats(_ratio(S_lo, S_hi), S, s_hat, p_hat)
            S, S_lo, S_hi = S[alive], S_lo[alive], S_hi[alive]
        history.append((cand, g, s_hat, int(S.size)))
        if S.size == 0:  # (2.20): only the incumbent is left
            break
        # (2.18): the most promising survivor (first of equal ratios: lowest index).
        pos = int(np.argmax(_ratio(S_lo, S_hi)))
        cand = int(S[pos])
    return CullingResult(index=int(p_hat), gii=float(s_hat), evaluations=int(evaluations),
                         iterations=len(history), seconds=time.perf_counter() - t0,
                         history=history)


def exhaustive(problem: DesignProblem, *, chunk_elements: int = 1 << 20) -> ExhaustiveResult:
    """GII of every design at every point (vectorised in chunks of designs) and its argmax.

    Args:
        problem: design problem (see module docstring).
        chunk_elements: designs x points evaluated per vectorised call (memory bound).
    """
    _check_problem(problem)
    t0 = time.perf_counter()
    n, N = int(problem.n_designs), int(problem.n_points)
    per = max(1, chunk_elements // N)
    out = np.empty(n)
    pts = np.arange(N)[None, :]
    for a in range(0, n, per):
        d = np.arange(a, min(n, a + per))[:, None]
        smin, smax = problem.extremes(d, pts)
        out[a:a + d.shape[0]] = gii_from_extremes(smin, smax, axis=1)
    k = int(np.argmax(out))
    return ExhaustiveResult(index=k, gii=float(out[k]), evaluations=n * N,
                            seconds=time.perf_counter() - t0, all_gii=out)


class MatrixProblem:
    """A design problem from any design-matrix function (closed-form singular values for
    2 x 2 and 3 x 3 matrices, LAPACK otherwise).

    Args:
        params: (n_designs, k) design parameter vectors (e.g. ``ParameterGrid.values``).
        points: (n_points, d) workspace sample.
        matrix: ``matrix(params (..., k), points (..., d)) -> (..., m, n)``, vectorised.
    """

    def __init__(self, params: ArrayLike, points: ArrayLike,
                 matrix: Callable[[FloatArray, FloatArray], FloatArray]) -> None:
        self.params = np.atleast_2d(np.asarray(params, dtype=np.float64))
        self.points = np.atleast_2d(np.asarray(points, dtype=np.float64))
        self.matrix = matrix
        self.n_designs = self.params.shape[0]
        self.n_points = self.points.shape[0]

    def extremes(self, designs: ArrayLike, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        d, p = np.broadcast_arrays(np.asarray(designs), np.asarray(points))
        with np.errstate(all="ignore"):
            G = self.matrix(self.params[d], self.points[p])
        return sv_extremes(G)
