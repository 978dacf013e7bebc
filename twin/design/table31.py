"""Table 3.1 rerun: the general five-bar's link lengths by GII culling, checked exhaustively.

Parameter space (Table 3.1): l1 in [0, 5] cm, l2 and l5 in [5, 10] cm, l3 and l4 in [8, 15]
cm, 0.5 cm resolution: 11 x 11 x 15 x 15 x 11 = 299,475 designs.  Design matrix: the
planar torque map ``G = J^-T`` (2.3) of the five-bar in its plane, working mode elbows out
(``planar``).  The waist is left out by default: it adds the singular value rho (its
torque per unit force normal to the plane is the distance from the waist axis), which only
measures how far W lies from the axis, and §3.4 optimises "the five-bar linkage" of Figure
3.2 whose isotropy §2.2.2 discusses in the plane; ``include_waist`` runs the 3-DOF version.

The workspace W.  The thesis does not state the W of Table 3.1.  We choose **"path"**: the
one five-bar workspace the thesis does state, §2.2.2's task y = 10 cm, x in
(-x_max, x_max), with x_max = 5 cm (the outermost ellipses of Figure 2.2), sampled at the
table's own 0.5 cm resolution (21 points).  It is at the scale of the parameter grid (the
links span 5-15 cm) and in the chapter that introduces the method.  **"dexterous"** is the
prototype's dexterous box (Table 4.2, X 160 x Y 100 x Z 100 mm about the home position) seen
from either five-bar at the home orientation: each tip sits at O6 relative to its own base,
so the box maps onto the plane rectangle x in [-80, 80] mm, rho = |(y, z)| in
[reach - 50, |(reach + 50, 50)|] mm, sampled at 5 mm.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from twin._types import ArrayLike, FloatArray

from . import culling, planar
from .gii import gii_from_extremes
from .grid import ParameterGrid
from .planar import PlanarFiveBarProblem, table_3_1_grid

#: Table 3.1's optimum (m).
THESIS_OPTIMUM = (0.015, 0.075, 0.09, 0.09, 0.075)
#: Table 3.1's resolution (m).
TABLE_STEP = 0.005
#: The prototype's five-bar (Table 4.2: shoulders 48 mm apart, upper arm 170, forearm 230 mm).
PROTOTYPE = (0.024, 0.170, 0.230, 0.230, 0.170)
#: name -> (grid step (m), range scale).  "prototype-scale" doubles Table 3.1's ranges (l1
#: 0-10, l2, l5 10-20, l3, l4 16-30 cm) at 1 cm, the same 299,475 designs, so that the
#: prototype's arms fall inside it (for the "dexterous" workspace).
PRESETS = {"table-3.1": (TABLE_STEP, 1.0), "reduced": (0.01, 1.0),
           "prototype-scale": (0.01, 2.0)}
WORKSPACES = ("path", "dexterous")


def path_workspace(step: float = TABLE_STEP, y: float = 0.10, x_max: float = 0.05) -> FloatArray:
    """§2.2.2's path: (N, 2) points [x, y] (m) at y = 10 cm, x from -x_max to x_max."""
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"workspace-step: must be a positive length in m, got {step!r}")
    n = int(round(2 * x_max / step)) + 1
    x = np.round(np.linspace(-x_max, x_max, max(n, 2)), 12)
    return np.stack([x, np.full_like(x, y)], -1)


def dexterous_workspace(step: float = TABLE_STEP, reach: float | None = None) -> FloatArray:
    """The prototype's dexterous box (Table 4.2) in a five-bar's plane (N, 2) [x, rho] (m)."""
    from twin.kinematics import DEXTEROUS_HALF_EXTENTS, HapticMaster

    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"workspace-step: must be a positive length in m, got {step!r}")
    if reach is None:
        reach = HapticMaster().home_reach
    hx, hy, hz = DEXTEROUS_HALF_EXTENTS
    r_lo, r_hi = reach - hz, float(np.hypot(reach + hz, hy))
    xs = np.linspace(-hx, hx, int(np.ceil(2 * hx / step)) + 1)
    rs = np.linspace(r_lo, r_hi, int(np.ceil((r_hi - r_lo) / step)) + 1)
    X, R = np.meshgrid(np.round(xs, 12), np.round(rs, 12), indexing="ij")
    return np.stack([X.ravel(), R.ravel()], -1)


def workspace(name: str, step: float = TABLE_STEP) -> FloatArray:
    if name == "path":
        return path_workspace(step)
    if name == "dexterous":
        return dexterous_workspace(step)
    raise ValueError(f"workspace: {name!r} is not valid; choose one of {list(WORKSPACES)}")


