"""``RunLogger``: one MCAP file per run, written from blocks of tick rows by a background thread.

The loop fills one float64 row per tick (layout ``twin.log.ticks.TELEOP_LAYOUT``) and hands
blocks of rows to :meth:`RunLogger.write_block`, which checks and copies them and returns;
the writer thread encodes each block (``twin.log.codec``), derives the Foxglove-facing
messages of the published rows (``twin.log.fox``), compresses everything as one MCAP chunk
and writes it with one ``os.write`` (``twin.log.mcapfile``).  Format and guarantees:
docs/logging.md.

Robustness:

- the header, schemas, channels (the tick layout in the ``/ticks`` channel's metadata) and
  the ``scenario`` metadata record are on disk before the constructor returns;
- one chunk per block, written whole and straight to the OS; :meth:`write_block` waits until
  the blocks before the one it is handed are on disk (at most one block in flight), so a
  killed process loses at most the caller's unhanded rows and the last block handed over.
  A compiled kernel of ticks hands its blocks over by the same rule without coming back to
  Python (:meth:`kernel_handoff`, twin.log.handoff);
- an exception or KeyboardInterrupt inside the ``with`` block writes an ``/events`` message
  and a ``run_end`` metadata record, finishes the file (summary and footer), joins the writer
  thread and re-raises; SIGTERM (if nobody handles it) becomes ``SystemExit(143)`` the same
  way.  The loop's thread never writes the file, so a signal cannot cut a record.
"""

from __future__ import annotations

import importlib.metadata
import math
import os
import platform
import queue
import signal
import threading
import time
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from twin._signals import signals_masked

from . import codec
from .fox import SCHEMAS, FoxgloveTopics, encode_log
from .fox import published_rows as fox_published
from .handoff import HS_HANDED, HS_N, HS_ROWS, HS_T_LAST, TAG_KERNEL, Handoff
from .mcapfile import McapWriter
from .resolution import Resolution
from .schemas import (
    EVENTS_TOPIC,
    LEVELS,
    LOG_FORMAT,
    TF_TOPIC,
    TICKS_ENCODING,
    TICKS_TOPIC,
    LogValidationError,
    encode_metadata,
    encode_metadata_value,
)
from .ticks import TELEOP_LAYOUT, TickLayout

__all__ = ["RunLogger", "library_versions"]

_NS = 1_000_000_000
#: The channel of the static scene (``RunLogger(scene=...)``).
SCENE_TOPIC = "/scene"
_STATUSES = ("completed", "interrupted", "error")


def library_versions() -> dict[str, str]:
    """Versions recorded in the ``scenario`` metadata (without importing mujoco)."""

    def version(dist: str) -> str:
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return "not installed"

    return {
        "log_format": LOG_FORMAT,
        "twin_version": version("haptic-twin"),
        "mujoco_version": version("mujoco"),
        "foxglove_sdk_version": version("foxglove-sdk"),
        "zstandard_version": version("zstandard"),
        "numpy_version": version("numpy"),
        "python_version": platform.python_version(),
    }


def _check_event(t: Any, level: Any, text: Any) -> int:
    """The event's time in ns; LogValidationError naming what is wrong."""
    if level not in LEVELS:
        raise LogValidationError(f"event level must be one of {LEVELS}, got {level!r}")
    if not isinstance(text, str):
        raise LogValidationError(f"event text must be a str, got {type(text).__name__}")
    try:
        t = float(t)
    except (TypeError, ValueError):
        raise LogValidationError(f"event time must be a number of seconds, got {t!r}") from None
    if not (t >= 0 and math.isfinite(t)):
        raise LogValidationError(f"event time must be finite and >= 0 s, got {t!r}")
    return round(t * _NS)


class _Shared:
    """What the caller's thread and the writer thread share.  The writer thread holds this
    and the file, never the RunLogger, so a dropped logger can still be garbage-collected
    (and then finishes its file).

    The hand-over is C-level (a ``SimpleQueue``, a pipe's byte, counters in an array:
    twin.log.handoff): after a compiled block of ticks the interpreter's code and data are
    cold, and a ``Condition``'s Python took 13 us a block there (7 us after a sleep)."""

    def __init__(self):
        self.items: queue.SimpleQueue = queue.SimpleQueue()
        #: the counters, the buffer of the block in flight and the wake-up (set before the
        #: writer thread starts)
        self.handoff: Handoff | None = None
        self.lock = threading.Lock()  # the counters below and ``failure``
        self.failure: BaseException | None = None
        #: the rows' rounding before they are coded (None: every value exactly)
        self.resolution: Resolution | None = None
        #: the writer thread's events outside blocks, written with the next chunk
        self.events: list[tuple[int, bytes]] = []
        self.rows_on_disk = 0
        self.t_on_disk = float("nan")  # time of the last row on disk
        # writer-thread costs, for the benchmark
        self.cpu_s = 0.0
        self.blocks = 0
        self.bytes = 0


