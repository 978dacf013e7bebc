"""The 6-DOF master (Chapter 3, §3.11; §6.2 force patterns): geometry, statics, closure."""

import importlib.util
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.kinematics import (
    DEXTEROUS_HALF_EXTENTS,
    HapticMaster,
    block_inverse,
    exp_so3,
    home_reach_criterion,
    log_so3,
    min_norm_torques,
    pose_error,
)

CONFIGS = (1, 2, 3)
TILT = np.radians(30.0)


@pytest.fixture(scope="module")
def dev():
    return HapticMaster()


def test_home_is_stylus_vertical_centred(dev):
    T = dev.forward(dev.home)
    np.testing.assert_allclose(T, dev.home_pose, atol=1e-14)
    np.testing.assert_allclose(T[:3, :3], np.eye(3), atol=1e-14)  # j6 = j: vertical
    top, bottom = dev.tips(dev.home)
    np.testing.assert_allclose(top - bottom, [0, 2 * 0.080, 0], atol=1e-14)
    np.testing.assert_allclose(dev.home[[0, 3]], np.pi / 2)  # Table 4.1: waists at 90 deg
    np.testing.assert_allclose(dev.home[0:3], dev.home[3:6])  # both five-bars alike
    # the symmetric five-bar posture: shoulder angles supplementary
    np.testing.assert_allclose(dev.home[1] + dev.home[2], np.pi, atol=1e-12)


@pytest.mark.parametrize("config", CONFIGS)
def test_forward_inverse_round_trip_over_dexterous_workspace(config):
    dev = HapticMaster(config)
    T = dev.random_poses(3000, np.random.default_rng(config))
    q = dev.inverse(T)
    assert np.all(np.isfinite(q)), "the whole dexterous box at +-30 deg must be reachable"
    dp, dr = pose_error(dev.forward(q), T)
    assert dp.max() < 1e-12 and dr.max() < 1e-12
    np.testing.assert_allclose(dev.closure_residual(q), 0.0, atol=1e-12)
    # grid corners too (the extreme points of the box, tilted)
    Tb = dev.dexterous_box(n=3, tilt=TILT)
    qb = dev.inverse(Tb)
    assert np.all(np.isfinite(qb))
    dp, dr = pose_error(dev.forward(qb), Tb)
    assert dp.max() < 1e-12 and dr.max() < 1e-12


@settings(max_examples=150, deadline=None)
@given(p=st.tuples(*[st.floats(-1, 1)] * 3), w=st.tuples(*[st.floats(-1, 1)] * 3))
def test_round_trip_hypothesis(p, w):
    dev = HapticMaster()
    T = np.eye(4)
    T[:3, :3] = exp_so3(np.array(w) * TILT / np.sqrt(3))
    T[:3, 3] = dev.home_pose[:3, 3] + np.array(p) * DEXTEROUS_HALF_EXTENTS
    q = dev.inverse(T)
    dp, dr = pose_error(dev.forward(q), T)
    assert dp < 1e-12 and dr < 1e-12


def test_dexterous_box_stays_away_from_singularities(dev):
    q = dev.inverse(dev.dexterous_box(n=5, tilt=TILT))
    assert dev.fivebar_distance(q).min() > 0.5
    assert dev.wrist_distance(q).min() > 0.4
    assert dev.singularity_distance(dev.home) > 0.6


def test_wrist_distance_falls_to_zero_as_the_roll_axis_meets_z6(dev):
    """theta4 is undefined when z3 (the roll axis) is along z6: it happens with the stylus
    tilted past horizontal (about 114 deg about i at home); the roll row of J blows up."""
    from scipy.optimize import minimize_scalar

    def pose(a):
        T = dev.home_pose.copy()
        T[:3, :3] = exp_so3([a, 0.0, 0.0])
        return dev.inverse(T)

    best = minimize_scalar(lambda a: float(dev.wrist_distance(pose(a))),
                           bounds=np.radians([105.0, 125.0]), method="bounded",
                           options={"xatol": 1e-10})
    assert best.fun < 1e-6
    dists, conds = [], []
    for da in np.radians([8.0, 2.0, 0.5, 0.1, 0.01]):
        q = pose(best.x - da)
        dists.append(float(dev.wrist_distance(q)))
        conds.append(np.linalg.cond(dev.jacobian(q)))
    assert np.all(np.diff(dists) < 0) and np.all(np.diff(conds) > 0)
    assert conds[-1] > 100 * conds[0]