def run(grid: ParameterGrid | None = None, W: ArrayLike | None = None, *,
        include_waist: bool = False, bound: str = "2.21", verify: bool = True,
        start: int | None = None) -> dict[str, Any]:
    """Cull (and optionally verify exhaustively) on ``grid`` (default Table 3.1) and ``W``
    (default "path"); returns the JSON-able report of ``twin design optimize``.

    ``bound="tight"`` runs ``tight.cull_tight`` and, side by side, the (2.21) culling:
    ``evaluations`` then holds ``culling`` (tight: box + point evaluations), ``2.21``,
    ``box``, ``point`` and ``arm`` (arm tabulations, no singular values).  With the thesis's
    bounds the tight search runs beside it and ``evaluations["tight"]`` holds its count."""
    grid = table_3_1_grid() if grid is None else grid
    W = path_workspace() if W is None else np.asarray(W, dtype=np.float64)
    prob = PlanarFiveBarProblem(grid, W, include_waist=include_waist)
    tight_res = None
    if bound == "tight":
        from .tight import cull_tight

        tight_res = cull_tight(prob)
        res = culling.cull(prob, start=start)  # the thesis's (2.21), side by side
    else:
        res = culling.cull(prob, bound=bound, start=start)
        from .tight import cull_tight

        side = cull_tight(prob)  # ours, side by side (its optimum is the same: tests)
    out = dict(
        optimum=grid.as_dict(res.index),
        gii=res.gii,
        working_mode=list(planar.WORKING_MODE),
        include_waist=bool(include_waist),
        bound=bound,
        grid=dict(names=list(grid.names), shape=list(grid.shape), size=grid.size,
                  min=[float(a[0]) for a in grid.axes], max=[float(a[-1]) for a in grid.axes]),
        workspace=W.tolist(),
        evaluations=dict(culling=res.evaluations),
        iterations=res.iterations,
        seconds=dict(culling=res.seconds),
        history=[dict(candidate=grid.as_dict(c), gii=g, incumbent_gii=s, survivors=k)
                 for c, g, s, k in res.history],
    )
    if tight_res is None:
        if side.index != res.index or side.gii != res.gii:  # both exact: cannot differ
            raise RuntimeError(f"tight bound optimum {side.index} differs from the culling's "
                               f"{res.index}")
        out["evaluations"]["tight"] = side.evaluations
        out["seconds"]["tight"] = side.seconds
    else:
        t = tight_res
        if t.index != res.index or t.gii != res.gii:  # both exact: cannot differ
            raise RuntimeError(f"tight bound optimum {t.index} (GII {t.gii!r}) differs from "
                               f"the (2.21) culling's {res.index} (GII {res.gii!r})")
        out["evaluations"] = {"culling": t.evaluations, "2.21": res.evaluations,
                              "box": t.box_evaluations, "point": t.point_evaluations,
                              "arm": t.arm_evaluations}
        out["seconds"] = {"culling": t.seconds, "2.21": res.seconds}
        out["iterations"] = t.iterations
        out["tight"] = dict(survivors=t.survivors, iterations=t.iterations,
                            levels=[dict(block=b, boxes=nb, kept=k, incumbent_gii=s)
                                    for b, nb, k, s in t.levels])
    thesis = None
    try:
        thesis = grid.index_of(THESIS_OPTIMUM)
    except ValueError:
        pass
    th_smin, th_smax = planar.extremes(*THESIS_OPTIMUM, W[:, 0], W[:, 1],
                                       include_waist=include_waist)
    th_gii = float(gii_from_extremes(th_smin, th_smax))
    out["thesis"] = dict(optimum=dict(zip(grid.names, THESIS_OPTIMUM, strict=True)),
                         gii=th_gii, on_grid=thesis is not None,
                         equals_optimum=bool(thesis == res.index))
    p_smin, p_smax = planar.extremes(*PROTOTYPE, W[:, 0], W[:, 1], include_waist=include_waist)
    out["prototype"] = dict(lengths=dict(zip(grid.names, PROTOTYPE, strict=True)),
                            gii=float(gii_from_extremes(p_smin, p_smax)))
    if verify:
        ex = culling.exhaustive(prob)
        out["exhaustive"] = dict(optimum=grid.as_dict(ex.index), gii=ex.gii,
                                 equal=bool(ex.index == res.index),
                                 reachable_designs=int(np.count_nonzero(ex.all_gii > 0)))
        out["evaluations"]["exhaustive"] = ex.evaluations
        out["evaluations"]["ratio"] = ex.evaluations / out["evaluations"]["culling"]
        if tight_res is not None:
            out["evaluations"]["ratio_2.21"] = ex.evaluations / res.evaluations
        else:
            out["evaluations"]["ratio_tight"] = ex.evaluations / side.evaluations
        out["seconds"]["exhaustive"] = ex.seconds
        # Designs within one part in 1e12 of the optimum (families that tie analytically).
        out["exhaustive"]["near_ties"] = int(np.count_nonzero(
            ex.all_gii >= ex.gii * (1.0 - 1e-12)))
        if thesis is not None and ex.all_gii[thesis] > 0:
            out["thesis"]["rank"] = int(np.count_nonzero(ex.all_gii > ex.all_gii[thesis])) + 1
        out["_all_gii"] = ex.all_gii  # for plots; dropped from the JSON
    return out