class RunLogger:
    """Writes one run to one ``.mcap`` file, from blocks of tick rows.

    Args:
        path: the file; its parent directory is created.
        metadata: the ``scenario`` metadata record (parameters, seed, ...): a dict with string
            keys, values JSON-encoded unless they are plain strings.  ``log_format`` and the
            versions of the libraries are added unless given.
        layout: the columns of a row (stored in the log, so the reader needs nothing else).
        static_frames: ``(parent, child, translation (3), quat_xyzw (4))`` constant transforms
            (m, unit quaternion x y z w), on every ``/tf`` message.
        tf_frames: ``(parent, child, topic)``: transforms taken from a pose topic of the
            layout (the pose of ``child`` in ``parent`` at the row's time).
        foxglove_rate: rows per simulated second published on the Foxglove-facing topics
            (the first row of each 1/rate interval); 0 or None: none (``/ticks`` and
            ``/events`` only).
        foxglove_topics: the layout topics published (pose topics as PoseInFrame,
            joint states as JointStates, motors as twin.Motors, wrenches as twin.Wrench);
            None: every pose, joint_state and wrench topic of the layout (``twin run``
            adds ``/master/motors``).
        scene: a serialized ``foxglove.SceneUpdate`` (the robots' geometry,
            ``twin.live.scene``), written once on ``/scene`` at t = 0, before the first
            block; its entities are frame-locked to frames on ``/tf``.
        derived: Foxglove-facing messages computed from the published rows by the caller's
            code, on the writer thread (the robots' body frames, the force arrows): objects
            with ``topic``, ``schema`` (a name in ``twin.log.fox.SCHEMAS``), ``description``
            and ``messages(rows) -> [bytes]``, one message per row given (``rows``
            ``(m, width)``, m >= 1: published rows, every ``derived_every``-th), stamped
            with the row's time.  A ``/tf`` one adds
            ``foxglove.FrameTransforms`` messages to ``/tf``.  Only with a
            ``foxglove_rate``.
        derived_every: the derived messages are made of every ``derived_every``-th published
            row (those whose 1/rate interval index is a multiple of it: ``Run.published``).
        resolution: how finely the rows are kept (``twin.log.resolution``; ``twin run``
            gives ``teleop_resolution``): rounded on the writer thread before they are
            coded, also for the Foxglove copies.  None: every value bit for bit.
        max_block: the longest block accepted (s of simulated time, last row minus first):
            what a killed run may lose is at most two blocks.
        compression_level: zstd level of the chunks.
        search_every: blocks between two choices of the predictors (``codec.BlockEncoder``).
        handle_signals: inside the ``with`` block, a SIGTERM nobody handles raises
            ``SystemExit(143)`` (status ``interrupted``) instead of killing the process with
            the file unfinished, and a Ctrl-C during :meth:`close` waits until the file is
            finished.  Only in the main thread, only for signals with Python's default
            handler.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: dict | None = None,
        *,
        layout: TickLayout = TELEOP_LAYOUT,
        static_frames: Sequence[tuple[str, str, Sequence[float], Sequence[float]]] = (),
        tf_frames: Sequence[tuple[str, str, str]] = (),
        foxglove_rate: float | None = 100.0,
        foxglove_topics: Sequence[str] | None = None,
        scene: bytes | None = None,
        derived: Sequence[Any] = (),
        derived_every: int = 1,
        resolution: Resolution | None = None,
        max_block: float = 0.1,
        compression_level: int = 3,
        search_every: int = 4,
        handle_signals: bool = True,
    ) -> None:
        if foxglove_rate is not None and not (foxglove_rate >= 0 and math.isfinite(foxglove_rate)):
            raise ValueError(f"foxglove_rate: expected a rate >= 0 (1/s) or None, got "
                             f"{foxglove_rate!r}")
        if not (max_block > 0 and math.isfinite(max_block)):
            raise ValueError(f"max_block: expected a positive duration (s), got {max_block!r}")
        scenario = encode_metadata("scenario", {**library_versions(), **(metadata or {})})
        self.path = Path(path)
        self.layout = layout
        self.status: str | None = None
        self._width = layout.width
        self._max_block = float(max_block)
        self._rate = float(foxglove_rate or 0.0)
        if isinstance(derived_every, bool) or not isinstance(derived_every, int) \
                or derived_every < 1:
            raise ValueError(f"derived_every: expected a whole number >= 1, got "
                             f"{derived_every!r}")
        static_frames = [(str(p), str(c), [float(v) for v in tr], [float(v) for v in q])
                         for p, c, tr, q in static_frames]
        for p, c, tr, q in static_frames:
            if len(tr) != 3 or len(q) != 4:
                raise ValueError(f"static frame {p}->{c}: expected translation (3) and "
                                 f"quat_xyzw (4), got {len(tr)} and {len(q)} values")
        tf_frames = [(str(p), str(c), str(topic)) for p, c, topic in tf_frames]
        if foxglove_topics is None:
            foxglove_topics = [tl.topic for tl in layout.topics
                               if tl.kind in ("pose", "joint_state", "wrench")]
        fox = FoxgloveTopics(layout, list(foxglove_topics) if self._rate else [],
                             static_frames if self._rate else (),
                             tf_frames if self._rate else ())
        for _, _, topic in tf_frames:  # checked also when nothing is published
            if layout.topic(topic).kind != "pose":
                raise ValueError(f"tf_frames: {topic} is not a pose topic of the layout")
        self._handle_signals = bool(handle_signals)
        self._saved_handlers: dict[int, Any] = {}
        self._critical = False
        self._closing = False
        self._pending_signal: int | None = None
        self._raised: int | None = None  # a signal raised as an exception (see write_block)
        self._signal_reason: str | None = None
        self._closed = True  # until the file is set up (also what __del__ looks at)
        self._shared = _Shared()
        if resolution is not None:
            if not isinstance(resolution, Resolution):
                raise ValueError("resolution: expected a twin.log.resolution.Resolution or "
                                 f"None, got {type(resolution).__name__}")
            if resolution.layout != layout:
                sizes = (f"{resolution.layout.width} columns; this logger's has {layout.width}"
                         if resolution.layout.width != layout.width else "of as many columns")
                raise ValueError(f"resolution: made for another layout ({sizes}): give one of "
                                 f"this layout, e.g. teleop_resolution(layout)")
            if not resolution.lossless:
                self._shared.resolution = resolution

        self.path.parent.mkdir(parents=True, exist_ok=True)
        writer = McapWriter(self.path, profile="",
                            library=f"twin.log format {LOG_FORMAT}",
                            level=compression_level)
        try:
            frames = {"static_frames": static_frames, "tf_frames": tf_frames}
            ticks_meta = {"layout": layout.to_json(),
                          "codec": f"{codec.MAGIC.decode()} {codec.VERSION}",
                          "units": "SI", "frames": encode_metadata_value(frames),
                          "foxglove_rate": repr(self._rate if fox.channels() else 0.0),
                          "resolution": (self._shared.resolution.to_json()
                                         if self._shared.resolution else "exact"),
                          "description": "every tick row; block format in docs/logging.md"}
            ticks_id = writer.add_channel(TICKS_TOPIC, TICKS_ENCODING, 0, ticks_meta)
            schema_ids: dict[str, int] = {}

            def schema(name):
                if name not in schema_ids:
                    schema_ids[name] = writer.add_schema(name, "protobuf", SCHEMAS[name])
                return schema_ids[name]

            events_id = writer.add_channel(EVENTS_TOPIC, "protobuf", schema("foxglove.Log"),
                                           {"description": "watchdog trips, held commands, "
                                            "saturations, end of an interrupted run"})
            fox_ids = []
            for topic, sname in fox.channels():
                meta = {"units": "SI", "rate_hz": repr(self._rate)}
                if topic != TF_TOPIC:
                    tl = layout.topic(topic)
                    meta["description"] = tl.description
                    if tl.frame:
                        meta["frame"] = tl.frame
                fox_ids.append(writer.add_channel(topic, "protobuf", schema(sname), meta))
            derived = list(derived) if self._rate else []
            derived_ids = []
            for d in derived:
                if d.topic == TF_TOPIC:
                    if not fox.has_tf:
                        raise ValueError("derived: a /tf producer needs static or tf frames")
                    derived_ids.append(fox_ids[-1])
                else:
                    derived_ids.append(writer.add_channel(d.topic, "protobuf", schema(d.schema), {
                        "units": "SI", "rate_hz": repr(self._rate / derived_every),
                        "description": d.description}))
            scene_id = None
            if scene is not None:
                scene_id = writer.add_channel(SCENE_TOPIC, "protobuf",
                                              schema("foxglove.SceneUpdate"),
                                              {"units": "SI", "description": "the robots' and "
                                               "the scene's geometry, frame-locked to /tf"})
            writer.add_metadata("scenario", scenario)
            if scene_id is not None:  # before every block: a viewer has it from the start
                writer.write_chunk([(scene_id, 0, bytes(scene))])
        except BaseException as e:
            _end_unstarted(writer, e)
            raise
        try:
            from . import _kernels  # numba: only the writer needs it

            self._take = _kernels.take_block
            encoder = codec.BlockEncoder(layout, search_every)
            chunk = _ChunkBuilder(fox, ticks_id, fox_ids, self._rate,
                                  list(zip(derived, derived_ids, strict=True)), derived_every)
            _warm_up(layout, fox, ticks_id, fox_ids, self._rate, search_every)
        except BaseException as e:
            _end_unstarted(writer, e)
            raise
        self._handoff: Handoff | None = None
        try:
            self._handoff = self._shared.handoff = Handoff(layout.width, self._max_block)
            self._thread = threading.Thread(
                target=_writer_thread, name=f"twin.log writer {self.path.name}", daemon=True,
                args=(self._shared, writer, encoder, chunk, events_id))
            # Started with Ctrl-C and SIGTERM blocked, the thread keeps them blocked: the
            # process's signals go to the loop's thread (whose mask can then hold them,
            # twin.teleop.run), and one arriving meanwhile is taken on the way out, when
            # the thread runs and the logger is open, so it can finish the file.
            with signals_masked(main_only=False):
                self._thread.start()
                self._closed = False
        except BaseException as e:
            if self._closed:  # the thread did not start: the file is still ours
                _end_unstarted(writer, e)
                if self._handoff is not None:
                    self._handoff.close()
            else:
                self.close(*_ending(e))
            raise

    # ------------------------------------------------------------------ context manager

    def __enter__(self) -> RunLogger:
        self._install_signal_handlers()
        return self

    def __exit__(self, exc_type, exc, tb) -> bool:
        try:
            if exc is None:
                self.close()
            else:
                status, reason = _ending(exc)
                if self._signal_reason and isinstance(exc, (KeyboardInterrupt, SystemExit)):
                    reason = self._signal_reason
                try:
                    self.close(status, reason)
                except Exception as e:  # never mask the run's own exception
                    exc.add_note(f"twin.log: could not finish {self.path}: {e!r}")
        finally:
            self._restore_signal_handlers()
        return False

    # ------------------------------------------------------------------ the hot path

    def write_block(self, rows: np.ndarray,
                    events: Iterable[tuple[float, str, str]] = ()) -> None:
        """Hand over a block of rows (and the events of those ticks) to the writer thread.

        Args:
            rows: ``(n, layout.width)`` float64, n >= 1, column 0 the simulated time (s),
                non-decreasing within the block and from the previous block, >= 0; the last
                row at most ``max_block`` after the first.  Copied: the caller may reuse the
                array as soon as this returns.  Any float64 value, NaN and inf included, is
                stored exactly, or as the logger's ``resolution`` rounds it.
            events: ``[(t, level, text)]``, level one of debug, info, warning, error.

        Waits (only) while the previous block is not yet on disk.  Raises
        LogValidationError, before anything is handed over, for a bad block.
        """
        if self._closed:
            raise RuntimeError(f"RunLogger({str(self.path)!r}) is closed")
        if self._raised is not None:
            # a signal raised before, whose exception never left the block: one raised inside
            # a ctypes callback (numba compiling a kernel through LLVM's) is printed and
            # dropped, and the run would go on; raise it again now
            signum, self._raised = self._raised, None
            self._raise_signal(signum)
        if (type(rows) is not np.ndarray or rows.dtype != np.float64 or rows.ndim != 2
                or rows.shape[1] != self._width or rows.shape[0] < 1):
            raise LogValidationError(
                f"write_block: expected an (n >= 1, {self._width}) float64 array, got "
                f"{type(rows).__name__} {getattr(rows, 'dtype', '')} "
                f"{getattr(rows, 'shape', '')}")
        ev = [(_check_event(et, lvl, txt), lvl, txt) for et, lvl, txt in events] if events \
            else ()
        n = len(rows)
        sh, ho = self._shared, self._handoff
        self._critical = True
        try:
            # until the previous block is on disk (or the writer is gone)
            if ho.in_flight() and not ho.wait_on_disk(self._thread.is_alive):
                self._check_failure()
                raise RuntimeError(f"twin.log: the writer thread of {self.path} ended")
            self._check_failure()
            # the writer is done with the buffer: reuse it (no allocation, no page faults)
            block = ho.buffer_for(n)
            if not self._take(rows, block, self.t_last, self._max_block):
                raise LogValidationError(self._time_problem(rows[:, 0]))
            _hand(sh, ("block", block, ev), block)  # the writer counts it on disk once it is
        finally:
            self._critical = False
            # a signal deferred meanwhile wins over an error of the block (run_end then says
            # interrupted, not error)
            if self._pending_signal is not None:
                self._raise_pending()

    def _time_problem(self, t: np.ndarray) -> str:
        if not np.all(np.isfinite(t)):
            return f"write_block: times must be finite, got {t[~np.isfinite(t)][:3].tolist()}"
        if t[0] < self.t_last:
            what = "must not be negative" if t[0] < 0 else \
                f"is before the previous block's last row at {self.t_last!r} s"
            return f"write_block: the first row's time {float(t[0])!r} s {what}"
        if t[-1] - t[0] > self._max_block:
            return (f"write_block: the block spans {float(t[-1] - t[0])!r} s, more than "
                    f"max_block = {self._max_block!r} s (what a killed run may lose)")
        k = int(np.flatnonzero(t[1:] < t[:-1])[0])
        return (f"write_block: row {k + 1}'s time {float(t[k + 1])!r} s is before row {k}'s "
                f"{float(t[k])!r} s; times must not decrease")

    # ------------------------------------------------------------------ events, metadata

    def event(self, t: float, level: str, text: str) -> None:
        """An ``/events`` message at simulated time ``t`` (s), outside a block; written with
        the next block (or at flush/close)."""
        self._put(("event", _check_event(t, level, text), level, text))

    def add_metadata(self, name: str, values: dict) -> None:
        """Another metadata record (values encoded as for ``scenario``)."""
        if not isinstance(name, str) or not name:
            raise LogValidationError(f"metadata name must be a non-empty str, got {name!r}")
        self._put(("metadata", name, encode_metadata(name, values)))

    def flush(self) -> None:
        """Wait until everything handed over so far is on disk (in the OS; no fsync)."""
        done = threading.Event()
        self._put(("flush", done))
        while not done.wait(0.05):
            if not self._thread.is_alive():
                break
        self._check_failure()

    def _put(self, item: tuple) -> None:
        if self._closed:
            raise RuntimeError(f"RunLogger({str(self.path)!r}) is closed")
        sh = self._shared
        self._critical = True
        try:
            self._check_failure()
            _hand(sh, item)
        finally:
            self._critical = False
            if self._pending_signal is not None:  # as in write_block: the signal wins
                self._raise_pending()

    def _check_failure(self) -> None:
        f = self._shared.failure
        if f is not None:
            raise RuntimeError(f"twin.log: writing {self.path} failed: {f!r}") from f

    # ------------------------------------------------------------------ end

    def close(self, status: str = "completed", reason: str = "") -> None:
        """End the run: for a status other than ``completed``, an ``/events`` message
        ("run interrupted: ..." at level warning, "run error: ..." at level error) at the
        last row's time; then the ``run_end`` metadata record {status, reason, t_end (s),
        rows, blocks}; then the summary and footer; the writer thread is joined.  Idempotent.
        """
        if self._closed:
            return
        if status not in _STATUSES:
            raise ValueError(f"close: status must be one of {_STATUSES}, got {status!r}")
        self._closing = True  # a Ctrl-C now waits until the file is finished
        sh = self._shared
        try:
            event = None
            if status != "completed":
                level = "error" if status == "error" else "warning"
                text = f"run {status}: {reason}" if reason else f"run {status}"
                event = (round(self.t_last * _NS), level, text)
            run_end = encode_metadata("run_end", {
                "status": status, "reason": reason, "t_end": self.t_last,
                "rows": self.rows})
            sh.handoff.stop_kernels()
            _hand(sh, ("close", run_end, event))  # one item: nothing can come between
            self._closed = True
            self.status = status
            while self._thread.is_alive():
                self._thread.join(0.1)
        finally:
            self._closing = False
            self._closed = True
            if not self._thread.is_alive():  # else its descriptors go with the process
                sh.handoff.close()
            self._pending_signal = None  # the file is finished: a deferred Ctrl-C is dropped
        self._check_failure()

    def __del__(self):
        # A logger dropped without close() (no with block): finish the file, as a file object
        # closes itself, and say so in run_end.  Never raises (interpreter shutdown).
        if getattr(self, "_closed", True):
            return
        try:
            self.close("error", "RunLogger was garbage-collected without close()")
        except BaseException:
            pass
        warnings.warn(f"RunLogger({str(self.path)!r}) was not closed; finished it",
                      ResourceWarning, stacklevel=2)

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def t_last(self) -> float:
        """The time of the last row handed over (s)."""
        return float(self._handoff.hs[HS_T_LAST])

    @property
    def rows(self) -> int:
        """Rows handed over so far."""
        return int(self._handoff.hs[HS_ROWS])

    def kernel_handoff(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(buffer, hs, wake): what a compiled kernel of ticks takes to hand its blocks
        over itself (``twin.log._kernels.hand_over``; twin.log.handoff), valid while the
        logger is open.  Raises RuntimeError if it is closed, and the writer's failure if
        it failed."""
        if self._closed:
            raise RuntimeError(f"RunLogger({str(self.path)!r}) is closed")
        if self._raised is not None:  # a dropped signal (see write_block), raised again now
            signum, self._raised = self._raised, None
            self._raise_signal(signum)
        self._check_failure()
        return self._handoff.kernel_args()

    def writer_stats(self) -> dict:
        """The writer thread's work so far: blocks written, its CPU time (s), bytes on disk,
        rows on disk and the time of the last of them."""
        sh = self._shared
        with sh.lock:
            return {"blocks": sh.blocks, "cpu_s": sh.cpu_s, "bytes": sh.bytes,
                    "rows_on_disk": sh.rows_on_disk, "t_on_disk": sh.t_on_disk}

    # ------------------------------------------------------------------ signals

    def _install_signal_handlers(self) -> None:
        if not self._handle_signals or threading.current_thread() is not threading.main_thread():
            return
        for signum, default in ((signal.SIGINT, signal.default_int_handler),
                                (signal.SIGTERM, signal.SIG_DFL)):
            if signal.getsignal(signum) is default:
                self._saved_handlers[signum] = default
                signal.signal(signum, self._on_signal)

    def _restore_signal_handlers(self) -> None:
        for signum, handler in self._saved_handlers.items():
            if signal.getsignal(signum) == self._on_signal:
                signal.signal(signum, handler)
        self._saved_handlers.clear()

    def _on_signal(self, signum: int, frame) -> None:
        # During a hand-over (a few microseconds) the signal waits until the item is queued,
        # so the logger's own state stays consistent; during close() it waits until the file
        # is finished (a second one then is raised at once).
        if (self._critical or self._closing) and self._pending_signal is None:
            self._pending_signal = signum
            return
        self._raise_signal(signum)

    def _raise_pending(self) -> None:
        if self._closing:
            return
        signum, self._pending_signal = self._pending_signal, None
        if signum is not None:
            self._raise_signal(signum)

    def _raise_signal(self, signum: int) -> None:
        self._raised = signum
        if signum == signal.SIGINT:
            self._signal_reason = "KeyboardInterrupt (SIGINT, Ctrl-C)"
            raise KeyboardInterrupt
        self._signal_reason = f"{signal.Signals(signum).name}"
        raise SystemExit(128 + signum)


