"""``--bound tight`` (twin.design.tight): box bounds of the five-bar's singular values, then
exact culling; the optimum equals the exhaustive search's (docs/design.md section 2)."""

import numpy as np
import pytest
from hypothesis import given, note, settings
from hypothesis import strategies as st

from twin.design import culling, planar, table31, tight
from twin.design.grid import ParameterGrid


def sub_grid(rng, lo=2, hi=7):
    """A random window of Table 3.1's grid, lo..hi-1 values per axis."""
    full = planar.table_3_1_grid(0.005)
    axes = []
    for a in full.axes:
        n = int(rng.integers(lo, hi))
        start = int(rng.integers(0, a.size - n + 1))
        axes.append(a[start:start + n])
    return ParameterGrid(("l1", "l2", "l3", "l4", "l5"), axes)


def random_workspace(rng, n):
    kind = rng.integers(3)
    if kind == 0:  # scattered points where most designs reach
        return np.stack([rng.uniform(-0.05, 0.05, n), rng.uniform(0.06, 0.15, n)], -1)
    if kind == 1:  # a segment of a line (like §2.2.2's path)
        y = rng.uniform(0.05, 0.16)
        return np.stack([np.linspace(-rng.uniform(0, 0.07), rng.uniform(0, 0.07), n),
                         np.full(n, y)], -1)
    # a wide scatter: many designs cannot reach (GII 0 for them)
    return np.stack([rng.uniform(-0.15, 0.15, n), rng.uniform(0.0, 0.25, n)], -1)


def test_factorisation_equals_the_planar_singular_values():
    """sigma of G from (A3, A4, psi) (module docstring) = planar.extremes, to rounding."""
    rng = np.random.default_rng(3)
    g = planar.table_3_1_grid()
    W = np.stack([rng.uniform(-0.06, 0.06, 50), rng.uniform(0.05, 0.16, 50)], -1)
    prob = planar.PlanarFiveBarProblem(g, W)
    d, p = rng.integers(0, g.size, 20000), rng.integers(0, len(W), 20000)
    smin, smax = prob.extremes(d, p)
    A3, f3, A4, f4 = tight.arm_quantities(prob, d, p)
    sp = np.abs(np.sin(f3 - f4))
    s, det = (A3 ** 2 + A4 ** 2) / sp ** 2, A3 * A4 / sp
    with np.errstate(invalid="ignore"):
        mx = np.sqrt((s + np.sqrt(s * s - 4 * det * det)) / 2)
    ok = np.isfinite(smax) & (smin > 0)
    assert ok.sum() > 5000
    np.testing.assert_allclose(mx[ok], smax[ok], rtol=1e-12)
    np.testing.assert_allclose(det[ok] / mx[ok], smin[ok], rtol=0, atol=1e-12 * smax[ok].max())
    # and the row-norm bounds sigma_min <= min(A3, A4), sigma_max >= max(A3, A4)
    assert np.all(smin[ok] <= np.minimum(A3, A4)[ok] * (1 + 1e-12))
    assert np.all(smax[ok] >= np.maximum(A3, A4)[ok] * (1 - 1e-12))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31), n_points=st.integers(1, 12), waist=st.booleans())
def test_box_bounds_enclose_every_design_of_every_box(seed, n_points, waist):
    """At every level, every box and every point: sigma_min_hi >= sigma_min(p, x) and
    sigma_max_lo <= sigma_max(p, x) for each design p of the box (up to 1e-12 relative,
    far inside the pruning margin 1e-9)."""
    rng = np.random.default_rng(seed)
    g = sub_grid(rng, 2, 6)
    W = random_workspace(rng, n_points)
    prob = planar.PlanarFiveBarProblem(g, W, include_waist=waist)
    shape = np.array(g.shape)
    L = int(np.ceil(np.log2(shape.max())))
    T = tight._Tables(prob, L)
    idx = np.arange(g.size)
    sub = np.stack(np.unravel_index(idx, g.shape), -1)
    smin, smax = prob.extremes(idx[:, None], np.arange(len(W))[None, :])
    for level in range(L + 1):
        blocks = sub >> level  # each design's block at this level
        hi, lo = T.bound(level, blocks, np.broadcast_to(np.arange(len(W)), (g.size, len(W))))
        scale = np.where(np.isfinite(smax), smax, 0.0)
        assert np.all(hi >= smin - 1e-12 * scale), level
        assert np.all(lo <= smax * (1 + 1e-12)), level


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n_points=st.integers(1, 25), waist=st.booleans(),
       mode=st.sampled_from([(1, 1), (1, -1), (-1, 1), (-1, -1)]))
