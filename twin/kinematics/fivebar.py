"""Three-DOF five-bar linkages of Chapter 3: general (§3.10), modified (§3.4), extended-l3 (§3.7).

Frame {b} of a five-bar (3.127): the waist axis is ``i`` (x); the waist angle ``q1`` turns the
linkage plane about ``i``.  The plane is spanned by ``i`` and the radial unit vector
``u(q1) = (0, cos q1, sin q1)``; its normal, the shoulder axis, is
``n(q1) = i x u = (0, -sin q1, cos q1)`` (third column of (3.132)).  In plane coordinates
``(x, rho)`` a point is ``x i + rho u``; angles in the plane are measured from ``i`` towards
``u`` (positive about ``n``).

Motor vector ``q = [q1, q2, q3]`` as in the thesis: ``q1`` waist, ``q2`` the shoulder at
``(-l1, 0)`` carrying the proximal link ``l5`` and the distal link ``l4``, ``q3`` the shoulder
at ``(+l1, 0)`` carrying ``l2`` and ``l3`` (3.153)-(3.157).  The distal link ``l3`` carries
frame {3} of the serial analogy (x3 along ``l3``, z3 = n), on which the master's wrist sits.

Jacobian naming follows the thesis: ``jacobian(q)`` maps end-point velocity to motor rates,
``qdot = J pdot``; ``inverse_jacobian(q)`` is the thesis's J^-1 of (3.25)/(3.146),
``pdot = J^-1 qdot``.  Both are closed forms (no matrix inversion), so each stays finite on
one side of the singularities: ``jacobian`` blows up at serial (type-1) singularities and at
rho -> 0, ``inverse_jacobian`` at parallel (type-2) ones.

The equations are the numba kernels of ``twin.kinematics._master_kernels`` (one source for
one pose, for batches and for the compiled control loop); the classes validate the input,
hold the geometry array the kernels take (``kernel_geometry``) and shape the results.
Methods accept one motor vector (3,) or any batch (..., 3).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from . import _master_kernels as _k
from ._types import ArrayLike, FloatArray
from ._validate import as_batch, choice

_MODES = (1, -1)
_F64 = np.dtype(np.float64)


# -- calling the kernels (shared with master.py) ----------------------------------------------
def _is_one(value: object, n: int) -> bool:
    """True for the fast path: an aligned, writeable, C-contiguous float64 array (n,), the
    one array type the kernels are compiled for (its finiteness is checked by the kernel)."""
    return (type(value) is np.ndarray and value.dtype is _F64 and value.shape == (n,)
            and value.flags.carray)


def _c(arr: np.ndarray) -> FloatArray:
    """``arr`` as an aligned, writeable, C-contiguous float64 array (a copy only if needed),
    so that the kernels see one array type and are compiled once."""
    if arr.dtype is _F64 and arr.flags.carray:
        return arr
    return np.array(arr, dtype=np.float64, order="C")


def _flat(arr: np.ndarray, trailing: tuple[int, ...]) -> tuple[tuple[int, ...], FloatArray]:
    """(leading shape, C-contiguous (N, *trailing) array) of a validated batch."""
    lead = arr.shape[:arr.ndim - len(trailing)]
    return lead, _c(arr.reshape((-1,) + trailing))


def _map(single: Callable[..., None], batch: Callable[..., None], geom: FloatArray,
         q: FloatArray, n: int, out_tail: tuple[int, ...]) -> FloatArray:
    """Run a per-pose kernel ``single(geom, q, out)`` on one validated input (n,) or its
    batched twin on a batch (..., n); returns out (..., *out_tail)."""
    if q.ndim == 1:
        out = np.empty(out_tail)
        single(geom, _c(q), out)
        return out
    lead, flat = _flat(q, (n,))
    out = np.empty((flat.shape[0],) + out_tail)
    batch(geom, flat, out)
    return out.reshape(lead + out_tail)


class _FiveBarBase:
    """Shared 3-D wrapping (waist, validation, Jacobian assembly) of the planar linkages."""

    kind = "base"
    _geom: np.ndarray

    # geometry is read-only: the kernels' array is built once, at construction
    @property
    def l1(self) -> float:
        """half the shoulder spacing (m)"""
        return self._lengths[0]

    @property
    def l2(self) -> float:
        """proximal link on q3 (m)"""
        return self._lengths[1]

    @property
    def l3(self) -> float:
        """distal link on q3's arm (m)"""
        return self._lengths[2]

    @property
    def l4(self) -> float:
        """distal link on q2's arm (m)"""
        return self._lengths[3]

    @property
    def l5(self) -> float:
        """proximal link on q2 (m)"""
        return self._lengths[4]

    @property
    def assembly_mode(self) -> int:
        return self._assembly_mode

    @property
    def working_mode(self) -> int | tuple[int, ...]:
        return self._working_mode

    def _set_geometry(self, code: float, lengths: Sequence[float] | FloatArray, assembly: float,
                      wm_a: float, wm_b: float) -> None:
        self._lengths = tuple(float(v) for v in lengths)
        g = np.full(_k.GEOMETRY_SIZE, np.nan)
        g[_k.KIND] = code
        g[_k.L1:_k.L5 + 1] = self._lengths
        g[_k.ASSEMBLY], g[_k.WM_A], g[_k.WM_B] = assembly, wm_a, wm_b
        self._geom = g

    @property
    def kernel_geometry(self) -> FloatArray:
        """The geometry array of the kernels (a copy; layout in ``_master_kernels``)."""
        return self._geom.copy()

    def plane_coordinates(self, q: ArrayLike
                          ) -> tuple[float, float] | tuple[FloatArray, FloatArray]:
        """Plane coordinates ``(x, rho)`` of O3, each (...,) (m), from motor angles ``q``
        (..., 3) (the waist angle does not enter); NaN where the loop cannot close."""
        q = as_batch("q", q, (3,))
        lead, flat = _flat(q, (3,))
        out = np.empty((flat.shape[0], 2))
        _k.fivebar_plane_batch(self._geom, _c(flat[:, 1]), _c(flat[:, 2]), out)
        if q.ndim == 1:
            return float(out[0, 0]), float(out[0, 1])
        return out[:, 0].reshape(lead), out[:, 1].reshape(lead)

    # -- public 3-D API -----------------------------------------------------------------------
    def forward(self, q: ArrayLike) -> FloatArray:
        """End point O3 in {b} (..., 3) (m) from motor angles ``q`` (..., 3) (rad).

        NaN where the two distal links cannot meet (elbows farther apart than l3 + l4).
        """
        q = as_batch("q", q, (3,))
        return _map(_k.fivebar_forward, _k.fivebar_forward_batch, self._geom, q, 3, (3,))

    def inverse(self, p: ArrayLike) -> FloatArray:
        """Motor angles (..., 3) placing O3 at ``p`` (..., 3) in {b}; NaN where unreachable.

        The waist solution keeps the end point on the positive radial side (rho > 0):
        ``q1 = atan2(z, y)``.  (3.145)'s ``tan^-1(z/y) sgn(O3.k)`` is a half turn off
        wherever y < 0 (every waist angle above 90 deg, half of the device's range);
        (3.24)'s ``atan2(z, y) sgn(O3.k)`` fails only for z < 0 (docs/kinematics.md, row 3).
        """
        p = as_batch("p", p, (3,))
        return _map(_k.fivebar_inverse, _k.fivebar_inverse_batch, self._geom, p, 3, (3,))

    def jacobian(self, q: ArrayLike) -> FloatArray:
        """``qdot = J pdot``: (..., 3, 3), rows q1, q2, q3, columns the {b} axes (rad/m).

        Row q1 is ``n / rho`` (the waist sees only the velocity normal to the plane); rows
        q2, q3 come from the planar loop constraints.
        """
        q = as_batch("q", q, (3,))
        return _map(_k.fivebar_jacobian, _k.fivebar_jacobian_batch, self._geom, q, 3, (3, 3))

    def inverse_jacobian(self, q: ArrayLike) -> FloatArray:
        """``pdot = J^-1 qdot`` (3.146): (..., 3, 3), column k is dO3/dq_k in {b} (m/rad)."""
        q = as_batch("q", q, (3,))
        return _map(_k.fivebar_inverse_jacobian, _k.fivebar_inverse_jacobian_batch,
                    self._geom, q, 3, (3, 3))

    def distal_frame(self, q: ArrayLike) -> FloatArray:
        """Rotation of frame {3} in {b} (..., 3, 3): x3 along l3, z3 the plane normal (3.132)."""
        q = as_batch("q", q, (3,))
        return _map(_k.fivebar_distal_frame, _k.fivebar_distal_frame_batch, self._geom, q, 3,
                    (3, 3))

    def singularity_distance(self, q: ArrayLike) -> FloatArray:
        """Reciprocal condition number of ``inverse_jacobian`` (..., ) in [0, 1].

        Its columns all have units m/rad, so the ratio is dimensionally sound.  It falls to 0
        at every singularity: serial (a proximal and its distal link aligned), parallel (the
        two distal links aligned, where J^-1 blows up) and the waist axis (rho = 0); it is
        also 0 where the loop cannot close.  The singular values come from a one-sided
        Jacobi SVD of the 3x3 matrix (within ~1e-16 of LAPACK's).
        """
        q = as_batch("q", q, (3,))
        if q.ndim == 1:
            return np.asarray(_k.fivebar_singularity_distance(self._geom, _c(q)))
        lead, flat = _flat(q, (3,))
        out = np.empty(flat.shape[0])
        _k.fivebar_singularity_distance_batch(self._geom, flat, out)
        return out.reshape(lead)


