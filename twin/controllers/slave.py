"""Slave controller: pose target -> IK branch kept by ``select`` -> reference -> joint PD (5.53).

(5.53): tau = Kp (theta_d - theta) - Kd s / (1 + tau_f s) [theta], the derivative acting on
the measured angle through a first-order low-pass.  Discretised with backward Euler at the
control period dt: v_k = (tau_f v_{k-1} + theta_k - theta_{k-1}) / (tau_f + dt).

Gains (SI) are tuned to the MuJoCo model rather than copied from Table 5.2, whose numbers are
in the CRS drive's own units (they cannot be N m/rad: Kp = 2.5 N m/rad would not hold the
upper arm against 10.6 N m of gravity).  Each joint gets a natural frequency ``omega`` and
damping ratio ``zeta`` on the model's joint inertia at the ready pose:
Kp = I omega^2, Kd = 2 zeta I omega.  With PD on the measured angle the steady tracking lag
is Kd / Kp = 2 zeta / omega: omega = 80 rad/s, zeta = 0.7 gives 17.5 ms.

Kernels (``twin._jit.njit``; the classes below and the compiled loop both call them):

* ``sigmoid_step(prm, start, goal, sc, target, t, out)``: one call of the smoother (below);
  ``prm`` = [duration, steepness, lo, span], ``sc`` = [t0, has_goal] (state).
* ``slave_set_target(geom, limits, weights, prm, st, T_0_6, Q, q) -> bool``: IK, branch
  selection and the speed limit; ``Q`` (8, 6) and ``q`` (6,) are scratch.
* ``slave_torques(prm, st, sm_prm, sm_start, sm_goal, sm_sc, theta, t, tau_g, tau)``: the
  reference, (5.53) and the feed-forward ``tau_g`` (N m, gravity at ``theta``), clipped.

State ``st`` (float64, :data:`SLAVE_STATE_SIZE`): q_cmd [0:6], q_ref [6:12], previous theta
[12:18], velocity estimate [18:24], has_prev [24], unreachable [25], speed_limited [26].
Parameters ``prm`` (:data:`SLAVE_PARAM_SIZE`): Kp [0:6], Kd [6:12], max_speed [12:18],
torque_limit [18:24], tau_f [24], dt [25], command period [26], gravity_ff [27],
smoothing (1 = sigmoid) [28].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from twin._jit import njit
from twin._types import ArrayLike, FloatArray, TorqueModel
from twin.kinematics import CrsA465
from twin.kinematics._crs_kernels import crs_inverse, crs_select

#: Joint inertias (kg m^2) of models/crs_a465.xml at the ready pose (diagonal of the mass
#: matrix, armature included), for the gain design above.
MODEL_INERTIA = np.array([0.4078, 1.1768, 0.3827, 0.03566, 0.0319, 0.02030])

SLAVE_STATE_SIZE = 27
SLAVE_PARAM_SIZE = 29


def design_gains(omega: float = 80.0, zeta: float = 0.7,
                 inertia: ArrayLike = MODEL_INERTIA) -> tuple[FloatArray, FloatArray]:
    """(Kp, Kd) per joint for natural frequency ``omega`` (rad/s) and damping ``zeta``."""
    inertia = np.asarray(inertia, float)
    return inertia * omega**2, 2.0 * zeta * inertia * omega


# -- kernels ------------------------------------------------------------------------------------
@njit
def sigmoid_blend(prm, s):
    """Normalised logistic: 0 at s <= 0, 1 at s >= 1 (``prm`` as in ``sigmoid_step``)."""
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return (1.0 / (1.0 + math.exp(-prm[1] * (s - 0.5))) - prm[2]) / prm[3]


@njit
def sigmoid_value(prm, start, goal, sc, t, out):
    b = sigmoid_blend(prm, (t - sc[0]) / prm[0])
    for i in range(out.size):
        out[i] = start[i] + b * (goal[i] - start[i])


@njit
def sigmoid_step(prm, start, goal, sc, target, t, out):
    """The smoother's reference at ``t`` for the latest set-point ``target`` (into out)."""
    n = target.size
    if sc[1] == 0.0:
        for i in range(n):
            start[i] = target[i]
            goal[i] = target[i]
            out[i] = target[i]
        sc[0] = t - prm[0]
        sc[1] = 1.0
        return
    if t - sc[0] >= prm[0]:  # the running blend has finished: a new set-point starts one
        same = True
        for i in range(n):
            if target[i] != goal[i]:
                same = False
                break
        if not same:
            for i in range(n):
                start[i] = goal[i]
                goal[i] = target[i]
            sc[0] = t
    sigmoid_value(prm, start, goal, sc, t, out)


