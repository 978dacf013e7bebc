"""The rigid master-to-slave map: poses from {B} into {0}, wrenches back from {0} into {B}.

A stylus displacement from the master's home pose, ``dp = p - p_home`` and
``dR = R R_home^T`` (both in {B}), commands the slave tool ``p = p_ready + s R_map dp`` and
``R = (R_map dR R_map^T) R_ready`` in the slave base frame {0}.  The default ``R_map`` lets
an operator standing in front of the master (facing -k) drive the arm as if standing behind
it (facing +x0): pushing the stylus away (-k) moves the tool away from the base (+x0), up
(j) moves it up (z0), right (+i) moves it right (-y0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twin._jit import njit
from twin._types import ArrayLike, FloatArray
from twin.kinematics import CrsA465, HapticMaster
from twin.kinematics._mat3 import mat3_mul, mat3_mul_bt, mat3_vec, mat3t_vec
from twin.kinematics._validate import check_rotation

#: Columns: images in {0} of the master axes i, j, k.
R_MAP_DEFAULT = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: The slave's ready posture (Table 5.1 angles): upper arm up, forearm forward, tool down;
#: the CRS model's ``home`` keyframe.
Q_READY = np.array([0.0, np.pi / 2, 0.0, 0.0, -np.pi / 2, 0.0])


@njit
def map_pose(R_map, T_home, T_ready, scale, T_B_6, T_out, work=None):
    """``T_out = T_0_6`` commanded for the master stylus pose ``T_B_6`` (the map above).

    The products are written out (twin.kinematics._mat3), associated as in the map's
    definition: ``((R_map dR) R_map^T) R_ready``.  ``work`` (4, 3, 3) float: work space,
    allocated when not given (the loop gives its own: four allocations are ~0.25 us
    there); another shape is refused."""
    if work is None:
        work = np.empty((4, 3, 3))
    elif work.shape[0] != 4 or work.shape[1] != 3 or work.shape[2] != 3:
        raise ValueError("map_pose: work must be of shape (4, 3, 3)")
    dR, A, B = work[0], work[1], work[2]
    mat3_mul_bt(T_B_6, T_home, dR)  # the upper-left 3x3 blocks: R H^T
    mat3_mul(R_map, dR, A)
    mat3_mul_bt(A, R_map, B)
    mat3_mul(B, T_ready, A)
    dp = work[3, 0]
    for i in range(3):
        dp[i] = T_B_6[i, 3] - T_home[i, 3]
    mat3_vec(R_map, dp, dp)
    for i in range(3):
        for j in range(3):
            T_out[i, j] = A[i, j]
        T_out[i, 3] = T_ready[i, 3] + scale * dp[i]
        T_out[3, i] = 0.0
    T_out[3, 3] = 1.0


@njit
def map_wrench(R_map, w_0, w_B):
    """A wrench [f; m] in {0} expressed in {B}: ``R_map^T`` applied to each half."""
    mat3t_vec(R_map, w_0[:3], w_B[:3])
    mat3t_vec(R_map, w_0[3:], w_B[3:])


@dataclass
class TeleopMap:
    """Rigid map with position scale ``scale`` (slave m per master m)."""

    scale: float = 1.0
    R_map: FloatArray = field(default_factory=lambda: R_MAP_DEFAULT.copy())
    T_master_home: FloatArray = field(default_factory=lambda: HapticMaster().home_pose.copy())
    T_slave_ready: FloatArray = field(default_factory=lambda: CrsA465().forward(Q_READY))

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and 0.0 < self.scale <= 10.0):
            raise ValueError(f"scale: must be in (0, 10] slave m per master m, got {self.scale}")
        self.R_map = np.asarray(self.R_map, float)
        if self.R_map.shape != (3, 3):
            raise ValueError(f"R_map: expected shape (3, 3), got {self.R_map.shape}")
        check_rotation("R_map", self.R_map)
        self.R_map = np.ascontiguousarray(self.R_map)
        self.T_master_home = np.ascontiguousarray(self.T_master_home, dtype=float)
        self.T_slave_ready = np.ascontiguousarray(self.T_slave_ready, dtype=float)

    def master_to_slave(self, T_B_6: ArrayLike) -> FloatArray:
        """Slave tool target ``T_0_6`` for the master stylus pose ``T_B_6``."""
        T = np.empty((4, 4))
        map_pose(self.R_map, self.T_master_home, self.T_slave_ready, float(self.scale),
                 np.ascontiguousarray(T_B_6, dtype=float), T)
        return T

    def slave_to_master_pose(self, T_0_6: FloatArray) -> FloatArray:
        """Inverse of ``master_to_slave`` (to compare master and slave in one frame)."""
        Rm, H, S = self.R_map, self.T_master_home, self.T_slave_ready
        T = np.eye(4)
        T[:3, :3] = Rm.T @ (T_0_6[:3, :3] @ S[:3, :3].T) @ Rm @ H[:3, :3]
        T[:3, 3] = H[:3, 3] + Rm.T @ (T_0_6[:3, 3] - S[:3, 3]) / self.scale
        return T

    def wrench_to_master(self, w_0: ArrayLike) -> FloatArray:
        """A wrench [f; m] in {0} expressed in {B} (rotation only; scaling is the renderer's)."""
        out = np.empty(6)
        map_wrench(self.R_map, np.ascontiguousarray(w_0, dtype=float), out)
        return out