@pytest.mark.parametrize("config", CONFIGS)
def test_home_reach_is_the_documented_optimum(config):
    """The home reach maximises the worst singularity distance over the tilted box."""
    dev = HapticMaster(config)
    best = home_reach_criterion(dev, dev.home_reach)
    for dz in (-0.004, -0.002, 0.002, 0.004):
        assert home_reach_criterion(dev, dev.home_reach + dz) < best
    grid = [home_reach_criterion(dev, r) for r in np.arange(0.10, 0.40, 0.01)]
    assert best >= max(grid)


@pytest.mark.parametrize("config", CONFIGS)
def test_jacobian_matches_finite_differences_of_inverse(config):
    dev = HapticMaster(config)
    T = dev.random_poses(100, np.random.default_rng(10 + config))
    q = dev.inverse(T)
    J = dev.jacobian(q)
    h = 1e-6
    cols = []
    for k in range(6):
        tw = np.zeros(6)
        tw[k] = h

        def moved(s, tw=tw):
            Tp = T.copy()  # spatial twist: v of O6 and w in {B}
            Tp[:, :3, 3] += s * tw[:3]
            Tp[:, :3, :3] = exp_so3(s * tw[3:]) @ T[:, :3, :3]
            return Tp

        cols.append((dev.inverse(moved(1)) - dev.inverse(moved(-1))) / (2 * h))
    np.testing.assert_allclose(J, np.stack(cols, -1), atol=2e-8 * np.abs(J).max())


def test_single_pose_equals_batch(dev):
    q = dev.inverse(dev.random_poses(5, np.random.default_rng(4)))
    w = np.array([1.0, -2.0, 0.5, 0.1, 0.05, -0.2])
    for qi in q:
        np.testing.assert_allclose(dev.forward(qi), dev.forward(qi[None])[0], atol=1e-15)
        np.testing.assert_allclose(dev.jacobian(qi), dev.jacobian(qi[None])[0], atol=1e-15)
        np.testing.assert_allclose(dev.joint_torques(qi, w), dev.joint_torques(qi[None], w)[0],
                                   atol=1e-14)
        np.testing.assert_allclose(dev.inverse(dev.forward(qi)), qi, atol=1e-12)


def test_one_pose_many_wrenches_broadcasts(dev):
    W = np.random.default_rng(11).normal(size=(6, 6))  # six wrenches (the 6 x 6 trap)
    tau = dev.joint_torques(dev.home, W)
    assert tau.shape == (6, 7)
    for wi, ti in zip(W, tau, strict=True):
        np.testing.assert_allclose(ti, dev.joint_torques(dev.home, wi), atol=1e-14)
    assert dev.joint_torques(dev.home, W[:4]).shape == (4, 7)
    Q = np.stack([dev.home] * 3)  # and a batch of poses with one wrench
    np.testing.assert_allclose(dev.joint_torques(Q, W[0]), np.stack(
        [dev.joint_torques(dev.home, W[0])] * 3), atol=1e-14)


def test_joint_torques_are_the_minimum_norm_statics(dev):
    rng = np.random.default_rng(5)
    q = dev.inverse(dev.random_poses(50, rng))
    w = rng.normal(size=(50, 6))
    tau = dev.joint_torques(q, w)
    J = dev.jacobian(q)
    np.testing.assert_allclose(np.einsum("nij,ni->nj", J, tau), w, atol=1e-10)  # J^T tau = w
    ref = np.stack([np.linalg.lstsq(Ji.T, wi, rcond=None)[0] for Ji, wi in zip(J, w, strict=True)])
    np.testing.assert_allclose(tau, ref, atol=1e-10)  # LAPACK's minimum-norm solution
    # minimum norm <=> tau orthogonal to the null space of J^T (the stylus's internal force)
    null = np.linalg.svd(np.swapaxes(J, -1, -2))[2][:, -1]
    np.testing.assert_allclose(np.einsum("ni,ni->n", tau, null), 0.0, atol=1e-10)
    # Appendix A.1's block formula gives the same (J^T J)^-1
    JtJ = np.swapaxes(J, -1, -2) @ J
    np.testing.assert_allclose(block_inverse(JtJ, 3) @ JtJ,
                               np.broadcast_to(np.eye(6), JtJ.shape), atol=1e-9)


