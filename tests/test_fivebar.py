"""Five-bar linkages of §3.4, §3.7, §3.10: round trips, Jacobians, modes, singularities, errata."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.kinematics import ExtendedFiveBar, FiveBar

PROTO = dict(l1=0.024, l2=0.170, l3=0.230, l4=0.230, l5=0.170)  # Table 4.2


def cross2(a, b):
    return a[0] * b[1] - a[1] * b[0]


def linkages():
    return {
        "general": FiveBar(**PROTO),
        "modified": FiveBar.modified(0.170, 0.230, 0.230, 0.170),
        "asymmetric": FiveBar(0.015, 0.075, 0.090, 0.090, 0.075),  # Table 3.1 optimum
        "extended": ExtendedFiveBar(0.170, 0.230, 0.060),
    }


def sample_points(fb, n, rng):
    """Points in front of the linkage at 40-80 % of its reach, any waist angle."""
    reach = min(fb.l2 + fb.l3, fb.l5 + fb.l4)
    r = rng.uniform(0.4, 0.8, n) * reach
    phi = rng.uniform(np.radians(40), np.radians(140), n)  # in-plane direction from i
    q1 = rng.uniform(-np.pi, np.pi, n)
    x, rho = r * np.cos(phi), r * np.sin(phi)
    return np.stack([x, rho * np.cos(q1), rho * np.sin(q1)], -1)


@pytest.mark.parametrize("name", list(linkages()))
def test_forward_inverse_round_trip(name):
    fb = linkages()[name]
    p = sample_points(fb, 2000, np.random.default_rng(1))
    q = fb.inverse(p)
    ok = np.all(np.isfinite(q), -1)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(fb.forward(q[ok]), p[ok], atol=1e-12)
    # and back: the inverse of the forward returns the same motor angles (mod 2 pi)
    dq = np.angle(np.exp(1j * (fb.inverse(fb.forward(q[ok])) - q[ok])))
    assert np.abs(dq).max() < 1e-9


@settings(max_examples=200, deadline=None)
@given(q1=st.floats(-3.0, 3.0), x=st.floats(-0.12, 0.12), rho=st.floats(0.12, 0.33))
def test_prototype_round_trip_hypothesis(q1, x, rho):
    fb = FiveBar(**PROTO)
    p = np.array([x, rho * np.cos(q1), rho * np.sin(q1)])
    q = fb.inverse(p)
    if np.all(np.isfinite(q)):
        np.testing.assert_allclose(fb.forward(q), p, atol=1e-12)


def test_symmetric_posture_known_value():
    # Shoulders at pi - t and t: the tip lies on the symmetry line x = 0 at
    # rho = l2 sin t + sqrt(l3^2 - (l1 + l2 cos t)^2) (Pythagoras in the plane).
    fb = FiveBar(**PROTO)
    t = np.radians(30.0)
    p = fb.forward([np.pi / 2, np.pi - t, t])
    rho = 0.170 * np.sin(t) + np.sqrt(0.230**2 - (0.024 + 0.170 * np.cos(t)) ** 2)
    np.testing.assert_allclose(p, [0.0, 0.0, rho], atol=1e-15)
    # q1 = 0 turns the plane onto the i-j plane: the same point along +j
    np.testing.assert_allclose(fb.forward([0.0, np.pi - t, t]), [0.0, rho, 0.0], atol=1e-15)


def test_extended_is_parallelogram():
    fb = ExtendedFiveBar(0.170, 0.230, 0.060)
    q2, q3 = 1.9, 0.7
    p = fb.forward([np.pi / 2, q2, q3])
    # theta3 = q2 - q3 (3.95): l3 parallel to l5
    o2 = 0.170 * np.array([np.cos(q3), np.sin(q3)])
    d = np.array([p[0], p[2]]) - o2
    np.testing.assert_allclose(np.arctan2(d[1], d[0]), q2, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(d), 0.230, atol=1e-14)


def test_working_modes_reach_the_same_point_differently():
    p = np.array([0.02, 0.0, 0.25])
    sols = []
    for wm in [(1, 1), (1, -1), (-1, 1), (-1, -1)]:
        fb = FiveBar(**PROTO, working_mode=wm)
        q = fb.inverse(p)
        assert np.all(np.isfinite(q))
        o2, o4 = fb.elbows(q)
        # elbow out (+1): O4 left of the line shoulder(-l1) -> tip, O2 right of its line
        side4 = cross2([p[0] + 0.024, p[2]], [o4[0] + 0.024, o4[2]])
        side2 = cross2([p[0] - 0.024, p[2]], [o2[0] - 0.024, o2[2]])
        assert np.sign(side4) == wm[0] and np.sign(side2) == -wm[1]
        # both assembly modes are needed to reach a point in every working mode
        back = [FiveBar(**PROTO, assembly_mode=a).forward(q) for a in (1, -1)]
        assert min(np.abs(b - p).max() for b in back) < 1e-12
        sols.append(q)
    assert len({tuple(np.round(s, 6)) for s in sols}) == 4


def test_assembly_modes_are_the_two_circle_intersections():
    q = np.array([np.pi / 2, 2.4, 0.6])
    a = FiveBar(**PROTO, assembly_mode=1)
    b = FiveBar(**PROTO, assembly_mode=-1)
    pa, pb = a.forward(q), b.forward(q)
    assert np.abs(pa - pb).max() > 1e-3
    o2, o4 = a.elbows(q)
    for p in (pa, pb):
        np.testing.assert_allclose([np.linalg.norm(p - o2), np.linalg.norm(p - o4)], 0.230,
                                   rtol=1e-12)
    # +1: tip to the left of the directed line O4 -> O2 (plane coordinates x, z at q1 = 90 deg)
    e, r = (o2 - o4)[[0, 2]], (pa - o4)[[0, 2]]
    assert cross2(e, r) > 0


@pytest.mark.parametrize("name", list(linkages()))
def test_jacobians_match_finite_differences(name):
    fb = linkages()[name]
    p = sample_points(fb, 200, np.random.default_rng(2))
    q = fb.inverse(p)
    q = q[np.all(np.isfinite(q), -1)]
    h = 1e-6
    fd = np.stack([(fb.forward(q + h * e) - fb.forward(q - h * e)) / (2 * h) for e in np.eye(3)],
                  -1)
    np.testing.assert_allclose(fb.inverse_jacobian(q), fd, atol=1e-8)
    fdi = np.stack([(fb.inverse(p2 + h * e) - fb.inverse(p2 - h * e)) / (2 * h)
                    for p2 in [fb.forward(q)] for e in np.eye(3)], -1)
    np.testing.assert_allclose(fb.jacobian(q), fdi, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(fb.jacobian(q) @ fb.inverse_jacobian(q),
                               np.broadcast_to(np.eye(3), (len(q), 3, 3)), atol=1e-10)


def test_distal_frame_follows_l3():
    fb = FiveBar(**PROTO)
    q = np.array([1.2, 2.5, 0.5])
    R = fb.distal_frame(q)
    o2, _ = fb.elbows(q)
    np.testing.assert_allclose(R[:, 0], (fb.forward(q) - o2) / 0.230, atol=1e-14)
    np.testing.assert_allclose(R[:, 2], [0, -np.sin(1.2), np.cos(1.2)], atol=1e-15)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)


def test_singularities_drive_the_distance_to_zero():
    fb = FiveBar(**PROTO)
    home = fb.inverse([0.0, 0.0, 0.179])
    assert fb.singularity_distance(home) > 0.5
    # serial: the l2-l3 arm stretched (tip 0.4 m - eps from the shoulder at +l1, at 100 deg)
    eps = np.array([1e-3, 1e-5, 1e-7])
    r, phi = 0.4 - eps, np.radians(100.0)
    stretched = fb.inverse(np.stack([0.024 + r * np.cos(phi), 0 * eps, r * np.sin(phi)], -1))
    d = fb.singularity_distance(stretched)
    assert np.all(np.diff(d) < 0) and d[-1] < 1e-3
    # waist: the tip on the waist axis (rho -> 0): the q1 column vanishes
    near_axis = fb.inverse(np.stack([0.35 + 0 * eps, 0 * eps, eps], -1))
    assert np.all(np.diff(fb.singularity_distance(near_axis)) < 0)
    # parallel: the prototype cannot reach one (its elbows are at most 2 l1 + 2 l2 = 0.388 m
    # apart, less than l3 + l4 = 0.46 m, and l3 = l4), so use a linkage that can: elbows
    # nearly l3 + l4 apart put the distal links nearly in one line.
    fb = FiveBar(0.02, 0.10, 0.07, 0.07, 0.10)
    eps = np.array([1e-4, 1e-6, 1e-8, 1e-10])  # the margin falls as sqrt(eps) here
    t = np.arccos((0.07 - eps / 2 - 0.02) / 0.10)  # O2 = (0.07 - eps/2, y), O4 = mirror
    q = np.stack([np.pi / 2 + 0 * t, np.pi - t, t], -1)
    d = fb.singularity_distance(q)
    assert np.all(np.diff(d) < 0) and d[-1] < 1e-3
    Ji = fb.inverse_jacobian(q)
    assert np.abs(Ji[-1]).max() > 100 * np.abs(Ji[0]).max()  # J^-1 blows up, J stays finite
    assert np.all(np.isfinite(fb.jacobian(q)))


def test_unreachable_is_nan():
    fb = FiveBar(**PROTO)
    assert np.all(np.isnan(fb.inverse([0.0, 0.0, 0.5])))  # beyond l2 + l3
    # batch: only the unreachable row is NaN
    q = fb.inverse([[0.0, 0.0, 0.5], [0.0, 0.0, 0.2]])
    assert np.all(np.isnan(q[0])) and np.all(np.isfinite(q[1]))
    # a loop that cannot close: elbows 0.30 m apart, distal links 0.08 + 0.08 m
    small = FiveBar(0.05, 0.1, 0.08, 0.08, 0.1)
    assert np.all(np.isnan(small.forward([np.pi / 2, np.pi, 0.0])))
    assert np.all(np.isfinite(small.forward([np.pi / 2, 1.24, 1.9])))  # elbows 35 mm apart


@pytest.mark.parametrize("bad, match", [
    (np.zeros(2), r"q: expected shape \(\.\.\., 3\)"),
    (np.zeros((4, 4)), r"q: expected shape"),
    ([0.0, np.nan, 0.0], "q: contains NaN"),
    ("abc", "q: expected a numeric array"),
])
def test_bad_input_names_the_argument(bad, match):
    with pytest.raises(ValueError, match=match):
        FiveBar(**PROTO).forward(bad)


def test_bad_construction():
    with pytest.raises(ValueError, match="assembly_mode"):
        FiveBar(**PROTO, assembly_mode=0)
    with pytest.raises(ValueError, match="working_mode"):
        FiveBar(**PROTO, working_mode=(1, 2))
    with pytest.raises(ValueError, match="lengths"):
        FiveBar(0.0, -1.0, 0.2, 0.2, 0.1)
    with pytest.raises(ValueError, match=r"p: expected shape"):
        FiveBar(**PROTO).inverse(np.zeros((3, 2)))


# -- thesis equations, checked against ours (errata table of docs/kinematics.md) ---------------
def test_erratum_3144_single_argument_arctan_fails_at_home():
    """(3.143)-(3.144) write the elbow angle as tan^-1(sqrt(1-K^2)/K); for K < 0 (elbow
    angle > 90 deg, as at the prototype's home) that lands in the wrong quadrant."""
    fb = FiveBar(**PROTO)
    l1, l4, l5 = 0.024, 0.230, 0.170
    x, y, z = 0.0, 0.0, 0.179
    d1 = np.sqrt((x + l1) ** 2 + y**2 + z**2)
    K1 = (d1**2 - l4**2 - l5**2) / (2 * l4 * l5)
    assert K1 < 0
    a_thesis = np.arctan(np.sqrt(1 - K1**2) / K1)
    a_ours = np.arctan2(np.sqrt(1 - K1**2), K1)
    q2_thesis = np.arctan2(np.hypot(y, z), x + l1) + np.arctan2(
        l4 * np.sin(a_thesis), l5 + l4 * np.cos(a_thesis))
    q2_fixed = np.arctan2(np.hypot(y, z), x + l1) + np.arctan2(
        l4 * np.sin(a_ours), l5 + l4 * np.cos(a_ours))
    q = fb.inverse([x, y, z])
    assert np.isclose(q2_fixed, q[1], atol=1e-12)
    assert abs(q2_thesis - q[1]) > 0.1
    bad = fb.forward([q[0], q2_thesis, q[2]])
    assert np.all(np.isnan(bad)) or np.abs(bad - [x, y, z]).max() > 1e-2


def test_erratum_3145_sign_folds_negative_z():
    fb = FiveBar(**PROTO)
    p = np.array([0.01, 0.1, -0.2])
    q = fb.inverse(p)
    q1_thesis = np.arctan2(p[2], p[1]) * np.sign(p[2])  # (3.24)/(3.145) with atan2
    np.testing.assert_allclose(fb.forward(q), p, atol=1e-12)
    assert np.abs(fb.forward([q1_thesis, q[1], q[2]]) - p).max() > 0.1


def test_check_3160_3163_theta3_rate_is_correct():
    """V1, V2 of (3.160)-(3.163) give theta3dot = alpha3dot - q3dot; they agree with ours."""
    fb = FiveBar(**PROTO)
    l1, l2, l5 = 0.024, 0.170, 0.170
    for q2, q3 in [(2.6, 0.4), (2.2, 0.9), (2.9, 0.2)]:
        p = fb.forward([np.pi / 2, q2, q3])
        O3 = np.array([p[0], p[2], 0.0])
        O2 = np.array([l1 + l2 * np.cos(q3), l2 * np.sin(q3), 0.0])
        O4 = np.array([-l1 + l5 * np.cos(q2), l5 * np.sin(q2), 0.0])  # (3.156) with l5
        O5 = np.array([-l1, 0.0, 0.0])
        k, j = np.array([0, 0, 1.0]), np.array([0, 1.0, 0])
        den = k @ np.cross(O4 - O2, O4 - O3)
        V1 = k @ np.cross(O4 - O3, O5 - O4) / den
        V2 = 2 * l1 * (j @ (O4 - O3)) / den - V1
        h = 1e-7

        def th3(a, b):
            return fb.distal_frame([np.pi / 2, a, b])

        def angle(R):
            return np.arctan2(R[2, 0], R[0, 0])

        dq2 = (angle(th3(q2 + h, q3)) - angle(th3(q2 - h, q3))) / (2 * h)
        dq3 = (angle(th3(q2, q3 + h)) - angle(th3(q2, q3 - h))) / (2 * h) - 1.0
        np.testing.assert_allclose([V1, V2], [dq2, dq3], rtol=1e-6)


def test_erratum_330_inverse_of_T_has_f1_f2_swapped():
    f1, f2 = 0.7, -0.3
    T = np.array([[1, 0, 0], [0, 0, 1], [0, f1, f2]])
    printed = np.array([[1, 0, 0], [0, -f1 / f2, 1 / f2], [0, 1, 0]])  # (3.30)
    ours = np.array([[1, 0, 0], [0, -f2 / f1, 1 / f1], [0, 1, 0]])  # as (3.151) has it
    np.testing.assert_allclose(np.linalg.inv(T), ours, atol=1e-15)
    assert np.abs(printed @ T - np.eye(3)).max() > 0.1


def test_erratum_3156_elbow_uses_l5():
    """(3.156) prints O4 = O5 + [l5 cos q2, l2 sin q2]: only right when l2 = l5."""
    fb = FiveBar(0.015, 0.075, 0.090, 0.090, 0.060)  # l2 != l5
    q = np.array([np.pi / 2, 2.0, 0.8])
    _, o4 = fb.elbows(q)
    printed = np.array([-0.015 + 0.060 * np.cos(2.0), 0.0, 0.075 * np.sin(2.0)])
    assert np.isclose(np.linalg.norm(o4 - [-0.015, 0, 0]), 0.060)
    assert not np.isclose(np.linalg.norm(printed - [-0.015, 0, 0]), 0.060)


def test_check_3133_3137_theta3_in_working_mode():
    """The printed half-angle construction of theta3 holds in the device's working mode."""
    fb = FiveBar(**PROTO)
    l1, l2, l3, l4, l5 = 0.024, 0.170, 0.230, 0.230, 0.170
    p = sample_points(fb, 50, np.random.default_rng(3))
    for q in fb.inverse(p):
        q2, q3 = q[1], q[2]
        R = fb.distal_frame(q)
        th3 = np.arctan2(R[:, 0] @ np.cross(R[:, 2], [1.0, 0, 0]), R[0, 0]) - q3
        O12 = l2 * np.array([np.cos(q3), np.sin(q3)])  # (3.134)
        O42 = O12 + np.array([2 * l1 - l5 * np.cos(q2), -l5 * np.sin(q2)])  # (3.135)
        u42, u12 = O42 / np.linalg.norm(O42), O12 / np.linalg.norm(O12)
        g3 = 2 * np.arctan(np.linalg.norm(u42 - u12) / np.linalg.norm(u42 + u12)) * np.sign(
            q3 - np.arctan(O42[1] / O42[0]))  # (3.136)
        n = np.linalg.norm(O42)
        g4 = np.pi - 2 * np.arctan(np.sqrt(((n + l3) ** 2 - l4**2) / (l4**2 - (n - l3) ** 2)))
        assert np.isclose(np.angle(np.exp(1j * (np.pi - g3 - g4 - th3))), 0.0, atol=1e-9)


def test_check_3129_3132_dh_chain_matches_closed_form():
    """Table 3.3 (theta2 + pi/2) multiplied out equals (3.132) and our end point."""
    l1, l2, l3 = 0.024, 0.170, 0.230

    def dh(a, alpha, d, theta):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st],
                         [0, sa, ca, d], [0, 0, 0, 1]])

    fb = FiveBar(**PROTO)
    q = np.array([1.3, 2.5, 0.45])
    R = fb.distal_frame(q)
    o2, _ = fb.elbows(q)
    t1, t2 = q[0], q[2]
    t3 = np.arctan2(R[:, 0] @ np.cross(R[:, 2], [1.0, 0, 0]), R[0, 0]) - t2
    Tb0 = np.array([[0, 0, 1, l1], [-1, 0, 0, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]])  # (3.127)
    T = Tb0 @ dh(0, np.pi / 2, 0, t1) @ dh(l2, 0, 0, t2 + np.pi / 2) @ dh(l3, 0, 0, t3)
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    c23, s23 = np.cos(t2 + t3), np.sin(t2 + t3)
    closed = np.array([l3 * c23 + l2 * c2 + l1, l3 * c1 * s23 + l2 * c1 * s2,
                       l3 * s1 * s23 + l2 * s1 * s2])  # (3.132)
    np.testing.assert_allclose(T[:3, 3], closed, atol=1e-15)
    np.testing.assert_allclose(T[:3, 3], fb.forward(q), atol=1e-15)
    np.testing.assert_allclose(T[:3, :3], R, atol=1e-15)
    np.testing.assert_allclose(Tb0 @ dh(0, np.pi / 2, 0, t1) @ dh(l2, 0, 0, t2 + np.pi / 2)
                               @ [0, 0, 0, 1], np.append(o2, 1.0), atol=1e-15)


