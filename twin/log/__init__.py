"""MCAP run logs of the twin (log format 5): ``RunLogger`` writes one ``.mcap`` file per run
from blocks of tick rows, ``read_run`` reads it back (also when the run was killed).  Format,
Foxglove topics and guarantees: docs/logging.md.

    from twin.log import RunLogger, read_run, TELEOP_LAYOUT
    with RunLogger("runs/a.mcap", metadata={"scenario": "free", "seed": 1}) as log:
        log.write_block(rows)                    # (n, TELEOP_LAYOUT.width) float64
    run = read_run("runs/a.mcap")
    run.series("/slave/pose")["pose.position"]   # (N, 3), every row
    run.resolution                               # twin run's rounding (None: exact)

This package imports neither mujoco nor the simulator.
"""

from .reader import LogError, LogMissingError, LogTruncatedWarning, Run, read_run
from .resolution import QUANTUM, Resolution, teleop_resolution
from .schemas import (
    EVENTS_TOPIC,
    FOXGLOVE_LOG_LEVELS,
    LEVELS,
    LOG_FORMAT,
    TF_TOPIC,
    TICKS_TOPIC,
    LogFormatError,
    LogValidationError,
    decode_metadata_value,
    encode_metadata_value,
)
from .ticks import MASTER_JOINTS, SLAVE_JOINTS, TELEOP_LAYOUT, TickLayout, TopicLayout
from .writer import RunLogger, library_versions

__all__ = [
    "EVENTS_TOPIC",
    "FOXGLOVE_LOG_LEVELS",
    "LEVELS",
    "LOG_FORMAT",
    "MASTER_JOINTS",
    "QUANTUM",
    "SLAVE_JOINTS",
    "TELEOP_LAYOUT",
    "TF_TOPIC",
    "TICKS_TOPIC",
    "LogError",
    "LogFormatError",
    "LogMissingError",
    "LogTruncatedWarning",
    "LogValidationError",
    "Resolution",
    "Run",
    "RunLogger",
    "TickLayout",
    "TopicLayout",
    "decode_metadata_value",
    "encode_metadata_value",
    "library_versions",
    "read_run",
    "teleop_resolution",
]
