"""The general five-bar in its plane (§3.10) as a design matrix over (designs x points).

Plane coordinates as (3.139)-(3.140): the shoulder carrying ``l2`` (proximal) and ``l3``
(distal) at ``(+l1, 0)``, motor ``q3``; the one carrying ``l5`` and ``l4`` at ``(-l1, 0)``,
motor ``q2``; the end point ``P = (x, y)`` (m), ``y`` the in-plane distance from the waist
axis (``rho`` of ``twin.kinematics.FiveBar``).  Working mode elbows out ``(+1, +1)``
(``FiveBar``'s default, the branch of (3.143)-(3.144)): each elbow on the far side of the
line shoulder -> P from the symmetry axis.

For each arm (shoulder B, proximal a, distal b) with ``D = P - B``, the elbow is
``B + u`` with ``u = alpha D + s beta perp(D)``, where ``perp(x, y) = (-y, x)``,
``alpha = (a^2 - b^2 + |D|^2) / (2 |D|^2)`` and ``beta = sqrt(a^2 / |D|^2 - alpha^2)``
(the two-circle intersection), ``s = -1`` for the arm at ``+l1`` and ``+1`` for the arm at
``-l1`` (elbows out).  The distal link is ``d = D - u`` and differentiating
``|P - elbow|^2 = b^2`` gives ``qdot = (d . Pdot) / c`` with ``c = u x d = -s beta |D|^2``
(2-D cross product).  So the motor-rate Jacobian (``qdot = J Pdot``, rows q2, q3) is

    J = [[d4 / c4], [d3 / c3]],   J^-1 = [[d3y c4, -d4y c3], [-d3x c4, d4x c3]] / (d4 x d3),

and the design matrix of (2.3) is ``G = J^-T`` (motor torques per unit end-point force,
N m / N): its singular values are the torque-ellipse semi-axes of §2.2.2.  Only
``+ - * /`` and square roots appear, so every evaluation is exact to rounding and
bitwise reproducible, whichever subset of designs or points it is computed with (the
culling optimiser relies on this to reproduce the exhaustive optimum exactly).  In closed
form ``sigma_min(G) = |c3 c4| / sigma_max(N)`` and ``sigma_max(G) = sigma_max(N) / |d4 x d3|``
with ``N = (d4 x d3) J^-1``: ``sigma_min`` falls to 0 at a serial singularity (an arm
stretched or folded, ``c = 0``) and ``sigma_max`` grows without bound at a parallel one (the
distal links aligned).

The waist (the third motor of the 3-DOF linkage) adds the singular value ``y`` (= rho, m):
its column of ``dO3/dq`` is ``rho n``, orthogonal to the plane, so the 3 x 3 design matrix
has singular values ``{rho} U sv(G)`` (``include_waist``).
"""

from __future__ import annotations

import numpy as np

from twin._types import ArrayLike, FloatArray

from .gii import sv2_extremes
from .grid import ParameterGrid

#: Working mode reported in results: (arm at -l1 (q2), arm at +l1 (q3)), +1 = elbow out.
WORKING_MODE = (1, 1)


def _arm(bx, a2, b2, x, y, s):
    """Elbow vector u, distal vector d and c = u x d of one arm (see module docstring)."""
    dx, dy = x - bx, y
    dd = dx * dx + dy * dy
    alpha = (a2 - b2 + dd) / (2.0 * dd)
    beta = np.sqrt(a2 / dd - alpha * alpha)  # NaN where the arm cannot reach P
    sb = s * beta
    ux, uy = alpha * dx - sb * dy, alpha * dy + sb * dx
    return dx - ux, dy - uy, -sb * dd, ux, uy


def _parts(l1, l2, l3, l4, l5, x, y, working_mode=WORKING_MODE):
    sa, sb = working_mode
    d3x, d3y, c3, _, _ = _arm(l1, l2 * l2, l3 * l3, x, y, -float(sb))
    d4x, d4y, c4, _, _ = _arm(-l1, l5 * l5, l4 * l4, x, y, float(sa))
    return d3x, d3y, c3, d4x, d4y, c4


def elbows(l1: ArrayLike, l2: ArrayLike, l3: ArrayLike, l4: ArrayLike, l5: ArrayLike,
           x: ArrayLike, y: ArrayLike, working_mode: tuple[int, int] = WORKING_MODE
           ) -> tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]:
    """Elbow positions ((O2x, O2y), (O4x, O4y)) (m): O2 ends l2 (shoulder +l1), O4 ends l5.
    NaN where P is out of reach."""
    sa, sb = working_mode
    with np.errstate(all="ignore"):
        _, _, _, u3x, u3y = _arm(l1, l2 * l2, l3 * l3, x, y, -float(sb))
        _, _, _, u4x, u4y = _arm(-l1, l5 * l5, l4 * l4, x, y, float(sa))
    return (l1 + u3x, u3y), (-l1 + u4x, u4y)


def motor_jacobian(l1: ArrayLike, l2: ArrayLike, l3: ArrayLike, l4: ArrayLike, l5: ArrayLike,
                   x: ArrayLike, y: ArrayLike,
                   working_mode: tuple[int, int] = WORKING_MODE) -> FloatArray:
    """``J`` with ``[q2dot, q3dot] = J [xdot, ydot]`` (..., 2, 2) (rad/m), broadcast over the
    lengths (m) and the point (m).  NaN where P is out of reach."""
    with np.errstate(all="ignore"):
        d3x, d3y, c3, d4x, d4y, c4 = _parts(l1, l2, l3, l4, l5, x, y, working_mode)
        rows = [[d4x / c4, d4y / c4], [d3x / c3, d3y / c3]]
    flat = np.broadcast_arrays(*[e for r in rows for e in r])
    return np.stack(flat, axis=-1).reshape(flat[0].shape + (2, 2))