def test_home_force_pattern_of_section_6_2(dev):
    """§6.2: along x only the four shoulders, equal; along y only the two waists, equal;
    along z only the shoulders, equal; the roll motor only for a moment about the stylus."""
    F = 1.0  # N
    tx = dev.joint_torques(dev.home, [F, 0, 0, 0, 0, 0])
    ty = dev.joint_torques(dev.home, [0, F, 0, 0, 0, 0])
    tz = dev.joint_torques(dev.home, [0, 0, F, 0, 0, 0])
    scale = 1e-12
    shoulders, waists = [1, 2, 4, 5], [0, 3]
    for t in (tx, tz):
        np.testing.assert_allclose(t[[0, 3, 6]], 0.0, atol=scale)
        np.testing.assert_allclose(np.abs(t[shoulders]), np.abs(t[1]), rtol=1e-12)
        assert abs(t[1]) > 0.01  # tens of mN m per N: the shoulders really work
    np.testing.assert_allclose(ty[shoulders + [6]], 0.0, atol=scale)
    np.testing.assert_allclose(ty[0], ty[3], rtol=1e-12)
    # a vertical force is carried by the waists on the full reach: tau = F * reach / 2 each
    np.testing.assert_allclose(ty[waists], -F * dev.home_reach / 2, rtol=1e-12)
    # the direction of the x pattern: both five-bars alike, the two shoulders of one alike
    np.testing.assert_allclose(tx[1:3], tx[4:6], rtol=1e-12)
    np.testing.assert_allclose(tz[1], -tz[2], rtol=1e-12)
    for m in ([1, 0, 0], [0, 0, 1]):
        np.testing.assert_allclose(dev.joint_torques(dev.home, [0, 0, 0, *m])[6], 0.0, atol=scale)
    roll = dev.joint_torques(dev.home, [0, 0, 0, 0, 1.0, 0])
    np.testing.assert_allclose(roll[6], -1.0, rtol=1e-12)  # z3 = -j at home: opposite sign


def test_roll_motor_sees_only_the_moment_about_the_stylus_axis(dev):
    rng = np.random.default_rng(6)
    T = dev.random_poses(100, rng)
    q = dev.inverse(T)
    j6 = T[:, :3, 1]
    w = rng.normal(size=(100, 6))
    w[:, 3:] -= np.einsum("ni,ni->n", w[:, 3:], j6)[:, None] * j6  # no moment about j6
    np.testing.assert_allclose(dev.joint_torques(q, w)[:, 6], 0.0, atol=1e-12)
    w2 = np.zeros((100, 6))
    w2[:, 3:] = j6
    assert np.all(np.abs(dev.joint_torques(q, w2)[:, 6]) > 0.5)


def test_wrist_angles_rebuild_the_stylus_through_3166_3168(dev):
    def dh(theta, alpha):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        return np.array([[ct, -st * ca, st * sa], [st, ct * ca, -ct * sa], [0, sa, ca]])

    for qi in dev.inverse(dev.random_poses(20, np.random.default_rng(7))):
        th4, th5, th6 = dev.wrist_angles(qi)
        R3 = dev.fivebar.distal_frame(qi[0:3])
        R45 = np.array([[0, -np.sin(th5), np.cos(th5)], [0, np.cos(th5), np.sin(th5)],
                        [-1, 0, 0]])  # (3.167) as printed
        R6 = R3 @ dh(th4, -np.pi / 2) @ R45 @ dh(th6, 0.0)  # (3.166), (3.167), (3.168)
        T = dev.forward(qi)
        np.testing.assert_allclose(R6, T[:3, :3], atol=1e-12)
        top, _ = dev.tips(qi)
        np.testing.assert_allclose(T[:3, 3], top - 0.080 * R6[:, 1], atol=1e-14)
        assert abs(th6) < np.pi / 2


