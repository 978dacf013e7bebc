"""Device datasheet of the prototype over its dexterous workspace, beside commercial devices.

Guaranteed force (torque) at the stylus: the largest F such that *every* force of magnitude
F, in every direction, at every pose of the sample, with zero moment (zero force), is
rendered by the minimum-norm motor torques ``tau = A w`` (``HapticMaster.joint_torques``,
``A = J (J^T J)^-1``) within ``|tau_i| <= t_i``.  For one pose, with ``A_f`` the force
columns of ``A``, ``max_{|f| = 1} |A_f[i] . f| = ||A_f[i]||_2``, so
``F(pose) = min_i t_i / ||A_f[i]||_2`` and the guarantee is its minimum over the poses.  The
limits ``t_i`` are Table 4.2's continuous and stall torques of the direct-drive motors
(§4.2.2: no transmission): continuous gives the guaranteed continuous value, stall the peak.

Resolution: the first-order worst case of the pose error caused by encoder quantisation,
``sum_k |d pose / d q_k| step_k / 2`` with ``step = 2 pi / counts`` (Table 4.2: 4000
counts/rev on the six five-bar motors, 1440 on the roll motor); the position columns are
``dO6/dq = [J^-1_top / 2, J^-1_bottom / 2, 0]`` exactly (``O6`` is the tips' midpoint) and
the rotation columns are central differences of ``HapticMaster.forward`` (checked by
``D J = I`` in the tests).  This is the bound docs/kinematics.md quotes (0.44 mm,
0.41 deg over the dexterous box at +-30 deg).

Force isotropy: the GII (2.2) of the force map ``A_f`` normalised by the continuous motor
torques (2.6), ``S_J^-1 A_f`` (an isotropic force task, S_T = 1 N I, whose scale cancels).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from twin._types import ArrayLike, FloatArray
from twin.kinematics import DEXTEROUS_HALF_EXTENTS, HapticMaster

from .gii import gii_from_extremes, singular_values

#: Table 4.2 motor torques (N m) in motor order A1..A7 (waist, shoulder, shoulder per
#: five-bar, then the roll motor): continuous ("Torque Con.") and stall.
#: Written in mN m as printed, converted to N m.
CONTINUOUS_TORQUE = np.array([302.0, 105.0, 105.0, 302.0, 105.0, 105.0, 1.54]) / 1000.0
STALL_TORQUE = np.array([1360.0, 394.0, 394.0, 1360.0, 394.0, 394.0, 3.24]) / 1000.0


def _drive_torque() -> FloatArray:
    """The torque each motor can make through its drive model (twin.hardware): the D/A
    range caps the current below stall (docs/hardware.md)."""
    from twin.hardware import DriveBank, MotorBank

    motors = MotorBank.master()
    return np.minimum(STALL_TORQUE, motors.kt * DriveBank.master().max_current)


DRIVE_TORQUE = _drive_torque()
#: Table 4.2 encoder resolution (counts/rev), motor order A1..A7.
ENCODER_COUNTS = np.array([4000, 4000, 4000, 4000, 4000, 4000, 1440])
MOTOR_NAMES = ("A1 top waist", "A2 top shoulder 1", "A3 top shoulder 2", "A4 bottom waist",
               "A5 bottom shoulder 1", "A6 bottom shoulder 2", "A7 roll")

#: Published maximum force (N) and torque (N m) of commercial 6-DOF devices, as CHAI3D's
#: device classes specify them (``m_maxLinearForce``, ``m_maxAngularTorque``).
REFERENCES = (
    dict(device="PHANToM Premium 1.5 6DOF", force=8.5, torque=0.188,
         source="CHAI3D src/devices/CPhantomDevices.cpp (chai3d/chai3d 7c76b1f, 2024); "
                "CHAI3D 2.x listed 4.0 N"),
    dict(device="Force Dimension omega.6", force=12.0, torque=None,
         source="CHAI3D src/devices/CDeltaDevices.cpp: max torque 0, rotations sensed only"),
    dict(device="Force Dimension sigma.7", force=12.0, torque=0.200,
         source="CHAI3D src/devices/CDeltaDevices.cpp"),
    dict(device="MPB Freedom 6S", force=2.5, torque=0.250,
         source="CHAI3D 2.x src/devices/CFreedom6SDevice.cpp"),
)


def torque_map(master: HapticMaster, q: ArrayLike) -> FloatArray:
    """``A`` (..., 7, 6): motor torques (N m) per unit wrench [f (N); m (N m)] at O6 in
    {B}, column k = ``master.joint_torques(q, e_k)`` (the minimum-norm solution)."""
    q = np.asarray(q, dtype=np.float64)
    qq = np.broadcast_to(q[..., None, :], q.shape[:-1] + (6, 7))
    tau = master.joint_torques(qq, np.eye(6))  # (..., 6 wrenches, 7 motors)
    return np.swapaxes(tau, -1, -2)


def guaranteed(A_block: ArrayLike, limits: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Per pose: the largest magnitude renderable in every direction, ``min_i t_i /
    ||A_block[i]||``, and the index of the binding motor.

    Args:
        A_block: (..., 7, 3) torque per unit force (or moment) component.
        limits: (7,) motor torque limits (N m).
    """
    row = np.linalg.norm(A_block, axis=-1)  # (..., 7)
    with np.errstate(divide="ignore"):
        per_motor = np.where(row > 0.0, np.asarray(limits) / row, np.inf)
    return per_motor.min(axis=-1), per_motor.argmin(axis=-1)


