"""Tests of the CRS A465 kinematics against thesis Chapter 5 (Table 5.1, eqs. 5.1-5.52).

The reference throughout is an independent, literal DH product (one 4x4 matmul per joint)
and literal transcriptions of the thesis equations, so each erratum is demonstrated by a
failing thesis formula next to the passing corrected one.
"""

from __future__ import annotations

import functools
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from twin._jit import njit
from twin.kinematics import _crs_kernels
from twin.kinematics.crs_a465 import (
    CrsA465,
    crs_forward,
    crs_inverse,
    crs_jacobian,
    crs_select,
    crs_within_limits,
)

ROBOT = CrsA465()
D1, A2, D4, D6 = ROBOT.d1, ROBOT.a2, ROBOT.d4, ROBOT.d6
LO, HI = ROBOT.joint_limits[:, 0], ROBOT.joint_limits[:, 1]
# Table 5.1 rows (a, alpha, d); theta is the joint variable.
DH = [(0.0, np.pi / 2, D1), (A2, 0.0, 0.0), (0.0, np.pi / 2, 0.0), (0.0, -np.pi / 2, D4),
      (0.0, np.pi / 2, 0.0), (0.0, 0.0, D6)]
TOL = 1e-9


def dh(a, alpha, d, theta):
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    ct, st_, ca, sa = math.cos(theta), math.sin(theta), math.cos(alpha), math.sin(alpha)
    return np.array([[ct, -st_ * ca, st_ * sa, a * ct], [st_, ct * ca, -ct * sa, a * st_],
                     [0, sa, ca, d], [0, 0, 0, 1.0]])


def frames(q, links=None):
    """[0T0, 0T1, ..., 0T6] by the literal product (5.7)."""
    out = [np.eye(4)]
    for i, t in enumerate(q):
        out.append(out[-1] @ (links[i](t) if links else dh(*DH[i], t)))
    return out


def pose_error(Ta, Tb):
    """(position error in m, rotation error as max |entry| of Ra - Rb)."""
    return (np.linalg.norm(Ta[..., :3, 3] - Tb[..., :3, 3], axis=-1),
            np.abs(Ta[..., :3, :3] - Tb[..., :3, :3]).max(axis=(-2, -1)))


def angdiff(a, b):
    """Smallest signed difference a - b modulo 2 pi."""
    return (np.asarray(a) - b + np.pi) % (2 * np.pi) - np.pi


def random_q(n, seed):
    return np.random.default_rng(seed).uniform(LO, HI, (n, 6))


def regular(q):
    """Mask of configurations away from wrist, elbow and shoulder singularities (1e-3)."""
    f = ROBOT.forward(q)
    pc = f[..., :3, 3] - D6 * f[..., :3, 2]
    return ((np.abs(np.sin(q[..., 4])) > 1e-3) & (np.abs(np.cos(q[..., 2])) > 1e-3)
            & (np.hypot(pc[..., 0], pc[..., 1]) > 1e-3))


q_strategy = st.tuples(*[st.floats(float(lo), float(hi)) for lo, hi in ROBOT.joint_limits])


# ---------------------------------------------------------------------- forward kinematics
def test_forward_matches_literal_dh_product():
    q = random_q(200, 1)
    ref = np.array([frames(qi)[-1] for qi in q])
    assert np.abs(ROBOT.forward(q) - ref).max() < 1e-12
    assert ROBOT.forward(q.reshape(10, 20, 6)).shape == (10, 20, 4, 4)


def test_known_posture_robot_zero_is_upright():
    f = frames(ROBOT.ROBOT_ZERO_OFFSET)
    np.testing.assert_allclose(f[2][:3, 3], [0, 0, D1 + A2], atol=1e-12)  # elbow above shoulder
    np.testing.assert_allclose(f[4][:3, 3], [0, 0, D1 + A2 + D4], atol=1e-12)  # wrist centre
    T = ROBOT.forward(ROBOT.ROBOT_ZERO_OFFSET)
    np.testing.assert_allclose(T[:3, 3], [0, 0, 1.2152], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0, 0, 1], atol=1e-12)  # tool axis straight up


def test_known_posture_table_zero_forearm_down():
    f = frames(np.zeros(6))
    np.testing.assert_allclose(f[2][:3, 3], [A2, 0, D1], atol=1e-12)  # upper arm horizontal
    np.testing.assert_allclose(f[4][:3, 3], [A2, 0, D1 - D4], atol=1e-12)
    T = ROBOT.forward(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [A2, 0, D1 - D4 - D6], atol=1e-12)
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)  # tool pointing down


def printed_5_1(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0, s, 0], [s, 0, -c, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])


def printed_5_2(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0, A2 * c], [s, c, 0, A2 * c], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def test_erratum_5_2_elbow_y_entry():
    """(5.2) prints 304.8 C2 as the y translation: the elbow moves wrongly unless C2 = S2."""
    for t2 in (0.0, 0.3, 1.2, np.pi / 2, 2.5):
        assert np.allclose(printed_5_2(t2)[:3, :3], dh(*DH[1], t2)[:3, :3])
        gap = np.linalg.norm(printed_5_2(t2)[:3, 3] - dh(*DH[1], t2)[:3, 3])
        assert gap == pytest.approx(A2 * abs(math.cos(t2) - math.sin(t2)), abs=1e-12)
        assert gap > 1e-3
    assert np.allclose(printed_5_2(np.pi / 4), dh(*DH[1], np.pi / 4))  # only where C2 = S2
    links = [lambda t, i=i: dh(*DH[i], t) for i in range(6)]
    links[1] = printed_5_2
    top = frames(ROBOT.ROBOT_ZERO_OFFSET, links)[-1][:3, 3]
    assert abs(top[2] - 1.2152) > 0.1  # the upright posture is not reproduced


def test_erratum_5_1_missing_d1():
    """(5.1) prints a zero z translation: the whole arm drops by d1 = 330.2 mm."""
    links = [lambda t, i=i: dh(*DH[i], t) for i in range(6)]
    links[0] = printed_5_1
    for q in random_q(20, 2):
        drop = ROBOT.forward(q)[:3, 3] - frames(q, links)[-1][:3, 3]
        np.testing.assert_allclose(drop, [0, 0, D1], atol=1e-12)


