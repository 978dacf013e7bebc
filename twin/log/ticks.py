"""The tick record: one float64 row per control tick, the unit of the full-rate log.

The loop writes one row per 1 kHz tick into a preallocated ``(block, width)`` array; the
logger stores blocks of rows (every value of every tick) and derives the Foxglove-facing
topics from them.  A :class:`TickLayout` names the columns: each logical topic (the topics
of the JSON logs before log format 2, e.g. ``/slave/pose``) is a list of fields, each field
a run of columns.  Every value in a row describes the state at the row's time ``t``.

Integer fields (encoder counts) are stored as float64: exact for |n| < 2**53.

A layout is stored in every log (``TickLayout.to_dict``), so a log describes its own rows.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

__all__ = ["TopicLayout", "TickLayout", "TELEOP_LAYOUT", "MASTER_JOINTS", "SLAVE_JOINTS"]

MASTER_JOINTS = ("A1", "A2", "A3", "A4", "A5", "A6", "A7")
SLAVE_JOINTS = ("J1", "J2", "J3", "J4", "J5", "J6")


@dataclass(frozen=True)
class TopicLayout:
    """One logical topic of the row.

    Attributes:
        topic: the topic name (``/slave/pose``).
        kind: ``joint_state``, ``motors``, ``pose``, ``wrench``, ``scalar``: how it maps onto
            a Foxglove schema.
        fields: ``(name, width)`` pairs; ``pose`` fields are ``pose.position`` (3) and
            ``pose.orientation`` (4, quaternion x, y, z, w).
        frame: the frame a pose or wrench is expressed in ("" if none).
        names: joint names of a ``joint_state`` topic.
        integer: fields that hold whole numbers.
        description: one line for the channel metadata.
        integrates: ``(field, rate)`` pairs of fields of this topic such that
            ``field[k] == field[k-1] + dt * rate[k]`` exactly (semi-implicit Euler, as MuJoCo
            integrates joint positions); the log codec uses it as a predictor (a hint only:
            a pair that does not hold costs size, never correctness).
        scales: ``(field, topic, ref)`` triples: each column ``j`` of ``field`` is a constant
            multiple of column ``j`` of ``topic``'s field ``ref``, ``field[k] == c_j *
            ref[k]`` in float64 exactly (a motor's torque ``kt * current``); the log codec's
            PRODUCT predictor (a hint too).
    """

    topic: str
    kind: str
    fields: tuple[tuple[str, int], ...]
    frame: str = ""
    names: tuple[str, ...] = ()
    integer: tuple[str, ...] = ()
    description: str = ""
    integrates: tuple[tuple[str, str], ...] = ()
    scales: tuple[tuple[str, str, str], ...] = ()


@dataclass(frozen=True)
class TickLayout:
    """Column layout of the tick row: column 0 is ``t`` (s), then each topic's fields."""

    topics: tuple[TopicLayout, ...]
    offsets: dict = field(init=False, repr=False, compare=False)
    width: int = field(init=False)

    def __post_init__(self):
        offsets, col = {}, 1
        for tl in self.topics:
            for name, width in tl.fields:
                offsets[(tl.topic, name)] = (col, width)
                col += width
        object.__setattr__(self, "offsets", offsets)
        object.__setattr__(self, "width", col)

    def column(self, topic: str, name: str) -> int:
        """First column of a field."""
        try:
            return self.offsets[(topic, name)][0]
        except KeyError:
            known = sorted(f"{t}:{n}" for t, n in self.offsets)
            raise KeyError(f"{topic}:{name} is not in the tick layout; known: {known}") from None

    def topic(self, topic: str) -> TopicLayout:
        for tl in self.topics:
            if tl.topic == topic:
                return tl
        raise KeyError(f"{topic} is not in the tick layout; known: "
                       f"{[tl.topic for tl in self.topics]}")

    def to_dict(self) -> dict:
        """JSON-ready description (what a log stores; :meth:`from_dict` rebuilds it)."""
        return {"width": self.width, "topics": [
            {"topic": tl.topic, "kind": tl.kind, "fields": [list(f) for f in tl.fields],
             "frame": tl.frame, "names": list(tl.names), "integer": list(tl.integer),
             "description": tl.description, "integrates": [list(p) for p in tl.integrates],
             "scales": [list(p) for p in tl.scales]}
            for tl in self.topics]}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), separators=(",", ":"))

    @classmethod
    def from_dict(cls, d: dict) -> TickLayout:
        """The layout described by ``d`` (from :meth:`to_dict`); ValueError if inconsistent."""
        try:
            layout = cls(tuple(
                TopicLayout(t["topic"], t["kind"], tuple((str(n), int(w)) for n, w in t["fields"]),
                            t.get("frame", ""), tuple(t.get("names", ())),
                            tuple(t.get("integer", ())), t.get("description", ""),
                            tuple((str(a), str(b)) for a, b in t.get("integrates", ())),
                            tuple((str(a), str(b), str(c)) for a, b, c in t.get("scales", ())))
                for t in d["topics"]))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"malformed tick layout: {e!r}") from None
        if "width" in d and d["width"] != layout.width:
            raise ValueError(f"malformed tick layout: width {d['width']} but the fields add "
                             f"up to {layout.width}")
        return layout

    @classmethod
    def from_json(cls, text: str) -> TickLayout:
        return cls.from_dict(json.loads(text))