# ---------------------------------------------------------------------- the writer thread


def _hand(sh: _Shared, item: tuple, block: np.ndarray | None = None) -> None:
    """Queue ``item`` (a block in the buffer: ``block``, which is counted) and wake the
    writer for it.  An item without its byte, or a block without its count, would leave the
    writer waiting for ever, so everything after the queueing runs in a ``finally`` with no
    call before the last one (a signal's handler raises only at a call's end, a function's
    start or a backward jump): the counts are computed before, and stored by subscripts."""
    hs, fd = sh.handoff.hs, sh.handoff.write_fd
    counted = block is not None
    n = float(len(block)) if counted else 0.0
    t = float(block[int(n) - 1, 0]) if counted else 0.0
    try:
        sh.items.put(item)
    finally:
        if counted:
            hs[HS_T_LAST] = t
            hs[HS_ROWS] += n
            hs[HS_HANDED] += 1.0
        os.write(fd, b"q")


def _warm_up(layout: TickLayout, fox: FoxgloveTopics, ticks_id: int, fox_ids: list[int],
             rate: float, search_every: int) -> None:
    """Run the writer's kernels once on two rows, on the caller's thread before the run: numba
    loads (or, the first time in a checkout, compiles) them now, not at the first block,
    where the loop would wait for it."""
    rows = np.zeros((2, layout.width))
    rows[1, 0] = 1e-3
    encoder = codec.BlockEncoder(layout, search_every)
    _ChunkBuilder(fox, ticks_id, fox_ids, rate).records(encoder.state, rows,
                                                        *encoder.plan(rows))
    from . import _kernels

    buf = np.empty((2, layout.width))
    _kernels.take_block(rows, buf, 0.0, 1.0)  # a block of rows, and a view of wider rows
    _kernels.take_block(np.zeros((2, layout.width + 1))[:, :layout.width], buf, 0.0, 1.0)
    idx = np.zeros((3, 1), dtype=np.int64)
    _kernels.message_indexes(idx[0], idx[1], idx[2], 1, 0, np.empty(64, dtype=np.uint8),
                             np.empty(1, dtype=np.int64), np.empty(1, dtype=np.int64),
                             np.empty(2, dtype=np.int64))


