"""Torque ellipses, the GII's circles and the condition number along a path (§2.2.2).

For a planar five-bar, ``tau = G f`` with ``G = J^-T`` (2.3) maps the unit circle of
end-point forces onto the *torque ellipse*: semi-axes ``sigma_max(G)``, ``sigma_min(G)``
along the left singular vectors (Figure 2.2).  Over a path, the GII (2.2) is the ratio of
the largest circle inside every ellipse (radius ``min_x sigma_min``) to the smallest circle
containing every ellipse (radius ``max_x sigma_max``) (Figure 2.3).  Because the two radii
may come from different points, ``GII <= min_x 1/K(x)`` with the condition number (2.1).

§2.2.2's example as printed, (l1..l5) = (1.5, 10, 7, 5, 6) cm on y = 10 cm with the link
assignment of (3.139)-(3.140), cannot reach x = +5 cm, where Figure 2.2 draws an ellipse:
the arm l5 + l4 = 11 cm on the shoulder (-1.5, 0) reaches y = 10 cm only for
``x <= sqrt(11^2 - 10^2) - 1.5 = 3.08 cm`` (``printed_reach``).  ``READINGS`` holds the
printed assignment and the one we draw the figures with, "proximal-first": l2, l3 the
proximal links and l4, l5 the distal ones (arms (l2, l4) at +l1, (l3, l5) at -l1), a common
alternative labelling under which the whole path |x| <= 5 cm is reachable (docs/design.md,
erratum D1).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin._types import ArrayLike, BoolArray, FloatArray

from . import planar
from .gii import gii_from_extremes, singular_values

#: §2.2.2: the example's link lengths as printed (m), the path height y = 10 cm, and the
#: abscissae of Figure 2.2's ellipses (x = 0, +-5 cm).
PRINTED_LENGTHS = (0.015, 0.10, 0.07, 0.05, 0.06)
PATH_Y = 0.10
FIGURE_2_2_X = (-0.05, 0.0, 0.05)

#: (l1, l2, l3, l4, l5) in the plane convention of ``planar`` (arm l2-l3 at +l1, arm l5-l4
#: at -l1) for each reading of the printed list (1.5, 10, 7, 5, 6) cm.
READINGS = {
    "printed": PRINTED_LENGTHS,
    # proximal l2 = 10, l3 = 7; distal l4 = 5 (on l2), l5 = 6 (on l3):
    # arm at +l1: proximal 10, distal 5; arm at -l1: proximal 7, distal 6.
    "proximal-first": (0.015, 0.10, 0.05, 0.06, 0.07),
}


def reach_interval(lengths: Sequence[float], y: float) -> tuple[float, float]:
    """(x_lo, x_hi) (m): the interval of the line at height ``y`` around x = 0 that both arms
    reach.

    An arm (shoulder B, links a, b) reaches P where ``|a - b| <= |P - B| <= a + b``; the
    result is the intersection of the two arms' intervals containing x = 0 (closed form;
    a NaN pair if x = 0 itself is out of reach).  Parallel singularities inside the interval
    are not excluded (there sigma_max grows without bound and the GII falls to 0).
    """
    l1, l2, l3, l4, l5 = lengths
    lo, hi = -np.inf, np.inf
    for bx, a, b in ((l1, l2, l3), (-l1, l5, l4)):
        rmax, rmin = a + b, abs(a - b)
        if y > rmax:
            return (np.nan, np.nan)
        half = np.sqrt(rmax * rmax - y * y)
        lo, hi = max(lo, bx - half), min(hi, bx + half)
        if y < rmin:  # the inner circle cuts the line: keep the side containing x = 0
            inner = np.sqrt(rmin * rmin - y * y)
            if abs(bx) < inner:
                return (np.nan, np.nan)
            if bx > 0:
                hi = min(hi, bx - inner)
            else:
                lo = max(lo, bx + inner)
    if not lo < 0.0 < hi:
        return (np.nan, np.nan)
    return (float(lo), float(hi))


def ellipse_points(G: ArrayLike, n: int = 181) -> FloatArray:
    """Torques ``tau = G f`` (..., n, 2) for unit forces ``f = (cos t, sin t)``, t in [0, 2 pi]."""
    t = np.linspace(0.0, 2.0 * np.pi, n)
    f = np.stack([np.cos(t), np.sin(t)], axis=-1)
    return np.einsum("...ij,kj->...ki", np.asarray(G), f)


def ellipse_axes(G: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Semi-axes and direction of each torque ellipse of G (..., 2, 2).

    Returns:
        (sigma_max, sigma_min, angle): the semi-axes (N m / N) and the angle (rad) of the
        major axis in torque space, measured from the tau2 axis towards tau3.
    """
    U, s, _ = np.linalg.svd(np.asarray(G))
    return s[..., 0], s[..., 1], np.arctan2(U[..., 1, 0], U[..., 0, 0])


