"""Where a tick of the compiled loop goes (a benchmark, not a test: it prints).

Runs the free-motion loop's tick as ``twin.teleop.kernel.run_blocks`` does (calls of 20
blocks, as ``twin run``, without a log), with the wall clock read between the steps
(``mj_step1``, sense, control, guard, actuate, record, ``mj_step2``), and the rest of
``TeleopLoop.run`` (Python once per call: the script, the noise, the events, the kernel
call; per tick, the clock reads and their sums) as the remainder; beside them, the bare
``mj_step`` of the same scene from Python.  The clock is the loop's tick clock (the TSC where it is
invariant: a few ns a read, 8 a tick; else clock_gettime, ~40 ns alone, more in the loop).

    python benchmarks/loop_profile.py [--blocks N]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import twin.teleop.kernel as K
from twin import scenarios
from twin._jit import njit
from twin.sim._mjc import F_STEP1, F_STEP2, ccall
from twin.sim.scene import Scene
from twin.teleop.loop import BLOCK_TICKS, RUN_TICKS, TeleopLoop

STEPS = ("mj_step1", "sense", "control", "guard", "actuate", "record", "mj_step2")


@njit(cache=False)
def _timed_blocks(n, bt, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push,
                  wd, noise, rows, ev, flt, net, ho, acc):
    """run_blocks' sequence (no log) with the tick clock between the steps (acc: seconds
    per step)."""
    k0 = 0
    while k0 < n:
        m = min(bt, n - k0)
        _timed_block(k0, m, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push,
                     wd, noise, rows, ev, flt, net, acc)
        k0 += m
        if ls[K.LS_EVENTS] != 0.0 or ls[K.LS_DROPPED] != 0.0:
            break
    return k0, 0


@njit(cache=False)
def _timed_block(k0, m, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, ctl, gsd, mgd, op, push, wd,
                 noise, rows, ev, flt, net, acc):
    """One block of ``kernel._block`` with the tick clock (the TSC where invariant: a few ns
    a read) between the steps."""
    sc = K.scratch()
    tk = np.zeros(K.TK_SIZE)
    ls[K.LS_EVENTS] = 0.0
    ls[K.LS_DROPPED] = 0.0
    t = ls[K.LS_TIME]
    every = int(lp[K.LP_COMMAND_EVERY])
    ts = sc[20]
    for k in range(k0, k0 + m):
        c0 = K._tick_clock(fn, lp, ts)
        ccall(fn[F_STEP1], (m_addr, d_addr))
        c1 = K._tick_clock(fn, lp, ts)
        tick = int(ls[K.LS_TICK])
        K.sense(t, lp, ls, mjb, idx, dev, tk, sc, noise, ev, flt)
        c2 = K._tick_clock(fn, lp, ts)
        K.control(t, c1, fn, lp, ls, mjb, idx, dev, ctl, gsd, mgd, tk, sc, ev,
                  tick % every == 0, wd, flt, net)
        c3 = K._tick_clock(fn, lp, ts)
        K.guard(t, lp, ls, wd, tk, ev, flt)
        c4 = K._tick_clock(fn, lp, ts)
        K.actuate(k, t, fn, m_addr, d_addr, lp, ls, mjb, idx, dev, op, push, tk, sc, ev, c1,
                  flt)
        c5 = K._tick_clock(fn, lp, ts)
        K.record(fn, lp, ls, mjb, idx, ctl, tk, sc, rows[k], net)
        c6 = K._tick_clock(fn, lp, ts)
        ccall(fn[F_STEP2], (m_addr, d_addr))
        c7 = K._tick_clock(fn, lp, ts)
        t = t + lp[K.LP_DT]
        K._mujoco_warnings(t, ls, mjb[10], ev)
        ls[K.LS_TICK] = tick + 1
        ls[K.LS_TIME] = t
        unit = lp[K.LP_CLOCK_S] if lp[K.LP_CLOCK_S] > 0.0 else 1.0  # TSC counts, or s
        for i, (a, b) in enumerate(((c0, c1), (c1, c2), (c2, c3), (c3, c4), (c4, c5), (c5, c6),
                                    (c6, c7))):
            acc[i] += (b - a) * unit


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--blocks", type=int, default=100, help="50-tick blocks to time")
    args = ap.parse_args()
    n = -(-args.blocks * BLOCK_TICKS // RUN_TICKS) * RUN_TICKS  # whole calls
    p = scenarios.parameters("free-motion", duration=n * 1e-3 + 1.0)
    cfg, script, push = scenarios.get("free-motion").build(p)
    loop = TeleopLoop(cfg, script, push)
    acc = np.zeros(len(STEPS))
    real = K.run_blocks
    K.run_blocks = lambda *a: _timed_blocks(*a, acc)
    loop.run(RUN_TICKS)  # compiles the timed copy
    acc[:] = 0.0
    t0 = time.perf_counter()
    done = 0
    while done < n:
        done += len(loop.run(RUN_TICKS))
    wall = time.perf_counter() - t0
    K.run_blocks = real
    scene = Scene.load(hand_mass=0.3)
    m, d = scene.model, scene.data
    mujoco.mj_forward(m, d)
    d.qfrc_applied[:] = d.qfrc_bias
    t1 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    bare = (time.perf_counter() - t1) / n
    tick = wall / n
    print(f"free-motion tick: {tick * 1e6:.1f} us (loop / bare mj_step rate "
          f"{bare / tick:.3f}); bare mj_step of the scene from Python: {bare * 1e6:.1f} us")
    for name, a in zip(STEPS, acc, strict=True):
        print(f"  {name:<10} {a / n * 1e6:7.2f} us  {100 * a / wall:5.1f} %")
    rest = wall - acc.sum()
    print(f"  {'python':<10} {rest / n * 1e6:7.2f} us  {100 * rest / wall:5.1f} %  "
          "(once per call of 20 blocks: script, noise, events, the kernel call; per "
          "tick: the clock reads and their sums)")


if __name__ == "__main__":
    main()
