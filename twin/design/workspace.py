"""Reachable workspace envelope of the prototype (§3.12, Figure 3.21) and the box that fits.

The workspace is the set of stylus centres O6 (frame {B}, m) reachable at one fixed stylus
orientation (default: home, stylus vertical) that satisfy every constraint below.  Each is
evaluated point-wise on a voxel grid through the analytic inverse ``HapticMaster.inverse``:

- **reach**: the inverse is finite (both tips within reach, wrist not exactly singular);
- **singularity margin**: ``HapticMaster.singularity_distance`` (the five-bars' reciprocal
  condition numbers and the wrist's ``|cos theta6|``) and the alignment of the roll axis z3
  with the stylus axis z6, ``|z3 x z6|``, are all >= ``margin``.  The second term is ours:
  where z3 -> z6 the wrist's theta4 and theta6 axes align and the roll row of the Jacobian
  grows like ``1/|z3 x z6|``, which ``singularity_distance`` does not see (it stays 0.64 at
  the home reach while ``cond(J)`` passes 90; ``test_roll_axis_alignment_is_a_singularity``);
- **joint limits** (``JointLimits``): the thesis and the kinematic model give none.  The
  defaults are estimates, each with its reason in ``JointLimits``;
- **link interference**: neither the kinematic model nor the MuJoCo model defines it
  (models/haptic6dof.md: joint limits and interference are not modelled), so the only
  interference we can check is the one the kinematics imply: the two links of one arm
  folding through each other is a serial singularity (covered by the margin) and the
  two arms' links crossing in the five-bar plane (``planar_crossing``, assuming coplanar
  links; it never binds inside the other constraints at the prototype's geometry, which
  the tests check).

At the home orientation both tips sit at O6 relative to their own five-bar bases (``l6 =
l7``), so the workspace is a solid of revolution about ``i``: the planar region
``A = {(x, rho) feasible}`` swept over the allowed waist angles ``Phi``, and by Pappus
``V = |Phi| * integral_A rho dx drho`` (``pappus_volume``), which the voxel count converges
to (``test_voxel_volume_converges_to_pappus``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from twin._types import ArrayLike, BoolArray, FloatArray
from twin.kinematics import DEXTEROUS_HALF_EXTENTS, ExtendedFiveBar, FiveBar, HapticMaster

#: Table 4.2's dexterous box: X 160, Y 100, Z 100 mm (m, full edges).
DEXTEROUS_BOX = 2.0 * DEXTEROUS_HALF_EXTENTS


@dataclass(frozen=True)
class JointLimits:
    """Motor angle limits (rad).  All estimates: neither the thesis nor the model give any.

    Attributes:
        waist: (min, max) of each five-bar's q1.  Estimate [15, 165] deg: the linkages
            point towards the operator (home 90 deg, Table 4.1); towards 0 or 180 deg the
            two five-bars' planes pass within ``2 l6 sin q1`` of the other's base, which
            carries the phi 60 mm waist motors (§4.2.2): 2 l6 sin 15 deg = 41 mm > 30 mm.
        shoulder: (min, max) of q2 and q3.  Default unlimited: Table 4.2's dexterous box
            needs q2 up to 208.5 deg and q3 down to -28.5 deg (proximal links behind the
            shoulder line), so an estimate such as [0, 180] deg would contradict the thesis;
            the elbows-out working mode and the singularity margin bound them instead.
    """

    waist: tuple[float, float] = (np.radians(15.0), np.radians(165.0))
    shoulder: tuple[float, float] = (-np.inf, np.inf)

    def ok(self, q: ArrayLike) -> BoolArray:
        """Mask (...,) of motor vectors A1..A7 (..., 7) inside the limits."""
        q = np.asarray(q)
        w = np.stack([q[..., 0], q[..., 3]], -1)
        s = q[..., [1, 2, 4, 5]]
        return (np.all((w >= self.waist[0]) & (w <= self.waist[1]), -1)
                & np.all((s >= self.shoulder[0]) & (s <= self.shoulder[1]), -1))


NO_LIMITS = JointLimits(waist=(-np.inf, np.inf), shoulder=(-np.inf, np.inf))


def _segments_cross(p0, p1, q0, q1):
    """Proper intersection of 2-D segments p0-p1 and q0-q1 (arrays (..., 2))."""
    def orient(a, b, c):
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (
            b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])
    d1, d2 = orient(q0, q1, p0), orient(q0, q1, p1)
    d3, d4 = orient(p0, p1, q0), orient(p0, p1, q1)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def planar_crossing(fivebar: FiveBar | ExtendedFiveBar, q: ArrayLike) -> BoolArray:
    """True where two non-adjacent links of a five-bar cross in its plane, (...,).

    ``q`` (..., 3) motor angles; links: base, l2 (shoulder +l1 to O2), l3 (O2 to O3),
    l4 (O3 to O4), l5 (O4 to shoulder -l1).  Adjacent links share a joint and cannot
    properly cross; the pairs tested are l2-l4, l2-l5, l3-l5 and each distal link with the
    base segment.
    """
    q = np.asarray(q)
    x, rho = fivebar.plane_coordinates(q)
    l1, l2, l5 = fivebar.l1, fivebar.l2, fivebar.l5
    b3 = np.stack(np.broadcast_arrays(l1, 0.0 * x), -1)
    b2 = np.stack(np.broadcast_arrays(-l1, 0.0 * x), -1)
    o2 = np.stack([l1 + l2 * np.cos(q[..., 2]), l2 * np.sin(q[..., 2])], -1)
    o4 = np.stack([-l1 + l5 * np.cos(q[..., 1]), l5 * np.sin(q[..., 1])], -1)
    o3 = np.stack([x, rho], -1)
    return (_segments_cross(b3, o2, o3, o4) | _segments_cross(b3, o2, o4, b2)
            | _segments_cross(o2, o3, o4, b2) | _segments_cross(o2, o3, b2, b3)
            | _segments_cross(o3, o4, b3, b2))


def roll_axis_alignment(master: HapticMaster, q: ArrayLike, R: ArrayLike) -> FloatArray:
    """``|z3 x z6|`` (...,): 0 where the roll axis (top plane normal z3) is parallel to the
    stylus z-axis, i.e. the wrist's theta4 and theta6 axes align."""
    q1 = np.asarray(q)[..., 0]
    z3 = np.stack([np.zeros_like(q1), -np.sin(q1), np.cos(q1)], -1)
    return np.linalg.norm(np.cross(z3, np.asarray(R)[..., :, 2]), axis=-1)