def _pose(topic, frame, description):
    return TopicLayout(topic, "pose", (("pose.position", 3), ("pose.orientation", 4)), frame,
                       description=description)


#: The teleoperation loop's row (twin.teleop): 143 columns.
TELEOP_LAYOUT = TickLayout((
    TopicLayout("/master/joint_state", "joint_state",
                (("position", 7), ("velocity", 7), ("effort", 7)), names=MASTER_JOINTS,
                description="master motor angles A1..A7 (rad), rates (rad/s), motor torques "
                            "applied (N m)", integrates=(("position", "velocity"),),
                scales=(("effort", "/master/motors", "current"),)),  # kt * current
    TopicLayout("/master/motors", "motors", (("current", 7), ("voltage", 7), ("counts", 7)),
                names=MASTER_JOINTS, integer=("counts",),
                description="drive currents delivered (A), command voltages signed by the "
                            "direction line (V), encoder counts"),
    _pose("/master/pose", "master_base", "stylus pose T_B_6 estimated from the counts"),
    TopicLayout("/master/wrench_cmd", "wrench", (("force", 3), ("torque", 3)), "master_base",
                description="wrench rendered at O6 in {B} after limiting (N, N m)"),
    _pose("/slave/pose_cmd", "slave_base", "slave tool target T_0_6 mapped from the master"),
    _pose("/slave/pose_ref", "slave_base", "forward kinematics of the PD reference"),
    _pose("/slave/pose", "slave_base", "simulated tool pose T_0_6"),
    TopicLayout("/slave/joint_state", "joint_state",
                (("position", 6), ("velocity", 6), ("effort", 6)), names=SLAVE_JOINTS,
                description="slave joint angles (rad), rates (rad/s), torques commanded (N m)",
                integrates=(("position", "velocity"),)),
    TopicLayout("/slave/wrench", "wrench", (("force", 3), ("torque", 3)), "ft_sensor",
                description="F/T sensor reading, tared, sensor frame (N, N m)"),
    TopicLayout("/closure", "scalar", (("violation_max", 1),),
                description="largest loop-closure violation of the master model (m)"),
    _pose("/master/stylus", "master_base", "simulated stylus pose T_B_6 (for /tf)"),
    TopicLayout("/loop/timing", "scalar", (("controller_s", 1),),
                description="wall time of the controller step of the tick (s)"),
    # The two ports of the network between the sides (twin.network, docs/network.md), in the
    # slave's units and base frame {0}: twists [v; w] (m/s, rad/s), wrenches [f; m] about
    # the tool point (N, N m).  Power into the network is master_wrench . master_twist at
    # the master port and -slave_wrench . slave_twist at the slave port.
    TopicLayout("/network", "scalar",
                (("master_twist", 6), ("master_wrench", 6), ("slave_twist", 6),
                 ("slave_wrench", 6), ("energy", 3), ("dissipated", 2), ("age", 2),
                 ("arrived", 2)),
                description="network ports in {0}: master twist (the mapped stylus rate) "
                            "and the wrench the operator puts in (-displayed / scale); "
                            "slave twist (the pose command's rate) and the wrench it puts "
                            "on the environment (-F/T at the tool point); energy [observer "
                            "E = int(P_master - P_slave), int P_master, int P_slave] (J); "
                            "dissipated by the passivity controllers [master, slave] (J); "
                            "age of the packet in use [at master, at slave] (s, NaN: none); "
                            "arrived [at master, at slave] (1: a new packet this tick)"),
))