@njit
def slave_set_target(geom, limits, weights, prm, st, T_0_6, Q, q):
    """New pose target: the in-limit IK branch nearest the last command, shortened along the
    same joint-space direction if it would move a joint faster than max_speed.  Returns
    False (command kept, unreachable flag set) when no in-limit solution exists."""
    crs_inverse(geom, T_0_6, Q)
    found = crs_select(Q, st[0:6], limits, weights, q)
    if not found:
        st[25] = 1.0
        return False
    for i in range(6):
        if not math.isfinite(q[i]):
            st[25] = 1.0
            return False
    st[25] = 0.0
    ratio = -math.inf
    for i in range(6):
        r = abs(q[i] - st[i]) / (prm[12 + i] * prm[26])
        if r > ratio or r != r:
            ratio = r
    limited = ratio > 1.0
    st[26] = 1.0 if limited else 0.0
    for i in range(6):
        st[i] = st[i] + (q[i] - st[i]) / ratio if limited else q[i]
    return True


@njit
def slave_torques(prm, st, sm_prm, sm_start, sm_goal, sm_sc, theta, t, tau_g, tau):
    """(5.53) on measured angles ``theta`` (rad) at time ``t`` (s), plus ``tau_g`` if
    gravity_ff; clipped to the torque limits (N m)."""
    ref = st[6:12]
    if prm[28] != 0.0:
        sigmoid_step(sm_prm, sm_start, sm_goal, sm_sc, st[0:6], t, ref)
    else:
        for i in range(6):
            ref[i] = st[i]
    if st[24] == 0.0:
        for i in range(6):
            st[12 + i] = theta[i]
        st[24] = 1.0
    tf, dt = prm[24], prm[25]
    for i in range(6):
        v = (tf * st[18 + i] + (theta[i] - st[12 + i])) / (tf + dt)
        st[18 + i] = v
        st[12 + i] = theta[i]
        x = prm[i] * (ref[i] - theta[i]) - prm[6 + i] * v
        if prm[27] != 0.0:
            x = x + tau_g[i]
        lim = prm[18 + i]
        tau[i] = -lim if x < -lim else (lim if x > lim else x)


# -- Python API ---------------------------------------------------------------------------------
@dataclass
class SigmoidSmoother:
    """Reference smoothing of §6.1 (footnote 1): a change of set-point is followed by a
    sigmoid blend from the previous set-point to the new one, lasting ``duration`` s.
    Set-points that arrive while a blend runs are not blended in mid-way (a restart would
    start again with zero slope every tick and never catch up): when the blend ends, the
    latest set-point starts the next one.  The reference therefore moves in smooth steps
    and lags the commands by up to about two blend durations.

    ``duration`` (0.2 s) and ``steepness`` (10, the logistic slope over the unit blend,
    normalised to start at 0 and end at 1) are estimates: the thesis gives neither.
    """

    duration: float = 0.2
    steepness: float = 10.0
    size: int = 6

    def __post_init__(self) -> None:
        if not (self.duration > 0 and np.isfinite(self.duration)):
            raise ValueError(f"duration: must be a positive time in s, got {self.duration}")
        if not (self.steepness > 0 and np.isfinite(self.steepness)):
            raise ValueError(f"steepness: must be positive, got {self.steepness}")
        k = self.steepness
        lo = 1.0 / (1.0 + math.exp(k / 2))
        self.kernel_params = np.array([self.duration, k, lo,
                                       1.0 / (1.0 + math.exp(-k / 2)) - lo])
        self.start = np.zeros(self.size)
        self.goal = np.zeros(self.size)
        self.scalars = np.zeros(2)  # [t0, has_goal]

    def blend(self, s: float) -> float:
        """Normalised logistic: 0 at s <= 0, 1 at s >= 1."""
        return sigmoid_blend(self.kernel_params, float(s))

    def __call__(self, target: ArrayLike, t: float) -> FloatArray:
        target = np.ascontiguousarray(target, dtype=float)
        if target.shape != (self.size,):
            raise ValueError(f"target: expected shape ({self.size},), got {target.shape}")
        out = np.empty(self.size)
        sigmoid_step(self.kernel_params, self.start, self.goal, self.scalars, target,
                     float(t), out)
        return out

    def value(self, t: float) -> FloatArray:
        out = np.empty(self.size)
        sigmoid_value(self.kernel_params, self.start, self.goal, self.scalars, float(t), out)
        return out