@dataclass
class Constraints:
    """What makes a stylus pose part of the workspace (see the module docstring).

    Attributes:
        margin: least singularity margin (dimensionless, 0..1).  Default 0.2 (condition
            numbers <= 5): an estimate; the prototype keeps >= 0.57 over its dexterous box
            (docs/kinematics.md), 0.2 leaves room around it while excluding the
            near-singular fringe where force output degrades by more than 5:1 with direction.
        limits: ``JointLimits`` (estimates).
        interference: check planar link crossing.
    """

    margin: float = 0.2
    limits: JointLimits = field(default_factory=JointLimits)
    interference: bool = True

    def __post_init__(self) -> None:
        if not (np.isfinite(self.margin) and 0.0 <= self.margin < 1.0):
            raise ValueError(f"margin: must be in [0, 1), got {self.margin!r}")


def feasible(master: HapticMaster, P: ArrayLike, R: ArrayLike | None = None,
             constraints: Constraints | None = None, *, detail: bool = False
             ) -> BoolArray | tuple[BoolArray, dict[str, BoolArray]]:
    """Workspace membership of stylus centres ``P`` (..., 3) (m, frame {B}) at the fixed
    orientation ``R`` (3, 3) (default: home, identity).

    Returns:
        Boolean mask (...,); with ``detail`` also a dict of the individual constraint masks
        (reach, margin, limits, interference) and the margin values.
    """
    c = constraints or Constraints()
    P = np.asarray(P, dtype=np.float64)
    R = np.eye(3) if R is None else np.asarray(R, dtype=np.float64)
    T = np.zeros(P.shape[:-1] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = P
    T[..., 3, 3] = 1.0
    q = master.inverse(T)
    reach = np.all(np.isfinite(q), axis=-1)
    q0 = np.where(reach[..., None], q, master.home)
    with np.errstate(all="ignore"):
        sd = master.singularity_distance(q0)
        wa = roll_axis_alignment(master, q0, T[..., :3, :3])
    marg = np.where(reach, np.minimum(sd, wa), 0.0)
    ok_margin = reach & (marg >= c.margin)
    ok_limits = reach & c.limits.ok(q0)
    if c.interference:
        cross = planar_crossing(master.fivebar, q0[..., 0:3]) | planar_crossing(
            master.fivebar, q0[..., 3:6])
        ok_int = reach & ~cross
    else:
        ok_int = reach
    ok = ok_margin & ok_limits & ok_int
    if detail:
        return ok, dict(reach=reach, margin=ok_margin, limits=ok_limits, interference=ok_int,
                        margin_value=marg)
    return ok


@dataclass
class VoxelWorkspace:
    """Feasibility on a regular grid of O6 positions (cell centres), frame {B} (m)."""

    axes: tuple  # three 1-D arrays of cell-centre coordinates (m)
    step: float  # cell edge (m)
    mask: np.ndarray  # (nx, ny, nz) bool

    @property
    def volume(self) -> float:
        """Count of feasible cells times the cell volume (m^3)."""
        return float(self.mask.sum()) * self.step ** 3


def bounding_box(master: HapticMaster, R: ArrayLike | None = None) -> FloatArray:
    """[[lo, hi]] x 3 (m) containing every reachable O6 at the orientation ``R`` (default
    home).  Each tip lies within ``r = l1 + max(l2 + l3, l5 + l4)`` of its base, and the
    tips are ``O6 +- l7 j6``: O6 lies in the intersection of the two boxes of half-edge r
    about ``+-(l6 j - l7 j6)`` (at home both centres are the origin)."""
    fb = master.fivebar
    r = fb.l1 + max(fb.l2 + fb.l3, fb.l5 + fb.l4)
    j6 = (np.eye(3) if R is None else np.asarray(R, dtype=np.float64))[:, 1]
    c_top = master.l6 * np.array([0.0, 1.0, 0.0]) - master.l7 * j6
    c_bot = -c_top
    return np.stack([np.maximum(c_top, c_bot) - r, np.minimum(c_top, c_bot) + r], -1)


def voxelise(master: HapticMaster, step: float, R: ArrayLike | None = None,
             constraints: Constraints | None = None, bounds: ArrayLike | None = None,
             chunk: int = 200_000) -> VoxelWorkspace:
    """Evaluate ``feasible`` on cell centres of a grid of edge ``step`` (m) over ``bounds``
    (default ``bounding_box``), vectorised in chunks."""
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"resolution: must be a positive length in m, got {step!r}")
    b = bounding_box(master, R) if bounds is None else np.asarray(bounds, dtype=np.float64)
    axes = tuple(np.arange(lo + 0.5 * step, hi, step) for lo, hi in b)
    shape = tuple(a.size for a in axes)
    if int(np.prod(shape)) > 50_000_000:
        raise ValueError(f"resolution: {step} m gives {int(np.prod(shape))} cells; use a "
                         f"coarser step")
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    P = np.stack([X.ravel(), Y.ravel(), Z.ravel()], -1)
    out = np.zeros(P.shape[0], dtype=bool)
    for a in range(0, P.shape[0], chunk):
        out[a:a + chunk] = feasible(master, P[a:a + chunk], R, constraints)
    return VoxelWorkspace(axes=axes, step=float(step), mask=out.reshape(shape))


