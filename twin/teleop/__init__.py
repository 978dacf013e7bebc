"""The coupled teleoperation runtime: the compiled loop (kernel), its Python driver (loop),
the safety layer and ``twin run`` (run).  Imports MuJoCo."""

from .loop import (
    BLOCK_TICKS,
    RUN_TICKS,
    SLAVE_COUNTS_PER_REV,
    SPEED_EVENT_TICKS,
    TF_FRAMES,
    LoopConfig,
    Push,
    TeleopLoop,
    static_frames,
)
from .run import RowsSink, run_scenario
from .safety import Watchdog, watchdog_check

__all__ = [
    "BLOCK_TICKS", "LoopConfig", "Push", "RUN_TICKS", "RowsSink", "SLAVE_COUNTS_PER_REV",
    "SPEED_EVENT_TICKS", "TF_FRAMES", "TeleopLoop", "Watchdog", "run_scenario",
    "static_frames", "watchdog_check",
]