def test_encoder_quantised_readings_are_fitted_within_the_resolution(dev):
    """Quantise true motor angles to Table 4.2's 4000 counts/rev (five-bar motors) and
    1440 counts/rev (roll).  The readings no longer close; the fitted pose must stay within
    the first-order worst case sum_k |d pose / d q_k| * step_k / 2 (+1 % for curvature)."""
    step = 2 * np.pi / np.array([4000] * 6 + [1440])
    rng = np.random.default_rng(8)
    T = dev.random_poses(300, rng)
    q = dev.inverse(T)
    qm = np.round(q / step) * step
    Tm, res = dev.forward(qm, return_residual=True)
    dp, dr = pose_error(Tm, T)
    h = 1e-7
    Dp, Dr = [], []
    for k in range(7):
        Tk = dev.forward(q + h * np.eye(7)[k])
        Dp.append(np.linalg.norm(Tk[:, :3, 3] - T[:, :3, 3], axis=-1) / h)
        Dr.append(np.linalg.norm(log_so3(np.swapaxes(T[:, :3, :3], -1, -2) @ Tk[:, :3, :3]),
                                 axis=-1) / h)
    bound_p = (np.stack(Dp, -1) * step / 2).sum(-1)
    bound_r = (np.stack(Dr, -1) * step / 2).sum(-1)
    assert np.all(dp <= 1.01 * bound_p) and np.all(dr <= 1.01 * bound_r)
    assert dp.max() > 0 and np.abs(res).max() > 0  # the readings really do not close
    # the resolution the encoders allow, in numbers (also in docs/kinematics.md)
    assert bound_p.max() < 0.5e-3 and bound_r.max() < np.radians(0.5)
    # closure residual bounded by the tips' own quantisation: 2 * sum |dtip/dq| step/2
    Ji = dev.fivebar.inverse_jacobian(np.stack([q[:, 0:3], q[:, 3:6]], 1))
    tip_bound = (np.linalg.norm(Ji, axis=-2) * step[:3] / 2).sum(-1).sum(-1)
    assert np.all(np.abs(res) <= 1.01 * tip_bound)


def test_closure_residual_flags_a_miscalibrated_encoder(dev):
    """The residual sees a tip error along the stylus to first order and one across it only
    to second order: at home a waist offset shows, a shoulder offset hardly does."""
    q = dev.home.copy()
    q[0] += np.radians(1.0)  # top waist off by 1 deg (11 counts): the top tip moves along j
    T, res = dev.forward(q, return_residual=True)
    np.testing.assert_allclose(res, -dev.home_reach * np.sin(np.radians(1.0)), rtol=1e-3)
    assert abs(res) > 10 * 2 * np.pi / 4000 * dev.home_reach  # ten counts' worth
    assert np.all(np.isfinite(T))
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-14)
    q = dev.home.copy()
    q[1] += np.radians(1.0)  # top shoulder 1 off by 1 deg: the tip moves across the stylus
    top, bottom = dev.tips(q)
    shift = np.linalg.norm((top - bottom)[[0, 2]])
    res = dev.closure_residual(q)
    np.testing.assert_allclose(res, np.hypot(shift, 0.160) - 0.160, rtol=1e-9)
    assert 0 < res < 1e-4 < shift


def test_unreachable_pose_is_nan_not_wrong(dev):
    T = dev.home_pose.copy()
    T[2, 3] = 0.6  # beyond the 0.4 m reach
    assert np.all(np.isnan(dev.inverse(T)))
    Tb = np.stack([dev.home_pose, T])
    q = dev.inverse(Tb)
    assert np.all(np.isfinite(q[0])) and np.all(np.isnan(q[1]))


@pytest.mark.parametrize("call, match", [
    (lambda d: d.forward(np.zeros(6)), r"q: expected shape \(\.\.\., 7\)"),
    (lambda d: d.forward([0, 0, 0, 0, 0, np.inf, 0]), "q: contains NaN"),
    (lambda d: d.jacobian(np.zeros((2, 3))), r"q: expected shape"),
    (lambda d: d.joint_torques(d.home, np.zeros(3)), r"wrench: expected shape \(\.\.\., 6\)"),
    (lambda d: d.joint_torques(d.home, [np.nan] * 6), "wrench: contains NaN"),
    (lambda d: d.inverse(np.eye(3)), r"T: expected shape \(\.\.\., 4, 4\)"),
    (lambda d: d.inverse(np.diag([1.0, 1.0, 2.0, 1.0])), "T: rotation part is not orthonormal"),
    (lambda d: d.inverse(np.diag([1.0, 1.0, -1.0, 1.0])), "T: rotation part"),
    (lambda d: d.inverse(np.ones((4, 4))), r"T: last row"),
])
def test_bad_input_names_the_argument(dev, call, match):
    with pytest.raises(ValueError, match=match):
        call(dev)