def test_printed_5_3_to_5_6_match_dh():
    def printed(t):
        c, s = math.cos(t), math.sin(t)
        return [np.array([[c, 0, s, 0], [s, 0, -c, 0], [0, 1, 0, 0], [0, 0, 0, 1]]),
                np.array([[c, 0, -s, 0], [s, 0, c, 0], [0, -1, 0, D4], [0, 0, 0, 1]]),
                np.array([[c, 0, s, 0], [s, 0, -c, 0], [0, 1, 0, 0], [0, 0, 0, 1]]),
                np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, D6], [0, 0, 0, 1]])]
    for t in (0.0, 0.7, -2.1):
        for i, M in enumerate(printed(t), start=2):
            assert np.allclose(M, dh(*DH[i], t), atol=1e-15)


def test_wrist_rotation_entries_and_D():
    """3R6 entries used by (5.17)-(5.22) and sin(theta3) = D of (5.13)."""
    for q in random_q(50, 3):
        f = frames(q)
        R36 = f[3][:3, :3].T @ f[6][:3, :3]
        c, s = np.cos(q), np.sin(q)
        np.testing.assert_allclose(
            [R36[0, 2], R36[1, 2], R36[2, 2], R36[2, 0], R36[2, 1]],
            [c[3] * s[4], s[3] * s[4], c[4], -s[4] * c[5], s[4] * s[5]], atol=1e-12)
        px, py, pz = f[4][:3, 3]
        D = (px**2 + py**2 + (pz - D1) ** 2 - A2**2 - D4**2) / (2 * A2 * D4)
        assert D == pytest.approx(s[2], abs=1e-12)


# ---------------------------------------------------------------------- inverse kinematics
def check_all_reproduce(T):
    Q = ROBOT.inverse(T)
    assert Q.shape == T.shape[:-2] + (8, 6)
    ok = ~np.isnan(Q).any(axis=-1)
    assert np.all(np.isnan(Q[~ok]))  # a branch is either complete or all NaN
    dp, dr = pose_error(ROBOT.forward(np.where(ok[..., None], Q, 0.0)), T[..., None, :, :])
    assert np.all(dp[ok] < TOL) and np.all(dr[ok] < TOL)
    assert np.all((Q[ok] > -np.pi) & (Q[ok] <= np.pi))
    return Q, ok


def test_inverse_reproduces_random_poses_batched():
    q = random_q(20000, 4)
    Q, ok = check_all_reproduce(ROBOT.forward(q))
    assert ok.all()  # poses generated by the arm are reachable by all eight branches
    reg = regular(q)
    found = np.abs(angdiff(Q, q[:, None])).max(axis=-1).min(axis=-1) < 1e-8
    assert reg.mean() > 0.99 and found[reg].all()


@settings(max_examples=300, deadline=None)
@given(q_strategy)
def test_inverse_contains_generating_q(q):
    q = np.array(q)
    T = ROBOT.forward(q)
    Q, _ = check_all_reproduce(T)
    assume(regular(q))
    assert np.abs(angdiff(Q, q)).max(axis=-1).min() < 1e-8
    # The four arm/elbow pairs (theta1..3) are distinct configurations.
    arm = Q[::2, :3]
    gaps = [np.abs(angdiff(arm[i], arm[j])).max() for i in range(4) for j in range(i)]
    assert min(gaps) > 1e-6


@settings(max_examples=200, deadline=None)
@given(q_strategy)
def test_solution_numbering_matches_branches(q):
    q = np.array(q)
    assume(regular(q))
    T = ROBOT.forward(q)
    Q = ROBOT.inverse(T)
    pc = T[:3, 3] - D6 * T[:3, 2]
    rho, h = np.hypot(pc[0], pc[1]), pc[2] - D1
    D = (rho**2 + h**2 - A2**2 - D4**2) / (2 * A2 * D4)
    sq = math.sqrt(1 - D * D)
    for k in range(8):
        arm, elbow, wrist = k // 4, (k // 2) % 2, k % 2
        radial = np.cos(Q[k, 0]) * pc[0] + np.sin(Q[k, 0]) * pc[1]
        assert radial == pytest.approx(rho if arm == 0 else -rho, abs=1e-9)  # right: along x1
        # theta3 as printed: (5.14) -sqrt, (5.24) +sqrt, (5.35) +sqrt, (5.45) -sqrt.
        sign = [-1, 1, 1, -1][2 * arm + elbow]
        assert abs(angdiff(Q[k, 2], math.atan2(sign * sq, D) + np.pi / 2)) < 1e-9
        assert np.sin(Q[k, 4]) * (1 if wrist else -1) >= 0  # #1: S5 <= 0, #2: S5 >= 0
        # "Elbow up": the elbow lies above the shoulder-to-wrist-centre line in the arm plane.
        elbow_pt = frames(Q[k])[2][:3, 3]
        e = (np.array([pc[0], pc[1]]) @ elbow_pt[:2] / rho, elbow_pt[2] - D1)
        above = -h * e[0] + rho * e[1]
        assert (above > 0) == (elbow == 0)


