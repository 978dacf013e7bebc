"""GII culling (2.11)-(2.21) equals the exhaustive search, and counts its evaluations."""

import numpy as np
import pytest
from hypothesis import given, note, settings
from hypothesis import strategies as st

from twin.design import culling, planar, table31
from twin.design.gii import gii_from_extremes
from twin.design.grid import ParameterGrid, axis_values
from twin.kinematics import FiveBar


def sub_grid(rng):
    """A random reduced grid inside Table 3.1's ranges: a random window, 2-5 values per axis."""
    names = ("l1", "l2", "l3", "l4", "l5")
    full = planar.table_3_1_grid(0.005)
    axes = []
    for a in full.axes:
        n = int(rng.integers(2, 6))
        start = int(rng.integers(0, a.size - n + 1))
        axes.append(a[start:start + n])
    return ParameterGrid(names, axes)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n_points=st.integers(1, 25),
       bound=st.sampled_from(culling.BOUNDS), order=st.sampled_from(culling.ORDERS),
       waist=st.booleans())
def test_culling_equals_exhaustive_on_random_workspaces(seed, n_points, bound, order, waist):
    rng = np.random.default_rng(seed)
    g = sub_grid(rng)
    # points where most designs of the grid reach (a few may not: GII 0 is a valid case)
    W = np.stack([rng.uniform(-0.05, 0.05, n_points), rng.uniform(0.06, 0.15, n_points)], -1)
    prob = planar.PlanarFiveBarProblem(g, W, include_waist=waist)
    ex = culling.exhaustive(prob)
    note(f"optimum GII {ex.gii}, {np.count_nonzero(ex.all_gii)} of {g.size} designs reach W")
    res = culling.cull(prob, bound=bound, order=order, start=int(rng.integers(g.size)))
    assert res.index == ex.index
    assert res.gii == ex.gii  # exact: the same values, computed bitwise alike
    assert ex.evaluations == g.size * n_points
    if bound == "2.21":  # no (design, point) pair is evaluated twice
        assert res.evaluations <= ex.evaluations
    # and the exhaustive values are the GII of (2.2) design by design
    k = int(rng.integers(g.size))
    smin, smax = prob.extremes(np.full(n_points, k), np.arange(n_points))
    assert ex.all_gii[k] == gii_from_extremes(smin, smax)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31), n_points=st.integers(2, 15))
def test_generic_3x3_problem_culling_equals_exhaustive(seed, n_points):
    """MatrixProblem with the 3-DOF linkage's 3 x 3 dO3/dq (closed-form 3 x 3 singular
    values) over random points at random waist angles."""
    rng = np.random.default_rng(seed)
    g = sub_grid(rng)
    params = g.values(np.arange(g.size))
    pts = np.stack([rng.uniform(-0.05, 0.05, n_points), rng.uniform(0.07, 0.15, n_points),
                    rng.uniform(0.5, 2.5, n_points)], -1)  # x, rho, q1

    def matrix(p, w):
        # dO3/dq of the 3-DOF linkage: waist column rho n(q1), planar columns G^T mapped
        # onto (i, u(q1)) (the same matrix as FiveBar.inverse_jacobian, test_design_planar)
        x, rho, q1 = w[..., 0], w[..., 1], w[..., 2]
        Gm = planar.torque_matrix(*(p[..., k] for k in range(5)), x, rho)
        c, s = np.cos(q1), np.sin(q1)
        z = np.zeros_like(x)
        rows = [[z, Gm[..., 0, 0], Gm[..., 1, 0]],
                [-rho * s, Gm[..., 0, 1] * c, Gm[..., 1, 1] * c],
                [rho * c, Gm[..., 0, 1] * s, Gm[..., 1, 1] * s]]
        return np.stack([np.stack(r, -1) for r in rows], -2)

    fb = FiveBar(*params[-1])
    x, rho, q1 = pts.T
    target = np.stack([x, rho * np.cos(q1), rho * np.sin(q1)], -1)
    q = fb.inverse(target)
    # Only where the linkage's own assembly mode reaches the point from those motor angles:
    # elsewhere (e.g. seed 2432) inverse's working mode closes the loop on the other
    # assembly branch, forward lands millimetres away, and dO3/dq is that other point's.
    ok = np.all(np.isfinite(q), -1)
    ok[ok] = np.all(np.abs(fb.forward(q[ok]) - target[ok]) < 1e-9, -1)
    if ok.any():
        M = matrix(np.broadcast_to(params[-1], (int(ok.sum()), 5)), pts[ok])
        np.testing.assert_allclose(M, fb.inverse_jacobian(q[ok]), rtol=1e-9, atol=1e-12)
    prob = culling.MatrixProblem(params, pts, matrix)
    ex = culling.exhaustive(prob)
    res = culling.cull(prob, start=int(rng.integers(g.size)))
    assert res.index == ex.index and res.gii == ex.gii