def test_bad_configuration():
    with pytest.raises(ValueError, match=r"config: 4 is not valid; choose one of \[1, 2, 3\]"):
        HapticMaster(config=4)
    with pytest.raises(ValueError, match="l7"):
        HapticMaster(l7=-0.08)
    with pytest.raises(ValueError, match="home_reach"):
        HapticMaster(home_reach=0.9)


def test_erratum_374_T2_must_pass_the_angular_velocity(dev):
    """(3.73)-(3.85): with T2's last block 0 as printed, w6 is dropped before T4 uses it,
    so the roll row only sees the tips' motion.  Spinning the stylus about its own axis
    (w along j6) moves neither tip, so the printed J would predict no motor moving at all;
    finite differences show the roll motor turning, as our J (with I there) does."""
    T = dev.home_pose.copy()
    T[:3, :3] = exp_so3([0.2, -0.1, 0.3])
    q = dev.inverse(T)
    j6 = T[:3, 1]
    xi = np.concatenate([np.zeros(3), j6])  # pure spin about the stylus axis through O6
    h = 1e-6
    Tp, Tm = T.copy(), T.copy()
    Tp[:3, :3] = exp_so3(h * j6) @ T[:3, :3]
    Tm[:3, :3] = exp_so3(-h * j6) @ T[:3, :3]
    fd = (dev.inverse(Tp) - dev.inverse(Tm)) / (2 * h)
    np.testing.assert_allclose(fd[:6], 0.0, atol=1e-8)  # the tips do not move ...
    assert abs(fd[6]) > 0.5  # ... but the roll motor turns
    J = dev.jacobian(q)
    np.testing.assert_allclose(J @ xi, fd, atol=1e-7)
    # The roll row is c_tips + r . w with r = (z4 x z5) / (z3 . (z4 x z5)), the first row
    # of [z3 z4 z5]^-1 (3.82); the printed T2 keeps only the part through the tips.
    R3 = dev.fivebar.distal_frame(q[0:3])
    z3 = R3[:, 2]
    z4 = -np.sin(q[6]) * R3[:, 0] + np.cos(q[6]) * R3[:, 1]
    w45 = np.cross(z4, T[:3, 2])
    r = w45 / (z3 @ w45)
    printed_row = J[6].copy()
    printed_row[3:] -= r
    assert abs(printed_row @ xi) < 1e-9 and abs(J[6] @ xi - fd[6]) < 1e-7


def test_erratum_358_offset_along_x6_leaves_the_stylus_line(dev):
    """(3.58) puts O6 at the tip + l x6; (3.60) makes j6 the stylus axis, so O6 must be
    at the tip +- l j6: along x6 it would not lie between the tips."""
    T = dev.forward(dev.inverse(dev.random_poses(1, np.random.default_rng(12))[0]))
    top, bottom = dev.tips(dev.inverse(T))
    o6_printed = top + dev.l7 * T[:3, 0]  # (3.58): translation along x6
    o6_ours = top - dev.l7 * T[:3, 1]  # along the stylus, from the top tip
    np.testing.assert_allclose(o6_ours, T[:3, 3], atol=1e-14)
    np.testing.assert_allclose(o6_ours, (top + bottom) / 2, atol=1e-14)
    d = np.cross(o6_printed - bottom, top - bottom)  # distance from the stylus line
    assert np.linalg.norm(d) / np.linalg.norm(top - bottom) > 0.05


