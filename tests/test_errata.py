"""The errata audit of docs/kinematics.md, section 7: each erratum's printed form fails
numerically where the table says, and the form the code uses passes.  Equation numbers are
the thesis's (docs/references.md).  The printed forms are written out here, literally, as
small helpers; nothing of twin.kinematics is changed to make them fail."""

import numpy as np
import pytest

from twin.kinematics import ExtendedFiveBar, FiveBar, HapticMaster
from twin.kinematics.rotations import exp_so3

PROTO = (0.024, 0.170, 0.230, 0.230, 0.170)  # Table 4.2


def in_plane(v, q1):
    """In-plane angle of a {b} vector from i towards u(q1) = (0, cos q1, sin q1)."""
    u = np.array([0.0, np.cos(q1), np.sin(q1)])
    return np.arctan2(v @ u, v[0])


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


def sgn(v):
    return np.sign(v)


# -- row 2: (3.168) writes the tip-to-O6 distance l6 ---------------------------------------------
def test_erratum_3168_tip_offset_is_l7_not_l6_when_they_differ():
    """With l6 = l7 (the prototype) the symbol cannot matter; with a 60 mm half-stylus on
    80 mm base offsets the printed (3.168) translation (-l6 S6, l6 C6) misses O6 by 20 mm."""
    l6, l7 = 0.080, 0.060
    dev = HapticMaster(l6=l6, l7=l7)
    rng = np.random.default_rng(21)
    for q in dev.inverse(dev.random_poses(10, rng)):
        T = dev.forward(q)
        top, bottom = dev.tips(q)
        th4, th5, th6 = dev.wrist_angles(q)
        R3 = dev.fivebar.distal_frame(q[0:3])
        R4 = R3 @ np.array([[np.cos(th4), 0, -np.sin(th4)], [np.sin(th4), 0, np.cos(th4)],
                            [0, -1, 0]])  # (3.166)
        R5 = R4 @ np.array([[0, -np.sin(th5), np.cos(th5)], [0, np.cos(th5), np.sin(th5)],
                            [-1, 0, 0]])  # (3.167)

        def o6(length, top=top, R5=R5, th6=th6):  # (3.168)'s translation from the wrist
            # centre (the top tip, row 1)
            return top - R5 @ np.array([-length * np.sin(th6), length * np.cos(th6), 0.0])

        np.testing.assert_allclose(o6(l7), T[:3, 3], atol=1e-13)  # ours: l7
        np.testing.assert_allclose(o6(l7), (top + bottom) / 2, atol=1e-13)
        assert np.linalg.norm(o6(l6) - T[:3, 3]) == pytest.approx(l6 - l7, rel=1e-9)


# -- row 3: (3.24) and (3.145), the waist angle ---------------------------------------------------
def q1_3_24(y3, z3):
    return np.arctan2(z3, y3) * sgn(z3)  # (3.24) as printed


def q1_3_145(y3, z3):
    with np.errstate(divide="ignore"):
        return np.arctan(z3 / y3) * sgn(z3)  # (3.145) as printed


def test_erratum_3145_one_argument_arctan_fails_for_y3_negative_inside_the_waist_range():
    """(3.145) tan^-1(z3/y3) sgn(O3.k) lands in the wrong half-plane for y3 < 0, i.e. for
    every waist angle above 90 deg: half of the device's range (15-165 deg, docs/design.md
    section 5). (3.24) prints atan2 instead and is right for every z3 > 0."""
    fb = FiveBar(*PROTO)
    q1s = np.radians(np.arange(15.0, 166.0, 5.0))
    for q1 in q1s:
        q = np.array([q1, 2.6, 0.5])
        p = fb.forward(q)
        assert p[2] > 0
        np.testing.assert_allclose(fb.inverse(p), q, atol=1e-12)  # the code: atan2(z3, y3)
        assert abs(wrap(q1_3_24(p[1], p[2]) - q1)) < 1e-12  # (3.24): right for z3 > 0
        err = abs(wrap(q1_3_145(p[1], p[2]) - q1))
        if p[1] < -1e-12:
            assert err == pytest.approx(np.pi, abs=1e-9)  # off by a half turn
            assert np.abs(fb.forward([q1_3_145(p[1], p[2]), 2.6, 0.5]) - p).max() > 0.1
        else:
            assert err < 1e-12