@dataclass
class SlaveConfig:
    omega: float = 80.0
    zeta: float = 0.7
    #: Derivative filter time constant (s): a 500 rad/s cut-off, six times the PD's 80 rad/s
    #: bandwidth, so the filter adds little phase there; an estimate (Table 5.2 has none).
    tau_f: float = 0.002
    gravity_ff: bool = True
    smoothing: str = "none"  # "none" | "sigmoid"
    sigmoid_duration: float = 0.2
    torque_limit: FloatArray = field(
        default_factory=lambda: np.array([60.0, 100.0, 50.0, 8.0, 8.0, 4.0]))
    #: Joint speed limits (rad/s): public CRS figures, 180 deg/s (J1-J3), 171 deg/s
    #: (J4-J6), as in models/crs_a465.xml's custom numerics.
    max_speed: FloatArray = field(
        default_factory=lambda: np.radians([180.0, 180.0, 180.0, 171.0, 171.0, 171.0]))

    def validate(self) -> None:
        if self.smoothing not in ("none", "sigmoid"):
            raise ValueError(f"smoothing: {self.smoothing!r} is not valid; choose one of "
                             "['none', 'sigmoid']")
        for name in ("omega", "zeta", "tau_f"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be positive, got {v}")


class SlaveController:
    """Joint-space PD of the CRS A465 on the IK of mapped master poses.

    The controller sees measured joint angles (from the arm's encoders) and, optionally, a
    gravity model (``gravity(q) -> tau``, the feed-forward); it outputs joint torques.
    Its state lives in ``kernel_state`` (layout in the module docstring), shared with the
    compiled loop.
    """

    def __init__(self, dt: float, config: SlaveConfig | None = None, q0: ArrayLike | None = None,
                 gravity: TorqueModel | None = None, command_period: float | None = None) -> None:
        self.cfg = SlaveConfig() if config is None else config
        self.cfg.validate()
        self.dt = float(dt)
        self.arm = CrsA465()
        self.kp, self.kd = design_gains(self.cfg.omega, self.cfg.zeta)
        self.gravity = gravity
        self.period = self.dt if command_period is None else float(command_period)
        cfg = self.cfg
        self.kernel_params = np.concatenate([
            self.kp, self.kd, np.asarray(cfg.max_speed, float),
            np.asarray(cfg.torque_limit, float),
            [cfg.tau_f, self.dt, self.period,
             float(bool(cfg.gravity_ff) and gravity is not None),
             1.0 if cfg.smoothing == "sigmoid" else 0.0]])
        self.kernel_state = np.zeros(SLAVE_STATE_SIZE)
        q0 = np.array(q0 if q0 is not None else [0, np.pi / 2, 0, 0, -np.pi / 2, 0.0], float)
        self.kernel_state[0:6] = q0
        self.kernel_state[6:12] = q0
        self.smoother = SigmoidSmoother(cfg.sigmoid_duration)
        self._Q, self._q = np.empty((8, 6)), np.empty(6)
        self._zero6 = np.zeros(6)
        arm = self.arm  # the kernels' views of the arm, fetched once (each is a copy)
        self._arm_arrays = (arm.kernel_geometry, arm.kernel_limits, arm.kernel_weights)

    # state views
    @property
    def q_cmd(self) -> FloatArray:
        """The joint command (rad) the PD tracks (before smoothing)."""
        return self.kernel_state[0:6].copy()

    @property
    def q_ref(self) -> FloatArray:
        """The PD reference of the last ``torques`` call (rad)."""
        return self.kernel_state[6:12].copy()

    @property
    def velocity_estimate(self) -> FloatArray:
        return self.kernel_state[18:24].copy()

    @property
    def unreachable(self) -> bool:
        return bool(self.kernel_state[25])

    @property
    def speed_limited(self) -> bool:
        return bool(self.kernel_state[26])

    def set_target(self, T_0_6: ArrayLike) -> bool:
        """New pose target; keeps the IK branch nearest the last command (within the joint
        limits: ``select`` returns no solution outside them).  Returns False, and keeps the
        last reachable command, when no in-limit solution exists.  A command that would
        move a joint faster than ``max_speed`` is shortened along the same joint-space
        direction (``speed_limited`` tells)."""
        T = np.ascontiguousarray(T_0_6, dtype=float)
        geom, limits, weights = self._arm_arrays
        return bool(slave_set_target(geom, limits, weights, self.kernel_params,
                                     self.kernel_state, T, self._Q, self._q))

    def torques(self, theta: ArrayLike, t: float) -> FloatArray:
        """(5.53) on measured angles ``theta`` at time ``t``, plus gravity feed-forward."""
        theta = np.ascontiguousarray(theta, dtype=float)
        tau_g = (np.asarray(self.gravity(theta), float)
                 if self.cfg.gravity_ff and self.gravity is not None else self._zero6)
        prm = self.kernel_params
        tau = np.empty(6)
        sm = self.smoother
        slave_torques(prm, self.kernel_state, sm.kernel_params, sm.start, sm.goal, sm.scalars,
                      theta, float(t), tau_g, tau)
        return tau
