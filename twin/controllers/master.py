"""Master controller: encoder counts in, drive commands out.

counts -> angles (the encoders' decoder) -> ``HapticMaster.forward`` (best-fit stylus pose
and closure residual) -> the force to render, ``w = scale * (slave wrench mapped into {B})``
-> ``tau = joint_torques(q, w)`` (+ the active counterbalance of §6.2.2 if enabled) ->
the whole tau vector scaled down until every motor is within its limit (the direction of
the rendered wrench is kept; clipping motors one by one would render a different wrench)
-> currents ``tau / Kt`` -> the drives' voltages and direction signals.

Kernels (``twin._jit.njit``; :class:`MasterController` and the compiled loop call them):

* ``master_estimate(geom, residual_limit, q, T, last_pose) -> (residual, valid)``: the pose
  of decoded angles ``q``; an invalid reading gets ``T = last_pose`` (held).
* ``master_render(geom, prm, q, have_wrench, wrench_B, tau_g, limit, w_out, tau_out,
  room=None) -> (valid, limit_scale)``: the wrench to render and the motor torques, ``prm``
  = [feedback, force_scale, moment_scale, gravity_comp]; ``tau_g`` the counterbalance (N
  m); ``room`` (n,) float work space (n = ``q.size``), allocated when not given (the
  loop gives its own: an allocation a tick is ~60 ns there); a shorter one is refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from twin._jit import njit
from twin._types import ArrayLike, FloatArray, TorqueModel
from twin.kinematics import HapticMaster
from twin.kinematics._master_kernels import master_forward, master_joint_torques
from twin.kinematics._mat3 import pose_copy


@dataclass
class MasterConfig:
    feedback: bool = True
    #: Rendered force per sensed force: the thesis renders below 1.5 N from its 65 N sensor
    #: (§6.2.2), so the default maps the full sensor range onto 1.5 N.
    force_scale: float = 1.5 / 65.0
    #: Rendered moment per sensed moment (N m per N m) at the tool point: the same ratio as
    #: the force, since the map turns 1:1 (our choice; the thesis renders forces only).
    moment_scale: float = 1.5 / 65.0
    gravity_comp: bool = False
    #: Readings whose closure residual exceeds this (m) are rejected: torques off, last pose
    #: kept.  About ten counts' worth of tip motion along the stylus (0.31 mm per count).
    residual_limit: float = 3e-3
    #: Motor torque limit used for the scaling (N m per motor, A1..A7); defaults to the
    #: stall torques (Table 4.2) when None.
    torque_limit: FloatArray | None = None

    def validate(self) -> None:
        for name in ("force_scale", "moment_scale", "residual_limit"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name}: must be a finite value >= 0, got {v}")

    def kernel_params(self) -> FloatArray:
        return np.array([float(bool(self.feedback)), self.force_scale, self.moment_scale,
                         float(bool(self.gravity_comp))])


@dataclass
class MasterOutput:
    q: FloatArray  # decoded motor angles A1..A7 (rad)
    T_B_6: FloatArray  # best-fit stylus pose
    residual: float  # closure residual (m)
    valid: bool  # reading accepted
    wrench_cmd: FloatArray  # wrench rendered at O6 in {B} after limiting (N, N m)
    tau: FloatArray  # motor torques commanded (N m)
    limit_scale: float  # factor applied to keep every motor within its limit (1 = none)


# -- kernels ------------------------------------------------------------------------------------
@njit
def scale_ratio(tau, limit):
    """max_i |tau_i| / limit_i (NaN if any term is NaN)."""
    ratio = -math.inf
    for i in range(tau.size):
        r = abs(tau[i]) / limit[i]
        if r > ratio or r != r:
            ratio = r
            if r != r:
                break
    return ratio


@njit
def master_estimate(geom, residual_limit, q, T, last_pose):
    residual = master_forward(geom, q, T)
    valid = abs(residual) <= residual_limit
    for i in range(4):
        for k in range(4):
            if not math.isfinite(T[i, k]):
                valid = False
    if valid:
        pose_copy(last_pose, T)
    else:
        pose_copy(T, last_pose)
    return residual, valid


@njit
def master_render(geom, prm, q, have_wrench, wrench_B, tau_g, limit, w_out, tau_out,
                  room=None):
    n = q.size
    any_w = False
    for i in range(6):
        w_out[i] = 0.0
    if prm[0] != 0.0 and have_wrench:
        for i in range(3):
            w_out[i] = prm[1] * wrench_B[i]
            w_out[3 + i] = prm[2] * wrench_B[3 + i]
        for i in range(6):
            if w_out[i] != 0.0:
                any_w = True
    if any_w:
        master_joint_torques(geom, q, w_out, tau_out)
    else:
        for i in range(n):
            tau_out[i] = 0.0
    grav = prm[3] != 0.0
    finite = True
    for i in range(n):
        if not math.isfinite(tau_out[i]) or (grav and not math.isfinite(tau_g[i])):
            finite = False
    if not finite:  # singular J^T J
        w_out[:] = 0.0
        tau_out[:] = 0.0
        return False, 1.0
    if grav:
        # The counterbalance is served first; the rendered wrench is scaled within what is
        # left, so its direction is kept and the logged wrench is the one rendered.
        short = False
        for i in range(n):
            if limit[i] - abs(tau_g[i]) < 0.0:
                short = True
        if short:  # gravity alone exceeds a motor: scale everything, render nothing
            ratio = scale_ratio(tau_g, limit)
            for i in range(n):
                tau_out[i] = tau_g[i] if ratio <= 1.0 else tau_g[i] / ratio
            w_out[:] = 0.0
            return True, 0.0
    if room is None:
        room = np.empty(n)
    elif room.size < n:
        raise ValueError("master_render: room must hold q.size values")
    for i in range(n):
        r = limit[i] - abs(tau_g[i]) if grav else limit[i] - 0.0
        room[i] = r if r > 1e-300 else 1e-300
    ratio = scale_ratio(tau_out, room)
    factor = 1.0
    if ratio > 1.0:
        factor = 1.0 / ratio
        for i in range(n):
            tau_out[i] = tau_out[i] / ratio
        for i in range(6):
            w_out[i] = w_out[i] * factor
    if grav:
        for i in range(n):
            tau_out[i] = tau_out[i] + tau_g[i]
    else:
        for i in range(n):
            tau_out[i] = tau_out[i] + 0.0
    return True, factor


# -- Python API ---------------------------------------------------------------------------------
def limit_by_scaling(tau: ArrayLike, limit: ArrayLike) -> tuple[FloatArray, float]:
    """Scale the whole vector so that every |tau_i| <= limit_i; returns (tau, factor)."""
    tau = np.asarray(tau, float)
    ratio = scale_ratio(np.ascontiguousarray(tau), np.ascontiguousarray(limit, dtype=float))
    if ratio <= 1.0:
        return tau, 1.0
    return tau / ratio, 1.0 / ratio


class CountDecoder(Protocol):
    """What :class:`MasterController` needs of its encoders (e.g. ``twin.hardware.EncoderBank``):
    counts in, motor angles (rad) out."""

    def decode(self, counts: ArrayLike) -> FloatArray: ...


class MasterController:
    """Stylus pose and force rendering from encoder counts.

    Args:
        encoders: decoder with ``decode(counts) -> angles`` (A1..A7, rad).
        stall_torque: per-motor torque limit (N m).
        config: rendering options.
        gravity: optional ``gravity(q) -> tau`` counterbalance model.
        kinematics: the analytic master (default: the prototype).
    """

    def __init__(self, encoders: CountDecoder, stall_torque: ArrayLike,
                 config: MasterConfig | None = None, gravity: TorqueModel | None = None,
                 kinematics: HapticMaster | None = None) -> None:
        self.cfg = MasterConfig() if config is None else config
        self.cfg.validate()
        self.kin = HapticMaster() if kinematics is None else kinematics
        self.encoders = encoders
        self.limit = np.ascontiguousarray(self.cfg.torque_limit if self.cfg.torque_limit
                                          is not None else stall_torque, dtype=float)
        self.gravity = gravity
        self.kernel_params = self.cfg.kernel_params()
        if gravity is None:
            self.kernel_params[3] = 0.0
        #: The last accepted stylus pose (kernel state, shared with the compiled loop).
        self.kernel_last_pose = self.kin.home_pose.copy()
        self._zero7 = np.zeros(7)

    @property
    def last_pose(self) -> FloatArray:
        """The last accepted stylus pose (held while readings are rejected)."""
        return self.kernel_last_pose.copy()

    def step(self, counts: ArrayLike, wrench_B: ArrayLike | None) -> MasterOutput:
        """One control tick: ``counts`` (A1..A7) and the slave wrench already expressed in
        {B} at the point mapped to O6 (N, N m; None: nothing to render)."""
        q = np.ascontiguousarray(self.encoders.decode(counts), dtype=float)
        T = np.empty((4, 4))
        geom = self.kin.kernel_geometry
        residual, valid = master_estimate(geom, self.cfg.residual_limit, q, T,
                                          self.kernel_last_pose)
        w, tau = np.zeros(6), np.zeros(7)
        if not valid:
            return MasterOutput(q, T, float(residual), False, w, tau, 1.0)
        tau_g = self._zero7
        if self.kernel_params[3]:
            tau_g = np.ascontiguousarray(self.gravity(q), dtype=float)
        have = wrench_B is not None
        wB = np.ascontiguousarray(wrench_B if have else np.zeros(6), dtype=float)
        ok, factor = master_render(geom, self.kernel_params, q, have, wB, tau_g, self.limit, w,
                                   tau)
        return MasterOutput(q, T, float(residual), bool(ok), w, tau, float(factor))