def test_erratum_3_24_sign_factor_folds_z3_negative_and_zeroes_z3_zero():
    """Where (3.24) really fails: z3 < 0 (it returns -q1) and z3 = 0 with y3 < 0 (sgn 0
    gives q1 = 0 instead of pi); both outside the device's waist range."""
    fb = FiveBar(*PROTO)
    for q1 in (-0.4, -1.6, -2.8, np.pi):
        p = fb.forward([q1, 2.6, 0.5])
        np.testing.assert_allclose(fb.forward(fb.inverse(p)), p, atol=1e-12)
        printed = q1_3_24(p[1], p[2] if q1 != np.pi else 0.0)
        assert np.abs(fb.forward([printed, 2.6, 0.5]) - p).max() > 0.05


# -- row 4: (3.143)-(3.144), the one-argument arctangent of the elbow angle --------------------
def printed_shoulders(p, l1, l2, l3, l4, l5, arctan):
    x3, y3, z3 = p
    d1 = np.sqrt((x3 + l1) ** 2 + y3 ** 2 + z3 ** 2)  # (3.139)
    d2 = np.sqrt((x3 - l1) ** 2 + y3 ** 2 + z3 ** 2)  # (3.140)
    K1 = (d1 ** 2 - l4 ** 2 - l5 ** 2) / (2 * l4 * l5)  # (3.141)
    K2 = (d2 ** 2 - l2 ** 2 - l3 ** 2) / (2 * l2 * l3)  # (3.142)
    e1, e2 = arctan(np.sqrt(1 - K1 ** 2), K1), arctan(np.sqrt(1 - K2 ** 2), K2)
    rho = np.hypot(y3, z3)
    q2 = np.arctan2(rho, x3 + l1) + np.arctan2(l4 * np.sin(e1), l5 + l4 * np.cos(e1))
    q3 = np.arctan2(rho, x3 - l1) - np.arctan2(l3 * np.sin(e2), l2 + l3 * np.cos(e2))
    return q2, q3, K1, K2


def test_erratum_3143_3144_printed_shoulders_are_1p95_rad_off_at_the_179_mm_home():
    dev = HapticMaster()
    fb = dev.fivebar
    p = np.array([0.0, 0.0, dev.home_reach])
    q = fb.inverse(p)
    printed = printed_shoulders(p, *PROTO, lambda s, c: np.arctan(s / c))
    fixed = printed_shoulders(p, *PROTO, np.arctan2)
    assert printed[2] < 0 and printed[3] < 0  # elbow angles above 90 deg at home
    np.testing.assert_allclose(fixed[:2], q[1:], atol=1e-12)
    off = np.abs(np.array(printed[:2]) - q[1:])
    np.testing.assert_allclose(off, 1.95, atol=0.005)  # the value docs/kinematics.md quotes
    bad = fb.forward([q[0], printed[0], printed[1]])
    assert np.all(np.isnan(bad)) or np.abs(bad - p).max() > 0.05


# -- row 7 and the new rows on §3.7-§3.8: the extended (parallelogram) five-bar ----------------
L2E, L3E, L5E = 0.170, 0.230, 0.060  # config 2 of docs/kinematics.md


def dh(a, alpha, d, theta):
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                     [0, sa, ca, d], [0, 0, 0, 1.0]])


def extended_chain(q, offset):
    """(3.86)-(3.90) with theta1 = q1, theta2 = q3, theta3 = q2 - q3 (3.91)-(3.95);
    ``offset`` = 0 is (3.88) as printed, pi/2 the offset of (3.3)/Table 3.3."""
    Tb0 = np.array([[0, 0, 1, 0], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]])  # (3.86)
    T = Tb0 @ dh(0, np.pi / 2, 0, q[0]) @ dh(L2E, 0, 0, q[2] + offset) \
        @ dh(L3E, 0, 0, q[1] - q[2])
    return T[:3, 3]


