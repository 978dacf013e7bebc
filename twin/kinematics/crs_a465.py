"""Forward/inverse kinematics and Jacobian of the CRS A465 slave arm (thesis Chapter 5).

Frames follow the standard Denavit-Hartenberg convention of thesis Table 5.1,
``A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``:

* {0} base frame: z0 is the joint-1 axis pointing up, origin on that axis a height
  ``d1`` below the shoulder (joint-2 axis); x0 is where the arm reaches at theta1 = 0.
* {4} = {5} origin: the wrist centre (joint 4, 5, 6 axes intersect there).
* {6}: the tool point, ``d6`` beyond the wrist centre along z6 (the tool axis).

Angles ``q`` are theta1..theta6 of Table 5.1 (rad, no offsets).  At q = 0 the upper arm
is horizontal along x0 and the forearm points straight down.  The robot's own joint zero
is different; see :data:`ROBOT_ZERO_OFFSET`.  Thesis errata (5.1), (5.2), (5.12)/(5.33)
and (5.36)/(5.46) are corrected here; docs/crs_a465_notes.md lists them with their tests.

The maths is in numba kernels, :mod:`twin.kinematics._crs_kernels`, which every method of
:class:`CrsA465` calls and which other compiled code (the 1 kHz loop) calls per pose,
re-exported here (all arrays float64, C-contiguous, outputs written in place)::

    crs_forward(geom, q, T)                      q (6,) -> T (4, 4)
    crs_jacobian(geom, q, J)                     q (6,) -> J (6, 6)
    crs_inverse(geom, T, Q) -> bool              T (4, 4) -> Q (8, 6), NaN rows; False if
                                                 out of reach (T is not validated)
    crs_select(Q, q_prev, limits, weights, out) -> bool
                                                 (8, 6), (6,) -> out (6,); False (NaN) if
                                                 no row is within limits
    crs_within_limits(q, limits) -> bool

with ``geom = arm.kernel_geometry`` ([d1, a2, d4, d6], m), ``limits = arm.kernel_limits``
((6, 2), rad, without ``LIMIT_TOL``) and ``weights = arm.kernel_weights`` for an instance
``arm``.  The batch kernels and the details are in the kernels' module docstring.
"""

from __future__ import annotations

import numpy as np

from twin.kinematics._crs_kernels import (
    LIMIT_TOL,
    _forward_checked,
    _inverse_batch_checked,
    _inverse_checked,
    _jacobian_checked,
    _select_checked,
    _transform_ok,
    _within_limits_checked,
    crs_forward,
    crs_forward_batch,
    crs_inverse,
    crs_inverse_batch,
    crs_jacobian,
    crs_jacobian_batch,
    crs_select,
    crs_select_batch,
    crs_within_limits,
    crs_within_limits_batch,
)
from twin.kinematics._types import ArrayLike, BoolArray, FloatArray
from twin.kinematics._validate import as_batch, as_transform

__all__ = [
    "CrsA465",
    "LIMIT_TOL",
    "crs_forward",
    "crs_inverse",
    "crs_jacobian",
    "crs_select",
    "crs_within_limits",
]

_F64 = np.dtype(np.float64)
_Q_INF = "Q: contains infinite values (only NaN rows are allowed)"


def _ready(x: object, shape: tuple[int, ...]) -> bool:
    """Whether ``x`` can go to a kernel as it is: an ndarray of exactly ``shape``, float64
    (native order), C-contiguous, aligned and writeable (``flags.carray``).  Anything else
    is converted first; this keeps one compiled signature per kernel (numba types
    read-only, unaligned or strided arrays separately)."""
    return type(x) is np.ndarray and x.dtype is _F64 and x.shape == shape and x.flags.carray


def _kernel_array(x: np.ndarray) -> FloatArray:
    """A validated float64 array as the kernels take it (a copy only if it must be)."""
    if x.dtype is _F64 and x.flags.carray:
        return x
    return np.array(x, dtype=np.float64, order="C")