def _writer_thread(sh: _Shared, writer: McapWriter, encoder: codec.BlockEncoder,
                   chunk: _ChunkBuilder, events_id: int) -> None:
    """Take the items in the order they were handed over (the pipe's tags: a kernel's block
    in the buffer, or the queue's next item) and write them; on a failure keep only trying
    to finish the file (the caller sees the failure at its next call)."""
    ho = sh.handoff
    try:
        while True:
            tags = ho.tags()
            if not tags:
                raise RuntimeError("the hand-over pipe was closed under the writer thread")
            for tag in tags:
                if tag == TAG_KERNEL:
                    item = ("block", ho.buffer[:int(ho.hs[HS_N])], ())
                else:
                    item = sh.items.get_nowait()
                if _write_item(sh, writer, encoder, chunk, events_id, item):
                    return
    except BaseException as e:  # noqa: BLE001 - the protocol broke: finish what is on disk
        with sh.lock:
            if sh.failure is None:
                sh.failure = e
        ho.stop_kernels()
        try:
            writer.add_metadata("run_end", encode_metadata("run_end", {
                "status": "error", "reason": f"twin.log writer thread: {_describe_exception(e)}",
                "t_end": sh.t_on_disk if sh.rows_on_disk else 0.0, "rows": sh.rows_on_disk}))
            writer.finish()
        except BaseException:  # noqa: BLE001 - the failure above is what the caller sees
            writer.close()