# -- the kernels: geometry, composition in compiled code, the minimum-norm solver ---------------
def test_kernel_geometry_layout_and_read_only_lengths(dev):
    K = HapticMaster.kernels
    g = dev.kernel_geometry
    assert g.dtype == np.float64 and g.shape == (K.GEOMETRY_SIZE,) and g.flags.c_contiguous
    np.testing.assert_array_equal(g[[K.L1, K.L2, K.L3, K.L4, K.L5]],
                                  [0.024, 0.170, 0.230, 0.230, 0.170])  # Table 4.2
    assert g[K.KIND] == K.GENERAL and g[K.ASSEMBLY] == 1 and g[K.WM_A] == g[K.WM_B] == 1
    assert g[K.L6] == dev.l6 == 0.080 and g[K.L7] == dev.l7 == 0.080
    assert HapticMaster(1).kernel_geometry[K.KIND] == K.MODIFIED
    g2 = HapticMaster(2).kernel_geometry
    assert g2[K.KIND] == K.EXTENDED and g2[K.L4] == g2[K.L2] and g2[K.L1] == 0.0
    g[K.L7] = 1.0  # a copy: the instance keeps its geometry
    assert dev.kernel_geometry[K.L7] == 0.080
    with pytest.raises(AttributeError):
        dev.l7 = 0.1  # the geometry is fixed at construction (the kernels' array)


def test_kernels_compose_inside_compiled_code(dev):
    """The 1 kHz loop calls the per-pose kernels from its own compiled tick."""
    from twin._jit import njit

    K = HapticMaster.kernels

    @njit(cache=False)  # a local function cannot be cached
    def tick(geom, q, w, T, J, tau):
        r = K.master_forward(geom, q, T)
        K.master_jacobian(geom, q, J)
        K.master_joint_torques(geom, q, w, tau)
        return r

    g = dev.kernel_geometry
    q = dev.inverse(dev.random_poses(1, np.random.default_rng(13))[0]) + 1e-3
    w = np.array([1.0, -2.0, 0.5, 0.1, 0.05, -0.2])
    T, J, tau = np.empty((4, 4)), np.empty((7, 6)), np.empty(7)
    r = tick(g, q, w, T, J, tau)
    T_ref, r_ref = dev.forward(q, return_residual=True)
    assert r == r_ref and np.array_equal(T, T_ref)
    assert np.array_equal(J, dev.jacobian(q)) and np.array_equal(tau, dev.joint_torques(q, w))


def test_min_norm_torques_is_the_least_squares_minimum_norm_solution():
    rng = np.random.default_rng(14)
    J = rng.normal(size=(40, 7, 6))
    w = rng.normal(size=(40, 6))
    tau = min_norm_torques(J, w)
    ref = np.stack([np.linalg.lstsq(Ji.T, wi, rcond=None)[0] for Ji, wi in zip(J, w, strict=True)])
    np.testing.assert_allclose(tau, ref, atol=1e-12)
    np.testing.assert_array_equal(min_norm_torques(J[3], w[3]), tau[3])  # one pose, same code
    J[5, 2, 1] = np.nan  # NaN rows where J is not finite ...
    J[6, :, 2] = 0.0  # ... or J^T J singular (a zero column)
    tau = min_norm_torques(J, w)
    assert np.all(np.isnan(tau[5])) and np.all(np.isnan(tau[6]))
    assert np.all(np.isfinite(np.delete(tau, [5, 6], axis=0)))
    assert min_norm_torques(J[:4], w[0]).shape == (4, 7)  # one wrench for many poses


def test_inverse_accepts_exactly_what_the_validator_accepts(dev):
    """The kernels' fast input check only short-cuts poses well inside the validator's
    tolerances; every other pose goes through _validate.as_transform, so what inverse
    accepts (one pose or a batch) is unchanged, and so is the result."""
    from twin.kinematics._validate import as_transform

    T0 = dev.home_pose.copy()
    cases = []
    for e in (0.1e-6, 0.2e-6, 0.45e-6, 0.6e-6, 2e-6):  # R00 = 1 + e: |R^T R - I| = 2e + e^2
        T = T0.copy()
        T[0, 0] += e
        cases.append(T)
    for k, v in ((2, 5e-10), (2, 2e-9), (3, 1 + 5e-6), (3, 1 + 2e-5)):  # allclose's last row
        T = T0.copy()
        T[3, k] = v
        cases.append(T)
    cases += [np.asfortranarray(T0), T0.astype(np.float32), T0.astype(int), T0.tolist()]
    for T in cases:
        try:
            Tv = as_transform("T", T)
        except ValueError as exc:
            with pytest.raises(ValueError, match=re.escape(str(exc))):
                dev.inverse(T)
            with pytest.raises(ValueError):
                dev.inverse(np.stack([T0, np.asarray(T, dtype=float)]))
            continue
        q = dev.inverse(T)
        np.testing.assert_array_equal(q, dev.inverse(np.ascontiguousarray(Tv, dtype=float)))
        np.testing.assert_array_equal(dev.inverse(np.stack([T0, Tv.astype(float)]))[1], q)
    assert np.all(np.isfinite(dev.inverse(cases[1])))  # 0.4e-6 off: accepted, exact path