def planar_region(master: HapticMaster, step: float, constraints: Constraints | None = None
                  ) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Feasible (x, rho) of the five-bar plane at the home orientation (cell centres).

    Evaluated through ``feasible`` on the ray q1 = 90 deg (O6 = (x, 0, rho)), whose every
    constraint except the waist terms depends on (x, rho) only (see ``pappus_volume``).

    Returns:
        (xs, rhos, mask (nx, nr)).
    """
    c = constraints or Constraints()
    b = bounding_box(master)
    xs = np.arange(b[0, 0] + 0.5 * step, b[0, 1], step)
    rs = np.arange(0.5 * step, b[2, 1], step)
    X, Rr = np.meshgrid(xs, rs, indexing="ij")
    P = np.stack([X, np.zeros_like(X), Rr], -1)
    planar = Constraints(margin=c.margin, interference=c.interference,
                         limits=JointLimits(waist=(-np.inf, np.inf), shoulder=c.limits.shoulder))
    return xs, rs, feasible(master, P, None, planar)


def waist_measure(constraints: Constraints | None = None, n: int = 2_000_001) -> float:
    """|Phi| (rad): measure of the waist angles allowed at the home orientation, where the
    roll-axis alignment is ``|sin q1|`` and both five-bars share q1: ``{q1 in limits :
    |sin q1| >= margin}`` (closed form on [0, pi], checked against a fine sample)."""
    c = constraints or Constraints()
    lo, hi = max(c.limits.waist[0], -np.pi), min(c.limits.waist[1], np.pi)
    if hi <= lo:
        return 0.0
    a = np.arcsin(c.margin)
    # allowed set of |sin q1| >= m on (-pi, pi]: [a, pi - a] U [-pi + a, -a]
    total = 0.0
    for s_lo, s_hi in ((a, np.pi - a), (-np.pi + a, -a)):
        total += max(0.0, min(hi, s_hi) - max(lo, s_lo))
    return float(total)


def pappus_volume(master: HapticMaster, step: float,
                  constraints: Constraints | None = None) -> float:
    """Workspace volume (m^3) at the home orientation by Pappus: ``|Phi| * sum rho dA`` over
    the planar region sampled at ``step`` (m).  Valid at the home orientation only, where the
    feasible set is (planar region) x (waist set); the voxel count converges to it."""
    xs, rs, mask = planar_region(master, step, constraints)
    moment = float((mask * rs[None, :]).sum()) * step * step
    return waist_measure(constraints) * moment


def box_points(center: Sequence[float] | FloatArray, half: Sequence[float] | FloatArray,
               step: float) -> FloatArray:
    """Points (n, 3) filling the box ``center +- half`` (m), faces included, spacing <= step."""
    axes = [np.linspace(c - h, c + h, max(2, int(np.ceil(2 * h / step)) + 1))
            for c, h in zip(center, half, strict=True)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], -1)


def _rotations(R):
    if R is None:
        return [np.eye(3)]
    R = np.asarray(R, dtype=np.float64)
    return [R] if R.ndim == 2 else list(R)


def box_fits(master: HapticMaster, center: Sequence[float] | FloatArray,
             half: Sequence[float] | FloatArray,
             step: float = 0.01, R: ArrayLike | None = None,
             constraints: Constraints | None = None) -> bool:
    """Every point of the box (sampled at ``step``, faces included) is in the workspace at
    the orientation ``R`` (3, 3), or at every one of ``R`` (k, 3, 3).  The faces are tested
    first (a growing box usually leaves through them), then the whole box."""
    pts = box_points(center, half, step)
    lo, hi = np.asarray(center) - half, np.asarray(center) + half
    face = np.any(np.isclose(pts, lo, atol=1e-12) | np.isclose(pts, hi, atol=1e-12), axis=1)
    for Rk in _rotations(R):
        if not np.all(feasible(master, pts[face], Rk, constraints)):
            return False
    return all(bool(np.all(feasible(master, pts[~face], Rk, constraints)))
               for Rk in _rotations(R))


def largest_box(master: HapticMaster, center: Sequence[float] | FloatArray,
                shape: ArrayLike = DEXTEROUS_BOX,
                step: float = 0.01, R: ArrayLike | None = None,
                constraints: Constraints | None = None, tol: float = 1e-3) -> float:
    """Largest scale s such that the box ``center +- s shape / 2`` fits (``box_fits``),
    by bisection to relative ``tol``.  ``shape`` (3,) full edges (m); default Table 4.2's
    box.  Returns 0 if not even the centre is in the workspace."""
    half = 0.5 * np.asarray(shape, dtype=np.float64)
    if not box_fits(master, center, 1e-6 * half, step, R, constraints):
        return 0.0
    lo, hi = 0.0, 1.0
    while box_fits(master, center, hi * half, step, R, constraints):
        lo, hi = hi, 2.0 * hi
        if hi > 64:
            return lo
    while hi - lo > tol * hi:
        mid = 0.5 * (lo + hi)
        if box_fits(master, center, mid * half, step, R, constraints):
            lo = mid
        else:
            hi = mid
    return lo


def tilted_orientations(tilt_deg: float = 30.0) -> FloatArray:
    """Home and +-tilt about x and about z (5, 3, 3): the orientation set of
    ``HapticMaster.dexterous_box`` and docs/kinematics.md."""
    from twin.kinematics import rotx, rotz

    a = np.radians(tilt_deg)
    return np.stack([np.eye(3), rotx(a), rotz(a), rotx(-a), rotz(-a)])


def report(master: HapticMaster | None = None, step: float = 0.01,
           constraints: Constraints | None = None, tilt_deg: float = 30.0,
           margins: Sequence[float] = (0.0, 0.1, 0.2, 0.3, 0.4)) -> dict[str, Any]:
    """JSON-able results of ``twin design workspace`` (SI units).

    Volumes: the voxel count at ``step`` and the Pappus integral at ``step / 4``; the
    dexterous box of Table 4.2 about the home position: fits or not, and the largest box of
    its proportions that fits, at the home orientation and over the +-``tilt_deg`` set;
    the Pappus volume for each margin in ``margins``.
    """
    dev = master or HapticMaster()
    c = constraints or Constraints()
    vox = voxelise(dev, step, None, c)
    centre = dev.home_pose[:3, 3].copy()
    fine = step / 4.0
    s_home = largest_box(dev, centre, step=step, constraints=c)
    s_tilt = largest_box(dev, centre, step=step, R=tilted_orientations(tilt_deg), constraints=c)
    cube = largest_box(dev, centre, shape=np.full(3, 0.1), step=step, constraints=c)
    xs, rs, mask = planar_region(dev, fine, c)
    sweep = []
    for m in margins:
        cm = Constraints(margin=float(m), limits=c.limits, interference=c.interference)
        sweep.append(dict(margin=float(m), volume=pappus_volume(dev, fine, cm)))
    nolim = Constraints(margin=c.margin, limits=NO_LIMITS, interference=c.interference)
    return dict(
        orientation="home (stylus vertical, R = I)",
        constraints=dict(margin=c.margin, waist_limits=list(c.limits.waist),
                         shoulder_limits=list(c.limits.shoulder), interference=c.interference,
                         note="joint limits and margin are estimates; see twin.design.workspace"),
        resolution=step,
        volume=vox.volume,
        volume_pappus=pappus_volume(dev, fine, c),
        volume_without_joint_limits=pappus_volume(dev, fine, nolim),
        waist_measure=waist_measure(c),
        volume_by_margin=sweep,
        dexterous_box=dict(center=centre.tolist(), size=DEXTEROUS_BOX.tolist(),
                           fits=bool(s_home >= 1.0), fits_tilted=bool(s_tilt >= 1.0),
                           tilt_deg=float(tilt_deg)),
        largest_box=dict(scale=s_home, size=(s_home * DEXTEROUS_BOX).tolist(),
                         volume=float(np.prod(s_home * DEXTEROUS_BOX))),
        largest_box_tilted=dict(scale=s_tilt, size=(s_tilt * DEXTEROUS_BOX).tolist(),
                                volume=float(np.prod(s_tilt * DEXTEROUS_BOX))),
        largest_cube=dict(edge=0.1 * cube),
        _voxels=vox, _planar=(xs, rs, mask),
    )