def _write_item(sh: _Shared, writer: McapWriter, encoder: codec.BlockEncoder,
                chunk: _ChunkBuilder, events_id: int, item: tuple) -> bool:
    """Write one item; True once the file is finished (``close``)."""
    kind = item[0]
    cpu = time.thread_time()
    ho = sh.handoff
    try:
        if sh.failure is not None and kind != "close":
            if kind == "flush":
                item[1].set()
            elif kind == "block":
                ho.on_disk()  # dropped: the caller raises the failure
            return False
        if kind == "block":
            _, rows, block_events = item
            if sh.resolution is not None:
                rows = sh.resolution.apply(rows)
            mode, ref, h, mult = encoder.plan(rows)
            extra = [(events_id, tn, encode_log(tn, lvl, txt))
                     for tn, lvl, txt in block_events]
            extra.extend((events_id, tn, data) for tn, data in sh.events)
            sh.events.clear()
            chunk.write(writer, encoder.state, rows, mode, ref, h, mult, extra)
            with sh.lock:
                sh.blocks += 1
                sh.rows_on_disk += len(rows)
                sh.t_on_disk = float(rows[-1, 0])
                sh.bytes = writer.position
            ho.on_disk()
        elif kind == "event":
            _, tn, lvl, txt = item
            sh.events.append((tn, encode_log(tn, lvl, txt)))
        elif kind == "metadata":
            writer.add_metadata(item[1], item[2])
        elif kind == "flush":
            writer.write_chunk([(events_id, tn, data) for tn, data in sh.events])
            sh.events.clear()
            item[1].set()
        elif kind == "close":
            if sh.failure is None:
                if item[2] is not None:  # the end's event ("run interrupted: ...")
                    tn, lvl, txt = item[2]
                    sh.events.append((tn, encode_log(tn, lvl, txt)))
                writer.write_chunk([(events_id, tn, data) for tn, data in sh.events])
                writer.add_metadata("run_end", item[1])
            writer.finish()
            return True
    except BaseException as e:  # noqa: BLE001 - kept for the caller, who re-raises it
        with sh.lock:
            if sh.failure is None:
                sh.failure = e
        ho.stop_kernels()
        if kind == "block" and ho.in_flight():  # failed before it was counted
            ho.on_disk()
        if kind == "flush":
            item[1].set()
        if kind == "close":
            writer.close()
            return True
    finally:
        with sh.lock:
            sh.cpu_s += time.thread_time() - cpu
            sh.bytes = writer.position
    return False