def test_tight_equals_exhaustive_on_random_grids_and_workspaces(seed, n_points, waist, mode):
    rng = np.random.default_rng(seed)
    g = sub_grid(rng, 2, 7)
    W = random_workspace(rng, n_points)
    prob = planar.PlanarFiveBarProblem(g, W, working_mode=mode, include_waist=waist)
    ex = culling.exhaustive(prob)
    note(f"optimum GII {ex.gii}, {np.count_nonzero(ex.all_gii)} of {g.size} reach")
    res = tight.cull_tight(prob, probes=int(rng.integers(0, 4)),
                           full_points=int(rng.choice([0, 20000])))
    assert res.index == ex.index
    assert res.gii == ex.gii  # bitwise: the final culling evaluates with planar.extremes
    assert res.evaluations == res.box_evaluations + res.point_evaluations


def test_table_3_1_path_tight_is_50x_below_exhaustive_with_the_same_optimum():
    g = planar.table_3_1_grid()
    W = table31.path_workspace()
    prob = planar.PlanarFiveBarProblem(g, W)
    res = tight.cull_tight(prob)
    ex = culling.exhaustive(prob)
    assert (res.index, res.gii) == (ex.index, ex.gii)
    assert ex.evaluations >= 50 * res.evaluations
    # and below the thesis's (2.21) culling, which cannot go under one evaluation per design
    assert res.evaluations < culling.cull(prob).evaluations


def test_dexterous_box_tight_is_50x_below_exhaustive_with_the_same_optimum():
    """Exhaustive here takes 40 s; the (2.21) culling is the reference (it equals the
    exhaustive optimum, test_design_culling and docs/design.md section 3)."""
    g = planar.table_3_1_grid()
    prob = planar.PlanarFiveBarProblem(g, table31.dexterous_workspace())
    res = tight.cull_tight(prob)
    ref = culling.cull(prob)
    assert (res.index, res.gii) == (ref.index, ref.gii)
    assert g.size * prob.n_points >= 50 * res.evaluations


def test_run_reports_both_bounds_side_by_side():
    g = planar.table_3_1_grid(0.01)
    rep = table31.run(g, table31.path_workspace(0.01), bound="tight")
    ev = rep["evaluations"]
    assert rep["exhaustive"]["equal"] and rep["exhaustive"]["gii"] == rep["gii"]
    assert ev["culling"] == ev["box"] + ev["point"]
    assert ev["exhaustive"] == g.size * 11 and ev["2.21"] > 0 and ev["arm"] > 0
    assert ev["ratio"] == ev["exhaustive"] / ev["culling"]
    # with the thesis's bound, the tight count is reported beside it
    rep = table31.run(g, table31.path_workspace(0.01))
    ev = rep["evaluations"]
    assert ev["tight"] < ev["culling"] < ev["exhaustive"]
    assert ev["ratio_tight"] == ev["exhaustive"] / ev["tight"]


def test_tight_rejects_other_problems():
    prob = culling.MatrixProblem(np.ones((2, 1)), np.ones((1, 1)),
                                 lambda p, w: np.eye(2) * p[..., :1, None])
    with pytest.raises(TypeError, match="PlanarFiveBarProblem"):
        tight.cull_tight(prob)


def test_cli_bound_tight_json_keys(tmp_path, capsys):
    import argparse
    import json

    from twin.design import cli

    p = argparse.ArgumentParser(prog="twin")
    cli.add_parser(p.add_subparsers(dest="command"))
    js = tmp_path / "t.json"
    args = p.parse_args(["design", "optimize", "--preset", "reduced", "--bound", "tight",
                         "--json", str(js)])
    assert cli.run(args) == 0
    rep = json.loads(js.read_text())
    assert rep["exhaustive"]["optimum"] == rep["optimum"]
    assert rep["exhaustive"]["gii"] == rep["gii"]
    ev = rep["evaluations"]
    assert {"culling", "exhaustive", "2.21", "box", "point", "arm"} <= set(ev)
    out = capsys.readouterr().out
    assert f"tight {ev['culling']}" in out and f"(2.21) {ev['2.21']}" in out
