"""Scripted hand motions, as (T_B_hand, twist) of time.

Each script is callable for one time, ``script(t) -> (T (4, 4), twist (6,))`` or None (the
hand is off the stylus), and has ``batch(ts) -> (T (n, 4, 4), twist (n, 6), active (n,))``
for a block of times, which the loop uses once per block (``time_only`` scripts: once per 20
blocks; the attribute promises that ``batch`` is a function of each time alone, with no
state, defined for every t >= 0).  The segment motions of free
motion run as a compiled kernel (the loop evaluates them every 50 ms of simulated time);
tests/test_parity.py checks them, through the loop, against the golden logs of the Python
scripts they replaced.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from twin._jit import njit
from twin._types import ArrayLike, FloatArray
from twin.kinematics import HapticMaster
from twin.kinematics._mat3 import mat3_mul

from .params import ParamValue

#: One segment of a :class:`SegmentScript`: (axis 0-5, amplitude m or rad, omega rad/s).
Segment = tuple[float, float, float]
#: A block of a script: (T (n, 4, 4), twist (n, 6), active (n,) 1.0 or 0.0).
Block = tuple[FloatArray, FloatArray, FloatArray]


@njit
def segment_motion(home, segs, seg_time, two, ts, T, twist):
    """The hand pose T (n, 4, 4) and twist (n, 6) of :class:`SegmentScript` at times ts.

    ``segs`` (k, 3) = (axis, amp, omega) per segment; ``two`` = 2.0, passed in so that the
    compiler cannot turn ``pow(s, 2)`` into ``s * s`` (libm's pow, which Python's ``**``
    calls, differs from the product by an ulp for some s)."""
    H = np.ascontiguousarray(home[:3, :3])
    R = np.empty((3, 3))
    for r in range(ts.size):
        t = ts[r]
        T[r] = home
        twist[r] = 0.0
        k = int(t // seg_time)
        if k >= segs.shape[0]:
            continue
        axis, amp, om = int(segs[k, 0]), segs[k, 1], segs[k, 2]
        tau = t - k * seg_time
        w = math.pow(math.sin(math.pi * tau / seg_time), two)
        dw = math.pi / seg_time * math.sin(2 * math.pi * tau / seg_time)
        x = amp * math.sin(om * tau) * w
        v = amp * (om * math.cos(om * tau) * w + math.sin(om * tau) * dw)
        if axis < 3:
            T[r, axis, 3] += x
        else:  # rotation about axis - 3 by x, then the product with home
            i = axis - 3
            j, m = (i + 1) % 3, (i + 2) % 3
            c, s = math.cos(x), math.sin(x)
            R[:, :] = 0.0
            R[i, i] = 1.0
            R[j, j], R[j, m], R[m, j], R[m, m] = c, -s, s, c
            # written out (twin.kinematics._mat3): np.dot's BLAS call cost 0.2 us a time,
            # more than the rest.  The same bits as np.dot for the scenarios' home (its
            # rotation the identity; the goldens of tests/test_parity.py); for another
            # home, within an ulp of it (BLAS fuses multiply-adds, this does not)
            mat3_mul(R, H, T[r, :3, :3])
        twist[r, axis] = v


class SegmentScript:
    """One axis at a time: segment k moves axis ``segments[k] = (axis, amp, omega)`` (axis
    0-2 translation along x, y, z of {B}; 3-5 rotation about them) as
    ``amp sin(omega tau) sin^2(pi tau / seg_time)`` over ``seg_time`` s (smooth start and end;
    the peak rate is close to amp * omega).  After the last segment the hand rests at home.
    Both calls evaluate the compiled :func:`segment_motion`."""

    #: ``batch(ts)`` is a function of each time alone (no state, no input but t): the loop
    #: evaluates it many blocks ahead (twin.teleop.loop.AHEAD_BLOCKS)
    time_only = True

    def __init__(self, home: ArrayLike, segments: Iterable[Segment], seg_time: float) -> None:
        self.home = np.ascontiguousarray(home, dtype=float)
        self.segments = list(segments)
        self.seg_time = float(seg_time)
        self._segs = np.array(self.segments, dtype=float).reshape(-1, 3)

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray]:
        T, twist, _ = self.batch(np.array([float(t)]))
        return T[0], twist[0]

    def batch(self, ts: ArrayLike) -> Block:
        ts = np.ascontiguousarray(ts, dtype=float)
        n = len(ts)
        T, twist = np.empty((n, 4, 4)), np.empty((n, 6))
        segment_motion(self.home, self._segs, self.seg_time, 2.0, ts, T, twist)
        return T, twist, np.ones(n)


def segment_script(home: ArrayLike, segments: Iterable[Segment], seg_time: float) -> SegmentScript:
    return SegmentScript(home, segments, seg_time)


def free_motion_script(p: dict[str, ParamValue], home: ArrayLike | None = None) -> SegmentScript:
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

    time_only = True  # batch(ts): a function of each time alone (module docstring)

    def __init__(self, T_hold: ArrayLike, release_at: float) -> None:
        self.T = np.asarray(T_hold, float)
        self.release_at = float(release_at)

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray] | None:
        return (self.T, np.zeros(6)) if t < self.release_at else None

    def batch(self, ts: ArrayLike) -> Block:
        ts = np.asarray(ts, float)
        n = len(ts)
        return (np.broadcast_to(self.T, (n, 4, 4)).copy(), np.zeros((n, 6)),
                (ts < self.release_at).astype(float))


def hold_then_release(T_hold: ArrayLike, release_at: float) -> HoldThenRelease:
    return HoldThenRelease(T_hold, release_at)


def hold_still(T: ArrayLike) -> HoldThenRelease:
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

    time_only = True  # batch(ts): a function of each time alone (module docstring)

    def __init__(self, home: ArrayLike, depth: float, approach: float, hold: float) -> None:
        self.home = np.asarray(home, float)
        self.depth, self.approach, self.hold = float(depth), float(approach), float(hold)

    def _profile(self, t: float) -> tuple[float, float]:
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

    def __call__(self, t: float) -> tuple[FloatArray, FloatArray]:
        T = self.home.copy()
        twist = np.zeros(6)
        s, ds = self._profile(t)
        T[1, 3] -= self.depth * s
        twist[1] = -self.depth * ds
        return T, twist

    def batch(self, ts: ArrayLike) -> Block:
        # the profile is piecewise: a Python loop over the times, cheap next to the block
        n = len(ts)
        T = np.broadcast_to(self.home, (n, 4, 4)).copy()
        twist = np.zeros((n, 6))
        for i, t in enumerate(np.asarray(ts, float).tolist()):
            s, ds = self._profile(t)
            T[i, 1, 3] -= self.depth * s
            twist[i, 1] = -self.depth * ds
        return T, twist, np.ones(n)


def down_and_press(home: ArrayLike, depth: float, approach: float, hold: float) -> DownAndPress:
    return DownAndPress(home, depth, approach, hold)
