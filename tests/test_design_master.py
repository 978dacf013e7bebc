"""The whole master as a design problem (twin.design.master): its Jacobian, pose derivative
and datasheet equal twin.kinematics' / twin.design.datasheet's at the prototype, the
constraints bind, and the culling equals the exhaustive search on small grids."""

import json

import numpy as np
import pytest

from twin.design import culling, datasheet, master
from twin.design.grid import ParameterGrid
from twin.kinematics import HapticMaster


@pytest.fixture(scope="module")
def dev():
    return HapticMaster()


@pytest.fixture(scope="module")
def box(dev):
    T = dev.dexterous_box(n=3, tilt=np.radians(30.0))
    return T, dev.inverse(T)


def test_jacobian_equals_the_kinematics_at_the_prototype(dev, box):
    T, q = box
    J = master.jacobian(np.array(master.PROTOTYPE), T)
    np.testing.assert_allclose(J, dev.jacobian(q), rtol=0, atol=1e-12)
    # and the poses are HapticMaster.dexterous_box's
    np.testing.assert_array_equal(master.poses(dev.home_reach), T)


def test_jacobian_follows_l6_and_l7(box):
    """Other l6, l7 through HapticMaster's own (l6, l7) arguments."""
    T, _ = box
    for l6, l7 in [(0.06, 0.10), (0.10, 0.05)]:
        d = HapticMaster(l6=l6, l7=l7)
        q = d.inverse(T)
        ok = np.all(np.isfinite(q), -1)
        assert ok.sum() > 100
        design = np.array(master.PROTOTYPE)
        design[5:7] = l6, l7
        np.testing.assert_allclose(master.jacobian(design, T[ok]), d.jacobian(q[ok]),
                                   atol=1e-12)


def test_pose_derivative_is_the_forward_derivative(dev, box):
    T, q = box
    D = master.pose_derivative(np.array(master.PROTOTYPE), T)
    np.testing.assert_allclose(D, datasheet.pose_derivative(dev, q), atol=1e-8)
    np.testing.assert_allclose(D @ dev.jacobian(q), np.broadcast_to(np.eye(6), (len(T), 6, 6)),
                               atol=1e-12)


def test_design_datasheet_of_the_prototype_equals_the_datasheet():
    sheet = master.design_datasheet(np.array(master.PROTOTYPE))
    ref = datasheet.compute()
    assert sheet["continuous"]["force"] == pytest.approx(ref.force_continuous, rel=1e-9)
    assert sheet["peak"]["force"] == pytest.approx(ref.force_peak, rel=1e-9)
    assert sheet["drives"]["force"] == pytest.approx(ref.force_drives, rel=1e-9)
    assert sheet["continuous"]["torque"] == pytest.approx(ref.torque_continuous, rel=1e-9)
    assert sheet["peak"]["torque_transverse"] == pytest.approx(ref.torque_transverse_peak,
                                                               rel=1e-9)
    assert sheet["resolution"]["position"] == pytest.approx(ref.position_resolution, rel=1e-9)
    assert sheet["resolution"]["orientation"] == pytest.approx(ref.orientation_resolution,
                                                               rel=1e-6)


def test_normalisation_is_2_10_with_the_stylus_frame_task():
    """J_hat = S_J J S_T^-T with S_T = diag(R6, R6) diag(task maxima): J_hat^T dtau = df,
    the task fractions in the stylus frame (2.8)."""
    rng = np.random.default_rng(4)
    T = master.poses(0.179)[rng.integers(0, 135, 5)]
    J = master.jacobian(np.array(master.PROTOTYPE), T)
    Jh = master.normalised(J, datasheet.DRIVE_TORQUE, T[:, :3, :3])
    dtau = rng.uniform(-1, 1, (5, 7))
    wrench = np.einsum("nij,ni->nj", J, dtau * datasheet.DRIVE_TORQUE)  # J^T tau
    R = T[:, :3, :3]
    local = np.concatenate([np.einsum("nji,nj->ni", R, wrench[:, :3]),
                            np.einsum("nji,nj->ni", R, wrench[:, 3:])], -1)
    df = local / master.task_maxima(datasheet.DRIVE_TORQUE)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", Jh, dtau), df, atol=1e-12)


