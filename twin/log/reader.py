"""``read_run``: a run log (format 5, or 4, 3 or 2) back as numpy arrays, also when the run
was killed.

The file is read front to back (``twin.log.mcapfile.scan``), never through its summary, so a
file whose writer was killed reads the same way as a finished one: every complete chunk and
metadata record before the cut is recovered, ``Run.complete`` is False and ``Run.truncated``
True.  The tick blocks are decoded in file order on first use (``twin.log.codec``); the layout
of their rows comes from the ``/ticks`` channel's metadata, so the reader needs nothing but
the file.

A damaged file (a chunk failing its CRC, bytes that are no record, a missing tick block, a
finished file whose data section fails its CRC) raises :class:`LogError`, one line naming
the file and the damage; ``read_run(path, salvage=True)`` (what ``twin log recover`` uses)
returns instead what is intact before the damage, with ``Run.corrupt`` saying what it is.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from .codec import BlockDecoder, CodecError
from .fox import decode_log, published_rows
from .mcapfile import scan
from .resolution import Resolution
from .schemas import (
    EVENTS_TOPIC,
    READ_FORMATS,
    TF_TOPIC,
    TICKS_ENCODING,
    TICKS_TOPIC,
    LogFormatError,
    decode_metadata_value,
)
from .ticks import TickLayout

__all__ = ["LogError", "LogMissingError", "LogTruncatedWarning", "Run", "read_run"]

_NS = 1_000_000_000


class LogError(ValueError):
    """A run log that cannot be read (damaged, cut before its layout, not MCAP), or that lacks
    what a command needs; the message is one line naming the file and what is wrong.
    ``read_run``'s format errors (:class:`~twin.log.LogFormatError`) are LogErrors too.
    ``exit_code``: 1 (a runtime failure); 2 for the subclasses that are bad input."""

    exit_code = 1


class LogMissingError(LogError):
    """The log lacks topics or metadata a command needs (``Run.require``): bad input."""

    exit_code = 2


class _FormatError(LogFormatError, LogError):
    """A LogFormatError raised by ``read_run``: also a LogError (bad input: exit code 2)."""

    exit_code = 2


class LogTruncatedWarning(UserWarning):
    """A command works on a truncated log: what is there (the message: ``Run.notice()``)."""


def _num(x: float) -> str:
    """Seconds for a one-line message: 0.09, 0.299, 30."""
    return f"{round(x, 3):g}"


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
        resolution: how finely the rows were kept (a
            :class:`~twin.log.resolution.Resolution`: ``twin run``'s rounding), or None:
            every value bit for bit (``twin run --exact-log``, logs before it).
        complete: the file was finished (summary, footer and closing magic present, both CRCs
            right).
        truncated: the file ends before its data section does (the writer was killed, or the
            file was cut): the rows are those of every complete block before the end.
        corrupt: with ``salvage=True`` only: the damage reading stopped at (None if none).
        error: why reading stopped before the end of a file that is not complete, e.g.
            ``"EndOfFile: ..."`` for a file cut inside a record (None if complete).
        status: ``run_end``'s status (``completed``, ``interrupted``, ``error``,
            ``recovered``), or ``"unfinished"`` when there is no ``run_end`` record (the
            writer was killed).
        blocks: tick blocks recovered.
        size, intact: bytes in the file, and from its start read as valid records.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.library = ""
        self.metadata: dict[str, dict[str, Any]] = {}
        self.layout: TickLayout | None = None
        self.topics: list[str] = []
        self.channels: dict[str, str] = {}
        self.channel_metadata: dict[str, dict[str, str]] = {}
        self.frames: dict[str, list] = {"static_frames": [], "tf_frames": []}
        self.resolution: Resolution | None = None
        self.complete = False
        self.truncated = False
        self.corrupt: str | None = None
        self.error: str | None = None
        self.size = 0
        self.intact = 0
        self._salvage = False
        self._payloads: list[tuple[int, bytes]] = []
        self._events: list[tuple[float, str, str]] = []
        self._rows: np.ndarray | None = None

    @classmethod
    def from_rows(cls, rows: np.ndarray, metadata: dict[str, dict[str, Any]],
                  events: Iterable[tuple[float, str, str]] = (),
                  layout: TickLayout | None = None) -> Run:
        """A run held in memory, as :func:`read_run` gives a finished log of it: the rows
        (``(N, layout.width)`` float64, copied, read-only), the metadata records
        (``scenario``, ``run_end``) and the events (their times to whole nanoseconds, as
        the log stores them); no file (``path`` is ``<memory>``), no
        ``/tf`` or other Foxglove channel.  What a study that keeps no logs computes its
        metrics on (``twin.sweep``)."""
        from .ticks import TELEOP_LAYOUT

        run = cls(Path("<memory>"))
        run.layout = layout or TELEOP_LAYOUT
        rows = np.array(rows, dtype=np.float64, copy=True)
        if rows.ndim != 2 or rows.shape[1] != run.layout.width:
            raise ValueError(f"rows: expected (N, {run.layout.width}), got {rows.shape}")
        rows.flags.writeable = False
        run._rows = rows
        run.metadata = {k: dict(v) for k, v in metadata.items()}
        # stamped in whole nanoseconds, as the log stores them
        run._events = sorted(((round(float(t) * 1e9) / 1e9, str(lv), str(tx))
                              for t, lv, tx in events), key=lambda e: e[0])
        run.topics = [tl.topic for tl in run.layout.topics] + [EVENTS_TOPIC]
        run.complete = True
        return run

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
        written (decoded on first use; read-only).  Raises :class:`LogError` if a block
        cannot be decoded (with ``salvage=True``: the rows before it, ``corrupt`` set)."""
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
            except (CodecError, ValueError, IndexError, TypeError, struct.error) as e:
                # the blocks after a bad one cannot be decoded (predictors continue)
                what = f"tick block {i} cannot be decoded ({e})"
                if not self._salvage:
                    raise LogError(_damaged(self.path, what, i)) from None
                self.corrupt = self.error = what
                self.complete = False
                self._payloads = self._payloads[:i]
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
    def t_expected(self) -> float | None:
        """The run's planned end (s): the ``duration`` of the ``scenario`` record (its
        ``parameters``, as ``twin run`` writes it), None if there is none."""
        scen = self.metadata.get("scenario", {})
        params = scen.get("parameters") if isinstance(scen, dict) else None
        for d in (params if isinstance(params, dict) else {}, scen if isinstance(scen, dict)
                  else {}):
            v = d.get("duration")
            if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) \
                    and v > 0:
                return float(v)
        return None

    def notice(self) -> str | None:
        """One line saying what is missing when the log is truncated (or, salvaged, damaged),
        e.g. ``log ends at t = 0.09 s of 30 s: truncated``; None for a whole log."""
        if not (self.truncated or self.corrupt):
            return None
        t_end, t_exp = self.t_end, self.t_expected
        end = self.metadata.get("run_end", {})
        if not self.corrupt and end.get("rows") == len(self.rows()):
            return None  # cut after its run_end record: every row is there
        what = "truncated" if not self.corrupt else f"damaged ({self.corrupt})"
        if t_end is None:
            return f"log ends at byte {self.intact} of {self.size}, before its first tick " \
                   f"block: {what}"
        of = f" of {_num(t_exp)} s" if t_exp is not None else ""
        return f"log ends at t = {_num(t_end)} s{of}: {what}"

    def require(self, topics: Iterable[str] = (), metadata: Iterable[str] = (),
                command: str = "") -> None:
        """Raise :class:`LogMissingError` (a LogError) naming, in one line, every topic (of
        ``topics``) and metadata record or ``record.key`` (of ``metadata``) the log lacks;
        ``command`` names who needs them."""
        missing = [t for t in topics if t not in self.topics]
        for m in metadata:
            rec, _, key = m.partition(".")
            values = self.metadata.get(rec)
            if values is None or (key and key not in values):
                missing.append(f"{'metadata ' if not key else ''}{m}")
        if missing:
            who = f" (needed by {command})" if command else ""
            raise LogMissingError(f"{self.path}: no {', '.join(missing)} in the log{who}")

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

    def published(self, every: int = 1) -> np.ndarray:
        """Indices of the rows published on the Foxglove-facing topics (``/tf``, the poses,
        ...): the first row of each 1/``foxglove_rate`` interval, the writer's rule; with
        ``every`` > 1 those whose interval index is a multiple of it (the rows of derived
        messages written with ``derived_every``: ``/forces``, the body frames)."""
        t = self.rows()[:, 0]
        rate = float(self.channel_metadata.get(TICKS_TOPIC, {}).get("foxglove_rate", "0"))
        if not rate or not len(t):
            return np.zeros(0, dtype=np.intp)
        pub, k, _ = published_rows(t, rate)
        return pub[k % every == 0] if every > 1 else pub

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