# -- the kernels: parity with the pre-kernel code (tests/golden/record_master.py) ---------------
@pytest.fixture(scope="module")
def golden():
    """(the recording script as a module, the recorded arrays)."""
    path = Path(__file__).parent / "golden" / "record_master.py"
    spec = importlib.util.spec_from_file_location("record_master", path)
    rec = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(rec)
    with np.load(rec.OUT) as z:
        return rec, {k: z[k] for k in z.files}


GOLDEN_LINKAGES = ("general", "general_am-1_wm-1+1", "modified", "asymmetric", "parallel",
                   "small", "extended", "extended_wm-1")


@pytest.mark.parametrize("name", GOLDEN_LINKAGES)
def test_kernels_reproduce_the_pre_kernel_code(golden, name):
    """forward, inverse, jacobian, inverse_jacobian, distal_frame and elbows equal the code of
    commit 563e1c4 to the last bit, one pose and batched (closed, far and degenerate
    inputs, every assembly/working mode); the SVD-based singularity distance (now a Jacobi
    SVD in the kernel) to 1e-15."""
    rec, ref = golden
    fb, p = rec.linkages()[name], f"fb.{name}."
    q, pts = rec.fivebar_inputs(ref, name)
    single = rec.fivebar_single(fb, q, pts)
    batch = rec.fivebar_batch(fb, q, pts)
    assert set(ref[p + "batch_equals_single"]) == set(single) - {"inv"}
    for key, v in single.items():
        assert np.array_equal(rec.digest(v), ref[p + "digest." + key]), key
        np.testing.assert_array_equal(v[:rec.SAMPLE], ref[p + "sample." + key])
        np.testing.assert_array_equal(batch[key], v)  # the batch runs the one-pose kernel
    old = rec.batch_from(single["inv"], ref, p + "batch.inv")  # the old batched inverse
    np.testing.assert_array_equal(np.isnan(batch["inv"]), np.isnan(old))
    np.testing.assert_allclose(batch["inv"], old, rtol=0, atol=1e-15)
    d = fb.singularity_distance(q)
    np.testing.assert_array_equal(np.isnan(d), np.isnan(ref[p + "distance"]))
    np.testing.assert_allclose(d, ref[p + "distance"], rtol=0, atol=1e-15)
    assert fb.singularity_distance(q[7]) == d[7]