# -- parity with the pre-kernel implementation (tests/golden/record_master.py) ------------------
@pytest.fixture(scope="module")
def golden():
    """(the recording script as a module, the recorded arrays)."""
    path = Path(__file__).parent / "golden" / "record_master.py"
    spec = importlib.util.spec_from_file_location("record_master", path)
    rec = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rec)
    with np.load(rec.OUT) as z:
        return rec, {k: z[k] for k in z.files}


def _digests(rec, a, slices):
    return np.concatenate([rec.digest(a[s]) for s in slices.values()])


@pytest.mark.parametrize("config", CONFIGS)
def test_one_pose_path_reproduces_the_pre_kernel_code_bit_for_bit(golden, config):
    """forward (+ residual), jacobian, tips, closure_residual, wrist_angles and inverse of one
    pose equal the float code of commit 563e1c4 to the last bit (NaN where it was NaN), over
    closed, encoder-quantised, far, near-singular and degenerate inputs."""
    rec, ref = golden
    dev, p = HapticMaster(config), f"c{config}."
    q, w = rec.master_inputs(ref, config)
    sl = rec.set_slices(ref, p, rec.MASTER_SETS)
    single = rec.master_single(dev, q, w)
    for key in rec.MASTER_SINGLE:
        bad = np.flatnonzero(_digests(rec, single[key], sl) != ref[p + "digest." + key])
        assert bad.size == 0, f"{key}: digest blocks {bad.tolist()} differ"
        sample = np.concatenate([single[key][s][:rec.SAMPLE] for s in sl.values()])
        np.testing.assert_array_equal(sample, ref[p + "sample." + key])
    T = rec.inverse_inputs(ref, config)
    qi = np.stack([dev.inverse(Ti) for Ti in T])
    np.testing.assert_array_equal(qi[:rec.SAMPLE], ref[p + "sample.inverse"])
    assert np.array_equal(rec.digest(qi), ref[p + "digest.inverse"])


@pytest.mark.parametrize("config", CONFIGS)
def test_batched_path_reproduces_the_pre_kernel_code(golden, config):
    """Batches run the one-pose kernels: bit for bit the old batched results where those
    equalled the old one-pose ones, within 1e-15 where numpy's vectorised functions made
    them differ (inverse)."""
    rec, ref = golden
    dev, p = HapticMaster(config), f"c{config}."
    q, w = rec.master_inputs(ref, config)
    sl = rec.set_slices(ref, p, rec.MASTER_SETS)
    batch = rec.master_batch(dev, q, w)
    assert set(ref[p + "batch_equals_single"]) == set(rec.MASTER_SINGLE)
    for key in rec.MASTER_SINGLE:
        bad = np.flatnonzero(_digests(rec, batch[key], sl) != ref[p + "digest." + key])
        assert bad.size == 0, f"{key}: digest blocks {bad.tolist()} differ"
    T = rec.inverse_inputs(ref, config)
    qi = np.stack([dev.inverse(Ti) for Ti in T])
    qb = dev.inverse(T)
    np.testing.assert_array_equal(qb, qi)  # the batch runs the one-pose kernel
    old = rec.batch_from(qi, ref, p + "batch.inverse")  # qi is the old one-pose result
    np.testing.assert_array_equal(np.isnan(qb), np.isnan(old))
    np.testing.assert_allclose(qb, old, rtol=0, atol=1e-15)
    # any leading dims: the same results, shaped
    q6 = q[:6].reshape(2, 3, 7)
    top, bottom = dev.tips(q6)
    assert top.shape == bottom.shape == (2, 3, 3)
    np.testing.assert_array_equal(np.stack([top, bottom], -2).reshape(6, 2, 3), batch["tips"][:6])
    T6, r6 = dev.forward(q6, return_residual=True)
    np.testing.assert_array_equal(T6.reshape(6, 4, 4), batch["T"][:6])
    np.testing.assert_array_equal(r6.reshape(6), batch["res"][:6])
    np.testing.assert_array_equal(dev.jacobian(q6).reshape(6, 7, 6), batch["J"][:6])
    np.testing.assert_array_equal(dev.inverse(T[:6].reshape(3, 2, 4, 4)).reshape(6, 7), qb[:6])


