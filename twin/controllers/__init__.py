"""Controllers: they see the devices as the real ones are seen (counts and sensor readings in,
drive commands out), never the simulator state.

Each controller's maths is a compiled kernel (``master_estimate``, ``master_render``,
``map_pose``, ``map_wrench``, ``slave_set_target``, ``slave_torques``, ``sigmoid_step``) that
the classes below and the compiled loop (twin.teleop) both call.
"""

from .mapping import Q_READY, R_MAP_DEFAULT, TeleopMap, map_pose, map_wrench
from .master import (
    MasterConfig,
    MasterController,
    MasterOutput,
    limit_by_scaling,
    master_estimate,
    master_render,
)
from .slave import (
    MODEL_INERTIA,
    SigmoidSmoother,
    SlaveConfig,
    SlaveController,
    design_gains,
    sigmoid_step,
    slave_set_target,
    slave_torques,
)

__all__ = [
    "MODEL_INERTIA", "MasterConfig", "MasterController", "MasterOutput", "Q_READY",
    "R_MAP_DEFAULT", "SigmoidSmoother", "SlaveConfig", "SlaveController", "TeleopMap",
    "design_gains", "limit_by_scaling", "map_pose", "map_wrench", "master_estimate",
    "master_render", "sigmoid_step", "slave_set_target", "slave_torques",
]