def thesis_solution(T, n, swapped_q1=True, left_q2="thesis"):
    """Thesis solution n (1..8) transcribed literally from (5.9)-(5.52).

    swapped_q1: use (5.12)/(5.33) as printed, atan2(px, py); else atan2(py, px).
    left_q2: "thesis" uses q~3 of (5.36)/(5.46); "plus_pi_2" adds the pi/2 that (5.35) has;
    "q3" uses q3 itself (our correction).
    """
    R, (x6, y6, z6) = T[:3, :3], T[:3, 3]
    px, py, pz = x6 - D6 * R[0, 2], y6 - D6 * R[1, 2], z6 - D6 * R[2, 2]  # (5.9)-(5.11)
    right = n <= 4
    if swapped_q1:
        q1 = math.atan2(px, py) if right else math.atan2(-px, -py)
    else:
        q1 = math.atan2(py, px) if right else math.atan2(-py, -px)
    D = (px**2 + py**2 + (pz - D1) ** 2 - A2**2 - D4**2) / (2 * A2 * D4)
    sq, rho = math.sqrt(1 - D * D), math.hypot(px, py)
    sign = {1: -1, 2: -1, 3: 1, 4: 1, 5: 1, 6: 1, 7: -1, 8: -1}[n]
    q3 = math.atan2(sign * sq, D) + np.pi / 2
    if right:  # (5.15)/(5.25)
        q2 = math.atan2(pz - D1, rho) - math.atan2(D4 * math.sin(q3 - np.pi / 2),
                                                   A2 + D4 * math.cos(q3 - np.pi / 2))
    else:  # (5.36)/(5.46), q~3 has the opposite sqrt sign to q3 and no + pi/2
        qt = {"thesis": math.atan2(-sign * sq, D), "q3": q3,
              "plus_pi_2": math.atan2(-sign * sq, D) + np.pi / 2}[left_q2]
        q2 = np.pi - math.atan2(pz - D1, rho) - math.atan2(D4 * math.sin(qt - np.pi / 2),
                                                           A2 + D4 * math.cos(qt - np.pi / 2))
    R36 = frames([q1, q2, q3, 0, 0, 0])[3][:3, :3].T @ R  # (5.16)
    if n % 2:  # wrist solution #1: (5.17)-(5.19)
        q456 = (math.atan2(-R36[1, 2], -R36[0, 2]), math.atan2(-math.sqrt(1 - R36[2, 2] ** 2),
                R36[2, 2]), math.atan2(-R36[2, 1], R36[2, 0]))
    else:  # wrist solution #2: (5.20)-(5.22)
        q456 = (math.atan2(R36[1, 2], R36[0, 2]), math.atan2(math.sqrt(1 - R36[2, 2] ** 2),
                R36[2, 2]), math.atan2(R36[2, 1], -R36[2, 0]))
    return np.array([q1, q2, q3, *q456])


def generic_poses(n, seed):
    q = random_q(4 * n, seed)
    q = q[regular(q)][:n]
    assert len(q) == n
    return q, ROBOT.forward(q)


def test_erratum_5_12_swapped_atan2():
    """(5.12)/(5.33) atan2(px, py) puts the arm in the wrong vertical plane: the wrist
    centre, hence the tool point, misses by 2 rho |sin(e/2)| = sqrt(2) |px - py| (e the
    theta1 error; zero only where px = py) while the orientation is still met.
    atan2(py, px) reproduces the pose."""
    q, T = generic_poses(100, 5)
    for Ti in T:
        px, py = Ti[:2, 3] - D6 * Ti[:2, 2]
        for n in range(1, 9):
            dp_fixed, _ = pose_error(ROBOT.forward(thesis_solution(Ti, n, False, "q3")), Ti)
            assert dp_fixed < TOL
            dp, dr = pose_error(ROBOT.forward(thesis_solution(Ti, n, True, "q3")), Ti)
            assert dr < TOL
            assert dp == pytest.approx(math.sqrt(2) * abs(px - py), abs=1e-9)
    assert np.mean([abs(px - py) > 1e-2 for px, py in T[:, :2, 3] - D6 * T[:, :2, 2]]) > 0.9


def test_right_arm_thesis_formulas_match_inverse():
    """Solutions 1-4 as printed (with the atan2 fix) equal inverse() rows 0-3."""
    q, T = generic_poses(100, 6)
    Q = ROBOT.inverse(T)
    for Ti, Qi in zip(T, Q, strict=True):
        for n in range(1, 5):
            assert np.abs(angdiff(thesis_solution(Ti, n, False), Qi[n - 1])).max() < 1e-8


@pytest.mark.parametrize("n", [5, 6, 7, 8])
def test_erratum_left_arm_q2_5_36_5_46(n):
    """(5.36)/(5.46) with q~3 misplace the elbow except at D = -1/sqrt2 (5.36), +1/sqrt2
    (5.46); adding the missing pi/2 does not help; using q3 itself reproduces the pose."""
    q, T = generic_poses(100, 7)
    Q = ROBOT.inverse(T)
    fails = 0
    for Ti, Qi in zip(T, Q, strict=True):
        good = thesis_solution(Ti, n, False, "q3")
        assert pose_error(ROBOT.forward(good), Ti)[0] < TOL
        assert np.abs(angdiff(good, Qi[n - 1])).max() < 1e-8
        D = math.sin(Qi[n - 1, 2])
        if abs(D - (-1 if n < 7 else 1) / math.sqrt(2)) > 1e-2:
            fails += pose_error(ROBOT.forward(thesis_solution(Ti, n, False)), Ti)[0] > 1e-3
        assert pose_error(ROBOT.forward(thesis_solution(Ti, n, False, "plus_pi_2")), Ti)[0] > 1e-3
    assert fails == sum(
        abs(math.sin(Qi[n - 1, 2]) - (-1 if n < 7 else 1) / math.sqrt(2)) > 1e-2 for Qi in Q)
    # At the coincidence point the printed formula happens to be right.
    qc = np.array([0.3, 1.0, np.pi - np.arcsin(-1 / math.sqrt(2)) if n < 7 else np.pi / 4,
                   0.5, 0.8, -0.4])
    Tc = ROBOT.forward(qc)
    assert pose_error(ROBOT.forward(thesis_solution(Tc, n, False)), Tc)[0] < 1e-9


def test_inverse_singular_and_unreachable():
    # Robot zero: shoulder (rho = 0), elbow (D = 1) and wrist (S5 = 0) singular at once.
    for q in (ROBOT.ROBOT_ZERO_OFFSET, np.zeros(6), [0.4, 1.1, 0.9, 0.7, 0.0, -0.3]):
        Q, ok = check_all_reproduce(ROBOT.forward(np.array(q, dtype=float)))
        assert ok.all()
        singular = np.abs(np.sin(Q[:, 4])) < 1e-12
        assert singular.any() and np.all(Q[singular, 3] == 0.0)  # theta4 := 0, not noise
    far = np.eye(4)
    far[:3, 3] = [2.0, 0, 0.5]
    near = np.eye(4)
    near[:3, 3] = [0.0, 0, D1 + D6]  # wrist centre on the shoulder: inside the 25 mm hole
    assert np.isnan(ROBOT.inverse(np.stack([far, near]))).all()