def test_kernel_hypot_is_pythons_math_hypot_bit_for_bit():
    """CPython computes math.hypot itself (not the C library's, which differs in the last bit
    for ~0.3 % of inputs); the inverse kinematics' kernel port must equal it."""
    import math

    from twin._jit import njit
    from twin.kinematics import _master_kernels as K

    @njit(cache=False)
    def many(x, y, out):
        for i in range(x.shape[0]):
            out[i] = K._hypot(x[i], y[i])

    rng = np.random.default_rng(15)
    x = np.concatenate([rng.normal(size=20000), rng.normal(size=5000) * 1e-9,
                        rng.normal(size=2000) * 1e300, rng.normal(size=2000) * 1e-310,
                        [0.0, -0.0, 3.0, np.inf, -np.inf, np.nan, 1e-320, 5e-324]])
    y = np.concatenate([rng.normal(size=20000) * rng.uniform(0, 2, 20000),
                        rng.normal(size=5000), rng.normal(size=2000) * 1e299,
                        rng.normal(size=2000) * 1e-311,
                        [0.0, 0.0, 4.0, np.nan, 1.0, np.inf, 2e-320, 0.0]])
    out = np.empty_like(x)
    many(x, y, out)
    ref = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)])
    np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize("name", list(linkages()))
def test_plane_coordinates_are_the_end_point_in_the_linkage_plane(name):
    """O3 = x i + rho u(q1): the plane coordinates rebuild forward's point at any waist."""
    fb = linkages()[name]
    q = fb.inverse(sample_points(fb, 200, np.random.default_rng(16)))
    q = q[np.all(np.isfinite(q), -1)]
    x, rho = fb.plane_coordinates(q)
    p = np.stack([x, rho * np.cos(q[:, 0]), rho * np.sin(q[:, 0])], -1)
    np.testing.assert_array_equal(p, fb.forward(q))
    assert fb.plane_coordinates(q[0]) == (x[0], rho[0])
    n = 2 * (len(q) // 2)  # any leading shape
    x2, rho2 = fb.plane_coordinates(q[:n].reshape(2, -1, 3))
    np.testing.assert_array_equal(x2.ravel(), x[:n])
    np.testing.assert_array_equal(rho2.ravel(), rho[:n])