def _jtj_cond(J):
    return np.array([np.linalg.cond(Ji.T @ Ji) if np.all(np.isfinite(Ji)) else np.inf
                     for Ji in J])


def _check_torques(tau, old, cond, label):
    """tau against the recorded torques: the same NaN pattern and 1e-12 relative (normwise)
    wherever J^T J is well conditioned (cond <= 1e3, every closed and encoder reading here);
    beyond, two backward-stable solvers differ by up to ~eps cond(J^T J), the bound checked.
    Where cond >= 1/eps J^T J is singular to working precision and either answer (NaN or
    not) is right."""
    tau, old = tau.reshape(-1, 7), old.reshape(-1, 7)
    decided = cond < 1e16
    nan_new, nan_old = np.isnan(tau).any(-1), np.isnan(old).any(-1)
    np.testing.assert_array_equal(nan_new[decided], nan_old[decided], err_msg=label)
    both = ~nan_new & ~nan_old & decided
    rel = np.abs(tau - old).max(-1)[both] / np.abs(old).max(-1)[both]
    good = cond[both] <= 1e3
    assert good.any() and rel[good].max() <= 1e-12, label
    assert np.all(rel <= np.finfo(float).eps * cond[both]), label


@pytest.mark.parametrize("config", CONFIGS)
def test_joint_torques_match_the_pre_kernel_lapack_results(golden, config):
    """The solver changed from LAPACK (dposv for one pose, LU for batches) to the kernel's
    Cholesky: checked against both recordings (see ``_check_torques``)."""
    rec, ref = golden
    dev, p = HapticMaster(config), f"c{config}."
    q, w = rec.master_inputs(ref, config)
    cond = _jtj_cond(dev.jacobian(q))
    single = np.stack([dev.joint_torques(qi, wi) for qi, wi in zip(q, w, strict=True)])
    _check_torques(single, ref[p + "single.tau"], cond, "one pose (LAPACK dposv)")
    batch = dev.joint_torques(q, w)
    np.testing.assert_array_equal(batch, single)  # one source: the batch runs the same kernel
    old_batch = rec.batch_from(ref[p + "single.tau"], ref, p + "batch.tau")
    # The old batch solved by LU, switching every member to an SVD with a cond < 1e12 cut
    # when one was exactly singular: its NaNs depend on the batch.  Compare where it and
    # dposv agreed on NaN-ness.
    same = np.isnan(old_batch).any(-1) == np.isnan(ref[p + "single.tau"]).any(-1)
    _check_torques(batch[same], old_batch[same], cond[same], "batch (numpy LU)")
    sel = ref[p + "many.index"]
    for key, W in (("eye", np.eye(6)), ("random", ref[p + "many.W_k"] * rec.W_UNIT)):
        many = np.stack([dev.joint_torques(qi, W) for qi in q[sel]])
        assert many.shape == (len(sel), 6, 7)
        np.testing.assert_array_equal(many, np.stack([[dev.joint_torques(qi, wk) for wk in W]
                                                      for qi in q[sel]]))
        _check_torques(many, ref[p + "many." + key], np.repeat(cond[sel], 6), key)


@pytest.mark.parametrize("config", CONFIGS)
def test_singularity_distances_match_the_pre_kernel_svd(golden, config):
    """numpy's LAPACK SVD became a one-sided Jacobi SVD in the kernel: the reciprocal
    condition numbers agree to 1e-15, with the same NaN pattern."""
    rec, ref = golden
    dev, p = HapticMaster(config), f"c{config}."
    q, _ = rec.master_inputs(ref, config)
    d = rec.master_distances(dev, q)
    old = ref[p + "distances"]
    np.testing.assert_array_equal(np.isnan(d), np.isnan(old))
    np.testing.assert_allclose(d, old, rtol=0, atol=1e-15)
    for k in range(0, len(q), 97):  # one pose: the same kernel
        assert dev.singularity_distance(q[k]) == d[k, 2]
        assert dev.fivebar_distance(q[k]) == d[k, 0] and dev.wrist_distance(q[k]) == d[k, 1]