def pose_derivative(master: HapticMaster, q: ArrayLike, h: float = 1e-6) -> FloatArray:
    """``D = d [O6; rotation] / dq`` (..., 6, 7): position rows exact (m/rad), rotation rows
    (rad/rad, spatial angular velocity in {B}) by central differences of ``forward``."""
    from twin.kinematics import log_so3

    q = np.asarray(q, dtype=np.float64)
    fb = master.fivebar
    D = np.zeros(q.shape[:-1] + (6, 7))
    D[..., :3, 0:3] = 0.5 * fb.inverse_jacobian(q[..., 0:3])
    D[..., :3, 3:6] = 0.5 * fb.inverse_jacobian(q[..., 3:6])
    for k in range(7):
        dq = np.zeros(7)
        dq[k] = h
        Rp = master.forward(q + dq)[..., :3, :3]
        Rm = master.forward(q - dq)[..., :3, :3]
        D[..., 3:, k] = log_so3(Rp @ np.swapaxes(Rm, -1, -2)) / (2.0 * h)
    return D


def resolution(D: ArrayLike, counts: ArrayLike = ENCODER_COUNTS) -> tuple[FloatArray, FloatArray]:
    """First-order worst-case position (m) and orientation (rad) error per pose from
    quantisation to ``counts`` per revolution: ``sum_k |D[:, k]| step_k / 2``."""
    step = 2.0 * np.pi / np.asarray(counts, dtype=np.float64)
    pos = (np.linalg.norm(D[..., :3, :], axis=-2) * step / 2.0).sum(-1)
    rot = (np.linalg.norm(D[..., 3:, :], axis=-2) * step / 2.0).sum(-1)
    return pos, rot


@dataclass
class Datasheet:
    """Computed figures of the prototype (SI) and where their worst cases occur."""

    n_poses: int
    tilt_deg: float
    force_continuous: float  # N
    force_peak: float  # N
    torque_continuous: float  # N m
    torque_peak: float  # N m
    force_binding_motor: str
    torque_binding_motor: str
    position_resolution: float  # m
    orientation_resolution: float  # rad
    position_resolution_home: float  # m, at the home pose
    torque_transverse_continuous: float  # N m, moments perpendicular to the stylus axis
    torque_transverse_peak: float  # N m
    force_gii: float  # normalised by continuous torques
    force_gii_unnormalised: float
    torque_gii: float
    force_drives: float = float("nan")  # N, within what the drives deliver (twin.hardware)
    torque_drives: float = float("nan")  # N m, likewise
    force_drives_binding_motor: str = ""

    def rows(self) -> list[dict[str, Any]]:
        """The comparison table: our row, then the reference rows (force N, torque N m)."""
        ours = dict(device="this prototype (computed)", force=self.force_peak,
                    torque=self.torque_peak, force_continuous=self.force_continuous,
                    torque_continuous=self.torque_continuous,
                    source="Table 4.2 stall/continuous torques through the Jacobian")
        return [ours] + [dict(r) for r in REFERENCES]


