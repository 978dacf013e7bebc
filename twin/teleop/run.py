"""``twin run SCENARIO``: build the loop, run it headless in blocks of ticks, write
``DIR/SCENARIO.mcap`` and ``DIR/SCENARIO.summary.json``."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from twin import scenarios
from twin._outputs import write_text_atomic
from twin.log import RunLogger

from .loop import BLOCK_TICKS, TF_FRAMES, TeleopLoop, static_frames


def _progress(done: float, total: float, start: float, stream) -> None:
    frac = min(1.0, done / total) if total else 1.0
    bar = "#" * int(30 * frac)
    rate = done / max(time.perf_counter() - start, 1e-9)
    stream.write(f"\r  [{bar:<30s}] {100 * frac:5.1f}%  {done:6.2f}/{total:.2f} s sim  "
                 f"{rate:5.1f}x real time")
    stream.flush()


def run_scenario(name: str, params: dict, out_dir: Path, progress: bool | None = None,
                 foxglove_rate: float = 100.0) -> dict:
    """Run scenario ``name`` with validated ``params``; returns the summary dict."""
    sc = scenarios.get(name)
    cfg, script, push = sc.build(params)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    mcap_path = out_dir / f"{name}.mcap"
    progress = sys.stderr.isatty() if progress is None else progress
    meta = {"scenario": name, "seed": params["seed"], "parameters": params}
    start = time.perf_counter()
    loop = TeleopLoop(cfg, script, push)
    for f in params.get("faults", []):  # scripted faults (twin.scenarios.faults)
        loop.inject(f["kind"], f["start"], f["end"], channel=f["channel"],
                    value=float(f["value"] or 0))
    n = round(cfg.duration / cfg.control_dt)
    status = "completed"
    try:  # a summary also when the logger's own start-up (its kernels) is interrupted
        with RunLogger(mcap_path, meta, static_frames=static_frames(loop),
                       tf_frames=TF_FRAMES, foxglove_rate=foxglove_rate) as log:
            done = 0
            while done < n:
                k = min(BLOCK_TICKS, n - done)
                rows = loop.step(k)
                log.write_block(rows, loop.pop_events())
                done += k
                if progress and done % 200 < k:
                    _progress(loop.data.time, cfg.duration, start, sys.stderr)
    except (KeyboardInterrupt, SystemExit):  # Ctrl-C; SIGTERM (the logger's SystemExit)
        status = "interrupted"
        raise
    except BaseException:
        status = "error"
        raise
    finally:
        if progress:
            sys.stderr.write("\n")
        wall = time.perf_counter() - start
        summary = _summary(name, params, loop, wall, status, mcap_path)
        with _signals_held():  # a second Ctrl-C/SIGTERM must not cut the summary off
            write_text_atomic(out_dir / f"{name}.summary.json",
                              json.dumps(summary, indent=2) + "\n")
    return summary


class _signals_held:
    """Ctrl-C and SIGTERM held back (delivered on exit) while a block runs, in the main
    thread; elsewhere a no-op."""

    def __enter__(self):
        import signal
        import threading

        self._held = threading.current_thread() is threading.main_thread()
        if self._held:
            self._old = signal.pthread_sigmask(signal.SIG_BLOCK,
                                               {signal.SIGINT, signal.SIGTERM})
        return self

    def __exit__(self, *exc):
        if self._held:
            import signal

            signal.pthread_sigmask(signal.SIG_SETMASK, self._old)
        return False


def _summary(name, params, loop, wall, status, mcap_path) -> dict:
    st = loop.stats
    ct = np.asarray(st["controller_time"]) * 1e6
    sim_time = float(loop.data.time)
    v = loop.data.qvel[loop.master_sim.motor_dof]
    return {
        "scenario": name,
        "status": status,
        "parameters": params,
        "log": str(mcap_path),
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