class FiveBar(_FiveBarBase):
    """General five-bar (§3.10): shoulders at (+-l1, 0), links l2..l5 as in Figure 3.2.

    Args:
        l1: half the distance between the shoulder motors (m).
        l2, l3: proximal and distal link on the shoulder at (+l1, 0) (m).
        l4, l5: distal and proximal link on the shoulder at (-l1, 0) (m).
        assembly_mode: +1 puts O3 to the left of the directed line from elbow O4 to elbow O2
            (at the symmetric posture: the end point beyond the elbows, away from the base);
            -1 the mirror solution.
        working_mode: (sigma_a, sigma_b) for the arms at -l1 and +l1; +1 is "elbow out"
            (each elbow away from the symmetry line), the branch of (3.143)-(3.144).

    With l1 = 0 (``FiveBar.modified``) the kernels' type code is "modified"; the equations
    are the general ones, exact at l1 = 0.
    """

    kind = "general"

    def __init__(self, l1: float, l2: float, l3: float, l4: float, l5: float, *,
                 assembly_mode: int = 1, working_mode: Sequence[int] = (1, 1)) -> None:
        lengths = np.array([l1, l2, l3, l4, l5], dtype=float)
        if not np.all(np.isfinite(lengths)) or lengths[0] < 0 or np.any(lengths[1:] <= 0):
            raise ValueError(f"lengths: need finite l1 >= 0 and l2..l5 > 0 (m), got "
                             f"{lengths.tolist()}")
        self._assembly_mode = choice("assembly_mode", assembly_mode, _MODES)
        if len(tuple(working_mode)) != 2:
            raise ValueError(f"working_mode: expected a pair of +-1, got {working_mode!r}")
        for k, s in enumerate(working_mode):
            choice(f"working_mode[{k}]", s, _MODES)
        self._working_mode = tuple(working_mode)
        code = _k.MODIFIED if lengths[0] == 0.0 else _k.GENERAL
        self._set_geometry(code, lengths, assembly_mode, *self._working_mode)

    @classmethod
    def modified(cls, l2: float, l3: float, l4: float, l5: float,
                 **kw: int | Sequence[int]) -> FiveBar:
        """The modified five-bar of §3.4 (coaxial shoulders, l1 = 0)."""
        return cls(0.0, l2, l3, l4, l5, **kw)

    def __repr__(self) -> str:
        return (f"FiveBar(l1={self.l1}, l2={self.l2}, l3={self.l3}, l4={self.l4}, l5={self.l5}, "
                f"assembly_mode={self.assembly_mode}, working_mode={self.working_mode})")

    def elbows(self, q: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Elbows O2 (end of l2) and O4 (end of l5) in {b}, each (..., 3)."""
        q = as_batch("q", q, (3,))
        if q.ndim == 1:
            o2, o4 = np.empty(3), np.empty(3)
            _k.fivebar_elbows(self._geom, _c(q), o2, o4)
            return o2, o4
        lead, flat = _flat(q, (3,))
        o2, o4 = np.empty((flat.shape[0], 3)), np.empty((flat.shape[0], 3))
        _k.fivebar_elbows_batch(self._geom, flat, o2, o4)
        return o2.reshape(lead + (3,)), o4.reshape(lead + (3,))


class ExtendedFiveBar(_FiveBarBase):
    """Five-bar with l1 = 0, l4 = l2 and l3 extended (§3.7, Figure 3.11): a parallelogram.

    O, O2, P, O4 form a parallelogram (|O O2| = |O4 P| = l2, |O O4| = |O2 P| = l5), so the
    extended link l3 stays parallel to l5: theta3 = q2 - q3 (3.95) and
    ``O3 = l2 e(q3) + l3 e(q2)``.  The forward map is unique once the linkage is a
    parallelogram (the crossed, anti-parallelogram assembly is excluded).

    Args:
        l2: proximal link on motor q3, equal to the coupler l4 (m).
        l3: full length of the extended link, from O2 to the end point (m).
        l5: crank on motor q2, equal to |O2 P| (m).
        working_mode: +1 for q2 > q3 (l2 on the +i side of the end point), -1 the mirror.
    """

    kind = "extended"

    def __init__(self, l2: float, l3: float, l5: float, *, working_mode: int = 1) -> None:
        lengths = np.array([l2, l3, l5], dtype=float)
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise ValueError(f"lengths: l2, l3, l5 must be positive finite lengths (m), got "
                             f"{lengths.tolist()}")
        self._working_mode = choice("working_mode", working_mode, _MODES)
        self._assembly_mode = 1
        l2, l3, l5 = lengths
        self._set_geometry(_k.EXTENDED, (0.0, l2, l3, l2, l5), 1.0, working_mode, 1.0)

    def __repr__(self) -> str:
        return (f"ExtendedFiveBar(l2={self.l2}, l3={self.l3}, l5={self.l5}, "
                f"working_mode={self.working_mode})")