def test_ties_resolve_to_the_lowest_index_like_argmax():
    """Duplicate designs tie exactly; (2.15)'s tie rule keeps the one numpy.argmax picks."""
    rng = np.random.default_rng(7)
    params = np.repeat(rng.uniform(0.5, 2.0, (5, 4)), 3, axis=0)  # each design thrice
    params = params[rng.permutation(len(params))]
    pts = rng.uniform(-1, 1, (6, 2))

    def matrix(p, w):
        a, b, c, d = (p[..., k] for k in range(4))
        x, y = w[..., 0], w[..., 1]
        return np.stack([np.stack([a + x * y, b * x], -1), np.stack([c * y, d + x], -1)], -2)

    prob = culling.MatrixProblem(params, pts, matrix)
    ex = culling.exhaustive(prob)
    for start in range(len(params)):
        res = culling.cull(prob, start=start)
        assert res.index == ex.index and res.gii == ex.gii


def test_bad_arguments():
    prob = planar.PlanarFiveBarProblem(planar.table_3_1_grid(0.025), [[0.0, 0.1]])
    with pytest.raises(ValueError, match="bound"):
        culling.cull(prob, bound="2.17")
    with pytest.raises(ValueError, match="order"):
        culling.cull(prob, order="random")
    with pytest.raises(ValueError, match="start"):
        culling.cull(prob, start=prob.n_designs)
    with pytest.raises(ValueError, match="resolution"):
        axis_values(0.0, 0.05, 0.0)


def test_reduced_table_3_1_culling_equals_exhaustive_with_fewer_evaluations():
    """Table 3.1's ranges at 1 cm (13,824 designs) on both workspaces of table31."""
    g = planar.table_3_1_grid(0.01)
    for name in table31.WORKSPACES:
        W = table31.workspace(name, 0.01)
        rep = table31.run(g, W)
        assert rep["exhaustive"]["equal"]
        assert rep["exhaustive"]["gii"] == rep["gii"]
        assert rep["evaluations"]["exhaustive"] == g.size * len(W)
        assert rep["evaluations"]["ratio"] > 1.0
        assert rep["working_mode"] == [1, 1]
        np.testing.assert_array_equal(np.asarray(rep["workspace"]), W)


def test_erratum_2_17_2_20_the_incumbent_culls_itself():
    """Erratum D3: after (2.14)-(2.16) for the candidate p_i, its own bounds are its exact
    extremes (x_lo, x_hi are its argmin/argmax), so its ratio equals s_hat and (2.17)'s strict
    '>' removes it from P_{i+1}; (2.18) then never returns p_hat and (2.20)'s
    'until p_hat_i = p_i' cannot trigger.  The text's rule ("until p_hat is the only parameter
    left") is what we implement: evaluated candidates leave the pool, stop when it is empty."""
    g = planar.table_3_1_grid(0.01)
    W = table31.path_workspace(0.01)
    prob = planar.PlanarFiveBarProblem(g, W)
    p0 = g.centre()
    smin, smax = prob.extremes(np.full(len(W), p0), np.arange(len(W)))
    s_hat = gii_from_extremes(smin, smax)  # (2.15)
    x_lo, x_hi = int(np.argmin(smin)), int(np.argmax(smax))  # (2.14)
    lo = min(np.inf, smin[x_lo], smin[x_hi])  # (2.21) for p = p0
    hi = max(0.0, smax[x_lo], smax[x_hi])
    assert lo / hi == s_hat  # so lo / hi > s_hat is False: p0 is culled by (2.17)
    res = culling.cull(prob, start=p0)
    assert res.history[-1][3] == 0 and res.index == culling.exhaustive(prob).index