@dataclass
class PathStudy:
    """Everything Figures 2.2-2.3 show, for one geometry on one path (SI units)."""

    lengths: tuple
    y: float
    x: FloatArray  # path abscissae (m)
    G: FloatArray  # (n, 2, 2) design matrices tau = G f (m)
    sigma_min: FloatArray  # (n,) (m)
    sigma_max: FloatArray  # (n,)
    condition: FloatArray  # (n,) K (2.1)
    gii: float  # (2.2) over the path
    inscribed_radius: float  # min sigma_min (m)
    circumscribed_radius: float  # max sigma_max (m)
    reach: tuple  # reach interval on the line (m)

    @property
    def argmin(self) -> int:
        return int(np.argmin(self.sigma_min))

    @property
    def argmax(self) -> int:
        return int(np.argmax(self.sigma_max))


def path_study(lengths: Sequence[float] = READINGS["proximal-first"], y: float = PATH_Y,
               x_max: float = 0.05, n: int = 101,
               working_mode: tuple[int, int] = planar.WORKING_MODE) -> PathStudy:
    """Ellipses along the path y = ``y``, x in [-x_max, x_max] (n points), (m).

    Raises:
        ValueError: if part of the path is out of reach (the GII would be 0).
    """
    if not np.isfinite(x_max) or x_max <= 0:
        raise ValueError(f"x_max: must be a positive length in m, got {x_max!r}")
    if int(n) < 3:
        raise ValueError(f"n: need at least 3 path points, got {n!r}")
    reach = reach_interval(lengths, y)
    if not (reach[0] < -x_max and x_max < reach[1]):
        raise ValueError(f"x_max: the path |x| <= {x_max} m at y = {y} m leaves the reachable "
                         f"interval {reach} of lengths {tuple(lengths)}")
    x = np.linspace(-x_max, x_max, int(n))
    G = planar.torque_matrix(*lengths, x, y, working_mode)
    s = singular_values(G)
    smax, smin = s[:, 0], s[:, 1]
    return PathStudy(lengths=tuple(float(v) for v in lengths), y=float(y), x=x, G=G,
                     sigma_min=smin, sigma_max=smax, condition=smax / smin,
                     gii=float(gii_from_extremes(smin, smax)),
                     inscribed_radius=float(smin.min()), circumscribed_radius=float(smax.max()),
                     reach=reach)


def at(lengths: Sequence[float], xs: ArrayLike, y: float = PATH_Y,
       working_mode: tuple[int, int] = planar.WORKING_MODE) -> tuple[FloatArray, BoolArray]:
    """Design matrices (k, 2, 2) at abscissae ``xs`` and a reachability mask (k,)."""
    xs = np.asarray(xs, dtype=np.float64)
    G = planar.torque_matrix(*lengths, xs, y, working_mode)
    return G, np.all(np.isfinite(G), axis=(-2, -1))


def report(reading: str = "proximal-first", lengths: Sequence[float] | None = None,
           y: float = PATH_Y, x_max: float = 0.05, n: int = 101,
           xs: Sequence[float] = FIGURE_2_2_X) -> dict[str, Any]:
    """JSON-able results of ``twin design ellipses`` (SI units).

    Args:
        reading: key of ``READINGS`` (ignored if ``lengths`` is given).
        lengths: (l1..l5) (m) in the convention of ``planar``, overriding ``reading``.
        y: path height (m); x_max: path half-length (m); n: path points.
        xs: abscissae (m) of the Figure 2.2 ellipses.
    """
    if lengths is None:
        if reading not in READINGS:
            raise ValueError(f"reading: {reading!r} is not valid; choose one of "
                             f"{list(READINGS)}")
        lengths = READINGS[reading]
    else:
        reading = "custom"
    lengths = tuple(float(v) for v in lengths)
    checks = {}
    for name, L in READINGS.items():
        lo, hi = reach_interval(L, y)
        checks[name] = dict(lengths=list(L), reach_interval=[lo, hi],
                            reaches=[bool(lo < x < hi) for x in xs],
                            symmetric_x_max=float(min(-lo, hi)) if np.isfinite(lo) else None)
    G, ok = at(lengths, xs, y)
    fig22 = []
    for x, Gi, oki in zip(xs, G, ok, strict=True):
        if not oki:
            fig22.append(dict(x=float(x), reachable=False))
            continue
        smax, smin, ang = ellipse_axes(Gi)
        fig22.append(dict(x=float(x), reachable=True, sigma_max=float(smax),
                          sigma_min=float(smin), major_axis_angle=float(ang),
                          condition=float(smax / smin), G=Gi.tolist()))
    st = path_study(lengths, y, x_max, n)
    return dict(
        reading=reading, lengths=dict(zip(("l1", "l2", "l3", "l4", "l5"), lengths,
                                          strict=True)),
        working_mode=list(planar.WORKING_MODE), y=float(y), x_max=float(x_max),
        readings=checks, figure_2_2=fig22,
        path=dict(x=st.x.tolist(), sigma_min=st.sigma_min.tolist(),
                  sigma_max=st.sigma_max.tolist(), condition=st.condition.tolist()),
        gii=st.gii, inscribed_radius=st.inscribed_radius,
        circumscribed_radius=st.circumscribed_radius,
        x_at_sigma_min=float(st.x[st.argmin]), x_at_sigma_max=float(st.x[st.argmax]),
        best_local_isotropy=float(np.max(1.0 / st.condition)),
        worst_local_isotropy=float(np.min(1.0 / st.condition)),
        reach_interval=list(st.reach),
    )