class _ChunkBuilder:
    """Builds and writes the chunk of a block: its records by the compiled kernels (no GIL),
    then zstd (no GIL) and one ``os.writev``, so the writer thread holds the GIL for a few
    short Python steps per block."""

    def __init__(self, fox: FoxgloveTopics, ticks_id: int, fox_ids: list[int], rate: float,
                 derived: list | None = None, derived_every: int = 1):
        from . import _kernels  # numba: only the writer needs it

        self._derived = derived or []
        self._last_pub = -1  # last published 1/rate interval, for the derived messages
        self._k = _kernels
        self._fox = fox
        self._ticks_id = ticks_id
        self._rate = float(rate) if fox_ids else 0.0
        self._every = derived_every
        self._cids = np.array(fox_ids, dtype=np.int64)
        self._n_channels = max([ticks_id, *fox_ids]) + 16
        self._seq = np.zeros(self._n_channels + 1, dtype=np.int64)
        self._last_k = np.array([-1], dtype=np.int64)  # last published 1/rate interval
        # bytes per published row at most: the template, and per message a record header
        # (31), a timestamp field (<= 19) and, on /tf, a length prefix per frame (<= 10)
        self._per_row = fox.template.size + (len(fox_ids) + 1) * 50 + 10 * len(fox.frames)
        self._buf = np.empty(0, dtype=np.uint8)
        self._idx = np.empty((3, 0), dtype=np.int64)

    def records(self, state, rows, mode, ref, h, mult):
        """(records, index): the block's Message records (uint8) and, per message, its
        channel, log time and offset (3, m)."""
        n, w = rows.shape
        m = n if self._rate else 0  # published rows at most
        size = 31 + 24 + 12 * w + 8 * w * n + m * self._per_row
        if self._buf.size < size:
            self._buf = np.empty(size, dtype=np.uint8)
        if self._idx.shape[1] < 1 + m * (len(self._cids) + 1):
            self._idx = np.empty((3, 1 + m * (len(self._cids) + 1)), dtype=np.int64)
        f = self._fox
        end, nmsg = self._k.block_records(
            state, rows, mode, ref, h, mult, self._rate, self._last_k, self._ticks_id, f.template,
            f.slot_off, f.slot_col, f.bounds, f.n_topics, self._cids, self._seq, self._buf,
            self._idx[0], self._idx[1], self._idx[2])
        return self._buf[:end], self._idx[:, :nmsg]

    def write(self, writer: McapWriter, state, rows, mode, ref, h, mult, extra) -> None:
        if self._derived and self._rate:
            extra = self._derived_messages(rows) + list(extra)
        records, index = self.records(state, rows, mode, ref, h, mult)
        if self._derived and self._rate:
            # derived messages on a kernel-built channel (/tf) continue its sequence numbers
            for cid in {c for _, c in self._derived if c in self._cids.tolist()}:
                writer._seq[cid] = int(self._seq[cid])
                self._seq[cid] += sum(1 for c, _, _ in extra if c == cid)
        writer.write_records(records, index, extra, self._k.message_indexes)

    def _derived_messages(self, rows) -> list[tuple[int, int, bytes]]:
        """The derived producers' messages for the rows the kernel publishes (the same rule:
        the first row of each 1/rate interval), every ``derived_every``-th of them."""
        pub, k, self._last_pub = fox_published(rows[:, 0], self._rate, self._last_pub)
        if self._every > 1:
            pub = pub[k % self._every == 0]
        if not pub.size:
            return []
        sel = rows[pub]
        t_ns = np.rint(sel[:, 0] * 1e9).astype(np.int64).tolist()
        out = []
        for producer, cid in self._derived:
            msgs = producer.messages(sel)
            if len(msgs) != len(t_ns):
                raise RuntimeError(f"derived {producer.topic}: {len(msgs)} messages for "
                                   f"{len(t_ns)} published rows")
            out.extend((cid, tn, bytes(b)) for tn, b in zip(t_ns, msgs, strict=True))
        return out