def test_segment_distance_against_sampling():
    rng = np.random.default_rng(2)
    p1, q1, p2, q2 = (rng.normal(size=(100, 3)) for _ in range(4))
    p2[:10] = p1[:10] + 0.3 * (q1[:10] - p1[:10])  # parallel and touching cases
    q2[:10] = p1[:10] + 0.8 * (q1[:10] - p1[:10]) + [0.0, 0.0, 0.01]
    d = master._seg_dist(p1, q1, p2, q2)
    s = np.linspace(0, 1, 301)
    A = p1[:, None, :] + (q1 - p1)[:, None, :] * s[None, :, None]
    B = p2[:, None, :] + (q2 - p2)[:, None, :] * s[None, :, None]
    brute = np.linalg.norm(A[:, :, None] - B[:, None, :], axis=-1).min(axis=(1, 2))
    assert np.all(d <= brute + 1e-12) and np.all(brute - d < 1e-2)


def test_constraints_zero_the_gii():
    base = np.array(master.PROTOTYPE)
    g = ParameterGrid(master.NAMES, [[v] for v in base])
    prob = master.MasterProblem(g)
    smin, _ = prob.extremes(np.zeros(prob.n_points, dtype=int), np.arange(prob.n_points))
    assert np.all(smin > 0)  # the prototype satisfies them all
    T = master.poses(0.179)
    assert np.all(master.clearance(base, T) >= master.CLEARANCE)
    assert np.all(master._margin_ok(base, T))
    for name, value, broken in (("reach", 0.45, "reach"), ("l6", 0.005, "clearance"),
                                ("reach", 0.285, "margin")):
        d = base.copy()
        d[master.NAMES.index(name)] = value
        Td = master.poses(d[7])
        J = master.jacobian(d, Td)
        if broken == "reach":
            assert not np.all(np.isfinite(J))
        elif broken == "clearance":
            assert np.all(np.isfinite(J)) and np.all(master._margin_ok(d, Td))
            assert np.nanmin(master.clearance(d, Td)) < master.CLEARANCE
        else:
            assert np.all(np.isfinite(J)) and not np.all(master._margin_ok(d, Td))
        g = ParameterGrid(master.NAMES, [[v] for v in d])
        smin, _ = master.MasterProblem(g).extremes(np.zeros(135, dtype=int), np.arange(135))
        assert np.any(smin == 0), name


def test_culling_equals_exhaustive_on_small_master_grids():
    rng = np.random.default_rng(8)
    for _ in range(2):
        axes = []
        for name in master.NAMES:
            lo, hi, step = master.BOUNDS[name]
            vals = np.round(np.arange(lo, hi + 1e-9, step), 12)
            axes.append(np.sort(rng.choice(vals, size=2, replace=False)))
        g = ParameterGrid(master.NAMES, axes)
        prob = master.MasterProblem(g)
        ex = culling.exhaustive(prob)
        res = culling.cull(prob, start=int(rng.integers(g.size)))
        assert (res.index, res.gii) == (ex.index, ex.gii)
        assert res.evaluations < ex.evaluations


def test_cli_device_master_json(tmp_path, monkeypatch, capsys):
    """On a reduced grid (monkeypatched bounds) the command writes the issue's keys."""
    import argparse

    from twin.design import cli

    small = {k: (p, p + v[2], v[2]) for (k, v), p in zip(master.BOUNDS.items(),
                                                         master.PROTOTYPE, strict=True)}
    monkeypatch.setattr(master, "BOUNDS", small)
    p = argparse.ArgumentParser(prog="twin")
    cli.add_parser(p.add_subparsers(dest="command"))
    js = tmp_path / "m.json"
    assert cli.run(p.parse_args(["design", "optimize", "--device", "master", "--json",
                                 str(js)])) == 0
    rep = json.loads(js.read_text())
    assert set(rep["optimum"]) == set(master.NAMES)
    assert rep["prototype"]["lengths"] == dict(zip(master.NAMES, master.PROTOTYPE, strict=True))
    assert 0 < rep["prototype"]["gii"] <= rep["gii"] <= 1  # the prototype is on this grid
    assert rep["datasheet"]["optimum"]["gii"] > 0
    assert [r["device"] for r in rep["rows"]][:2] == ["optimum (computed)",
                                                      "this prototype (computed)"]
    assert "optimum (mm)" in capsys.readouterr().out
    assert cli.run(p.parse_args(["design", "optimize", "--device", "master", "--out",
                                 str(tmp_path / "o")])) == 2
