"""``read_run``: a run log (format 2) back as numpy arrays, also when the run was killed.

The file is read front to back (``twin.log.mcapfile.scan``), never through its summary, so a
file whose writer was killed reads the same way as a finished one: every complete chunk and
metadata record before the cut is recovered, and ``Run.complete`` is False.  The tick blocks
are decoded in file order on first use (``twin.log.codec``); the layout of their rows comes
from the ``/ticks`` channel's metadata, so the reader needs nothing but the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from .codec import BlockDecoder, CodecError
from .fox import decode_log
from .mcapfile import scan
from .schemas import (
    EVENTS_TOPIC,
    LOG_FORMAT,
    TF_TOPIC,
    TICKS_ENCODING,
    TICKS_TOPIC,
    LogFormatError,
    decode_metadata_value,
)
from .ticks import TickLayout

__all__ = ["Run", "read_run"]

_NS = 1_000_000_000


class Run:
    """A run log, as read by :func:`read_run`.

    Attributes:
        path: the file.
        library: the writer's library string (MCAP header).
        metadata: ``{record name: {key: value}}``, values JSON-decoded (``scenario``,
            ``run_end``, and any others).
        layout: the :class:`~twin.log.ticks.TickLayout` of the rows.
        topics: the logical topics of the layout, then ``/tf`` and ``/events``.
        channels: ``{MCAP topic: schema name}`` of every channel in the file (``/ticks`` has
            none: ``""``).
        channel_metadata: ``{MCAP topic: {key: str}}``.
        frames: ``{"static_frames": [...], "tf_frames": [...]}`` as given to the writer.
        complete: the file was finished (summary, footer and closing magic present).
        error: why reading stopped before the end of a file that is not complete, e.g.
            ``"EndOfFile: ..."`` for a file cut inside a record (None if complete).
        status: ``run_end``'s status (``completed``, ``interrupted``, ``error``), or
            ``"unfinished"`` when there is no ``run_end`` record (the writer was killed).
        blocks: tick blocks recovered.
    """

    def __init__(self, path: Path):
        self.path = path
        self.library = ""
        self.metadata: dict[str, dict[str, Any]] = {}
        self.layout: TickLayout | None = None
        self.topics: list[str] = []
        self.channels: dict[str, str] = {}
        self.channel_metadata: dict[str, dict[str, str]] = {}
        self.frames: dict[str, list] = {"static_frames": [], "tf_frames": []}
        self.complete = False
        self.error: str | None = None
        self._payloads: list[tuple[int, bytes]] = []
        self._events: list[tuple[float, str, str]] = []
        self._rows: np.ndarray | None = None

    @property
    def status(self) -> str:
        return str(self.metadata.get("run_end", {}).get("status", "unfinished"))

    @property
    def blocks(self) -> int:
        return len(self._payloads)

    def __repr__(self) -> str:
        return (f"Run({str(self.path)!r}, status={self.status!r}, complete={self.complete}, "
                f"{self.blocks} blocks, t = {self.t_start}..{self.t_end} s)")

    # ------------------------------------------------------------------ rows

    def rows(self) -> np.ndarray:
        """Every recovered row, ``(N, layout.width)`` float64, bit-identical to what was
        written (decoded on first use; read-only)."""
        if self._rows is None:
            self._rows = self._decode()
        return self._rows

    def _decode(self) -> np.ndarray:
        width = self.layout.width
        dec = BlockDecoder(width)
        out = []
        for i, (_, payload) in enumerate(self._payloads):
            try:
                out.append(dec.decode(payload))
            except CodecError as e:  # the blocks after a bad one cannot be decoded
                self.error = f"tick block {i}: {e}"
                self.complete = False
                break
        rows = np.concatenate(out) if out else np.empty((0, width))
        rows.flags.writeable = False
        return rows

    @property
    def t_start(self) -> float | None:
        r = self.rows()
        return float(r[0, 0]) if len(r) else None

    @property
    def t_end(self) -> float | None:
        r = self.rows()
        return float(r[-1, 0]) if len(r) else None

    @property
    def counts(self) -> dict[str, int]:
        """Rows per logical topic (every topic has every row)."""
        n = len(self.rows())
        return {tl.topic: n for tl in self.layout.topics}

    def series(self, topic: str) -> dict[str, np.ndarray]:
        """``{"t": (N,) s, field: (N, width)}`` of a topic of the layout, at the full rate:
        every row, bit-identical to what was written.  Fields of width 1 are (N,); integer
        fields (``counts``) are int64."""
        try:
            tl = self.layout.topic(topic)
        except KeyError:
            raise KeyError(f"no topic {topic!r} in {self.path}; topics: {self.topics}") \
                from None
        rows = self.rows()
        out = {"t": rows[:, 0].copy()}
        for name, width in tl.fields:
            c = self.layout.column(topic, name)
            v = rows[:, c] if width == 1 else rows[:, c:c + width]
            if name in tl.integer and np.isfinite(v).all():
                v = v.astype(np.int64)
            out[name] = np.array(v)
        return out

    def published(self) -> np.ndarray:
        """Indices of the rows published on the Foxglove-facing topics (``/tf``, the poses,
        ...): the first row of each 1/``foxglove_rate`` interval, the writer's rule."""
        t = self.rows()[:, 0]
        rate = float(self.channel_metadata.get(TICKS_TOPIC, {}).get("foxglove_rate", "0"))
        if not rate or not len(t):
            return np.zeros(0, dtype=np.intp)
        k = np.floor(t * rate + 1e-6).astype(np.int64)
        return np.flatnonzero(k > np.concatenate(([-1], k[:-1])))

    def tf_series(self, parent: str, child: str) -> dict[str, np.ndarray]:
        """``{"t": (N,), "translation": (N, 3), "rotation": (N, 4) x, y, z, w}`` of the
        transform parent -> child on ``/tf`` (N: its messages; a static frame is on every
        one, a dynamic one is the row's pose).  Every row of a dynamic frame:
        ``series(topic)`` of its pose topic."""
        if TF_TOPIC not in self.channels:
            raise KeyError(f"no {TF_TOPIC} in {self.path} (written with foxglove_rate 0 or "
                           f"no frames); a dynamic frame's pose topic has every row")
        rows = self.rows()[self.published()]
        t = rows[:, 0].copy()
        for p, c, tr, q in self.frames.get("static_frames", []):
            if (p, c) == (parent, child):
                return {"t": t, "translation": np.tile(np.asarray(tr, float), (len(t), 1)),
                        "rotation": np.tile(np.asarray(q, float), (len(t), 1))}
        for p, c, topic in self.frames.get("tf_frames", []):
            if (p, c) == (parent, child):
                col = self.layout.column(topic, "pose.position")
                return {"t": t, "translation": np.array(rows[:, col:col + 3]),
                        "rotation": np.array(rows[:, col + 3:col + 7])}
        known = [tuple(f[:2]) for k in ("static_frames", "tf_frames") for f in self.frames[k]]
        raise KeyError(f"no transform {parent} -> {child} in {self.path}; known: {known}")

    def events(self) -> list[tuple[float, str, str]]:
        """``[(t in s, level, text), ...]`` from ``/events``, in time order (file order among
        equal times)."""
        return list(self._events)

    def raw(self, topic: str) -> list[tuple[int, bytes]]:
        """``[(log time in ns, payload bytes), ...]`` of an MCAP channel, in file order (for
        the Foxglove-facing topics: protobuf of the schema in ``channels[topic]``); another
        pass over the file."""
        if topic not in self.channels:
            raise KeyError(f"no channel {topic!r} in {self.path}; channels: "
                           f"{list(self.channels)}")
        s = scan(self.path, want=lambda ch: ch.topic == topic)
        return [m for msgs in s.messages.values() for m in msgs]