def test_erratum_388_drops_the_pi_over_2_offset_of_3_3():
    fb = ExtendedFiveBar(L2E, L3E, L5E)
    for q in ([np.pi / 2, 1.9, 0.7], [1.2, 2.3, 1.1], [0.6, 1.6, 0.3]):
        p = fb.forward(q)
        np.testing.assert_allclose(extended_chain(q, np.pi / 2), p, atol=1e-14)
        assert np.linalg.norm(extended_chain(q, 0.0) - p) > 0.1  # rotated by 90 deg


def printed_extended_inverse(p, phi1_printed=True):
    """(3.96)-(3.108) as printed (sin(psi4) = +sqrt); ``phi1_printed=False`` replaces
    (3.105) by the in-plane angle of O3 from the waist axis, atan2(|(y3, z3)|, x3)."""
    x3, y3, z3 = p
    R, M, S = z3, np.sqrt(x3 ** 2 + y3 ** 2 + z3 ** 2), np.sqrt(x3 ** 2 + y3 ** 2)
    c4 = (L2E ** 2 + L3E ** 2 - M ** 2) / (2 * L2E * L3E)  # (3.100)
    psi4 = np.arctan2(np.sqrt(1 - c4 ** 2), c4)  # (3.101)
    psi1 = np.pi - psi4  # (3.102), (3.104)
    phi1 = np.arctan2(R, S) if phi1_printed else np.arctan2(np.hypot(y3, z3), x3)  # (3.105)
    phi2 = np.arccos((L2E ** 2 + M ** 2 - L3E ** 2) / (2 * L2E * M))  # (3.106)
    q2 = phi1 + phi2  # (3.107)
    return q2, q2 - psi1  # (3.108)


def test_erratum_3107_3108_return_the_l2_angle_as_q2():
    """Row 7: in the mode where (3.107)'s '+' applies (l2 beyond O3's direction, working
    mode -1), (3.107)-(3.108) give (angle of l2, angle of l3) = (q3, q2) of §3.7.1."""
    fb = ExtendedFiveBar(L2E, L3E, L5E, working_mode=-1)
    q = np.array([np.pi / 2, 0.7, 1.9])
    p = fb.forward(q)
    q2p, q3p = printed_extended_inverse(p)
    np.testing.assert_allclose([q3p, q2p], q[1:], atol=1e-12)  # swapped, they fit
    assert abs(q2p - q[1]) > 1.0  # as printed they do not


def test_erratum_3105_elevation_is_not_the_in_plane_angle():
    """New: (3.105) phi1 = atan2(z3, |(x3, y3)|) is O3's elevation above the i-j plane; the
    in-plane angle from the waist axis (what (3.21) uses) is atan2(|(y3, z3)|, x3).  They
    agree only at q1 = 90 deg with x3 >= 0: elsewhere (3.105)-(3.108) miss, by 0.15 rad in
    both angles at q1 = 1.2 rad, even with row 7's swap."""
    fb = ExtendedFiveBar(L2E, L3E, L5E, working_mode=-1)
    for q1 in (np.pi / 2, 1.2, 0.6, 2.4):
        q = np.array([q1, 0.7, 1.9])
        p = fb.forward(q)
        fixed = printed_extended_inverse(p, phi1_printed=False)
        np.testing.assert_allclose([fixed[1], fixed[0]], q[1:], atol=1e-12)
        printed = printed_extended_inverse(p)
        if q1 == np.pi / 2:
            np.testing.assert_allclose(printed, fixed, atol=1e-12)
        else:
            assert np.abs(np.array(printed) - fixed).max() > 0.1
            back = fb.forward([q1, printed[1], printed[0]])
            assert np.linalg.norm(back - p) > 0.01


