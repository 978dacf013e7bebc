"""``twin run SCENARIO``: build the loop, run it headless in blocks of ticks, write
``DIR/SCENARIO.mcap`` and ``DIR/SCENARIO.summary.json``; with ``live``, paced to the wall
clock and served to Foxglove (``twin.live``)."""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Sequence
from contextlib import nullcontext
from pathlib import Path

import numpy as np

from twin import scenarios
from twin._outputs import write_text_atomic
from twin._signals import signals_masked
from twin.live.session import LiveOptions
from twin.log import Run, RunLogger
from twin.log.resolution import Resolution, teleop_resolution
from twin.log.ticks import TELEOP_LAYOUT, TickLayout

from .loop import BLOCK_TICKS, TF_FRAMES, TeleopLoop, static_frames


def _progress(done: float, total: float, start: float, stream) -> None:
    frac = min(1.0, done / total) if total else 1.0
    bar = "#" * int(30 * frac)
    rate = done / max(time.perf_counter() - start, 1e-9)
    stream.write(f"\r  [{bar:<30s}] {100 * frac:5.1f}%  {done:6.2f}/{total:.2f} s sim  "
                 f"{rate:5.1f}x real time")
    stream.flush()


class RowsSink:
    """Where a run's blocks go instead of its MCAP log (``run_scenario(..., sink=...)``):
    every row and event kept in memory, :meth:`run` a ``twin.log.Run`` of them, as
    ``read_run`` would read the log (the rows at the log's ``resolution``, which
    ``run_scenario`` sets: a study's metrics are the same whether it keeps its logs or
    not).  For studies that keep no logs (``twin sweep``): no encoding, no compression, no
    writer thread."""

    def __init__(self) -> None:
        self._rows: list[np.ndarray] = []
        self._events: list[tuple[float, str, str]] = []
        self.meta: dict = {}
        self.resolution: Resolution | None = None  # None: every value exactly

    def __enter__(self) -> RowsSink:
        return self

    def __exit__(self, *exc) -> bool:
        return False

    def write_block(self, rows: np.ndarray,
                    events: Sequence[tuple[float, str, str]] = ()) -> None:
        self._rows.append(np.array(rows))  # the loop reuses its buffer
        self._events.extend(events)

    def run(self, status: str = "completed") -> Run:
        """The run so far, its ``run_end`` record saying ``status``."""
        res = self.resolution
        blocks = self._rows if res is None else [res.apply(b) for b in self._rows]
        rows = np.concatenate(blocks) if blocks else np.empty((0, TELEOP_LAYOUT.width))
        end = {"status": status, "reason": None,
               "t_end": float(rows[-1, 0]) if len(rows) else None, "rows": len(rows)}
        run = Run.from_rows(rows, {"scenario": self.meta, "run_end": end}, self._events)
        run.resolution = res
        return run


#: The log's body frames (/tf) and force arrows (/forces) are made of every third published
#: row: 33 Hz at the default 100 Hz, the 3D view's motion at a video's frame rate (the
#: stylus and tool frames, the poses and the plots keep every published row).  Made of every
#: row they cost the writer thread about 0.9 ms of Python a 50-tick block (18 us a tick),
#: and the 30 s free-motion log took 0.354 MB per simulated second instead of 0.324
#: (docs/logging.md, Cost).
DERIVED_EVERY = 3

#: The log's rows when the network is the ideal one (the thesis's loop): without the
#: ``/network`` topic, the layout's last, which then says nothing the other topics do not
#: (the same pose and wrench at both ports; the observer is zero) and would cost a fifth of
#: the log (0.39 MB per simulated second of free motion instead of 0.32).  The summary's
#: ``network`` is measured on every row all the same.
IDEAL_LAYOUT = TickLayout(TELEOP_LAYOUT.topics[:-1])
assert TELEOP_LAYOUT.topics[-1].topic == "/network"