def _one_transform(name: str, T: np.ndarray) -> None:
    """``as_transform`` for one 4x4 float64 kernel array, in a kernel.

    ``as_transform``'s numpy checks of one matrix (isfinite, allclose, R^T R, det) cost
    ~50-120 us; the same tests in floats (:func:`_crs_kernels._transform_ok`) well under
    1 us, including numba's dispatch.  Whatever they do not clearly accept goes through
    ``as_transform`` itself, so what is accepted and every error stay identical.
    """
    if not _transform_ok(T):
        as_transform(name, T)  # raises with the shared message (or accepts a borderline T)


class CrsA465:
    """CRS A465 kinematics, vectorised over leading batch dimensions.

    Every method validates its arguments and runs the compiled kernels of
    :mod:`twin.kinematics._crs_kernels`.  A call without a batch dimension (q (6,),
    T (4, 4), Q (8, 6) with q_prev (6,)) is one kernel call that also does the checks, for
    the 1 kHz control loop; a batch is one call of a kernel that loops over the same
    per-pose kernel, so both give the same bits.  Compiled code calls the per-pose kernels
    itself, with :attr:`kernel_geometry`, :attr:`kernel_limits` and :attr:`kernel_weights`.

    Joint limits are the public CRS A465 specification (+-175, +-90, +-110, +-180, +-105,
    +-180 deg) about the robot's own zero.  Assumption (not in the thesis): the robot zero
    is the arm fully upright, upper arm vertical, forearm collinear with it pointing up and
    the wrist straight, which in Table 5.1 angles is theta2 = theta3 = +90 deg.  Table-5.1
    angle = robot angle + ``ROBOT_ZERO_OFFSET``, with the same positive sense (the sense of
    the robot's encoders is not in public data).
    """

    d1 = 0.3302  # shoulder height, m (Table 5.1)
    a2 = 0.3048  # upper arm, m
    d4 = 0.3302  # forearm, elbow to wrist centre, m
    d6 = 0.250  # wrist centre to tool point, m

    ROBOT_ZERO_OFFSET = np.array([0.0, np.pi / 2, np.pi / 2, 0.0, 0.0, 0.0])
    ROBOT_LIMITS_DEG = np.array([175.0, 90.0, 110.0, 180.0, 105.0, 180.0])
    #: (6, 2) [low, high] in Table-5.1 angles (J3 spans -20..200 deg, i.e. across +-pi).
    joint_limits = np.deg2rad(ROBOT_LIMITS_DEG)[:, None] * [-1.0, 1.0] + ROBOT_ZERO_OFFSET[:, None]
    #: Effort weights for select() tie-breaks: an estimate, heavier proximal joints cost more
    #: (thesis §5.3 "minimal power consumption"); not identified from the real robot.
    EFFORT_WEIGHTS = np.array([4.0, 4.0, 2.0, 1.0, 1.0, 0.5])
    for _a in (ROBOT_ZERO_OFFSET, ROBOT_LIMITS_DEG, joint_limits, EFFORT_WEIGHTS):
        _a.flags.writeable = False  # shared class constants: an in-place edit would leak
    del _a

    # ------------------------------------------------------------------ kernel arrays
    _geom_cache = _select_cache = None  # (inputs, kernel arrays), set per instance

    def _geometry(self) -> FloatArray:
        """[d1, a2, d4, d6] as a float64 array, rebuilt when they change (as the code before
        the kernels, which read them at every call, an instance or the class may change
        them)."""
        key = (self.d1, self.a2, self.d4, self.d6)
        cache = self._geom_cache
        if cache is None or cache[0] != key:
            cache = self._geom_cache = (key, np.array(key, dtype=np.float64))
        return cache[1]

    def _select_arrays(self) -> tuple[FloatArray, FloatArray]:
        """(limits (6, 2), weights (6,)) as kernel arrays, rebuilt when ``joint_limits`` or
        ``EFFORT_WEIGHTS`` is not the array it was built from (an instance may replace
        them)."""
        jl, wt = self.joint_limits, self.EFFORT_WEIGHTS
        cache = self._select_cache
        if cache is None or cache[0] is not jl or cache[1] is not wt:
            limits = np.array(np.broadcast_to(jl, (6, 2)), dtype=np.float64, order="C")
            weights = np.array(np.broadcast_to(wt, (6,)), dtype=np.float64, order="C")
            cache = self._select_cache = (jl, wt, limits, weights)
        return cache[2], cache[3]

    @property
    def kernel_geometry(self) -> FloatArray:
        """(4,) float64 [d1, a2, d4, d6], m: the ``geom`` argument of the kernels (a copy)."""
        return self._geometry().copy()

    @property
    def kernel_limits(self) -> FloatArray:
        """(6, 2) float64 ``joint_limits`` (rad, Table-5.1 angles, without ``LIMIT_TOL``):
        the ``limits`` argument of ``crs_select``/``crs_within_limits`` (a copy)."""
        return self._select_arrays()[0].copy()

    @property
    def kernel_weights(self) -> FloatArray:
        """(6,) float64 ``EFFORT_WEIGHTS``: the ``weights`` argument of ``crs_select``
        (a copy)."""
        return self._select_arrays()[1].copy()

    # ------------------------------------------------------------------ conversions
    def to_robot_angles(self, q: ArrayLike) -> FloatArray:
        """Table-5.1 angles (..., 6) -> robot joint angles (..., 6), rad."""
        return as_batch("q", q, (6,)) - self.ROBOT_ZERO_OFFSET

    def from_robot_angles(self, q_robot: ArrayLike) -> FloatArray:
        """Robot joint angles (..., 6) -> Table-5.1 angles (..., 6), rad."""
        return as_batch("q_robot", q_robot, (6,)) + self.ROBOT_ZERO_OFFSET

    def within_limits(self, q: ArrayLike) -> np.bool_ | BoolArray:
        """True where every joint of ``q`` (..., 6, Table-5.1 angles, not wrapped) is within
        ``joint_limits`` +- ``LIMIT_TOL``: a numpy bool, or a bool array of shape (...)."""
        limits = self._select_arrays()[0]
        if _ready(q, (6,)):
            inside = _within_limits_checked(q, limits)
            if inside >= 0:
                return np.bool_(inside)
        q = _kernel_array(as_batch("q", q, (6,)))  # raises for a non-finite q
        if q.ndim == 1:
            return np.bool_(crs_within_limits(q, limits))
        ok = np.empty(q.shape[:-1], dtype=bool)
        crs_within_limits_batch(q.reshape(-1, 6), limits, ok.reshape(-1))
        return ok

    # ------------------------------------------------------------------ forward
    def forward(self, q: ArrayLike) -> FloatArray:
        """Pose of the tool frame {6} in {0}, eq. (5.7).

        Args:
            q: (..., 6) theta1..theta6 of Table 5.1, rad.

        Returns:
            (..., 4, 4) homogeneous transforms 0T6.
        """
        geom, T = self._geometry(), np.empty((4, 4))
        if _ready(q, (6,)) and _forward_checked(geom, q, T):  # the 1 kHz path: one call
            return T
        q = _kernel_array(as_batch("q", q, (6,)))  # raises for a non-finite q
        if q.ndim == 1:
            crs_forward(geom, q, T)
            return T
        T = np.empty(q.shape[:-1] + (4, 4))
        crs_forward_batch(geom, q.reshape(-1, 6), T.reshape(-1, 4, 4))
        return T

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """Geometric Jacobian of the tool point, column i = [z_{i-1} x (p - o_{i-1}); z_{i-1}].

        Args:
            q: (..., 6) Table-5.1 angles, rad.

        Returns:
            (..., 6, 6): rows [v; w] (linear velocity of the tool point, angular velocity of
            {6}, both in {0}) per unit joint rate; columns are joints 1..6.
        """
        geom, J = self._geometry(), np.empty((6, 6))
        if _ready(q, (6,)) and _jacobian_checked(geom, q, J):
            return J
        q = _kernel_array(as_batch("q", q, (6,)))
        if q.ndim == 1:
            crs_jacobian(geom, q, J)
            return J
        J = np.empty(q.shape[:-1] + (6, 6))
        crs_jacobian_batch(geom, q.reshape(-1, 6), J.reshape(-1, 6, 6))
        return J

    # ------------------------------------------------------------------ inverse
    def inverse(self, T: ArrayLike) -> FloatArray:
        """All eight inverse-kinematics solutions, thesis §5.3 (5.9)-(5.52), corrected.

        Args:
            T: (..., 4, 4) desired 0T6 (tool point), proper rotation, last row [0 0 0 1].

        Returns:
            (..., 8, 6) Table-5.1 angles in (-pi, pi]; row k is thesis solution k + 1
            (k = 4*arm + 2*elbow + wrist).  Rows are NaN where the wrist centre is out of
            reach (|D| > 1).  At a wrist singularity (sin theta5 = 0) theta4 = 0 and theta6
            carries the whole rotation about the tool axis, so every row reproduces T.
        """
        geom, Q = self._geometry(), np.empty((8, 6))
        if _ready(T, (4, 4)) and _inverse_checked(geom, T, Q):  # checks and solves, one call
            return Q
        T = _kernel_array(as_batch("T", T, (4, 4)))  # shape and finiteness, as as_transform
        if T.ndim == 2:
            _one_transform("T", T)
            crs_inverse(geom, T, Q)
            return Q
        Q = np.empty(T.shape[:-2] + (8, 6))
        Tn, Qn = T.reshape(-1, 4, 4), Q.reshape(-1, 8, 6)
        if not _inverse_batch_checked(geom, Tn, Qn):  # some T not clearly accepted:
            as_transform("T", T)  # the whole batch, for the shared message (or accept it)
            crs_inverse_batch(geom, Tn, Qn)
        return Q

    # ------------------------------------------------------------------ selection
    def select(self, Q: ArrayLike, q_prev: ArrayLike) -> FloatArray:
        """Pick the solution nearest ``q_prev`` within joint limits (thesis §5.3 last para).

        Each joint of each candidate is shifted by a multiple of 2*pi to the equivalent
        nearest q_prev that lies within the joint limits.  Among candidates that are
        finite and within limits, the smallest Euclidean distance to q_prev wins; ties
        (1e-9 rad) go to the lower effort sum_i w_i |dq_i| (``EFFORT_WEIGHTS``), then to the
        lower index.  A candidate at a wrist singularity (|sin theta5| < 1e-9) keeps theta4
        of q_prev and carries the rest of the wrist rotation in theta6.

        Args:
            Q: (..., 8, 6) candidates, e.g. from :meth:`inverse` (NaN rows allowed).
            q_prev: (..., 6) previous Table-5.1 joint angles, rad.

        Returns:
            (..., 6) chosen angles (not wrapped: they are the in-limit equivalents), or a
            NaN row where no candidate is within limits.
        """
        limits, weights = self._select_arrays()
        out = np.empty(6)
        if _ready(Q, (8, 6)) and _ready(q_prev, (6,)):  # the 1 kHz path: one call
            status = _select_checked(Q, q_prev, limits, weights, out)
            if status == 0:
                return out
            if status == 1:
                raise ValueError(_Q_INF)
            as_batch("q_prev", q_prev, (6,))  # raises: q_prev is not finite
        Q = as_batch("Q", Q, (8, 6), finite=False)
        if np.isinf(Q).any():
            raise ValueError(_Q_INF)
        q_prev = as_batch("q_prev", q_prev, (6,))
        Q, q_prev = _kernel_array(Q), _kernel_array(q_prev)
        if Q.ndim == 2 and q_prev.ndim == 1:
            crs_select(Q, q_prev, limits, weights, out)
            return out
        try:
            batch = np.broadcast_shapes(Q.shape[:-2], q_prev.shape[:-1])
        except ValueError as exc:
            raise ValueError(f"Q, q_prev: batch shapes {Q.shape[:-2]} and "
                             f"{q_prev.shape[:-1]} do not broadcast") from exc
        if Q.shape[:-2] != batch:  # copies only what broadcasting repeats
            Q = np.array(np.broadcast_to(Q, batch + (8, 6)), order="C")
        if q_prev.shape[:-1] != batch:
            q_prev = np.array(np.broadcast_to(q_prev, batch + (6,)), order="C")
        out = np.empty(batch + (6,))
        crs_select_batch(Q.reshape(-1, 8, 6), q_prev.reshape(-1, 6), limits, weights,
                         out.reshape(-1, 6))
        return out