def test_erratum_3122_T7_sign_contradicts_3_95():
    """New: (3.122) T7 = [[1,0,0],[0,1,-1],[0,1,0]] maps (theta1..3 rates) to q rates; with
    theta2 = q3 and theta3 = q2 - q3 (3.91)-(3.95) the middle row must be [0, 1, 1]
    (q2dot = theta2dot + theta3dot).  Rates measured on the code's linkage: the in-plane
    angle of the l3 link (distal_frame's x3) and q3."""
    fb = ExtendedFiveBar(L2E, L3E, L5E)
    rng = np.random.default_rng(5)
    T7_printed = np.array([[1, 0, 0], [0, 1, -1], [0, 1, 0.0]])
    T7_fixed = np.array([[1, 0, 0], [0, 1, 1], [0, 1, 0.0]])
    h = 1e-6
    for _ in range(5):
        q = np.array([rng.uniform(0.5, 2.6), rng.uniform(1.7, 2.4), rng.uniform(0.3, 1.2)])
        qd = rng.normal(size=3)

        def theta(qq):
            alpha3 = in_plane(fb.distal_frame(qq)[:, 0], qq[0])
            return np.array([qq[0], qq[2], alpha3 - qq[2]])

        thd = (theta(q + h * qd) - theta(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(T7_fixed @ thd, qd, atol=1e-7)
        assert np.abs(T7_printed @ thd - qd).max() > 0.1 * np.abs(qd).max()


# -- new row: (3.67), the first configuration's roll angle ----------------------------------------
@pytest.mark.parametrize("config", [1, 3])
def test_erratum_3_67_theta4_has_the_wrong_sign_where_3178_has_it_right(config):
    """(3.67) theta4 = atan2(|j3 x k4|, j3.k4) sgn(i3.k4): with (3.56)/(3.166) k4 =
    (-S4, C4, 0) in {3}, so sgn(i3.k4) = -sgn(theta4) and (3.67) returns -theta4.  (3.178)
    for the third configuration carries the missing minus sign."""
    dev = HapticMaster(config)
    rng = np.random.default_rng(30 + config)
    Q = dev.inverse(dev.random_poses(20, rng))
    for q in np.concatenate([dev.home[None], Q]):
        th4 = dev.wrist_angles(q)[0]
        R3 = dev.fivebar.distal_frame(q[0:3])
        i3, j3 = R3[:, 0], R3[:, 1]
        k4 = -np.sin(th4) * i3 + np.cos(th4) * j3  # z4 of (3.166), the code's branch
        T = dev.forward(q)
        k3k6 = np.cross(R3[:, 2], T[:3, 2])
        np.testing.assert_allclose(abs(k4 @ k3k6), np.linalg.norm(k3k6), rtol=1e-9)  # (3.66)
        p367 = np.arctan2(np.linalg.norm(np.cross(j3, k4)), j3 @ k4) * sgn(i3 @ k4)
        p3178 = -2 * np.arctan(np.linalg.norm(j3 - k4) / np.linalg.norm(j3 + k4)) * sgn(i3 @ k4)
        assert p3178 == pytest.approx(th4, abs=1e-9)
        assert p367 == pytest.approx(-th4, abs=1e-9)
        assert abs(p367 - th4) > np.radians(10)  # the roll is never near 0 in these poses


# -- row 13: 2 tan^-1(|a-b|/|a+b|) sgn(.) and atan2(|a x b|, a.b) sgn(.) at a half turn -----------
def test_erratum_sign_factor_returns_zero_at_a_half_turn():
    """(3.173)/(3.180) and (3.62)/(3.69) for theta5 at theta5 = pi: k5 = -i4, so
    sgn(k5.j4) = 0 and both printed forms return 0; atan2 of the components (ours) gives pi.
    At any other angle the printed forms are right."""
    i4, j4 = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])

    def printed_2tan(k5):
        with np.errstate(divide="ignore"):
            return 2 * np.arctan(np.linalg.norm(k5 - i4) / np.linalg.norm(k5 + i4)) * sgn(k5 @ j4)

    def printed_atan2(k5):
        return np.arctan2(np.linalg.norm(np.cross(k5, i4)), k5 @ i4) * sgn(k5 @ j4)

    def ours(k5):
        return np.arctan2(k5 @ j4, k5 @ i4)

    for th in np.linspace(-3.0, 3.0, 13):
        k5 = np.array([np.cos(th), np.sin(th), 0.0])
        for f in (printed_2tan, printed_atan2, ours):
            assert f(k5) == pytest.approx(th, abs=1e-12)
    k5 = -i4
    assert abs(ours(k5)) == np.pi
    assert printed_2tan(k5) == 0.0 and printed_atan2(k5) == 0.0


