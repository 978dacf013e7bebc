"""Benchmark of the coupled teleoperation loop (a benchmark, not a test: it prints).

One run reports, in one process so that the ratios are robust to the machine's load:
- the free-motion loop with full logging (``twin run``'s own path: calls of 20 blocks of
  ticks, each block handed to the MCAP writer thread from the compiled kernel) and without
  logging: ticks per second, real-time factor, and the
  loop rate as a fraction of the bare ``mj_step`` rate of the same scene (hand on the
  stylus, from Python), stepped between the loop's blocks so that both rates see the same
  machine speed (a shared VM's speed drifts by 2x within a minute);
- the controller time per tick (sense + control + safety + drives, from the log's
  ``/loop/timing``): median and p99;
- the log's size per simulated second (as ``twin run`` writes it: the rows at its
  resolution, twin.log.resolution) and the logging share of a tick.

Goals (issue: fast twin): loop with logging >= 0.5 of the bare mj_step rate (stretch 0.67);
controller median <= 30 us, p99 <= 100 us; logging <= 20 % of a tick; log <= 0.3 MB per
simulated second.

    python benchmarks/loop.py [--duration S] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from twin import scenarios  # noqa: E402
from twin.log import RunLogger  # noqa: E402
from twin.log.resolution import teleop_resolution  # noqa: E402
from twin.sim._mjc import profiler_timers  # noqa: E402
from twin.sim.scene import Scene  # noqa: E402
from twin.teleop.loop import TF_FRAMES, TeleopLoop, static_frames  # noqa: E402
from twin.teleop.run import IDEAL_LAYOUT  # noqa: E402


class BareScene:
    """mj_step of the same scene (hand on the stylus), held in equilibrium at home by
    constant generalised forces, so that it steps a quiet state as the loop does."""

    def __init__(self):
        scene = Scene.load(hand_mass=0.3)
        self.m, self.d = scene.model, scene.data
        mujoco.mj_forward(self.m, self.d)
        self.d.qfrc_applied[:] = self.d.qfrc_bias
        self.steps, self.wall = 0, 0.0

    def step(self, n: int) -> None:
        m, d = self.m, self.d
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        self.wall += time.perf_counter() - t0
        self.steps += n


def loop_rate(duration: float, logging: bool, bare: BareScene, segment: float = 1.0) -> dict:
    """The free-motion loop in segments of ``segment`` simulated seconds, each followed by
    as many bare steps of the same scene: each segment's loop rate is compared with the
    bare rate measured right after it (the machine's drifting speed cancels in the ratio),
    and the median over the segments is reported.  With logging, the run writes one log;
    each segment ends with a ``flush``, so that the writer thread has finished the
    segment's blocks before the bare steps run (it does not slow them), timed apart: in a
    run the writer's work on a block overlaps the loop's next block, and only the close
    waits for the last one, once a run.  What the loop waits for inside a segment (a
    ``write_block`` whose previous block is not yet on disk) is in its time.  The flushes'
    and the close's times are reported beside (``flush_ms_per_segment``, ``close_ms``)."""
    p = scenarios.parameters("free-motion", duration=duration)
    cfg, script, push = scenarios.get("free-motion").build(p)
    loop = TeleopLoop(cfg, script, push)
    loop.run(1)  # compile or load the kernels before timing
    per_seg = round(segment / cfg.control_dt)
    n_seg = max(1, round(duration / segment))
    fractions, walls, flushes = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")
        # One log of the whole run, as twin run writes it (its fixed part, ~19 kB of
        # schemas, metadata and summary, counted once).  The constructor loads the writer's
        # kernels: outside the timing, as twin run's start-up is.  The rows twin run logs:
        # an ideal network's leave out /network (twin.teleop.run), at its resolution.
        log = (RunLogger(path, {"benchmark": "loop"}, layout=IDEAL_LAYOUT,
                         resolution=teleop_resolution(IDEAL_LAYOUT),
                         static_frames=static_frames(loop), tf_frames=TF_FRAMES)
               if logging else None)
        for _ in range(n_seg):
            t0 = time.perf_counter()
            done = 0
            while done < per_seg:  # twin run's calls: each block to the log from the kernel
                k = min(loop.run_ticks, per_seg - done)
                done += len(loop.step(k, log))
            wall = time.perf_counter() - t0
            if log is not None:  # the writer's last block of the segment: timed apart
                log.flush()
                flushes.append(time.perf_counter() - t0 - wall)
            bare.steps, bare.wall = 0, 0.0
            bare.step(per_seg)
            fractions.append((per_seg / wall) / (bare.steps / bare.wall))
            walls.append(wall)
        size, close_s = 0, 0.0
        if log is not None:
            t0 = time.perf_counter()
            log.close()
            close_s = time.perf_counter() - t0
            size = os.path.getsize(path)
    ct = loop.stats["controller_time"][1:] * 1e6
    sim = n_seg * per_seg * cfg.control_dt
    wall = float(sum(walls))
    return dict(ticks=n_seg * per_seg, wall_s=wall, real_time_factor=sim / wall,
                tick_rate_hz=n_seg * per_seg / wall,
                fraction_of_bare=float(np.median(fractions)),
                fraction_range=(float(min(fractions)), float(max(fractions))),
                controller_us_median=float(np.median(ct)),
                controller_us_p99=float(np.percentile(ct, 99)),
                log_mb_per_sim_s=size / 1e6 / sim,
                flush_ms_per_segment=float(np.median(flushes)) * 1e3 if flushes else 0.0,
                close_ms=close_s * 1e3)


def bare_with_timers(bare: BareScene, steps: int = 5000, rounds: int = 5) -> tuple[float, float]:
    """The bare step (s) without and with MuJoCo's profiler timers (the mujoco package's
    ``mjcb_time``, which the twin's scenes switch off: twin.sim._mjc.profiler_timers),
    alternated, the median of ``rounds`` each."""
    off, on = [], []
    try:
        for _ in range(rounds):
            for timers, out in ((False, off), (True, on)):
                profiler_timers(timers)
                bare.steps, bare.wall = 0, 0.0
                bare.step(steps)
                out.append(bare.wall / bare.steps)
    finally:
        profiler_timers(False)
    return float(np.median(off)), float(np.median(on))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--json", help="write the numbers to FILE")
    args = ap.parse_args()
    bare = BareScene()
    no_log = loop_rate(args.duration, logging=False, bare=bare)
    with_log = loop_rate(args.duration, logging=True, bare=bare)
    frac, frac_nolog = with_log["fraction_of_bare"], no_log["fraction_of_bare"]
    step_off, step_on = bare_with_timers(bare)
    # the logging share of a tick: the two runs' tick times, each relative to its own bare
    # step time (the machine's speed differs between the runs)
    tick_log = 1.0 / frac
    tick_nolog = 1.0 / frac_nolog
    log_share = 1.0 - tick_nolog / tick_log
    res = dict(loop_logging=with_log, loop_no_logging=no_log,
               loop_fraction_of_bare_physics=frac, loop_fraction_no_logging=frac_nolog,
               logging_share_of_tick=log_share, bare_step_s=step_off,
               bare_step_with_mujoco_timers_s=step_on)
    for name, r in (("with MCAP logging", with_log), ("without logging", no_log)):
        lo, hi = r["fraction_range"]
        print(f"free-motion loop {name}: {r['real_time_factor']:.1f}x real time, "
              f"{r['tick_rate_hz']:,.0f} ticks/s; loop rate / bare mj_step rate of the scene "
              f"{r['fraction_of_bare']:.3f} (median of 1 s segments, range {lo:.3f}-{hi:.3f});"
              f" controller per tick median {r['controller_us_median']:.1f} us, "
              f"p99 {r['controller_us_p99']:.1f} us")
    print(f"log: {with_log['log_mb_per_sim_s']:.3f} MB per simulated s; logging "
          f"{100 * log_share:.1f} % of a tick; outside the segments' times: the writer's last "
          f"block of a segment {with_log['flush_ms_per_segment']:.2f} ms (median), the close "
          f"{with_log['close_ms']:.1f} ms")
    print(f"bare mj_step of the scene (the ratios' reference): {step_off * 1e6:.2f} us; with "
          f"the mujoco package's profiler timers, which the twin switches off, "
          f"{step_on * 1e6:.2f} us")
    goals = [(f"loop with logging >= 0.5 of bare mj_step (stretch 0.67): {frac:.3f}",
              frac >= 0.5),
             (f"controller median <= 30 us: {with_log['controller_us_median']:.1f}",
              with_log["controller_us_median"] <= 30),
             (f"controller p99 <= 100 us: {with_log['controller_us_p99']:.1f}",
              with_log["controller_us_p99"] <= 100),
             (f"logging <= 20 % of a tick: {100 * log_share:.1f} %", log_share <= 0.2),
             (f"log <= 0.3 MB per simulated s: {with_log['log_mb_per_sim_s']:.3f}",
              with_log["log_mb_per_sim_s"] <= 0.3)]
    for text, ok in goals:
        print(f"  [{'PASS' if ok else 'MISS'}] {text}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=2)


if __name__ == "__main__":
    main()