def torque_matrix(l1: ArrayLike, l2: ArrayLike, l3: ArrayLike, l4: ArrayLike, l5: ArrayLike,
                  x: ArrayLike, y: ArrayLike,
                  working_mode: tuple[int, int] = WORKING_MODE) -> FloatArray:
    """Design matrix ``G = J^-T`` of (2.3): ``tau = G f`` (..., 2, 2) (N m / N = m), with
    ``tau = [tau2, tau3]`` the motor torques balancing an end-point force ``f = [fx, fy]``
    applied by the linkage (power: ``tau . qdot = f . Pdot``)."""
    with np.errstate(all="ignore"):
        d3x, d3y, c3, d4x, d4y, c4 = _parts(l1, l2, l3, l4, l5, x, y, working_mode)
        X = d4x * d3y - d4y * d3x
        # J^-1 = [[d3y c4, -d4y c3], [-d3x c4, d4x c3]] / X ; G is its transpose.
        ent = [[d3y * c4 / X, -d3x * c4 / X], [-d4y * c3 / X, d4x * c3 / X]]
    flat = np.broadcast_arrays(*[e for r in ent for e in r])
    return np.stack(flat, axis=-1).reshape(flat[0].shape + (2, 2))


def extremes(l1: ArrayLike, l2: ArrayLike, l3: ArrayLike, l4: ArrayLike, l5: ArrayLike,
             x: ArrayLike, y: ArrayLike, working_mode: tuple[int, int] = WORKING_MODE,
             include_waist: bool = False) -> tuple[FloatArray, FloatArray]:
    """(sigma_min, sigma_max) of ``G`` (m), broadcast over lengths and point (m).

    Out of reach (or exactly at a parallel singularity's pole): (0, inf), so the design's
    GII is 0.  With ``include_waist`` the waist singular value ``y`` joins the set.
    """
    with np.errstate(all="ignore"):
        d3x, d3y, c3, d4x, d4y, c4 = _parts(l1, l2, l3, l4, l5, x, y, working_mode)
        X = d4x * d3y - d4y * d3x
        # N = X J^-1 = [[d3y c4, -d4y c3], [-d3x c4, d4x c3]]
        _, nmax = sv2_extremes(d3y * c4, -d4y * c3, -d3x * c4, d4x * c3)
        smin = np.abs(c3 * c4) / nmax
        smax = nmax / np.abs(X)
        if include_waist:
            yy = np.abs(y) + 0.0 * smin
            smin, smax = np.minimum(smin, yy), np.maximum(smax, yy)
    ok = np.isfinite(smin) & np.isfinite(smax)
    return np.where(ok, smin, 0.0), np.where(ok, smax, np.inf)


def table_3_1_grid(step: float = 0.005, scale: float = 1.0) -> ParameterGrid:
    """Parameter space of Table 3.1 (m): l1 in [0, 5] cm, l2 and l5 in [5, 10] cm, l3 and l4
    in [8, 15] cm, all at ``step`` (Table 3.1: 0.5 cm, 11 x 11 x 15 x 15 x 11 = 299,475).
    ``scale`` multiplies the ranges (not the step)."""
    from .grid import axis_values

    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale: must be positive, got {scale!r}")
    lo = {"l1": 0.0, "l2": 0.05, "l3": 0.08, "l4": 0.08, "l5": 0.05}
    hi = {"l1": 0.05, "l2": 0.10, "l3": 0.15, "l4": 0.15, "l5": 0.10}
    names = ("l1", "l2", "l3", "l4", "l5")
    return ParameterGrid(names, [axis_values(scale * lo[n], scale * hi[n], step)
                                 for n in names])


class PlanarFiveBarProblem:
    """GII design problem of the planar general five-bar: a grid of (l1..l5) and a
    workspace sample of plane points.

    Args:
        grid: ``ParameterGrid`` with parameters named l1..l5 (m).
        points: (N, 2) plane points [x, y] (m), y the distance from the waist axis.
        working_mode: (arm at -l1, arm at +l1), +1 elbow out.
        include_waist: add the waist singular value (the 3 x 3 design matrix).
    """

    def __init__(self, grid: ParameterGrid, points: ArrayLike,
                 working_mode: tuple[int, int] = WORKING_MODE,
                 include_waist: bool = False) -> None:
        if grid.names != ("l1", "l2", "l3", "l4", "l5"):
            raise ValueError(f"grid: expected parameters l1..l5, got {grid.names}")
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 2 or P.shape[0] == 0 or not np.all(np.isfinite(P)):
            raise ValueError(f"points: expected a finite (N, 2) array of [x, y] (m), got "
                             f"shape {P.shape}")
        self.grid = grid
        self.points = P
        self.working_mode = tuple(working_mode)
        self.include_waist = bool(include_waist)
        self.n_designs = grid.size
        self.n_points = P.shape[0]
        self._cols = grid.columns()

    def extremes(self, designs: ArrayLike, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(sigma_min, sigma_max) for design indices and point indices (broadcast)."""
        designs = np.asarray(designs)
        points = np.asarray(points)
        l1, l2, l3, l4, l5 = (c[designs] for c in self._cols)
        x, y = self.points[points, 0], self.points[points, 1]
        return extremes(l1, l2, l3, l4, l5, x, y, self.working_mode, self.include_waist)