def read_run(path: str | os.PathLike, topics: Iterable[str] | None = None, *,
             salvage: bool = False) -> Run:
    """Read a run log written by ``RunLogger`` (log format 5, or 4, 3 or 2), finished, killed
    or cut.

    Args:
        path: the ``.mcap`` file.
        topics: accepted for compatibility with format 1 and ignored: the rows of every
            topic are decoded together, on first use.
        salvage: read a damaged file up to the damage (``Run.corrupt`` says what) instead of
            raising.

    A file cut anywhere (a killed writer) reads every complete block before the cut, exactly,
    with ``truncated`` True.  Nothing else is returned: a file read without an error holds
    exactly what was written, up to where it ends.

    Raises:
        LogError (a ValueError): the file is damaged (unless ``salvage``), cut before its
            tick channel, not an MCAP file, or unreadable as a run log; one line naming the
            file and what is wrong.
        LogFormatError (a LogError): the file is a run log of another format, or has no
            tick channel (one line naming the file, the format found and the one read).
        OSError: the file cannot be opened.
    """
    run = Run(Path(path))
    run._salvage = salvage
    found: dict[str, str] = {}

    def on_metadata(name, values):
        if name == "scenario":
            fmt = decode_metadata_value(values.get("log_format", '"?"'))
            found["format"] = str(fmt)
            if str(fmt) not in READ_FORMATS:
                raise _FormatError(_format_message(run.path, fmt))

    try:
        s = scan(run.path, want=lambda ch: ch.topic in (TICKS_TOPIC, EVENTS_TOPIC),
                 on_metadata=on_metadata)
    except LogError:
        raise
    except ValueError as e:  # not an MCAP file
        raise LogError(str(e)) from None
    run.library = s.library
    run.complete = s.complete
    run.truncated = s.truncated
    run.error = s.error
    run.size, run.intact = s.size, s.intact
    ticks = next((ch for ch in s.channels.values() if ch.topic == TICKS_TOPIC), None)
    if s.corrupt and not salvage:
        seqs = s.sequences.get(ticks.id, []) if ticks is not None else []
        n = next((i for i, q in enumerate(seqs) if q != i), len(seqs))  # up to a lost block
        raise LogError(_damaged(run.path, s.corrupt, n))
    run.corrupt = s.corrupt
    for name, values in s.metadata:
        run.metadata[name] = {k: decode_metadata_value(v) for k, v in values.items()}
    if ticks is None or ticks.message_encoding != TICKS_ENCODING or "layout" not in ticks.metadata:
        fmt = found.get("format")
        if fmt is None and any(ch.message_encoding == "json" for ch in s.channels.values()):
            fmt = "1"  # format 1 wrote JSON channels; its scenario record may be missing
        if ticks is None and fmt is None and (s.truncated or s.corrupt):
            what = "truncated" if s.truncated else f"damaged ({s.corrupt})"
            raise LogError(f"{run.path}: log ends at byte {s.intact} of {s.size}, before its "
                           f"tick channel: {what} (no log format or rows to read)")
        raise _FormatError(_format_message(run.path, fmt))
    try:
        run.layout = TickLayout.from_json(ticks.metadata["layout"])
        frames = decode_metadata_value(ticks.metadata.get("frames", "{}"))
        run.frames = {"static_frames": list(frames.get("static_frames", [])),
                      "tf_frames": list(frames.get("tf_frames", []))}
        res = ticks.metadata.get("resolution", "exact")
        run.resolution = None if res == "exact" else Resolution.from_json(run.layout, res)
    except (ValueError, KeyError, TypeError, AttributeError, IndexError, RecursionError) as e:
        raise LogError(f"{run.path}: the {TICKS_TOPIC} channel's layout, frames or resolution "
                       f"are unreadable ({type(e).__name__}: {e})") from None
    for ch in s.channels.values():
        run.channels[ch.topic] = ch.schema_name
        run.channel_metadata[ch.topic] = dict(ch.metadata)
    run.topics = [tl.topic for tl in run.layout.topics] + [TF_TOPIC, EVENTS_TOPIC]
    payloads = s.messages.get(ticks.id, [])
    seqs = s.sequences.get(ticks.id, [])
    gap = next((i for i, q in enumerate(seqs) if q != i), None)
    if gap is not None:  # a lost block: the blocks after it cannot be decoded
        what = (f"tick block {gap} is missing (the {TICKS_TOPIC} sequence goes from "
                f"{seqs[gap - 1] if gap else 'the start'} to {seqs[gap]})")
        if not salvage:
            raise LogError(_damaged(run.path, what, gap))
        run.corrupt = run.error = what
        run.complete = False
        payloads = payloads[:gap]
    # events of the blocks after a lost one go with them (the first of those starts at t_cut)
    t_cut = s.messages[ticks.id][gap][0] if gap is not None else None
    run._payloads = payloads
    events = []
    for ch in s.channels.values():
        if ch.topic == EVENTS_TOPIC:
            for i, (t, data) in enumerate(s.messages.get(ch.id, [])):
                if t_cut is not None and t >= t_cut:
                    continue
                try:
                    t_ns, level, text = decode_log(data)
                except (ValueError, IndexError, KeyError, TypeError, struct.error) as e:
                    what = f"event {i} cannot be decoded ({type(e).__name__}: {e})"
                    if not salvage:
                        raise LogError(_damaged(run.path, what, len(payloads))) from None
                    run.corrupt = run.corrupt or what
                    continue
                events.append((t_ns, i, level, text))
    events.sort()
    run._events = [(t_ns / _NS, level, text) for t_ns, _, level, text in events]
    return run


def _damaged(path: Path, what: str, blocks: int) -> str:
    return (f"{path}: damaged: {what}; `twin log recover {path} --out FIXED.mcap` keeps the "
            f"{blocks} tick block{'' if blocks == 1 else 's'} before it")


def _format_message(path: Path, found) -> str:
    what = f"log format {found}" if found is not None else "no log format (not a twin run log)"
    return (f"{path}: {what}; this version of twin reads log format "
            f"{', '.join(READ_FORMATS[:-1])} or {READ_FORMATS[-1]} only (re-run the scenario "
            f"to get a new log)")