def read_run(path, topics=None) -> Run:
    """Read a run log written by ``RunLogger`` (log format 2), finished or not.

    Args:
        path: the ``.mcap`` file.
        topics: accepted for compatibility with format 1 and ignored: the rows of every
            topic are decoded together, on first use.

    Raises:
        LogFormatError (a ValueError): the file is a run log of another format, or has no
            tick channel (one line naming the file, the format found and the one read).
        ValueError: the file does not start with the MCAP magic.
    """
    run = Run(Path(path))
    found: dict[str, str] = {}

    def on_metadata(name, values):
        if name == "scenario":
            fmt = decode_metadata_value(values.get("log_format", '"?"'))
            found["format"] = str(fmt)
            if str(fmt) != LOG_FORMAT:
                raise LogFormatError(_format_message(run.path, fmt))

    s = scan(run.path, want=lambda ch: ch.topic in (TICKS_TOPIC, EVENTS_TOPIC),
             on_metadata=on_metadata)
    run.library = s.library
    run.complete = s.complete
    run.error = s.error
    for name, values in s.metadata:
        run.metadata[name] = {k: decode_metadata_value(v) for k, v in values.items()}
    ticks = next((ch for ch in s.channels.values() if ch.topic == TICKS_TOPIC), None)
    if ticks is None or ticks.message_encoding != TICKS_ENCODING or "layout" not in ticks.metadata:
        fmt = found.get("format")
        if fmt is None and any(ch.message_encoding == "json" for ch in s.channels.values()):
            fmt = "1"  # format 1 wrote JSON channels; its scenario record may be missing
        raise LogFormatError(_format_message(run.path, fmt))
    run.layout = TickLayout.from_json(ticks.metadata["layout"])
    frames = decode_metadata_value(ticks.metadata.get("frames", "{}"))
    run.frames = {"static_frames": frames.get("static_frames", []),
                  "tf_frames": frames.get("tf_frames", [])}
    for ch in s.channels.values():
        run.channels[ch.topic] = ch.schema_name
        run.channel_metadata[ch.topic] = dict(ch.metadata)
    run.topics = [tl.topic for tl in run.layout.topics] + [TF_TOPIC, EVENTS_TOPIC]
    run._payloads = s.messages.get(ticks.id, [])
    events = []
    for ch in s.channels.values():
        if ch.topic == EVENTS_TOPIC:
            for i, (_, data) in enumerate(s.messages.get(ch.id, [])):
                t_ns, level, text = decode_log(data)
                events.append((t_ns, i, level, text))
    events.sort()
    run._events = [(t_ns / _NS, level, text) for t_ns, _, level, text in events]
    return run


def _format_message(path: Path, found) -> str:
    what = f"log format {found}" if found is not None else "no log format (not a twin run log)"
    return (f"{path}: {what}; this version of twin reads log format {LOG_FORMAT} only "
            f"(re-run the scenario to get a new log)")