# -- row 23: Table 4.1's angles ------------------------------------------------------------------
def test_table_4_1_angles_are_calibration_counts_not_the_symmetric_home():
    """Table 4.1: counts -984 and 628 of the 1000-line (4000 counts/rev) encoders are the
    printed 88.56 and -56.52 deg; as motor angles in the kinematic convention they are not a
    symmetric posture (q2 + q3 = 180 deg for l2 = l5, l3 = l4) and not our home."""
    np.testing.assert_allclose(np.array([984, 628]) * 360.0 / 4000, [88.56, 56.52])
    dev = HapticMaster()
    home = np.degrees(dev.home[1:3])
    assert home.sum() == pytest.approx(180.0, abs=1e-9)
    fb = FiveBar(*PROTO)
    p = fb.forward(np.radians([90.0, 88.56, -56.52]))
    assert np.all(np.isnan(p)) or abs(p[0]) > 0.01  # off the symmetry line, or no closure


# -- checked rows: printed forms that hold (they must pass) --------------------------------------
def test_check_3_7_3_13_modified_theta3():
    """(3.7)-(3.13): theta3 = pi - gamma1 - gamma2 of the l1 = 0 linkage, with the sines of
    (3.11), (3.13) taken positive (the working mode), equals the code's."""
    fb = FiveBar.modified(0.170, 0.230, 0.230, 0.170)
    l2, l3, l4, l5 = 0.170, 0.230, 0.230, 0.170
    rng = np.random.default_rng(9)
    for _ in range(20):
        p = np.array([rng.uniform(-0.1, 0.1), 0.0, rng.uniform(0.15, 0.3)])
        q = fb.inverse(p)
        g3 = q[1] - q[2]  # (3.8)
        d = np.sqrt(l2 ** 2 + l5 ** 2 - 2 * l2 * l5 * np.cos(g3))  # (3.9)
        c1 = (l2 ** 2 + d ** 2 - l5 ** 2) / (2 * l2 * d)  # (3.10)
        c2 = (l3 ** 2 + d ** 2 - l4 ** 2) / (2 * l3 * d)  # (3.12)
        g1 = np.arctan2(np.sqrt(1 - c1 ** 2), c1)  # (3.11)
        g2 = np.arctan2(np.sqrt(1 - c2 ** 2), c2)  # (3.13)
        th3 = np.pi - g1 - g2  # (3.7)
        alpha3 = in_plane(fb.distal_frame(q)[:, 0], q[0])
        assert abs(wrap(th3 - (alpha3 - q[2]))) < 1e-9


def test_check_3_14_3_23_modified_inverse():
    fb = FiveBar.modified(0.170, 0.230, 0.230, 0.170)
    l2, l3, l4, l5 = 0.170, 0.230, 0.230, 0.170
    rng = np.random.default_rng(10)
    for _ in range(20):
        q1 = rng.uniform(0.3, 2.8)
        x3, rho = rng.uniform(-0.1, 0.1), rng.uniform(0.15, 0.3)
        p = np.array([x3, rho * np.cos(q1), rho * np.sin(q1)])
        d = np.linalg.norm(p)  # (3.14)
        g1 = np.arccos((l2 ** 2 + d ** 2 - l3 ** 2) / (2 * l2 * d))  # (3.15)-(3.16)
        g2 = np.arccos((l5 ** 2 + d ** 2 - l4 ** 2) / (2 * l5 * d))  # (3.17)-(3.18)
        g5 = np.arctan2(np.hypot(p[1], p[2]), p[0])  # (3.21)
        printed = [np.arctan2(p[2], p[1]), g5 + g2, g5 - g1]  # (3.24) (z3 > 0), (3.22)-(3.23)
        np.testing.assert_allclose(printed, fb.inverse(p), atol=1e-12)


