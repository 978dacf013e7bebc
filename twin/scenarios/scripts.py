"""Scripted hand motions, as (T_B_hand, twist) of time.

Each script is callable for one time, ``script(t) -> (T (4, 4), twist (6,))`` or None (the
hand is off the stylus), and has ``batch(ts) -> (T (n, 4, 4), twist (n, 6), active (n,))``
for a block of times, which the compiled loop uses once per block.  Both evaluate the same
expressions (numpy's elementwise sin/cos are the C library's here, as ``math``'s are), and
tests/test_scenarios_scripts.py checks that they agree bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from twin.kinematics import HapticMaster


def _axis_rotation(i: int, a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    j, k = (i + 1) % 3, (i + 2) % 3
    R = np.eye(3)
    R[j, j], R[j, k], R[k, j], R[k, k] = c, -s, s, c
    return R


class SegmentScript:
    """One axis at a time: segment k moves axis ``segments[k] = (axis, amp, omega)`` (axis
    0-2 translation along x, y, z of {B}; 3-5 rotation about them) as
    ``amp sin(omega tau) sin^2(pi tau / seg_time)`` over ``seg_time`` s (smooth start and end;
    the peak rate is close to amp * omega).  After the last segment the hand rests at home."""

    def __init__(self, home: np.ndarray, segments, seg_time: float):
        self.home = np.asarray(home, float)
        self.segments = list(segments)
        self.seg_time = float(seg_time)

    def __call__(self, t):
        k = int(t // self.seg_time)
        T = self.home.copy()
        twist = np.zeros(6)
        if k >= len(self.segments):
            return T, twist
        axis, amp, om = self.segments[k]
        st = self.seg_time
        tau = t - k * st
        w = math.sin(math.pi * tau / st) ** 2
        dw = math.pi / st * math.sin(2 * math.pi * tau / st)
        x = amp * math.sin(om * tau) * w
        v = amp * (om * math.cos(om * tau) * w + math.sin(om * tau) * dw)
        if axis < 3:
            T[axis, 3] += x
        else:
            T[:3, :3] = _axis_rotation(axis - 3, x) @ self.home[:3, :3]
        twist[axis] = v
        return T, twist

    def batch(self, ts: np.ndarray):
        ts = np.asarray(ts, float)
        n, st = len(ts), self.seg_time
        T = np.broadcast_to(self.home, (n, 4, 4)).copy()
        twist = np.zeros((n, 6))
        seg = (ts // st).astype(np.int64)
        for k in range(max(int(seg[0]), 0), min(int(seg[-1]) + 1, len(self.segments))):
            axis, amp, om = self.segments[k]
            sel = np.nonzero(seg == k)[0]
            if not sel.size:
                continue
            tau = ts[sel] - k * st
            # Python's float ** 2 is libm's pow, which can differ from x * x by an ulp
            w = np.array([x ** 2 for x in np.sin(math.pi * tau / st).tolist()])
            dw = math.pi / st * np.sin(2 * math.pi * tau / st)
            x = amp * np.sin(om * tau) * w
            v = amp * (om * np.cos(om * tau) * w + np.sin(om * tau) * dw)
            if axis < 3:
                T[sel, axis, 3] += x
            else:  # _axis_rotation of every x, then the same product with home
                i = axis - 3
                j, m = (i + 1) % 3, (i + 2) % 3
                c, s = np.cos(x), np.sin(x)
                R = np.broadcast_to(np.eye(3), (len(sel), 3, 3)).copy()
                R[:, j, j], R[:, j, m], R[:, m, j], R[:, m, m] = c, -s, s, c
                T[sel, :3, :3] = R @ self.home[:3, :3]
            twist[sel, axis] = v
        return T, twist, np.ones(n)


def segment_script(home: np.ndarray, segments, seg_time: float) -> SegmentScript:
    return SegmentScript(home, segments, seg_time)


def free_motion_script(p: dict, home=None) -> SegmentScript:
    home = HapticMaster().home_pose if home is None else home
    rot = math.radians(p["amp_rot_deg"])
    rate = math.radians(p["peak_rate_deg"])
    segs = [(0, p["amp_x"], p["peak_speed"] / p["amp_x"]),
            (1, p["amp_y"], p["peak_speed"] / p["amp_y"]),
            (2, p["amp_z"], p["peak_speed"] / p["amp_z"]),
            (5, rot, rate / rot),   # roll about z (Fig. 6.7)
            (4, rot, rate / rot),   # pitch about y (Fig. 6.6)
            (3, rot, rate / rot)]   # yaw about x (Fig. 6.5)
    return segment_script(home, segs, p["duration"] / len(segs))


class HoldThenRelease:
    """The hand holds the stylus at ``T_hold`` until ``release_at``, then lets go."""

    def __init__(self, T_hold: np.ndarray, release_at: float):
        self.T = np.asarray(T_hold, float)
        self.release_at = float(release_at)

    def __call__(self, t):
        return (self.T, np.zeros(6)) if t < self.release_at else None

    def batch(self, ts):
        ts = np.asarray(ts, float)
        n = len(ts)
        return (np.broadcast_to(self.T, (n, 4, 4)).copy(), np.zeros((n, 6)),
                (ts < self.release_at).astype(float))


def hold_then_release(T_hold: np.ndarray, release_at: float) -> HoldThenRelease:
    return HoldThenRelease(T_hold, release_at)


def hold_still(T: np.ndarray) -> HoldThenRelease:
    """The hand holds the stylus at ``T``."""
    return HoldThenRelease(T, math.inf)


def push_profile(t: float, start: float, ramp: float, hold: float, peak: float) -> float:
    """A smooth (cosine) ramp to ``peak``, a hold, and a ramp back, starting at ``start``."""
    u = t - start
    if u <= 0 or u >= 2 * ramp + hold:
        return 0.0
    if u < ramp:
        return peak * 0.5 * (1 - math.cos(math.pi * u / ramp))
    if u < ramp + hold:
        return peak
    return peak * 0.5 * (1 + math.cos(math.pi * (u - ramp - hold) / ramp))


class DownAndPress:
    """Move the stylus straight down by ``depth`` (m, along -j of {B}) with a smooth
    (cosine) profile over ``approach`` s, hold for ``hold`` s, then come back up."""

    def __init__(self, home: np.ndarray, depth: float, approach: float, hold: float):
        self.home = np.asarray(home, float)
        self.depth, self.approach, self.hold = float(depth), float(approach), float(hold)

    def _profile(self, t):
        a, h = self.approach, self.hold
        if t < a:
            return (0.5 * (1 - math.cos(math.pi * t / a)),
                    0.5 * math.pi / a * math.sin(math.pi * t / a))
        if t < a + h:
            return 1.0, 0.0
        if t < 2 * a + h:
            u = t - a - h
            return (0.5 * (1 + math.cos(math.pi * u / a)),
                    -0.5 * math.pi / a * math.sin(math.pi * u / a))
        return 0.0, 0.0

    def __call__(self, t):
        T = self.home.copy()
        twist = np.zeros(6)
        s, ds = self._profile(t)
        T[1, 3] -= self.depth * s
        twist[1] = -self.depth * ds
        return T, twist

    def batch(self, ts):
        # the profile is piecewise; a block spans at most one switch, so floats are cheap
        n = len(ts)
        T = np.broadcast_to(self.home, (n, 4, 4)).copy()
        twist = np.zeros((n, 6))
        for i, t in enumerate(np.asarray(ts, float).tolist()):
            s, ds = self._profile(t)
            T[i, 1, 3] -= self.depth * s
            twist[i, 1] = -self.depth * ds
        return T, twist, np.ones(n)


def down_and_press(home: np.ndarray, depth: float, approach: float, hold: float):
    return DownAndPress(home, depth, approach, hold)
