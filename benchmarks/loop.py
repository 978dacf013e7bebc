"""Benchmark of the coupled teleoperation loop (a benchmark, not a test: it prints).

One run reports, in one process so that the ratios are robust to the machine's load:
- the bare ``mj_step`` rate of the same scene (hand on the stylus, from Python);
- the free-motion loop with full logging (``twin run``'s own path: blocks of ticks, the
  MCAP writer thread) and without logging: ticks per second, real-time factor, and the
  loop rate as a fraction of the bare physics rate;
- the controller time per tick (sense + control + safety + drives, from the log's
  ``/loop/timing``): median and p99;
- the log's size per simulated second and the logging share of a tick.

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
from twin.sim.scene import Scene  # noqa: E402
from twin.teleop.loop import BLOCK_TICKS, TF_FRAMES, TeleopLoop, static_frames  # noqa: E402


def bare_step_rate(seconds: float = 2.0) -> float:
    """mj_step of the same scene (hand on the stylus), held in equilibrium at home by
    constant generalised forces, so that it steps a quiet state as the loop does."""
    scene = Scene.load(hand_mass=0.3)
    m, d = scene.model, scene.data
    mujoco.mj_forward(m, d)
    d.qfrc_applied[:] = d.qfrc_bias
    n = int(seconds / m.opt.timestep)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return n / (time.perf_counter() - t0)


def loop_rate(duration: float, logging: bool) -> dict:
    p = scenarios.parameters("free-motion", duration=duration)
    cfg, script, push = scenarios.get("free-motion").build(p)
    loop = TeleopLoop(cfg, script, push)
    loop.run(1)  # compile or load the kernels before timing
    n = round(duration / cfg.control_dt) - 1
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "bench.mcap")
        if logging:
            # The constructor loads (or, once per checkout, compiles) the writer's kernels:
            # outside the timing, as twin run's start-up is; closing the file is inside.
            log = RunLogger(path, {"benchmark": "loop"}, static_frames=static_frames(loop),
                            tf_frames=TF_FRAMES)
            t0 = time.perf_counter()
            with log:
                done = 0
                while done < n:
                    k = min(BLOCK_TICKS, n - done)
                    log.write_block(loop.step(k), loop.pop_events())
                    done += k
        else:
            t0 = time.perf_counter()
            done = 0
            while done < n:
                k = min(BLOCK_TICKS, n - done)
                loop.step(k)
                done += k
        wall = time.perf_counter() - t0
        size = os.path.getsize(path) if logging else 0
    ct = loop.stats["controller_time"][1:] * 1e6
    return dict(ticks=n, wall_s=wall, real_time_factor=n * cfg.control_dt / wall,
                tick_rate_hz=n / wall, controller_us_median=float(np.median(ct)),
                controller_us_p99=float(np.percentile(ct, 99)),
                log_mb_per_sim_s=size / 1e6 / (n * cfg.control_dt))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="simulated seconds per run")
    ap.add_argument("--json", help="write the numbers to FILE")
    args = ap.parse_args()
    bare = bare_step_rate()
    no_log = loop_rate(args.duration, logging=False)
    with_log = loop_rate(args.duration, logging=True)
    bare2 = bare_step_rate()  # again: the machine's load drifts; the ratio uses the mean
    bare = 0.5 * (bare + bare2)
    frac = with_log["tick_rate_hz"] / bare
    frac_nolog = no_log["tick_rate_hz"] / bare
    log_share = 1.0 - no_log["wall_s"] / no_log["ticks"] / (with_log["wall_s"] / with_log["ticks"])
    res = dict(bare_mj_step_hz=bare, loop_logging=with_log, loop_no_logging=no_log,
               loop_fraction_of_bare_physics=frac, loop_fraction_no_logging=frac_nolog,
               logging_share_of_tick=log_share)
    print(f"bare mj_step of the scene: {bare:,.0f} steps/s (mean of {bare2:,.0f} and before)")
    for name, r in (("with MCAP logging", with_log), ("without logging", no_log)):
        print(f"free-motion loop {name}: {r['real_time_factor']:.1f}x real time, "
              f"{r['tick_rate_hz']:,.0f} ticks/s; controller per tick median "
              f"{r['controller_us_median']:.1f} us, p99 {r['controller_us_p99']:.1f} us")
    print(f"loop rate / bare physics rate: {frac:.3f} with logging, {frac_nolog:.3f} without")
    print(f"log: {with_log['log_mb_per_sim_s']:.3f} MB per simulated s; logging "
          f"{100 * log_share:.1f} % of a tick")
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
