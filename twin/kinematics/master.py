"""The 6-DOF haptic master of Chapter 3: two five-bars joined by a stylus, seven motors.

Frame {B} (3.164)-(3.165): ``i`` (x) horizontal along the shoulder-motor line and the waist
axes, ``j`` (y) vertical up, ``k`` (z) horizontal towards the operator.  The top five-bar's base
{b'} sits at ``+l6 j``, the bottom one's {b} at ``-l6 j``, both with the axes of {B}.

Motor order A1..A7 (§6.2, Figure 6.14): [top waist, top shoulder 1, top shoulder 2,
bottom waist, bottom shoulder 1, bottom shoulder 2, roll].  Shoulder 1 is the five-bar's
``q2`` (shoulder at -l1), shoulder 2 its ``q3`` (shoulder at +l1, carrying the l3 link with
the wrist).  A7 is the roll theta4 of the wrist.

The top tip carries a spherical wrist whose axes meet at the tip: theta4 (actuated, A7)
about z3 = the top plane normal, theta5 about z4, theta6 about z5, frames as (3.166)-(3.168);
the stylus is frame {6}.  The bottom tip joins the stylus by a ball joint.  The stylus
y-axis j6 runs from the bottom tip to the top tip (3.171); O6 is its midpoint, ``l7`` from
either tip.  Because theta5, theta6 are passive, the stylus frame follows from the tips and
theta4 alone: z6 = z5 = unit(j6 x z4) (on the |theta6| < 90 deg branch) and x6 = j6 x z6.

The equations are numba kernels (``twin.kinematics._master_kernels``, signatures in its
docstring), one source for a single pose, for batches and for the compiled 1 kHz loop, which
calls them with ``HapticMaster().kernel_geometry``.  This module validates inputs, picks the
per-pose or batched kernel and shapes the results.  One-pose results equal those of the
component-wise float code the kernels replaced (commit 563e1c4) bit for bit
(``tests/golden/master_reference.npz``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from . import _master_kernels as _k
from ._types import ArrayLike, FloatArray
from ._validate import as_batch, as_transform, choice
from .fivebar import _F64, ExtendedFiveBar, FiveBar, _c, _flat, _is_one

#: Half-extents (m) of the dexterous workspace box of Table 4.2 (X 160, Y 100, Z 100 mm),
#: centred on the home position of O6.
DEXTEROUS_HALF_EXTENTS = np.array([0.080, 0.050, 0.050])

#: Geometry of the three designs.  Config 3 is the prototype, Table 4.2.  The thesis gives no
#: dimensions for configurations 1 and 2: they reuse the prototype's arm lengths so the three
#: designs compare at one scale (estimates; the l5 crank of config 2 is chosen short, 60 mm).
#: ``home_reach`` is O6's distance along +k at home, chosen by ``home_reach_criterion``
#: (see docs/kinematics.md; tests/test_master.py checks it is the optimum).
_CONFIGS = {
    1: dict(fivebar=lambda: FiveBar.modified(0.170, 0.230, 0.230, 0.170), home_reach=0.176),
    2: dict(fivebar=lambda: ExtendedFiveBar(0.170, 0.230, 0.060), home_reach=0.248),
    3: dict(fivebar=lambda: FiveBar(0.024, 0.170, 0.230, 0.230, 0.170), home_reach=0.179),
}

_NOT_FINITE = "{}: contains NaN or infinite values"  # as _validate.as_batch words it


def min_norm_torques(J: ArrayLike, wrench: ArrayLike) -> FloatArray:
    """tau = J (J^T J)^-1 wrench (..., m): the minimum-norm tau with J^T tau = wrench.

    ``J`` (..., m, n), ``wrench`` (n,) or broadcastable to J's batch (..., n).  Solved by
    Cholesky of J^T J (``_master_kernels.min_norm_solve``); NaN where J^T J is singular or
    not positive definite (or J is not finite) instead of an exception.
    """
    J = np.asarray(J, dtype=np.float64)
    wrench = np.asarray(wrench, dtype=np.float64)
    n = J.shape[-1]
    if J.ndim == 2 and wrench.ndim == 1:  # one pose, one wrench: the 1 kHz loop's case
        tau = np.empty(J.shape[0])
        _k.min_norm_solve(_c(J), _c(np.broadcast_to(wrench, (n,))), tau, np.empty((n + 1, n)))
        return tau
    lead, Jf = _flat(J, J.shape[-2:])
    W = _c(np.broadcast_to(wrench, lead + (n,)).reshape(-1, n))
    tau = np.empty((Jf.shape[0], J.shape[-2]))
    _k.min_norm_solve_batch(Jf, W, tau)
    return tau.reshape(lead + (J.shape[-2],))


class HapticMaster:
    """Analytic kinematics of the master, configuration 1, 2 or 3 (default: the prototype).

    Args:
        config: 1 (§3.2, modified five-bars), 2 (§3.6, extended-l3), 3 (§3.9, general; built).
        l6: half the vertical distance between the two five-bar bases (m).  80 mm, equal to
            ``l7`` so that the stylus is vertical with both tips level with their bases.
        l7: half the stylus length between the tip joints (m); Table 4.2 "End-effector arm
            160 mm".  (The thesis reuses the symbol l6 for it in (3.58) and (3.168).)
        home_reach: override the home distance of O6 along +k (m).

    The equations are the numba kernels of ``twin.kinematics._master_kernels`` (also
    ``HapticMaster.kernels``); compiled code calls them with ``kernel_geometry``.  Methods
    take one motor vector (7,) / one pose (4, 4), which runs the per-pose kernel, or any
    batch (..., 7) / (..., 4, 4), which runs its batched twin (the same per-pose code in a
    compiled loop).
    """

    #: The kernel module (per-pose and batched kernels; signatures in its docstring).
    kernels = _k

    def __init__(self, config: int = 3, *, l6: float = 0.080, l7: float = 0.080,
                 home_reach: float | None = None) -> None:
        choice("config", config, tuple(_CONFIGS))
        spec = _CONFIGS[config]
        self.config = config
        self.fivebar = spec["fivebar"]()
        for name, v in (("l6", l6), ("l7", l7)):
            if not np.isfinite(v) or v <= 0:
                raise ValueError(f"{name}: must be a positive length in m, got {v!r}")
        g = self.fivebar.kernel_geometry
        g[_k.L6], g[_k.L7] = float(l6), float(l7)
        self._geom = g
        self.home_reach = float(spec["home_reach"] if home_reach is None else home_reach)
        self.base_top = np.array([0.0, self.l6, 0.0])
        self.base_bottom = np.array([0.0, -self.l6, 0.0])
        self.home_pose = np.eye(4)
        self.home_pose[2, 3] = self.home_reach
        home = self.inverse(self.home_pose)
        if not np.all(np.isfinite(home)):
            raise ValueError(f"home_reach: {self.home_reach} m is not reachable by config {config}")
        self.home = home

    # geometry is read-only: the kernels' array is built once, at construction
    @property
    def l6(self) -> float:
        """half the distance between the five-bar bases (m)"""
        return float(self._geom[_k.L6])

    @property
    def l7(self) -> float:
        """half the stylus length between the tip joints (m)"""
        return float(self._geom[_k.L7])

    @property
    def kernel_geometry(self) -> FloatArray:
        """The geometry array (float64, ``_master_kernels.GEOMETRY_SIZE``) that the kernels
        take as their first argument: five-bar type, l1..l5, modes, l6, l7 (a copy)."""
        return self._geom.copy()

    def __repr__(self) -> str:
        return f"HapticMaster(config={self.config}, fivebar={self.fivebar!r})"

    def _batch(self, q: FloatArray) -> tuple[tuple[int, ...], FloatArray]:
        """(leading shape, C-contiguous (N, 7)) of a validated batch of motor angles."""
        return _flat(q, (7,))

    # -- forward ------------------------------------------------------------------------------
    def tips(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Top and bottom five-bar tips in {B}, each (..., 3), from the six five-bar motors."""
        if not _is_one(q, 7):
            q = as_batch("q", q, (7,))
            if q.ndim > 1:
                lead, Q = self._batch(q)
                top, bot = np.empty((Q.shape[0], 3)), np.empty((Q.shape[0], 3))
                _k.master_tips_batch(self._geom, Q, top, bot, np.empty(Q.shape[0]))
                return top.reshape(lead + (3,)), bot.reshape(lead + (3,))
            q = _c(q)
        top, bot = np.empty(3), np.empty(3)
        if not _k.api_master_tips(self._geom, q, top, bot)[0]:
            raise ValueError(_NOT_FINITE.format("q"))
        return top, bot

    def closure_residual(self, q: ArrayLike) -> FloatArray:
        """Tip distance minus the stylus length 2*l7 (m), (...,).  Zero for a closed reading."""
        if not _is_one(q, 7):
            q = as_batch("q", q, (7,))
            if q.ndim > 1:
                lead, Q = self._batch(q)
                n = Q.shape[0]
                res = np.empty(n)
                _k.master_tips_batch(self._geom, Q, np.empty((n, 3)), np.empty((n, 3)), res)
                return res.reshape(lead)
            q = _c(q)
        ok, res = _k.api_master_tips(self._geom, q, np.empty(3), np.empty(3))
        if not ok:
            raise ValueError(_NOT_FINITE.format("q"))
        return np.asarray(res)

    def forward(self, q: ArrayLike, *, return_residual: bool = False
                ) -> FloatArray | tuple[FloatArray, FloatArray]:
        """Stylus frame {6} in {B} (..., 4, 4) from motor angles A1..A7 (..., 7) (rad).

        Readings that do not close (|tips| != 2 l7) are fitted in least squares: the segment of
        length 2 l7 nearest both measured tips has its midpoint at the tips' midpoint and its
        axis along their difference, so O6 = (top + bottom)/2 and j6 = unit(top - bottom).
        The roll then follows from theta4 = A7 on the measured top distal link.

        Args:
            q: motor angles A1..A7 (rad).
            return_residual: also return ``closure_residual(q)`` (m).

        Returns:
            ``T_B_6`` (..., 4, 4), NaN where a five-bar cannot close; with ``return_residual``
            the pair ``(T_B_6, residual)``.
        """
        if not _is_one(q, 7):
            q = as_batch("q", q, (7,))
            if q.ndim > 1:
                lead, Q = self._batch(q)
                T, res = np.empty((Q.shape[0], 4, 4)), np.empty(Q.shape[0])
                _k.master_forward_batch(self._geom, Q, T, res)
                T = T.reshape(lead + (4, 4))
                return (T, res.reshape(lead)) if return_residual else T
            q = _c(q)
        T = np.empty((4, 4))
        ok, res = _k.api_master_forward(self._geom, q, T)
        if not ok:
            raise ValueError(_NOT_FINITE.format("q"))
        return (T, np.asarray(res)) if return_residual else T

    def wrist_angles(self, q: ArrayLike) -> FloatArray:
        """Wrist joint angles [theta4, theta5, theta6] (..., 3) (rad) of a reading.

        theta5 turns x4 into z5 about z4, theta6 turns y5 into j6 about z5: (3.173)-(3.174)
        written with atan2 instead of 2 tan^-1(|a-b|/|a+b|) sgn(.).
        """
        if not _is_one(q, 7):
            q = as_batch("q", q, (7,))
            if q.ndim > 1:
                lead, Q = self._batch(q)
                out = np.empty((Q.shape[0], 3))
                _k.master_wrist_angles_batch(self._geom, Q, out)
                return out.reshape(lead + (3,))
            q = _c(q)
        out = np.empty(3)
        if not _k.api_master_wrist_angles(self._geom, q, out):
            raise ValueError(_NOT_FINITE.format("q"))
        return out

    # -- inverse ------------------------------------------------------------------------------
    def inverse(self, T: ArrayLike) -> FloatArray:
        """Motor angles A1..A7 (..., 7) for stylus poses ``T_B_6`` (..., 4, 4).

        Tips at O6 +- l7 j6 ((3.175)-(3.176), with the wrist at the top tip), each five-bar by
        its inverse, then z4 = unit(z3 x z6) (3.177) and theta4 from y3 to z4 about z3
        ((3.178) with atan2), on the |theta6| < 90 deg branch of the wrist.  NaN rows where a
        tip is out of reach or z3 is parallel to z6 (wrist singularity).
        """
        # The kernels' fast input check accepts only finite poses with an exact last row and
        # a rotation well inside the tolerance; anything else is validated exactly here.
        if type(T) is np.ndarray and T.dtype is _F64 and T.flags.carray:
            if T.shape == (4, 4):
                q = np.empty(7)
                if _k.api_master_inverse(self._geom, T, q):
                    return q
            elif T.ndim > 2 and T.shape[-2:] == (4, 4):
                lead, Tf = _flat(T, (4, 4))
                q = np.empty((Tf.shape[0], 7))
                if _k.api_master_inverse_batch(self._geom, Tf, q):
                    return q.reshape(lead + (7,))
        T = as_transform("T", T)
        if T.ndim == 2:
            q = np.empty(7)
            _k.master_inverse(self._geom, _c(T), q)
            return q
        lead, Tf = _flat(T, (4, 4))
        q = np.empty((Tf.shape[0], 7))
        _k.master_inverse_batch(self._geom, Tf, q)
        return q.reshape(lead + (7,))

    # -- differential -------------------------------------------------------------------------
    def jacobian(self, q: ArrayLike) -> FloatArray:
        """``qdot = J [v; w]`` (..., 7, 6): v, w of O6 / the stylus in {B}.

        Tip velocities (3.71)-(3.72) with the wrist at the top: top = v - l7 S(j6) w,
        bottom = v + l7 S(j6) w, each through its five-bar Jacobian (3.73)-(3.76).  The roll
        row solves w - w3 = [z3 z4 z5][th4dot th5dot th6dot] for th4dot (3.79)-(3.84):
        th4dot = r . (w - w3) with r = (z4 x z5) / (z3 . (z4 x z5)), where
        w3 = q1dot i + alpha3dot z3 is the rate of the top l3 link (T5 of (3.79)).
        """
        if not _is_one(q, 7):
            q = as_batch("q", q, (7,))
            if q.ndim > 1:
                lead, Q = self._batch(q)
                J = np.empty((Q.shape[0], 7, 6))
                _k.master_jacobian_batch(self._geom, Q, J)
                return J.reshape(lead + (7, 6))
            q = _c(q)
        J = np.empty((7, 6))
        if not _k.api_master_jacobian(self._geom, q, J):
            raise ValueError(_NOT_FINITE.format("q"))
        return J

    def joint_torques(self, q: ArrayLike, wrench: ArrayLike) -> FloatArray:
        """Motor torques (..., 7) (N m) rendering ``wrench = [f; m]`` at O6 in {B} (N, N m).

        The minimum-norm solution of J^T tau = wrench, tau = J (J^T J)^-1 wrench: the right
        pseudo-inverse of J^T of Appendix A.1, by Cholesky of J^T J in the kernel (A.1's claim
        that a 6x6 inverse needs Strassen's method is wrong; see ``block_inverse``).  NaN
        where J^T J is singular (not positive definite).  One pose with many wrenches
        (..., 6) uses one Jacobian; a batch of poses takes one wrench or one per pose.
        """
        if _is_one(q, 7) and _is_one(wrench, 6):
            tau = np.empty(7)
            status = _k.api_master_joint_torques(self._geom, q, wrench, tau)
            if status:
                raise ValueError(_NOT_FINITE.format("wrench" if status == 1 else "q"))
            return tau
        w = as_batch("wrench", wrench, (6,))
        q = as_batch("q", q, (7,))
        if q.ndim == 1:
            q = _c(q)
            if w.ndim == 1:
                tau = np.empty(7)
                _k.master_joint_torques(self._geom, q, _c(w), tau)
                return tau
            lead, W = _flat(w, (6,))  # one pose, many wrenches
            tau = np.empty((W.shape[0], 7))
            _k.master_joint_torques_many(self._geom, q, W, tau)
            return tau.reshape(lead + (7,))
        lead, Q = self._batch(q)
        W = _c(np.broadcast_to(w, lead + (6,)).reshape(-1, 6))
        tau = np.empty((Q.shape[0], 7))
        _k.master_joint_torques_batch(self._geom, Q, W, tau)
        return tau.reshape(lead + (7,))

    def _distance(self, q: ArrayLike, single: Callable[..., float],
                  batch: Callable[..., None]) -> float | FloatArray:
        q = as_batch("q", q, (7,))
        if q.ndim == 1:
            return single(self._geom, _c(q))
        lead, Q = self._batch(q)
        out = np.empty(Q.shape[0])
        batch(self._geom, Q, out)
        return out.reshape(lead)

    def fivebar_distance(self, q: ArrayLike) -> np.float64 | FloatArray:
        """Smaller of the two five-bars' reciprocal condition numbers (..., ), in [0, 1]."""
        d = self._distance(q, _k.master_fivebar_distance, _k.master_fivebar_distance_batch)
        return np.float64(d) if np.ndim(d) == 0 else d

    def wrist_distance(self, q: ArrayLike) -> FloatArray:
        """Smaller of the wrist margins |sin angle(j6, z4)| (theta6 at 90 deg) and
        |sin angle(z3, z6)| (the roll axis along z6, where theta4 is undefined) (..., )."""
        return np.asarray(self._distance(q, _k.master_wrist_distance,
                                         _k.master_wrist_distance_batch))

    def singularity_distance(self, q: ArrayLike) -> np.float64 | FloatArray:
        """min(fivebar_distance, wrist_distance) (..., ), in [0, 1]; 0 at any singularity."""
        d = self._distance(q, _k.master_singularity_distance,
                           _k.master_singularity_distance_batch)
        return np.float64(d) if np.ndim(d) == 0 else d

    # -- workspace ----------------------------------------------------------------------------
    def random_poses(self, n: int, rng: np.random.Generator,
                     tilt: float = np.radians(30.0)) -> FloatArray:
        """``n`` poses (n, 4, 4): positions uniform in the dexterous box around home,
        orientations within ``tilt`` (rad) of home about a uniformly random axis."""
        from .rotations import exp_so3

        T = np.zeros((n, 4, 4))
        axis = rng.normal(size=(n, 3))
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        T[:, :3, :3] = exp_so3(axis * rng.uniform(0, tilt, (n, 1)))
        T[:, :3, 3] = self.home_pose[:3, 3] + rng.uniform(-1, 1, (n, 3)) * DEXTEROUS_HALF_EXTENTS
        T[:, 3, 3] = 1.0
        return T

    def dexterous_box(self, n: int = 5, tilt: float = 0.0) -> FloatArray:
        """Poses (N, 4, 4) sampling the dexterous box (n per axis) around the home position,
        each at the home orientation and, if ``tilt`` > 0, tilted by +-tilt about x and z."""
        axes = [np.linspace(-h, h, n) for h in DEXTEROUS_HALF_EXTENTS]
        P = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        P[:, 2] += self.home_reach
        Rs = [np.eye(3)]
        if tilt > 0:
            for a in (tilt, -tilt):
                c, s = np.cos(a), np.sin(a)
                Rs.append(np.array([[1, 0, 0], [0, c, -s], [0, s, c]]))
                Rs.append(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))
        T = np.zeros((len(Rs), len(P), 4, 4))
        for k, R in enumerate(Rs):
            T[k, :, :3, :3] = R
        T[..., :3, 3] = P
        T[..., 3, 3] = 1.0
        return T.reshape(-1, 4, 4)


def pose_error(T_a: FloatArray, T_b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(position error m, orientation error rad) between transforms (..., 4, 4)."""
    from .rotations import log_so3

    dp = np.linalg.norm(T_a[..., :3, 3] - T_b[..., :3, 3], axis=-1)
    R = np.swapaxes(T_a[..., :3, :3], -1, -2) @ T_b[..., :3, :3]
    return dp, np.linalg.norm(log_so3(R), axis=-1)


def home_reach_criterion(master: HapticMaster, reach: float, tilt: float = np.radians(30.0),
                         n: int = 5) -> float:
    """Worst five-bar singularity distance over the dexterous box (tilted by +-tilt) with
    home at ``reach``; the home reach of each configuration maximises this (NaN counts as
    0).  The wrist margins depend on the orientation, hardly on the reach, so they are
    checked separately (``wrist_distance``)."""
    trial = copy.copy(master)  # the same device with only its home reach changed
    trial.home_reach = float(reach)
    q = trial.inverse(trial.dexterous_box(n=n, tilt=tilt))
    d = trial.fivebar_distance(np.where(np.isfinite(q), q, 0.0))
    d = np.where(np.all(np.isfinite(q), -1), d, 0.0)
    return float(np.min(d))