# ---------------------------------------------------------------------- selection
def run_path(path):
    sel, prev = [], path[0]
    Q = ROBOT.inverse(ROBOT.forward(path))  # batched; selection is sequential
    for Qi in Q:
        prev = ROBOT.select(Qi, prev)
        sel.append(prev)
    return np.array(sel)


def smooth_path(qa, qb, n=400):
    s = (1 - np.cos(np.linspace(0, np.pi, n))) / 2
    return qa + (qb - qa) * s[:, None]


def test_select_follows_path_across_pi_wrap_of_j3():
    qa = np.deg2rad([-150, 30, 120, -170, 20, -170])
    qb = np.deg2rad([160, 150, 195, 175, 100, 175])  # J3 beyond 180 deg, J4/J6 near +-180
    path = smooth_path(qa, qb)
    assert ROBOT.within_limits(path).all() and regular(path).all()
    sel = run_path(path)
    assert np.abs(sel - path).max() < 1e-8
    assert np.abs(np.diff(sel, axis=0)).max() < 2 * np.abs(np.diff(path, axis=0)).max()


@st.composite
def regular_endpoints(draw):
    """Two configurations whose straight joint-space path avoids the wrist (S5 = 0) and
    elbow (C3 = 0) singularities: theta5 and theta3 stay on one side of them."""
    t5_side, t3_range = draw(st.sampled_from([-1, 1])), draw(st.sampled_from(
        [(-20.0, 80.0), (100.0, 200.0)]))
    ends = []
    for _ in range(2):
        q = [draw(st.floats(float(lo), float(hi))) for lo, hi in ROBOT.joint_limits]
        q[2] = np.deg2rad(draw(st.floats(*t3_range)))
        q[4] = t5_side * np.deg2rad(draw(st.floats(6.0, 105.0)))
        ends.append(np.array(q))
    return ends


@settings(max_examples=40, deadline=None)
@given(regular_endpoints())
def test_select_never_jumps_branch(ends):
    path = smooth_path(*ends, 300)
    f = ROBOT.forward(path)
    pc = f[:, :3, 3] - D6 * f[:, :3, 2]
    assume(np.all(np.hypot(pc[:, 0], pc[:, 1]) > 0.05))  # shoulder singularity: rare
    sel = run_path(path)
    assert np.abs(sel - path).max() < 1e-8


