"""Serving a run over Foxglove's WebSocket protocol (foxglove-sdk's server) while it runs.

:class:`LiveServer` advertises the log's Foxglove-facing channels (the same topics,
schemas and message bytes as the MCAP: ``twin.log.fox`` encodes both) and, after each block,
publishes the block's rows at the log's Foxglove rate, stamped with simulated time (ns, as
in the log, so a live view and the log's playback look the same, but for the body frames
and arrows, which the server sends on every published row and the log keeps on every third,
``twin.teleop.run.DERIVED_EVERY``): the pose, joint-state,
motor and wrench topics and ``/tf`` (with the body frames), ``/forces``, ``/events``, and
``/scene`` when a client subscribes to it and every :data:`SCENE_EVERY` s of wall time (a
client that connects mid-run gets the geometry too).  One server per run, on its own
``foxglove.Context`` (channels of other runs in the process are not mixed in).
"""

from __future__ import annotations

import errno
import ipaddress
import threading
import time

import numpy as np

from twin.log.fox import SCHEMAS, FoxgloveTopics, encode_log, published_rows
from twin.log.ticks import TELEOP_LAYOUT, TickLayout

__all__ = ["LiveServer", "check_host", "check_port", "DEFAULT_HOST", "DEFAULT_PORT",
           "SCENE_EVERY"]

#: Foxglove's default address for a WebSocket connection.
DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
#: Wall seconds between two re-sends of the static scene.
SCENE_EVERY = 1.0
_NS = 1_000_000_000


def check_port(port) -> int:
    """``port`` as an int in 0..65535 (0: any free port); ValueError naming ``--port``."""
    try:
        p = int(port)
    except (TypeError, ValueError):
        raise ValueError(f"--port: expected a TCP port 0..65535, got {port!r}") from None
    if p != port and not isinstance(port, str) or not 0 <= p <= 65535:
        raise ValueError(f"--port: expected a TCP port 0..65535 (0: any free port), got "
                         f"{port!r}")
    return p


def check_host(host: str) -> str:
    """``host``: an IPv4/IPv6 address or ``localhost``; ValueError naming ``--host``."""
    h = str(host).strip()
    if h == "localhost":
        return h
    try:
        ipaddress.ip_address(h)
    except ValueError:
        raise ValueError(f"--host: expected an IP address to listen on (e.g. 127.0.0.1, "
                         f"0.0.0.0) or localhost, got {host!r}") from None
    return h


class _Listener:
    """foxglove-sdk server listener: a subscription to /scene asks for a re-send."""

    def __init__(self):
        self.scene_wanted = threading.Event()
        self.subscriptions = 0

    def on_subscribe(self, client, channel) -> None:
        self.subscriptions += 1
        if channel.topic == "/scene":
            self.scene_wanted.set()

    def on_unsubscribe(self, client, channel) -> None:
        pass


class LiveServer:
    """A Foxglove WebSocket server for one run.

    Args:
        host, port: where to listen (port 0: any free port; :attr:`port` says which).
        static_frames, tf_frames: the run's frames (as for ``RunLogger``).
        scene: the serialized ``foxglove.SceneUpdate`` of the robots (or None).
        derived: producers of more messages per published row (``twin.live.frames``,
            ``twin.live.arrows``), as for ``RunLogger``.
        rate: published rows per simulated second (the log's Foxglove rate).

    Raises:
        OSError: EADDRINUSE when the port is taken, EADDRNOTAVAIL when the host cannot be
            bound (a runtime failure: exit 1).
    """

    def __init__(self, host: str = DEFAULT_HOST, port: int = DEFAULT_PORT, *,
                 layout: TickLayout = TELEOP_LAYOUT, static_frames=(), tf_frames=(),
                 scene: bytes | None = None, derived=(), rate: float = 100.0) -> None:
        import foxglove

        self.rate = float(rate)
        self.host = check_host(host)
        from . import TOPICS

        self._fox = FoxgloveTopics(layout, list(TOPICS), static_frames, tf_frames)
        self._ctx = foxglove.Context()

        def channel(topic, schema):
            return foxglove.Channel(topic, schema=foxglove.Schema(
                name=schema, encoding="protobuf", data=SCHEMAS[schema]),
                message_encoding="protobuf", context=self._ctx)

        self._channels = [channel(t, s) for t, s in self._fox.channels()]
        by_topic = dict(zip((t for t, _ in self._fox.channels()), self._channels, strict=True))
        self._derived = []
        for d in derived:
            ch = by_topic.get(d.topic) or channel(d.topic, d.schema)
            by_topic[d.topic] = ch
            self._derived.append((d, ch))
        self._events = channel("/events", "foxglove.Log")
        self._scene = bytes(scene) if scene is not None else None
        self._scene_ch = channel("/scene", "foxglove.SceneUpdate") if scene is not None else None
        self._scene_at = -float("inf")
        self._last_k = -1
        self.listener = _Listener()
        self.messages = 0
        try:
            self.server = foxglove.start_server(name="haptic-twin", host=self.host,
                                                port=check_port(port), context=self._ctx,
                                                server_listener=self.listener)
        except RuntimeError as e:  # foxglove-sdk's FoxgloveError
            text = str(e)
            code = errno.EADDRINUSE if "in use" in text else errno.EADDRNOTAVAIL
            what = "address already in use" if code == errno.EADDRINUSE else text
            raise OSError(code, f"--port/--host: cannot serve on {self.host}:{port} ({what})"
                          ) from None
        self.port = int(self.server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def publish(self, rows: np.ndarray, events=(), t_now: float | None = None) -> None:
        """Publish a block: its rows at the Foxglove rate (first row of each 1/rate
        interval, the log's rule), its events, and the scene when due."""
        now = time.perf_counter() if t_now is None else t_now
        if self._scene is not None and (self.listener.scene_wanted.is_set()
                                        or now - self._scene_at >= SCENE_EVERY):
            self.listener.scene_wanted.clear()
            self._scene_at = now
            t0 = int(round(float(rows[0, 0]) * _NS)) if len(rows) else 0
            self._scene_ch.log(self._scene, log_time=t0)
            self.messages += 1
        for t, level, text in events:
            tn = int(round(float(t) * _NS))
            self._events.log(encode_log(tn, level, text), log_time=tn)
            self.messages += 1
        if not len(rows) or not self.rate:
            return
        pub, _, self._last_k = published_rows(rows[:, 0], self.rate, self._last_k)
        if not pub.size:
            return
        sel = np.ascontiguousarray(rows[pub])
        t_ns = np.rint(sel[:, 0] * 1e9).astype(np.int64).tolist()
        for tn, msgs in zip(t_ns, self._fox.encode(sel, t_ns), strict=True):
            for ch, data in zip(self._channels, msgs, strict=True):
                ch.log(data, log_time=tn)
            self.messages += len(msgs)
        for producer, ch in self._derived:
            for tn, data in zip(t_ns, producer.messages(sel), strict=True):
                ch.log(bytes(data), log_time=tn)
                self.messages += 1

    def stop(self) -> None:
        """Stop serving (clients are disconnected)."""
        try:
            self.server.stop()
        finally:
            for ch in [*self._channels, self._events, self._scene_ch]:
                if ch is not None:
                    ch.close()
