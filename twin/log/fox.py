"""The Foxglove-facing topics of a run log: protobuf messages with the schemas of foxglove-sdk.

The schemas (``FileDescriptorSet`` bytes, MCAP schema encoding ``protobuf``) come from
``foxglove.messages.X.get_schema()`` of the pinned foxglove-sdk.  The wrench topics use
``twin.Wrench`` (timestamp, frame_id, force and torque as ``foxglove.Vector3``): Foxglove has
no wrench schema, and one message per wrench keeps both vectors plottable under one topic
(``/slave/wrench.force.x``); its descriptor is built here from foxglove-sdk's own
``Vector3.proto`` and ``timestamp.proto`` descriptors plus a four-field message.

The messages are encoded here, not with foxglove-sdk's ``Message(...).encode()``: that costs
4-19 us per message of Python object building, held under the GIL on the writer thread.
Each topic's message after its timestamp is a byte template with the row's doubles at fixed
places; the writer's compiled kernel (``twin.log._kernels.block_records``) fills it and
the timestamp in without the GIL, and :meth:`FoxgloveTopics.encode` is the same in numpy.
The bytes are the standard protobuf wire format of the same schemas: identical to
foxglove-sdk's encoding (tested) except that a double equal to zero is written rather than
left out (proto3 allows both; leaving it out would turn -0.0 into 0.0).
``tests/test_log.py`` decodes them with ``google.protobuf`` against the stored descriptors.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from .ticks import TickLayout, TopicLayout

__all__ = ["FoxgloveTopics", "FrameBatch", "SCHEMAS", "encode_log", "decode_log",
           "parse_message", "published_rows", "round_view", "timestamp_field"]

_D = struct.Struct("<d")


def published_rows(t: np.ndarray, rate: float, last_k: int = -1
                   ) -> tuple[np.ndarray, np.ndarray, int]:
    """Which rows of times ``t`` (s, non-decreasing) the Foxglove-facing topics publish at
    ``rate`` (1/s): the first row of each 1/rate interval after interval ``last_k``, the
    rule of the compiled publisher (``_kernels``: ``floor(t * rate + 1e-6)``; the 1e-6
    keeps a row stamped a hair under a multiple of the interval in it).  Returns (their
    indices, their interval indices, the new ``last_k``).  The one rule of the log's
    writer, its reader and the live server."""
    k = np.floor(np.asarray(t) * rate + 1e-6).astype(np.int64)
    pub = np.flatnonzero(k > np.maximum.accumulate(np.concatenate(([last_k], k[:-1]))))
    return pub, k[pub], int(k[pub[-1]]) if pub.size else last_k

# ------------------------------------------------------------------ protobuf wire format


_SMALL = [bytes((i,)) for i in range(128)]


def varint(n: int) -> bytes:
    """Unsigned LEB128, as protobuf writes varints (n >= 0)."""
    if n < 128:
        return _SMALL[n]
    out = bytearray()
    while n > 0x7F:
        out.append((n & 0x7F) | 0x80)
        n >>= 7
    out.append(n)
    return bytes(out)


def _tag(field: int, wire: int) -> bytes:
    return varint(field << 3 | wire)


def _len_field(field: int, payload: bytes) -> bytes:
    return _tag(field, 2) + varint(len(payload)) + payload


def _string(field: int, text: str) -> bytes:
    return _len_field(field, text.encode())


def timestamp_field(t_ns: int, field: int = 1) -> bytes:
    """A ``google.protobuf.Timestamp`` field (seconds, nanos; zeros left out, as foxglove-sdk
    does) holding ``t_ns`` nanoseconds."""
    sec, nsec = divmod(t_ns, 1_000_000_000)
    body = (b"\x08" + varint(sec) if sec else b"") + (b"\x10" + varint(nsec) if nsec else b"")
    return _tag(field, 2) + varint(len(body)) + body


def parse_message(data: bytes) -> dict[int, list]:
    """A minimal protobuf parser: ``{field number: [values]}``, varints as int, fixed64 as
    float (double), fixed32 as int, length-delimited as bytes (parse again for a nested
    message).  Enough to read back the messages of this module."""
    out: dict[int, list] = {}
    i, n = 0, len(data)
    while i < n:
        key, i = _read_varint(data, i)
        field, wire = key >> 3, key & 7
        if wire == 0:
            value, i = _read_varint(data, i)
        elif wire == 1:
            value = _D.unpack_from(data, i)[0]
            i += 8
        elif wire == 2:
            size, i = _read_varint(data, i)
            value = bytes(data[i:i + size])
            if len(value) != size:
                raise ValueError("truncated protobuf field")
            i += size
        elif wire == 5:
            value = int.from_bytes(data[i:i + 4], "little")
            i += 4
        else:
            raise ValueError(f"protobuf wire type {wire} not supported")
        out.setdefault(field, []).append(value)
    if i != n:
        raise ValueError("truncated protobuf message")
    return out


def _read_varint(data: bytes, i: int) -> tuple[int, int]:
    shift = result = 0
    while True:
        if i >= len(data):
            raise ValueError("truncated protobuf varint")
        b = data[i]
        i += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, i
        shift += 7


# ------------------------------------------------------------------ schemas


def _foxglove_schema(name: str) -> bytes:
    import foxglove.messages as fm

    schema = getattr(fm, name).get_schema()
    if schema.encoding != "protobuf" or schema.name != f"foxglove.{name}":
        raise RuntimeError(f"foxglove-sdk's {name} schema is {schema.name}/{schema.encoding}")
    return bytes(schema.data)


def _files(fds: bytes) -> dict[str, bytes]:
    """The FileDescriptorProto entries of a FileDescriptorSet, by file name."""
    return {parse_message(f)[1][0].decode(): f for f in parse_message(fds).get(1, [])}


def _twin_descriptor_set(name: str, fields) -> bytes:
    """FileDescriptorSet of message ``twin.NAME`` (file ``twin/NAME.proto``) with
    foxglove-sdk's Vector3 and Timestamp files: ``fields`` are ``(name, number, type,
    type_name, repeated)`` (protobuf's FieldDescriptorProto.Type: 1 double, 9 string,
    11 message)."""
    deps = {**_files(_foxglove_schema("Vector3")), **_files(_foxglove_schema("PoseInFrame"))}
    need = ("google/protobuf/timestamp.proto", "foxglove/Vector3.proto")

    def field(name, number, type_, type_name="", repeated=False):
        # FieldDescriptorProto: name 1, number 3, label 4 (1 optional, 3 repeated), type 5,
        # type_name 6, json_name 10
        return (_string(1, name) + _tag(3, 0) + varint(number) + _tag(4, 0)
                + varint(3 if repeated else 1)
                + _tag(5, 0) + varint(type_) + (_string(6, type_name) if type_name else b"")
                + _string(10, "".join(w.capitalize() if i else w
                                      for i, w in enumerate(name.split("_")))))

    message = _string(1, name) + b"".join(_len_field(2, field(*f)) for f in fields)
    file = (_string(1, f"twin/{name}.proto") + _string(2, "twin")
            + b"".join(_string(3, d) for d in need) + _len_field(4, message)
            + _string(12, "proto3"))
    return b"".join(_len_field(1, deps[d]) for d in need) + _len_field(1, file)


def _wrench_descriptor_set() -> bytes:
    """``twin.Wrench``: timestamp 1, frame_id 2, force 3, torque 4 (foxglove.Vector3)."""
    return _twin_descriptor_set("Wrench", [
        ("timestamp", 1, 11, ".google.protobuf.Timestamp"), ("frame_id", 2, 9),
        ("force", 3, 11, ".foxglove.Vector3"), ("torque", 4, 11, ".foxglove.Vector3")])


def _motors_descriptor_set() -> bytes:
    """``twin.Motors``: timestamp 1, name 2, current 3 (A), voltage 4 (V), counts 5 (all
    repeated, one per motor, in the order of ``name``)."""
    return _twin_descriptor_set("Motors", [
        ("timestamp", 1, 11, ".google.protobuf.Timestamp"), ("name", 2, 9, "", True),
        ("current", 3, 1, "", True), ("voltage", 4, 1, "", True), ("counts", 5, 1, "", True)])


class _Schemas(dict):
    """``{schema name: FileDescriptorSet bytes}``, built on first use (imports foxglove)."""

    _names = {"foxglove.PoseInFrame": "PoseInFrame", "foxglove.FrameTransforms":
              "FrameTransforms", "foxglove.JointStates": "JointStates", "foxglove.Log": "Log",
              "foxglove.SceneUpdate": "SceneUpdate"}

    def __missing__(self, key: str) -> bytes:
        if key == "twin.Wrench":
            data = _wrench_descriptor_set()
        elif key == "twin.Motors":
            data = _motors_descriptor_set()
        elif key in self._names:
            data = _foxglove_schema(self._names[key])
        else:
            raise KeyError(key)
        self[key] = data
        return data


#: Schema name -> serialized FileDescriptorSet (MCAP schema encoding ``protobuf``).
SCHEMAS = _Schemas()

#: foxglove.Log levels of the /events levels (foxglove.LogLevel: 1 DEBUG .. 4 ERROR).
_LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4}
_LEVEL_NAMES = {v: k for k, v in _LOG_LEVELS.items()}


def encode_log(t_ns: int, level: str, text: str) -> bytes:
    """A ``foxglove.Log``: timestamp, level, message, name ``twin`` (file and line empty)."""
    return (timestamp_field(t_ns) + _tag(2, 0) + varint(_LOG_LEVELS[level])
            + _string(3, text) + _string(4, "twin"))


def decode_log(data: bytes) -> tuple[int, str, str]:
    """(t_ns, level, text) of a message written by :func:`encode_log`."""
    f = parse_message(data)
    ts = parse_message(f[1][0]) if 1 in f else {}
    t_ns = ts.get(1, [0])[0] * 1_000_000_000 + ts.get(2, [0])[0]
    level = _LEVEL_NAMES.get(f.get(2, [0])[0], "info")
    return t_ns, level, f.get(3, [b""])[0].decode()


# ------------------------------------------------------------------ templates


class _Template:
    """Bytes with double slots: constant pieces and (column of the row) places."""

    def __init__(self):
        self.parts: list[bytes] = []
        self.slots: list[tuple[int, int]] = []  # (byte offset, row column)
        self.size = 0

    def const(self, b: bytes) -> _Template:
        self.parts.append(b)
        self.size += len(b)
        return self

    def double(self, field: int, column: int) -> _Template:
        self.const(_tag(field, 1))
        self.slots.append((self.size, column))
        return self.const(b"\0" * 8)

    def sub(self, field: int, inner: _Template) -> _Template:
        """``inner`` as a length-delimited field."""
        self.const(_tag(field, 2) + varint(inner.size))
        base = self.size
        self.parts.extend(inner.parts)
        self.slots.extend((base + o, c) for o, c in inner.slots)
        self.size += inner.size
        return self

    def bytes(self) -> bytes:
        return b"".join(self.parts)


def _vector(columns) -> _Template:
    t = _Template()
    for i, c in enumerate(columns):
        t.double(i + 1, c)
    return t


def _pose(c: int) -> _Template:
    """foxglove.Pose from 7 columns (position x y z, orientation x y z w) starting at c."""
    return _Template().sub(1, _vector(range(c, c + 3))).sub(2, _vector(range(c + 3, c + 7)))


def _const_pose(translation, rotation) -> bytes:
    def vec(values):
        return b"".join(_tag(i + 1, 1) + _D.pack(float(v)) for i, v in enumerate(values))

    return _len_field(4, vec(translation)) + _len_field(5, vec(rotation))


@dataclass
class _Topic:
    topic: str
    schema: str
    tail: _Template  # the message after its timestamp field


_HALF29 = np.uint64(1 << 28)
_KEEP29 = np.uint64(0xFFFFFFFFE0000000)
_EXP = np.uint64(0x7FF0000000000000)


def round_view(values: np.ndarray) -> np.ndarray:
    """``values`` (float64) rounded to float32 precision, kept in float64's range: what the
    Foxglove-facing topics carry (the full values are in ``/ticks``, at the log's resolution).

    24 significant bits (7 decimal digits: 0.06 um at 1 m, 1e-7 rad) are plenty for a
    viewer, and the 29 cleared low bits are what made the copies cost 7 bytes a double after
    zstd.  Rounding is to nearest, ties away from zero; inf and NaN, and a value the
    rounding would carry to inf, are kept as they are.
    """
    u = np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)
    r = (u + _HALF29) & _KEEP29
    keep = ((u & _EXP) == _EXP) | ((r & _EXP) == _EXP)
    return np.where(keep, u, r).view(np.float64)


class FoxgloveTopics:
    """Encodes the Foxglove-facing messages of published rows.

    Args:
        layout: the tick layout.
        topics: the layout topics to publish: ``pose`` as ``foxglove.PoseInFrame`` (in the
            topic's frame), ``joint_state`` as ``foxglove.JointStates`` (name, position,
            velocity, effort), ``wrench`` as ``twin.Wrench``.
        static_frames: ``(parent, child, translation(3), quat_xyzw(4))`` constant transforms.
        tf_frames: ``(parent, child, pose topic)`` transforms taken from a pose of the row.

    ``/tf`` (``foxglove.FrameTransforms``, static frames first) is published when there is
    any frame.
    """

    def __init__(self, layout: TickLayout, topics, static_frames=(), tf_frames=()):
        self.layout = layout
        self.topics: list[_Topic] = []
        for name in topics:
            tl = layout.topic(name)
            if tl.kind == "pose":
                c = layout.column(name, "pose.position")
                tail = _Template().const(_string(2, tl.frame)).sub(3, _pose(c))
                self.topics.append(_Topic(name, "foxglove.PoseInFrame", tail))
            elif tl.kind == "joint_state":
                cp, cv, ce = (layout.column(name, f) for f in ("position", "velocity", "effort"))
                tail = _Template()
                for j, joint in enumerate(tl.names):
                    js = (_Template().const(_string(1, joint)).double(2, cp + j)
                          .double(3, cv + j).double(5, ce + j))
                    tail.sub(2, js)
                self.topics.append(_Topic(name, "foxglove.JointStates", tail))
            elif tl.kind == "motors":
                cols = [layout.column(name, f) for f in ("current", "voltage", "counts")]
                # repeated doubles written unpacked (one tag each: fixed slots); protobuf
                # parsers read both forms of a repeated scalar
                tail = _Template().const(b"".join(_string(2, j) for j in tl.names))
                for f, c in zip((3, 4, 5), cols, strict=True):
                    for j in range(len(tl.names)):
                        tail.double(f, c + j)
                self.topics.append(_Topic(name, "twin.Motors", tail))
            elif tl.kind == "wrench":
                cf, ct = layout.column(name, "force"), layout.column(name, "torque")
                tail = (_Template().const(_string(2, tl.frame)).sub(3, _vector(range(cf, cf + 3)))
                        .sub(4, _vector(range(ct, ct + 3))))
                self.topics.append(_Topic(name, "twin.Wrench", tail))
            else:
                raise ValueError(f"{name}: a {tl.kind!r} topic has no Foxglove message here "
                                 f"(pose, joint_state, motors and wrench topics have)")
        # /tf: one FrameTransform per frame; its tail follows the timestamp field
        self.frames: list[_Template] = []
        for parent, child, translation, rotation in static_frames:
            if len(translation) != 3 or len(rotation) != 4:
                raise ValueError(f"static frame {parent}->{child}: expected translation (3) "
                                 f"and quat_xyzw (4)")
            self.frames.append(_Template().const(_string(2, parent) + _string(3, child)
                                                 + _const_pose(translation, rotation)))
        for parent, child, topic in tf_frames:
            if layout.topic(topic).kind != "pose":
                raise ValueError(f"tf frame {parent}->{child}: {topic} is not a pose topic")
            c = layout.column(topic, "pose.position")
            self.frames.append(_Template().const(_string(2, parent) + _string(3, child))
                               .sub(4, _vector(range(c, c + 3)))
                               .sub(5, _vector(range(c + 3, c + 7))))
        # all tails side by side: one template row, one gather of the row's doubles
        pieces = [t.tail for t in self.topics] + self.frames
        self._bounds = np.cumsum([0] + [p.size for p in pieces]).tolist()
        self._template = np.frombuffer(b"".join(p.bytes() for p in pieces), dtype=np.uint8)
        offsets, columns = [], []
        for p, base in zip(pieces, self._bounds, strict=False):
            for o, c in p.slots:
                offsets.append(base + o)
                columns.append(c)
        self._columns = np.array(columns, dtype=np.intp)
        self._bytes = (np.array(offsets, dtype=np.intp)[:, None] + np.arange(8)).ravel()
        self.has_tf = bool(self.frames)
        # the same, for the writer's compiled kernel (twin.log._kernels.block_records)
        self.template = self._template.copy()
        self.slot_off = np.array(offsets, dtype=np.int64)
        self.slot_col = np.array(columns, dtype=np.int64)
        self.bounds = np.array(self._bounds, dtype=np.int64)
        self.n_topics = len(self.topics)

    def channels(self) -> list[tuple[str, str]]:
        """(topic, schema name) of every message :meth:`encode` yields per row, in order."""
        out = [(t.topic, t.schema) for t in self.topics]
        return out + ([("/tf", "foxglove.FrameTransforms")] if self.has_tf else [])

    def encode(self, rows: np.ndarray, t_ns: list[int]) -> list[list[bytes]]:
        """For each of ``rows`` (published rows, (m, width)): the messages of
        :meth:`channels`, stamped ``t_ns`` (the rows' times in ns).

        The reference encoding: the writer uses the compiled
        ``twin.log._kernels.block_records`` on the same templates, which the tests check
        against this, byte for byte."""
        m = len(rows)
        buf = np.tile(self._template, (m, 1))
        if self._columns.size:
            vals = round_view(np.ascontiguousarray(rows[:, self._columns]))
            buf[:, self._bytes] = vals.view(np.uint8).reshape(m, -1)
        b = self._bounds
        nt = len(self.topics)
        out = []
        frames = range(nt, len(b) - 1)
        for i in range(m):
            ts = timestamp_field(t_ns[i])
            row = buf[i].tobytes()
            msgs = [ts + row[b[k]:b[k + 1]] for k in range(nt)]
            if self.has_tf:
                # each FrameTransform is a length-delimited field 1 of FrameTransforms
                msgs.append(b"".join(b"\x0a" + varint(len(ts) + b[k + 1] - b[k]) + ts
                                     + row[b[k]:b[k + 1]] for k in frames))
            out.append(msgs)
        return out


class FrameBatch:
    """``foxglove.FrameTransforms`` messages of frames whose poses are computed outside the
    row (the robots' bodies, ``twin.live.frames``): the same templates as the ``/tf`` of
    :class:`FoxgloveTopics`, filled from an ``(m, len(frames), 7)`` array.

    Args:
        frames: ``(parent, child)`` of each transform, in the order of the poses' axis 1.
    """

    def __init__(self, frames):
        self.frames = [(str(p), str(c)) for p, c in frames]
        n = len(self.frames)
        layout = TickLayout(tuple(_pose_topic(f"/frame/{i}") for i in range(n)))
        self._fox = FoxgloveTopics(layout, [], (), [(p, c, f"/frame/{i}") for i, (p, c)
                                                      in enumerate(self.frames)])

    def encode(self, t: np.ndarray, poses: np.ndarray) -> list[bytes]:
        """One message per time: ``t`` (m,) s, ``poses`` (m, frames, 7): translation (m) and
        quaternion x y z w of each child in its parent, rounded as :func:`round_view`."""
        m = len(t)
        if not self.frames or not m:
            return [b""] * m if self.frames else []
        rows = np.empty((m, 1 + 7 * len(self.frames)))
        rows[:, 0] = t
        rows[:, 1:] = np.asarray(poses, float).reshape(m, -1)
        t_ns = np.rint(np.asarray(t, float) * 1e9).astype(np.int64).tolist()
        return [msgs[0] for msgs in self._fox.encode(rows, t_ns)]


def _pose_topic(topic: str) -> TopicLayout:
    return TopicLayout(topic, "pose", (("pose.position", 3), ("pose.orientation", 4)))
