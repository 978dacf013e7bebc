"""One live run: the pacer, the Foxglove server and MuJoCo's passive viewer around the loop.

``twin.teleop.run.run_scenario(..., live=LiveOptions(...))`` calls :meth:`LiveSession.wait`
before each block and :meth:`LiveSession.done` after it; without ``live`` none of this
exists (the loop runs as fast as it can, as before).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .pacing import Pacer, check_rate
from .server import DEFAULT_HOST, DEFAULT_PORT, LiveServer, check_host, check_port

__all__ = ["LiveError", "LiveOptions", "LiveSession", "display_problem"]


class LiveError(ValueError):
    """A live option that cannot be honoured (no display for ``--viewer``): exit 2."""

    exit_code = 2


@dataclass
class LiveOptions:
    """``rate``: simulated seconds per wall second (1.0 real time); ``serve``: run the
    Foxglove WebSocket server on ``host``:``port`` (0: any free port); ``viewer``: open
    MuJoCo's passive viewer."""

    rate: float = 1.0
    serve: bool = True
    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    viewer: bool = False

    def __post_init__(self):
        self.rate = check_rate(self.rate)
        self.host = check_host(self.host)
        self.port = check_port(self.port)


def display_problem() -> str | None:
    """Why MuJoCo's viewer cannot open here (None if a display is set)."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return None
    return "no display (DISPLAY and WAYLAND_DISPLAY are unset)"


class LiveSession:
    """Paces ``loop`` and shows it; :meth:`summary` is the summary's ``pacing`` record.

    Args:
        options: the live options.
        loop: the ``TeleopLoop`` (its model and data, for the viewer).
        static_frames, tf_frames, scene, derived, rate: what the server publishes (the
            log's frames, scene, derived producers and Foxglove rate).
    """

    def __init__(self, options: LiveOptions, loop, *, static_frames=(), tf_frames=(),
                 scene=None, derived=(), rate: float = 100.0) -> None:
        self.options = options
        if options.viewer and display_problem():
            raise LiveError(f"--viewer: {display_problem()}")
        self.pacer = Pacer(options.rate, loop.cfg.control_dt)
        self.server = None
        self.viewer = None
        self._served: dict | None = None
        if options.serve:
            self.server = LiveServer(options.host, options.port, static_frames=static_frames,
                                     tf_frames=tf_frames, scene=scene, derived=derived,
                                     rate=rate)
        if options.viewer:
            try:
                import mujoco.viewer

                from twin.sim._mjc import profiler_timers

                profiler_timers(True)  # the viewer's profiler reads them; the run is paced
                self.viewer = mujoco.viewer.launch_passive(loop.model, loop.data)
            except Exception:
                self.close()
                raise

    def wait(self, t_first: float) -> None:
        """Before a block starting at simulated time ``t_first``: sleep until it is due."""
        self.pacer.wait(t_first)

    def done(self, rows, events) -> None:
        """After a block: record its lateness, then publish it and refresh the viewer."""
        self.pacer.done(rows[:, 0])
        if self.server is not None:
            self.server.publish(rows, events)
        if self.viewer is not None and self.viewer.is_running():
            self.viewer.sync()

    def summary(self) -> dict:
        out = self.pacer.summary()
        served = self._served if self.server is None else {
            "url": self.server.url, "messages": self.server.messages}
        if served is not None:
            out["server"] = served
        return out

    def close(self) -> None:
        if self.server is not None:
            self._served = {"url": self.server.url, "messages": self.server.messages}
            self.server.stop()
            self.server = None
        if self.viewer is not None:
            self.viewer.close()
            self.viewer = None