def compute(master: HapticMaster | None = None, n: int = 5, tilt_deg: float = 30.0) -> Datasheet:
    """Datasheet over the dexterous box (n per axis, Table 4.2) at the home orientation and
    tilted by +-``tilt_deg`` about x and z (the pose set of docs/kinematics.md)."""
    dev = master or HapticMaster()
    if int(n) < 2:
        raise ValueError(f"n: need at least 2 samples per box axis, got {n!r}")
    if not (np.isfinite(tilt_deg) and 0.0 <= tilt_deg < 90.0):
        raise ValueError(f"tilt: must be in [0, 90) deg, got {tilt_deg!r}")
    T = dev.dexterous_box(n=int(n), tilt=np.radians(tilt_deg))
    q = dev.inverse(T)
    if not np.all(np.isfinite(q)):
        raise ValueError("tilt: part of the dexterous box is out of reach at this tilt")
    A = torque_map(dev, q)
    Af, Am = A[..., :3], A[..., 3:]
    fd, fd_m = guaranteed(Af, DRIVE_TORQUE)
    md, md_m = guaranteed(Am, DRIVE_TORQUE)
    fc, fc_m = guaranteed(Af, CONTINUOUS_TORQUE)
    fp, _ = guaranteed(Af, STALL_TORQUE)
    mc, mc_m = guaranteed(Am, CONTINUOUS_TORQUE)
    mp, _ = guaranteed(Am, STALL_TORQUE)
    # Moments perpendicular to the stylus (j6 = column 1 of R): restrict A_m to that plane.
    R = T[:, :3, :3]
    perp = np.stack([R[:, :, 0], R[:, :, 2]], -1)  # (n, 3, 2): x6, z6
    tc, _ = guaranteed(Am @ perp, CONTINUOUS_TORQUE)
    tp, _ = guaranteed(Am @ perp, STALL_TORQUE)
    D = pose_derivative(dev, q)
    pos, rot = resolution(D)
    Dh = pose_derivative(dev, dev.home[None])
    pos_h, _ = resolution(Dh)
    sf = singular_values(Af / CONTINUOUS_TORQUE[:, None])
    sf0 = singular_values(Af)
    sm = singular_values(Am / CONTINUOUS_TORQUE[:, None])
    return Datasheet(
        n_poses=int(q.shape[0]), tilt_deg=float(tilt_deg),
        force_continuous=float(fc.min()), force_peak=float(fp.min()),
        torque_continuous=float(mc.min()), torque_peak=float(mp.min()),
        force_binding_motor=MOTOR_NAMES[int(fc_m[np.argmin(fc)])],
        torque_binding_motor=MOTOR_NAMES[int(mc_m[np.argmin(mc)])],
        position_resolution=float(pos.max()), orientation_resolution=float(rot.max()),
        position_resolution_home=float(pos_h[0]),
        torque_transverse_continuous=float(tc.min()), torque_transverse_peak=float(tp.min()),
        force_gii=float(gii_from_extremes(sf[:, -1], sf[:, 0])),
        force_gii_unnormalised=float(gii_from_extremes(sf0[:, -1], sf0[:, 0])),
        torque_gii=float(gii_from_extremes(sm[:, -1], sm[:, 0])),
        force_drives=float(fd.min()), torque_drives=float(md.min()),
        force_drives_binding_motor=MOTOR_NAMES[int(fd_m[np.argmin(fd)])],
    )


def report(n: int = 5, tilt_deg: float = 30.0,
           master: HapticMaster | None = None) -> dict[str, Any]:
    """JSON-able results of ``twin design datasheet`` (SI units)."""
    d = compute(master, n, tilt_deg)
    out = dict(
        sample=dict(poses=d.n_poses, per_axis=int(n), tilt_deg=d.tilt_deg,
                    box_size=(2.0 * DEXTEROUS_HALF_EXTENTS).tolist()),
        force=dict(continuous=d.force_continuous, peak=d.force_peak,
                   binding_motor=d.force_binding_motor),
        torque=dict(continuous=d.torque_continuous, peak=d.torque_peak,
                    binding_motor=d.torque_binding_motor,
                    transverse_continuous=d.torque_transverse_continuous,
                    transverse_peak=d.torque_transverse_peak),
        resolution=dict(position=d.position_resolution,
                        orientation=d.orientation_resolution,
                        position_at_home=d.position_resolution_home,
                        encoder_counts=ENCODER_COUNTS.tolist()),
        isotropy=dict(force_gii=d.force_gii, force_gii_unnormalised=d.force_gii_unnormalised,
                      torque_gii=d.torque_gii),
        motor_torques=dict(continuous=CONTINUOUS_TORQUE.tolist(), stall=STALL_TORQUE.tolist(),
                           names=list(MOTOR_NAMES), source="Table 4.2"),
        through_drives=dict(force=d.force_drives, torque=d.torque_drives,
                            binding_motor=d.force_drives_binding_motor,
                            motor_torques=DRIVE_TORQUE.tolist(),
                            source="min(stall, Kt x the current the drives reach through the "
                                   "assumed +-5 V 13-bit D/A and (B.1)-(B.3)), twin.hardware"),
        rows=d.rows(),
    )
    return out


def table(report: dict[str, Any]) -> str:
    """The comparison as fixed-width text (force N, torque mN m)."""
    lines = [f"{'device':32s} {'force (N)':>10s} {'torque (mN m)':>14s}  source"]
    for r in report["rows"]:
        t = "-" if r["torque"] is None else f"{1000 * r['torque']:.3g}"
        lines.append(f"{r['device']:32s} {r['force']:10.3g} {t:>14s}  {r['source']}")
    f, m = report["force"], report["torque"]
    lines.append(f"  prototype guaranteed continuous: {f['continuous']:.3g} N "
                 f"({f['binding_motor']}), {1000 * m['continuous']:.3g} mN m "
                 f"({m['binding_motor']}); perpendicular to the stylus "
                 f"{1000 * m['transverse_continuous']:.3g} / {1000 * m['transverse_peak']:.3g}"
                 f" mN m (continuous / peak)")
    dr = report["through_drives"]
    lines.append(f"  through the drives (+-5 V D/A, B.1-B.3): {dr['force']:.3g} N "
                 f"({dr['binding_motor']}), {1000 * dr['torque']:.3g} mN m")
    r = report["resolution"]
    lines.append(f"  resolution: {1000 * r['position']:.3g} mm, "
                 f"{np.degrees(r['orientation']):.3g} deg (worst case); force GII "
                 f"{report['isotropy']['force_gii']:.3g}")
    return "\n".join(lines)
