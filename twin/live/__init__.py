"""Seeing the twin: the robots' geometry and frames for Foxglove (``scene``, ``frames``,
``arrows``), the layout (``layout``), and the live view of a run (``pacing``, ``server``):
``twin run SCENARIO --live`` paces the loop to the wall clock and serves it over Foxglove's
WebSocket protocol while the log is written as usual.  Imports MuJoCo (``scene``,
``frames``) and foxglove-sdk; docs/logging.md and docs/teleop.md ("Live view")."""

from twin.log.ticks import TELEOP_LAYOUT as _L

#: The Foxglove-facing topics of a ``twin run`` log and live view: every pose, joint-state,
#: motors and wrench topic of the tick layout.
TOPICS = tuple(tl.topic for tl in _L.topics if tl.kind in ("pose", "joint_state", "motors",
                                                            "wrench"))