def test_check_3_51_3_53_modified_theta3_rate():
    """f1 = H, f2 = -H (3.51)-(3.53) equal d theta3 / d q2 and d theta3 / d q3."""
    fb = FiveBar.modified(0.170, 0.230, 0.230, 0.170)
    l2, l5 = 0.170, 0.170
    h = 1e-6
    for q2, q3 in [(2.6, 0.4), (2.2, 0.9), (2.9, 0.2), (1.9, 0.1)]:
        q = np.array([np.pi / 2, q2, q3])
        x3, rho = fb.plane_coordinates(q)
        a, b, c = l2 * np.sin(q3), rho, l5 * np.sin(q2)  # j^T of O2, O3, O4 (3.33)-(3.35)
        d, e, f = -l2 * np.cos(q3), -x3, -l5 * np.cos(q2)
        H = f * (f * b - c * e) / ((f - d) * (f * b - c * e) + (f - e) * (c * d - a * f))

        def th3(qq):
            return in_plane(fb.distal_frame(qq)[:, 0], qq[0]) - qq[2]

        dq2 = (th3(q + [0, h, 0]) - th3(q - [0, h, 0])) / (2 * h)
        dq3 = (th3(q + [0, 0, h]) - th3(q - [0, 0, h])) / (2 * h)
        np.testing.assert_allclose([H, -H], [dq2, dq3], rtol=1e-6)


def test_check_3175_3176_tips_in_their_base_frames_and_3_72_T1():
    """(3.64)-(3.65) = (3.175)-(3.176): O6 -+ l7 j6 +- l6 j are the tips in their own base
    frames; (3.72) = (3.111)-(3.112): T1 maps [v; w] to the tips' velocities (bottom tip
    v + l7 S(j6) w, top v - l7 S(j6) w)."""
    dev = HapticMaster()
    rng = np.random.default_rng(11)
    jj = np.array([0, 1.0, 0])
    h = 1e-6
    for T in dev.random_poses(5, rng):
        q = dev.inverse(T)
        top, bottom = dev.tips(q)
        o6, j6 = T[:3, 3], T[:3, 1]
        np.testing.assert_allclose(dev.fivebar.forward(q[3:6]), o6 - dev.l7 * j6 + dev.l6 * jj,
                                   atol=1e-12)  # (3.175): bottom five-bar, in {b}
        np.testing.assert_allclose(dev.fivebar.forward(q[0:3]), o6 + dev.l7 * j6 - dev.l6 * jj,
                                   atol=1e-12)  # (3.176): top five-bar, in {b'}
        v, w = rng.normal(size=3), rng.normal(size=3)
        S = np.array([[0, -j6[2], j6[1]], [j6[2], 0, -j6[0]], [-j6[1], j6[0], 0]])
        T1 = np.block([[np.eye(3), dev.l7 * S], [np.eye(3), -dev.l7 * S]])  # (3.72)
        def tips_at(s, T=T, o6=o6, v=v, w=w):
            Ts = T.copy()
            Ts[:3, 3] = o6 + s * v
            Ts[:3, :3] = exp_so3(s * w) @ T[:3, :3]
            b_, t_ = dev.tips(dev.inverse(Ts))[::-1]
            return np.concatenate([b_, t_])

        fd = (tips_at(h) - tips_at(-h)) / (2 * h)
        np.testing.assert_allclose(T1 @ np.concatenate([v, w]), fd, atol=1e-7)
        assert np.allclose(np.concatenate([bottom, top]), tips_at(0.0), atol=1e-12)