def _end_unstarted(writer: McapWriter, exc: BaseException) -> None:
    """Finish the file of a logger whose start-up failed or was interrupted (a SIGTERM or
    Ctrl-C while its kernels load: under load that takes a while): its ``run_end`` says
    so, with no rows, so that no file is left without one.  Never raises over ``exc``: a
    failure to finish (a full disk) becomes a note on it."""
    try:
        status, reason = _ending(exc)
        writer.add_metadata("run_end", encode_metadata("run_end", {
            "status": status, "reason": reason, "t_end": 0.0, "rows": 0}))
        writer.finish()
    except Exception as e:
        exc.add_note(f"twin.log: could not finish the log: {e!r}")
    finally:
        writer.close()  # finished or not, the descriptor goes


def _ending(exc: BaseException) -> tuple[str, str]:
    """(status, reason) of a run ended by ``exc``: ``error`` for an Exception, else
    ``interrupted``; a SIGTERM turned into an exception (the CLI's ``Terminated``, or
    ``SystemExit(143)``) is "SIGTERM", as the logger's own handler records it."""
    if isinstance(exc, Exception):
        return "error", _describe_exception(exc)
    if getattr(exc, "signum", None) == signal.SIGTERM or (
            isinstance(exc, SystemExit) and exc.code == 128 + signal.SIGTERM):
        return "interrupted", "SIGTERM"
    return "interrupted", _describe_exception(exc)


def _describe_exception(exc: BaseException) -> str:
    text = str(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