def run_scenario(name: str, params: dict, out_dir: Path, progress: bool | None = None,
                 foxglove_rate: float = 100.0, live: LiveOptions | None = None,
                 sink: RowsSink | None = None, exact_log: bool = False) -> dict:
    """Run scenario ``name`` with validated ``params``; returns the summary dict.

    ``sink``: keep the rows in memory there instead of writing ``DIR/SCENARIO.mcap`` (the
    summary's ``log`` is then None; ``foxglove_rate`` and ``live`` do not apply).

    ``live``: a ``twin.live.session.LiveOptions`` to pace the run to the wall clock and
    show it (Foxglove server, MuJoCo viewer); the summary then has ``pacing``.  The log
    has the robots' geometry (``/scene``), body frames (on ``/tf``) and force arrows
    (``/forces``) whenever it has Foxglove topics (``foxglove_rate`` > 0).

    ``exact_log``: keep every value of the log's rows bit for bit, instead of at
    ``twin.log.resolution.teleop_resolution`` (2**-24 SI units: the files about half the
    size, benchmarks/log_size.py)."""
    sc = scenarios.get(name)
    with _interruption_kept():  # the scripts' kernels load (below: why)
        cfg, script, push = sc.build(params)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    mcap_path = out_dir / f"{name}.mcap" if sink is None else None
    progress = sys.stderr.isatty() if progress is None else progress
    meta = {"scenario": name, "seed": params["seed"], "parameters": params}
    if sink is not None:
        sink.meta, foxglove_rate, live = meta, 0.0, None
        sink.resolution = None if exact_log else teleop_resolution(TELEOP_LAYOUT)
    start = time.perf_counter()
    from twin._jit import cache_is_warm

    # the kernels' first loads go through LLVM callbacks that drop a KeyboardInterrupt (see
    # twin._jit): the loop's construction keeps a dropped one and raises it after (a mask
    # would hold a Ctrl-C for minutes where the cache is only partly warm: another process
    # compiling into it); the first call, once run_blocks is cached, is held back by the
    # mask (the log's writer thread keeps both signals blocked, so the main thread's mask
    # holds them; a live view's server thread does not, and there it narrows the window)
    warm = cache_is_warm()
    with _interruption_kept():  # every step of the start-up that may load or compile kernels
        loop = TeleopLoop(cfg, script, push, controllers=params.get("controllers"))
        from twin.study.measures import NetworkMeter

        meter = NetworkMeter(TELEOP_LAYOUT, params, name)  # the summary's ``network``
        for f in params.get("faults", []):  # scripted faults (twin.scenarios.faults)
            loop.inject(f["kind"], f["start"], f["end"], channel=f["channel"],
                        value=float(f["value"] or 0))
        frames = static_frames(loop)
        scene, derived = (_scene(loop), _producers(loop)) if foxglove_rate else (None, [])
    n = round(cfg.duration / cfg.control_dt)
    status = "completed"
    session = None
    try:  # a summary also when the logger's own start-up (its kernels) is interrupted
        if live is not None:
            from twin.live.session import LiveSession

            session = LiveSession(live, loop, static_frames=frames, tf_frames=TF_FRAMES,
                                  scene=scene, derived=_producers(loop) if derived else [],
                                  rate=foxglove_rate or 100.0)
            if session.server is not None:
                print(f"twin run: serving {name} on {session.server.url} (Foxglove: Open "
                      f"connection, Foxglove WebSocket)", file=sys.stderr, flush=True)
        ideal = cfg.network.ideal(cfg.control_dt)
        logged = IDEAL_LAYOUT.width if ideal and sink is None else TELEOP_LAYOUT.width
        layout = IDEAL_LAYOUT if ideal else TELEOP_LAYOUT
        with sink if sink is not None else _started(lambda: RunLogger(
                mcap_path, meta, layout=layout,
                resolution=None if exact_log else teleop_resolution(layout),
                static_frames=frames, tf_frames=TF_FRAMES,
                foxglove_rate=foxglove_rate, foxglove_topics=_topics(), scene=scene,
                derived=derived, derived_every=DERIVED_EVERY)) as log:
            done = 0
            while done < n:
                # headless: calls of up to 20 blocks, each block handed to the log from the
                # compiled kernel (TeleopLoop.run); live: a block at a time, paced
                k = min(BLOCK_TICKS if session is not None else loop.run_ticks, n - done)
                if session is not None:
                    session.wait(float(loop.data.time))  # the block's first tick
                tick0, rows = loop.tick_index, None
                try:
                    with signals_masked() if warm and done == 0 else nullcontext():
                        rows = loop.step(k) if session is not None else loop.step(k, log)
                finally:  # the summary's measures: every tick run, also of an interrupted call
                    meter.update(rows if rows is not None
                                 else loop.rows[:loop.tick_index - tick0])
                ran = len(rows)
                if not ran:
                    raise RuntimeError(f"twin run: the loop's step ran no tick at t = "
                                       f"{loop.data.time} s")
                if session is not None:
                    events = loop.pop_events()
                    log.write_block(rows[:, :logged], events)  # (a view: write_block copies)
                    session.done(rows, events)
                done += ran
                if progress and done % 200 < ran:
                    _progress(loop.data.time, cfg.duration, start, sys.stderr)
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C; SIGTERM (the logger's SystemExit)
        status = "interrupted"
        raise
    except BaseException:
        status = "error"
        raise
    finally:
        if session is not None:
            session.close()
        if progress:
            sys.stderr.write("\n")
        wall = time.perf_counter() - start
        summary = _summary(name, params, loop, wall, status, mcap_path)
        summary["network"] = _network(loop, meter)
        if session is not None:
            summary["pacing"] = session.summary()
        with signals_masked():  # a second Ctrl-C/SIGTERM must not cut the summary off
            write_text_atomic(out_dir / f"{name}.summary.json",
                              json.dumps(summary, indent=2) + "\n")
    return summary


def _topics() -> list[str]:
    """The log's Foxglove topics: the logger's default and the motors (for the layout's
    current plots)."""
    from twin.live import TOPICS

    return list(TOPICS)


def _scene(loop: TeleopLoop) -> bytes:
    """The robots' geometry, a serialized ``foxglove.SceneUpdate`` (``/scene``)."""
    from twin.live.scene import scene_update

    return scene_update(loop.model)


def _producers(loop: TeleopLoop) -> list:
    """New producers of the body frames (``/tf``) and force arrows (``/forces``): one set
    per consumer (the log's writer thread, the live server), each with its own MjData."""
    from twin.live.arrows import ForceArrows
    from twin.live.frames import BodyFrames

    return [BodyFrames(loop.model, loop.master_sim.prefix, loop.slave_sim.qpos_adr),
            ForceArrows()]


class _interruption_kept:
    """While kernels load or compile (minutes when the cache is cold: too long to hold
    Ctrl-C back), a Ctrl-C or SIGTERM raised inside one of LLVM's callbacks, called through
    ctypes, is printed and dropped: remember that one came, and raise it again on the way
    out if its exception did not get there.  The handlers in place (Python's, the CLI's) are wrapped
    meanwhile and put back on exit; in any thread but the main one, a no-op.  An error that
    comes out after such a drop is taken for its consequence and becomes the context of the
    interruption raised (a Ctrl-C that broke a compile off is a Ctrl-C, not an internal
    error)."""

    def __enter__(self):
        import signal
        import threading

        self._seen, self._old = None, {}
        if threading.current_thread() is threading.main_thread():
            for signum in (signal.SIGINT, signal.SIGTERM):
                old = signal.getsignal(signum)
                if callable(old):
                    self._old[signum] = old
                    signal.signal(signum, self._handler)
        return self

    def _handler(self, signum, frame):
        self._seen = (signum, frame)
        self._old[signum](signum, frame)  # raises: KeyboardInterrupt, the CLI's Terminated

    def __exit__(self, exc_type, exc, tb):
        import signal

        for signum, old in self._old.items():
            if signal.getsignal(signum) == self._handler:
                signal.signal(signum, old)
        if self._seen is not None and (exc_type is None or issubclass(exc_type, Exception)):
            # the dropped one, raised now; an error on its way out (numba's, of a compile
            # the dropped interruption broke off: "no compiled object yet") is its context
            signum, frame = self._seen
            self._old[signum](signum, frame)
        return False


def _started(make):
    """``make()`` (a RunLogger, whose start loads the writer's kernels) under
    :class:`_interruption_kept`; a Ctrl-C or SIGTERM dropped meanwhile finishes the
    logger's file as interrupted and is raised."""
    log = None
    try:
        with _interruption_kept():
            log = make()
    except BaseException as e:
        if log is not None:
            log.__exit__(type(e), e, e.__traceback__)
        raise
    return log


def _network(loop: TeleopLoop, meter) -> dict:
    """The run's ``network``: the channel each way and the architecture's gains, and the
    measures of twin.study.measures (docs/network.md)."""
    out = loop.cfg.network.settings()
    try:
        out.update(meter.summary(watchdog_trips=loop.stats["watchdog_trips"]))
    except Exception as e:  # a summary also when a measure cannot be made of what ran
        out["error"] = f"{type(e).__name__}: {e}"
    return out


def _summary(name, params, loop, wall, status, mcap_path) -> dict:
    st = loop.stats
    ct = np.asarray(st["controller_time"]) * 1e6
    sim_time = float(loop.data.time)
    v = loop.data.qvel[loop.master_sim.motor_dof]
    return {
        "scenario": name,
        "status": status,
        "parameters": params,
        "log": str(mcap_path) if mcap_path is not None else None,
        "simulated_time_s": sim_time,
        "wall_time_s": wall,
        "real_time_factor": sim_time / wall if wall > 0 else None,
        "ticks": st["ticks"],
        "controller_time_us": {"median": float(np.median(ct)) if ct.size else None,
                               "p99": float(np.percentile(ct, 99)) if ct.size else None},
        "closure_violation_max_m": st["violation_max"],
        "watchdog_trips": st["watchdog_trips"],
        "mujoco_warnings": st["mujoco_warnings"],
        "drive_saturated_ticks": st["saturated_ticks"],
        "slave_unreachable_ticks": st["unreachable_ticks"],
        "rejected_master_readings": st["rejected_readings"],
        "master_final_speed_rad_s": float(np.abs(v).max()),
        "faults": loop.fault_report(),
    }