def test_select_through_wrist_singularity():
    """theta5 passes exactly through 0: only theta4 + theta6 is defined there, inverse()
    returns theta4 = 0, and select keeps theta4 of q_prev, so the path stays continuous."""
    n = 201
    path = smooth_path(np.array([0.2, 1.0, 2.0, 0.8, 0.4, -0.5]),
                       np.array([0.6, 1.3, 2.4, 0.8, -0.4, -0.5]), n)
    path[n // 2, 4] = 0.0  # the middle sample lies exactly on the singularity
    Q = ROBOT.inverse(ROBOT.forward(path[n // 2]))
    assert np.all(Q[np.abs(np.sin(Q[:, 4])) < 1e-12, 3] == 0.0)  # the raw inverse: theta4 := 0
    sel = run_path(path)
    dp, dr = pose_error(ROBOT.forward(sel), ROBOT.forward(path))
    assert dp.max() < TOL and dr.max() < TOL
    np.testing.assert_allclose(sel, path, atol=1e-8)  # no jump of theta4/theta6 at all
    assert np.abs(np.diff(sel, axis=0)).max() < 2 * np.abs(np.diff(path, axis=0)).max()


def test_select_limits_equivalents_and_ties():
    base = np.array([0.1, 1.0, 1.5, 0.2, 0.5, 0.3])
    Q = np.tile(base, (8, 1))
    Q[0, 1] = -0.5  # J2 out of [0, 180] deg: never chosen although it is first
    Q[1, 2] = np.deg2rad(-170)  # J3: only 190 deg is within limits
    Q[2:] = np.nan
    out = ROBOT.select(Q, base)
    assert out[2] == pytest.approx(np.deg2rad(190)) and ROBOT.within_limits(out)
    Q[1] = -1.0  # J2 = -1 rad is out of limits: nothing left -> NaN row
    assert np.isnan(ROBOT.select(Q, base)).all()
    # J4 = pi: both -pi and pi are within limits; the one nearest q_prev wins.
    Q = np.tile(base, (8, 1))
    Q[:, 3] = np.pi
    assert ROBOT.select(Q, np.r_[base[:3], -3.1, base[4:]])[3] == -np.pi
    # Equal distance, different effort: the distal joint move is cheaper.
    Q[0], Q[1] = base + [0.1, 0, 0, 0, 0, 0], base + [0, 0, 0, 0, 0, 0.1]
    Q[2:] = np.nan
    np.testing.assert_allclose(ROBOT.select(Q, base), Q[1])
    Q[0] = Q[1]  # identical candidates: lowest index (same angles anyway)
    np.testing.assert_allclose(ROBOT.select(Q, base), Q[1])
    # Batched with a broadcast q_prev.
    q = random_q(50, 8)
    sel = ROBOT.select(ROBOT.inverse(ROBOT.forward(q)), q[0])
    assert sel.shape == (50, 6) and ROBOT.within_limits(sel).all()


def test_joint_limits_and_robot_angles():
    np.testing.assert_allclose(np.rad2deg(ROBOT.joint_limits),
                               [[-175, 175], [0, 180], [-20, 200], [-180, 180], [-105, 105],
                                [-180, 180]], atol=1e-12)
    q = random_q(100, 9)
    np.testing.assert_allclose(ROBOT.from_robot_angles(ROBOT.to_robot_angles(q)), q, atol=1e-15)
    np.testing.assert_allclose(ROBOT.to_robot_angles(ROBOT.ROBOT_ZERO_OFFSET), 0, atol=0)
    assert ROBOT.within_limits(ROBOT.ROBOT_ZERO_OFFSET) and ROBOT.within_limits(np.zeros(6))
    assert not ROBOT.within_limits([0, -0.01, 0, 0, 0, 0])
    assert ROBOT.within_limits(q).shape == (100,)


# ---------------------------------------------------------------------- Jacobian
@settings(max_examples=100, deadline=None)
@given(q_strategy)
def test_jacobian_matches_finite_differences(q):
    q, h = np.array(q), 1e-6
    dq = h * np.eye(6)
    Tp, Tm = ROBOT.forward(q + dq), ROBOT.forward(q - dq)  # (6, 4, 4), one row per joint
    v = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
    W = (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h) @ ROBOT.forward(q)[:3, :3].T  # Rdot R^T
    w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=-1)
    J = ROBOT.jacobian(q)
    assert np.abs(J[:3] - v.T).max() < 1e-6 and np.abs(J[3:] - w.T).max() < 1e-6
    assert ROBOT.jacobian(np.tile(q, (2, 3, 1))).shape == (2, 3, 6, 6)


# ---------------------------------------------------------------------- bad input
def _not_rotation():
    T = np.eye(4)
    T[:3, :3] *= 1.01
    return T


def _bad_last_row():
    T = np.eye(4)
    T[3, 0] = 0.5
    return T


@pytest.mark.parametrize("call, name", [
    (lambda: ROBOT.forward(np.zeros(5)), "q"),
    (lambda: ROBOT.forward([0, 0, np.nan, 0, 0, 0]), "q"),
    (lambda: ROBOT.jacobian(np.full(6, np.inf)), "q"),
    (lambda: ROBOT.within_limits(np.zeros((3, 7))), "q"),
    (lambda: ROBOT.to_robot_angles("abc"), "q"),
    (lambda: ROBOT.from_robot_angles(np.zeros(3)), "q_robot"),
    (lambda: ROBOT.inverse(np.eye(3)), "T"),
    (lambda: ROBOT.inverse(np.full((4, 4), np.nan)), "T"),
    (lambda: ROBOT.inverse(_not_rotation()), "T"),
    (lambda: ROBOT.inverse(_bad_last_row()), "T"),
    (lambda: ROBOT.select(np.zeros((7, 6)), np.zeros(6)), "Q"),
    (lambda: ROBOT.select(np.full((8, 6), np.inf), np.zeros(6)), "Q"),
    (lambda: ROBOT.select(np.zeros((8, 6)), np.zeros(5)), "q_prev"),
    (lambda: ROBOT.select(np.zeros((8, 6)), [np.nan] * 6), "q_prev"),
    (lambda: ROBOT.select(np.zeros((3, 8, 6)), np.zeros((2, 6))), "Q, q_prev"),
    # The same errors from the one-call kernel path (float64 C arrays of the right shape).
    (lambda: ROBOT.forward(np.array([0, 0, np.nan, 0, 0, 0.0])), "q"),
    (lambda: ROBOT.jacobian(np.array([0, 0, 0, 0, 0, -np.inf])), "q"),
    (lambda: ROBOT.select(np.zeros((8, 6)), np.full(6, np.nan)), "q_prev"),
    (lambda: ROBOT.select(np.where(np.eye(8, 6), np.inf, 0.0), np.full(6, np.nan)), "Q"),
    (lambda: ROBOT.select(np.full((2, 8, 6), -np.inf), np.zeros(6)), "Q"),
    (lambda: ROBOT.inverse(np.stack([np.eye(4), _not_rotation()])), "T"),
    (lambda: ROBOT.inverse(np.stack([np.eye(4), np.full((4, 4), np.nan)])), "T"),
])
def test_bad_input_names_argument(call, name):
    with pytest.raises(ValueError) as info:
        call()
    msg = str(info.value)
    assert msg.startswith(name + ":") and "\n" not in msg


# ---------------------------------------------------------------------- one pose = batch
# A call without a batch dimension runs on Python floats (the 1 kHz loop), a batch on numpy
# arrays; both must give the same answer.  math.atan2 and np.arctan2 may differ in the last
# bit, so inverse() angles are compared modulo 2 pi to 1e-15; the rest is exact arithmetic.
def special_q():
    """Singular and limit configurations: wrist (S5 = 0), elbow (C3 = 0), shoulder (wrist
    centre on the J1 axis), J4/J6 at +-pi, every joint at its limits, the robot zero."""
    q = random_q(400, 11)
    q[:80, 4] = np.tile([0.0, np.pi, -np.pi, 1e-13, -1e-10], 16)
    q[80:120, 2] = np.tile([np.pi / 2, 3 * np.pi / 2, np.pi / 2 + 1e-12, -np.pi / 2], 10)
    q[120:160, 3] = np.tile([np.pi, -np.pi], 20)
    q[160:200, 5] = np.tile([np.pi, -np.pi], 20)
    q[200:264] = np.where((np.arange(64)[:, None] >> np.arange(6)) % 2, HI, LO)
    q[264] = ROBOT.ROBOT_ZERO_OFFSET
    q[265] = 0.0
    # Shoulder singularity: theta2 with a2 C2 + d4 S23 = 0 puts the wrist centre on z0.
    s3, c3 = np.sin(q[266:300, 2]), np.cos(q[266:300, 2])
    q[266:300, 1] = np.arctan2(A2 + D4 * s3, -D4 * c3) % np.pi
    return q


def axis_poses():
    """Poses with the wrist centre exactly on the J1 axis (rho = 0), tool axis +-z0."""
    out = []
    for k, h in enumerate(np.linspace(-0.6, 0.6, 13)):
        a = 0.5 * k
        T = np.eye(4)
        T[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
        if k % 2:
            T[:3, :3] = T[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # tool pointing down
        T[:3, 3] = [0.0, 0.0, D1 + h + D6 * T[2, 2]]
        out.append(T)
    return np.array(out)


def test_single_forward_and_jacobian_equal_batch():
    q = np.concatenate([random_q(2000, 10), special_q()])
    T, J = ROBOT.forward(q), ROBOT.jacobian(q)
    for i, qi in enumerate(q):
        np.testing.assert_allclose(ROBOT.forward(qi), T[i], rtol=0, atol=1e-15)
        np.testing.assert_allclose(ROBOT.jacobian(qi), J[i], rtol=0, atol=1e-15)
    assert ROBOT.forward(q[0]).shape == (4, 4) and ROBOT.jacobian(q[0]).shape == (6, 6)
    # Other array-likes take the one-pose path too.
    np.testing.assert_allclose(ROBOT.forward(list(q[1])), T[1], rtol=0, atol=1e-15)
    np.testing.assert_allclose(ROBOT.jacobian(tuple(q[2])), J[2], rtol=0, atol=1e-15)


def test_single_inverse_equals_batch_incl_singular_and_unreachable():
    q = np.concatenate([random_q(2000, 12), special_q()])
    T = ROBOT.forward(q)
    far, hole, edge = T[:200].copy(), T[200:300].copy(), T[300:400].copy()
    far[:, :3, 3] *= np.linspace(1.0, 4.0, len(far))[:, None]  # mostly out of reach
    hole[:, :3, 3] = hole[:, :3, 2] * D6 + [0.0, 0.0, D1]  # wrist centre on the shoulder
    # Wrist centre exactly on the reach sphere (D = +-1) or just beyond it.
    pc = edge[:, :3, 3] - D6 * edge[:, :3, 2] - [0.0, 0.0, D1]
    u = pc / np.linalg.norm(pc, axis=-1, keepdims=True)
    radius = np.repeat([A2 + D4, D4 - A2, A2 + D4 + 1e-9, D4 - A2 - 1e-9], 25)[:, None]
    edge[:, :3, 3] = u * radius + [0.0, 0.0, D1] + D6 * edge[:, :3, 2]
    T = np.concatenate([T, far, hole, edge, axis_poses()])
    Q = ROBOT.inverse(T)
    nan = np.isnan(Q)
    i = len(q) + len(far) + len(hole)
    lost = nan[i:i + len(edge)].all(axis=(-2, -1)).reshape(4, 25)  # per radius
    assert not lost[:2].any() and lost[2:].all()  # |D| = 1 is reachable, beyond it is not
    assert nan.any(axis=-1).sum() > 400 and (~nan).all(axis=-1).sum() > 10000  # both occur
    for i, Ti in enumerate(T):
        Qi = ROBOT.inverse(Ti)
        assert Qi.shape == (8, 6)
        np.testing.assert_array_equal(np.isnan(Qi), nan[i])
        ok = ~nan[i].any(axis=-1)  # rows are all NaN or none
        assert np.abs(angdiff(Qi[ok], Q[i, ok])).max(initial=0.0) <= 1e-15
        assert np.all((Qi[ok] > -np.pi) & (Qi[ok] <= np.pi))
        np.testing.assert_array_equal(Qi[ok, 3] == 0.0, Q[i, ok, 3] == 0.0)  # singular theta4


def _select_cases():
    """(Q, q_prev) pairs: inverse() of random and special poses, with q_prev near the pose,
    anywhere in limits, and near the +-pi equivalents; plus arbitrary candidate arrays with
    NaN entries, angles beyond +-2 pi, on the limits and at the wrist singularity."""
    rng = np.random.default_rng(13)
    q = np.concatenate([random_q(1500, 14), special_q()])
    Q = ROBOT.inverse(ROBOT.forward(q))
    qp = np.concatenate([q[:600] + rng.normal(0, 0.02, (600, 6)), random_q(len(q) - 600, 15)])
    qp[::5, [3, 5]] = rng.choice([np.pi, -np.pi, 3.1, -3.1], (len(qp[::5]), 2))
    n = 1500
    R = rng.uniform(-8, 8, (n, 8, 6))
    R[rng.random((n, 8, 6)) < 0.03] = np.nan
    R[rng.random((n, 8)) < 0.1] = np.nan
    edges = np.stack([LO, HI, LO - 1e-9, HI + 1e-9, LO - 2e-9, HI + 2e-9, LO + 2 * np.pi,
                      HI - 2 * np.pi, np.full(6, np.pi), np.full(6, -np.pi)])
    pick = rng.random((n, 8, 6)) < 0.3
    R[pick] = edges[rng.integers(0, len(edges), pick.sum()), np.nonzero(pick)[2]]
    R[::3, :, 4] = rng.choice([0.0, np.pi, -np.pi, 1e-10, -2e-9], (len(R[::3]), 8))
    R[::4, 1] = R[::4, 0]  # identical candidates
    R[::7, 1] = R[::7, 0] + [0.1, 0, 0, 0, 0, 0]  # tie in distance with row 2, not in effort
    R[::7, 2] = R[::7, 0] + [0, 0, 0, 0, 0, 0.1]
    Rp = np.where(rng.random((n, 1)) < 0.5, R[:, 0], random_q(n, 16))
    Rp = np.where(np.isnan(Rp), random_q(n, 17), Rp)
    Rp[::9, [3, 5]] = 0.0  # J4/J6 at -pi and pi are equally near: the first (-pi) wins
    return np.concatenate([Q, R]), np.concatenate([qp, Rp])


def test_single_select_equals_batch():
    Q, qp = _select_cases()
    S = ROBOT.select(Q, qp)
    for i in range(len(Q)):
        s = ROBOT.select(Q[i], qp[i])
        assert s.shape == (6,)
        np.testing.assert_array_equal(s, S[i])
    none = np.isnan(S).all(axis=-1)
    assert 0.05 < none.mean() < 0.95 and np.isnan(S[~none]).sum() == 0  # both kinds occur
    assert ROBOT.within_limits(S[~none]).all()
    # A one-pose Q with a batch of q_prev (and the reverse) takes the batch path: same rows.
    np.testing.assert_array_equal(ROBOT.select(Q[0], qp[:5]), [ROBOT.select(Q[0], p)
                                                                  for p in qp[:5]])
    np.testing.assert_array_equal(ROBOT.select(Q[:5], qp[0]), [ROBOT.select(Qi, qp[0])
                                                                  for Qi in Q[:5]])


def test_single_transform_check_matches_as_transform():
    """The float checks of one 4x4 accept and reject exactly what as_transform does."""
    from twin.kinematics._validate import as_transform

    rng = np.random.default_rng(18)
    T = ROBOT.forward(random_q(600, 19))
    scale = np.repeat([0.0, 4e-7, 5e-7, 6e-7, 1e-6, 1e-3], 100)
    T[:, :3, :3] += scale[:, None, None] * rng.uniform(-1, 1, (600, 3, 3))
    T[::50, 3, :3] = rng.choice([0.0, 1e-9, 2e-9, -1e-9], (12, 3))
    T[::40, 3, 3] += rng.choice([0.0, 1e-5, 1.1e-5, -1e-5], 15)
    T[::30, :3, 0] *= -1.0  # det -1
    outcomes = set()
    for Ti in T:
        try:
            as_transform("T", Ti)
            expected = None
        except ValueError as exc:
            expected = str(exc)
        try:
            ROBOT.inverse(Ti)
            got = None
        except ValueError as exc:
            got = str(exc)
        assert got == expected
        outcomes.add(expected is None)
    assert outcomes == {True, False}


# ---------------------------------------------------------------------- reference parity
@functools.cache
def _record_crs():
    """tests/golden/record_crs.py as a module (tests/golden is not a package)."""
    path = Path(__file__).parent / "golden" / "record_crs.py"
    spec = importlib.util.spec_from_file_location("record_crs", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _bits(x):
    return _record_crs().canonical(x).view(np.int64)


def test_kernels_reproduce_pre_kernel_reference():
    """Every case of tests/golden/crs_a465_reference.npz (recorded from the pre-kernel
    implementation at 563e1c4: ~2700 joint vectors, ~3400 transforms, ~5000 selections,
    incl. singular wrists, shoulder and elbow, out-of-reach poses and out-of-limit
    candidates) gives the recorded result.

    One pose: bit-identical (a digest per case; NaN patterns exactly, -0.0 distinct).
    Batch: bit-identical too.  The reference batch results differ from the reference
    one-pose results by 0 ulp in every entry (numpy's sin/cos/arctan2 agreed with libm on
    the recording machine), and the batch kernels loop over the per-pose ones, so nothing
    looser than bit identity is needed; the recorded ulp differences are applied anyway.
    """
    rc = _record_crs()
    ref = np.load(rc.PATH)
    res = rc.run(ROBOT, {k: ref[k] for k in ("q_special", "T_axis")})
    inputs = ("q", "T", "Q", "q_prev")
    for name, key in [(None, "q"), ("forward", "T"), ("jacobian", None), ("inverse", "Q"),
                      ("select", None)]:
        if name is not None:
            got, n_nan = res[name], np.isnan(res[name]).sum()
            np.testing.assert_array_equal(_bits(got[::rc.SUBSET]), _bits(ref[f"{name}_subset"]))
            bad = np.flatnonzero(rc.digests(got) != ref[f"{name}_digest"])
            assert bad.size == 0, f"{name}: {bad.size} of {len(got)} cases differ: {bad[:8]}"
            batch = res[f"{name}_batch"]
            expected = rc.from_ulps(got, ref[f"{name}_batch_ulps"])
            np.testing.assert_array_equal(_bits(batch), _bits(expected))
            assert n_nan == np.isnan(expected).sum()
        if key is not None:  # inputs derived from the results just checked
            k = inputs.index(key)
            assert rc.digests(res[key].reshape(1, -1))[0] == ref["input_digest"][k], key
            if key == "Q":
                assert rc.digests(res["q_prev"].reshape(1, -1))[0] == ref["input_digest"][3]
    # The cases exercise what they claim: unreachable poses, singular wrists, no selection.
    assert np.isnan(res["inverse"]).all(axis=(-2, -1)).sum() > 300
    assert (res["inverse"][..., 3] == 0.0).sum() > 300
    assert 500 < np.isnan(res["select"]).all(axis=-1).sum() < len(res["select"]) - 3000


# ---------------------------------------------------------------------- kernels
def test_kernel_arrays():
    geom, limits, weights = ROBOT.kernel_geometry, ROBOT.kernel_limits, ROBOT.kernel_weights
    np.testing.assert_array_equal(geom, [D1, A2, D4, D6])
    np.testing.assert_array_equal(limits, ROBOT.joint_limits)
    np.testing.assert_array_equal(weights, ROBOT.EFFORT_WEIGHTS)
    for a in (geom, limits, weights):
        assert a.dtype == np.float64 and a.flags.carray
    geom[3] = 1.0  # a copy: editing it does not change the arm
    np.testing.assert_allclose(ROBOT.forward(np.zeros(6))[:3, 3], [A2, 0, D1 - D4 - D6],
                               atol=1e-12)
    # (5.13)'s a2^2 and d4^2: the kernel multiplies, the code it replaced used **2.
    assert A2 * A2 == A2**2 and D4 * D4 == D4**2


@njit(cache=False)
def _compiled_path(geom, limits, weights, path):
    """A compiled caller (as the 1 kHz loop is): per sample FK, IK, selection from the
    previous selection, the Jacobian and the limit test, all with preallocated arrays."""
    n = path.shape[0]
    T, Q, J = np.empty((4, 4)), np.empty((8, 6)), np.empty((6, 6))
    sel, jac = np.empty((n, 6)), np.empty((n, 6, 6))
    ok = np.empty(n, dtype=np.bool_)
    prev = path[0].copy()
    for i in range(n):
        crs_forward(geom, path[i], T)
        reach = crs_inverse(geom, T, Q)
        found = crs_select(Q, prev, limits, weights, sel[i])
        crs_jacobian(geom, sel[i], J)
        jac[i] = J
        ok[i] = reach and found and crs_within_limits(sel[i], limits)
        prev[:] = sel[i]
    return sel, jac, ok


def test_kernels_called_from_compiled_code():
    """The per-pose kernels inside another compiled function follow a path exactly (FK-IK
    round trip through selection) and give the public API's bits."""
    qa = np.deg2rad([-150, 30, 120, -170, 20, -170])
    qb = np.deg2rad([160, 150, 195, 175, 100, 175])
    path = smooth_path(qa, qb, 200)
    sel, jac, ok = _compiled_path(ROBOT.kernel_geometry, ROBOT.kernel_limits,
                                  ROBOT.kernel_weights, path)
    assert ok.all() and np.abs(sel - path).max() < 1e-8
    np.testing.assert_array_equal(sel, run_path(path))
    np.testing.assert_array_equal(jac, ROBOT.jacobian(sel))


def test_kernel_results_for_absent_solutions():
    """crs_inverse returns False with NaN rows out of reach; crs_select returns False with a
    NaN row when no candidate is within limits; both True otherwise."""
    geom, Q, out = ROBOT.kernel_geometry, np.zeros((8, 6)), np.zeros(6)
    far = np.eye(4)
    far[:3, 3] = [2.0, 0.0, 0.5]
    assert not crs_inverse(geom, far, Q) and np.isnan(Q).all()
    assert not crs_select(Q, np.zeros(6), ROBOT.kernel_limits, ROBOT.kernel_weights, out)
    assert np.isnan(out).all()
    q = np.array([0.1, 1.2, 2.0, 0.3, 0.5, 0.0])
    T = np.empty((4, 4))
    crs_forward(geom, q, T)
    assert crs_inverse(geom, T, Q) and not np.isnan(Q).any()
    assert crs_select(Q, q, ROBOT.kernel_limits, ROBOT.kernel_weights, out)
    np.testing.assert_allclose(out, q, atol=1e-12)
    J = np.empty((6, 6))
    crs_jacobian(geom, q, J)
    np.testing.assert_array_equal(J, ROBOT.jacobian(q))
    assert crs_within_limits(q, ROBOT.kernel_limits)
    assert not crs_within_limits(np.r_[q[:1], -0.01, q[2:]], ROBOT.kernel_limits)


def test_instance_geometry_and_limits_are_read_at_each_call():
    """An instance that changes d6 or its joint limits gets kernels with the new arrays."""
    arm = CrsA465()
    q = np.array([0.3, 1.1, 1.9, -0.4, 0.7, 0.2])
    T0 = arm.forward(q)
    arm.d6 = D6 + 0.05  # a longer tool: the tool point moves 5 cm along the tool axis z6
    T1 = arm.forward(q)
    np.testing.assert_allclose(T1[:3, 3] - T0[:3, 3], 0.05 * T0[:3, 2], atol=1e-15)
    np.testing.assert_array_equal(T1[:3, :3], T0[:3, :3])
    Q = arm.inverse(T1)
    assert np.abs(angdiff(Q, q)).max(axis=-1).min() < 1e-9  # the round trip with the new d6
    assert np.abs(arm.jacobian(q)[:3, 0] - ROBOT.jacobian(q)[:3, 0]).max() > 1e-3
    np.testing.assert_array_equal(ROBOT.forward(q), T0)  # other instances keep theirs
    assert arm.within_limits(q)
    arm.joint_limits = ROBOT.joint_limits.copy()
    arm.joint_limits[0] = [0.5, 1.0]  # theta1 = 0.3 is now out of limits
    assert not arm.within_limits(q) and np.isnan(arm.select(Q, q)).all()
    assert ROBOT.within_limits(q)


def test_inputs_are_converted_to_one_compiled_signature(monkeypatch):
    """Lists, ints, float32, Fortran-order, strided and read-only inputs are converted
    before they reach a kernel, so that every kernel CrsA465 calls sees one numba type
    signature (numba compiles one machine-code version per signature)."""
    import numba

    from twin.kinematics import crs_a465

    seen = {}

    def recording(name, kernel):
        def call(*args):
            seen.setdefault(name, set()).add(tuple(numba.typeof(a) for a in args))
            return kernel(*args)
        return call

    for name in dir(crs_a465):
        if getattr(getattr(crs_a465, name), "__module__", None) == _crs_kernels.__name__:
            monkeypatch.setattr(crs_a465, name, recording(name, getattr(crs_a465, name)))
    q = random_q(6, 20)
    T = ROBOT.forward(q)
    Q = ROBOT.inverse(T)
    variants = [q[0], list(q[0]), np.arange(6), q[0].astype(np.float32), q[:, 0],  # strided
                ROBOT.ROBOT_ZERO_OFFSET, np.asfortranarray(q), q[::2]]
    for v in variants:
        ROBOT.forward(v), ROBOT.jacobian(v), ROBOT.within_limits(v)
    for Ti in (T[0], T[0].tolist(), np.asfortranarray(T[0]), T[::2], np.asfortranarray(T)):
        ROBOT.inverse(Ti)
    for Qi, qi in ((Q[0], q[0]), (Q[0].tolist(), list(q[0])), (np.asfortranarray(Q[0]),
                   q[0, ::-1]), (Q[::2], q[::2]), (Q[0], q)):
        ROBOT.select(Qi, qi)
    assert {"_forward_checked", "crs_forward", "crs_forward_batch", "_inverse_checked",
            "crs_inverse", "_inverse_batch_checked", "_select_checked", "crs_select",
            "crs_select_batch", "_within_limits_checked", "crs_within_limits_batch"} <= set(seen)
    assert all(len(types) == 1 for types in seen.values()), seen


def test_batch_transform_check_matches_as_transform():
    """A batch is accepted or rejected as as_transform does, with its message (the worst
    error over the whole batch), although the kernels check the transforms themselves."""
    from twin.kinematics._validate import as_transform

    rng = np.random.default_rng(21)
    T = ROBOT.forward(random_q(400, 22)).reshape(40, 10, 4, 4)
    for k, scale in enumerate(np.repeat([0.0, 4e-7, 6e-7, 1e-6, 1e-3], 8)):
        i = rng.integers(0, 10)
        T[k, i, :3, :3] += scale * rng.uniform(-1, 1, (3, 3))
    T[::7, 3, :3, 0] *= -1.0  # det -1
    T[::11, 5, 3, 3] += 1.1e-5  # last row
    outcomes = set()
    for Tk in T:
        try:
            as_transform("T", Tk)
            expected = None
        except ValueError as exc:
            expected = str(exc)
        try:
            Q = ROBOT.inverse(Tk)
            got = None
        except ValueError as exc:
            got = str(exc)
        assert got == expected
        if got is None:
            np.testing.assert_array_equal(Q, [ROBOT.inverse(Ti) for Ti in Tk])
        outcomes.add(expected is None)
    assert outcomes == {True, False}
