"""What a call of the loop's kernel costs, and its hand-over to the log (a benchmark, not a
test: it prints).

- Ticks per call: the free-motion loop run in calls of 50, 100, 200 and 1000 ticks (no
  log), alternating in rounds of 1000 ticks with the bare ``mj_step`` of the same scene, in
  one process: the tick and its ratio to the bare step, the median over the rounds.  The
  difference is the Python around a call (the interpreter is cold after a compiled call).
- The kernel's wake-up of the writer thread: ``write(2)`` of one byte on the hand-over's
  pipe from a compiled loop (``twin._ccall``), with the reading thread asleep in
  ``read(2)`` (300 us between writes) and awake (back to back).
- The writer thread's rounding of a 50-tick block to ``twin run``'s resolution
  (``twin.log.resolution``), best of five rounds.
- A logged run as ``twin run`` makes it (10 s of free motion, calls of 1000 ticks, the rows
  at its resolution, every
  block handed over from the kernel where it can be): the blocks Python handed over
  instead (the writer was still on the one before, or the block had events) and the
  writer thread's CPU time per block.

    python benchmarks/loop_calls.py
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from loop import BareScene  # noqa: E402

from twin import scenarios  # noqa: E402
from twin._ccall import ccall_i64, libc_address  # noqa: E402
from twin.log import RunLogger  # noqa: E402
from twin.log.resolution import teleop_resolution  # noqa: E402
from twin.sim._mjc import cycle_seconds, cycles  # noqa: E402
from twin.teleop.loop import TF_FRAMES, TeleopLoop, static_frames  # noqa: E402
from twin.teleop.run import IDEAL_LAYOUT  # noqa: E402

SIZES = (50, 100, 200, 1000)


def _loop(duration: float) -> TeleopLoop:
    cfg, script, push = scenarios.get("free-motion").build(
        scenarios.parameters("free-motion", duration=duration))
    return TeleopLoop(cfg, script, push)


def ticks_per_call(rounds: int = 10) -> None:
    loops = {k: _loop(rounds + 2.0) for k in SIZES}
    for lp in loops.values():
        lp.run(1)  # compile or load
    bare = BareScene()
    times: dict = {k: [] for k in SIZES}
    bare_s = []
    for _ in range(rounds):
        for k, lp in loops.items():
            t0 = time.perf_counter()
            for _ in range(1000 // k):
                lp.run(k)
            times[k].append((time.perf_counter() - t0) / 1000)
        bare.steps, bare.wall = 0, 0.0
        bare.step(1000)
        bare_s.append(bare.wall / 1000)
    b = float(np.median(bare_s))
    print(f"ticks per call (no log, {rounds} rounds of 1000 ticks; bare mj_step "
          f"{b * 1e6:.2f} us):")
    for k in SIZES:
        t = float(np.median(times[k]))
        print(f"  {k:5d} ticks a call: {t * 1e6:6.2f} us a tick, {b / t:.3f} of the bare rate")


@numba.njit(nogil=True, cache=False)
def _writes(fd, tag, write, n, out, spin):
    for i in range(n):
        c0 = cycles()
        while cycles() - c0 < spin:
            pass
        c1 = cycles()
        ccall_i64(write, (fd, tag, 1))
        out[i] = cycles() - c1


def wake_up(n: int = 2000) -> None:
    s = cycle_seconds()
    if s == 0.0:
        print("wake-up: no invariant TSC here, not measured")
        return
    r, w = os.pipe()
    tag = np.array([ord("k")], dtype=np.uint8)

    def reader():
        while b"x" not in os.read(r, 4096):
            pass

    t = threading.Thread(target=reader)
    t.start()
    out = np.zeros(n, dtype=np.int64)
    for what, spin_us in (("reader asleep", 300), ("reader awake", 0)):
        _writes(w, tag.ctypes.data, libc_address("write"), n, out, int(spin_us * 1e-6 / s))
        print(f"wake-up write(2), {what}: median {np.median(out) * s * 1e6:.2f} us, "
              f"p90 {np.percentile(out, 90) * s * 1e6:.2f} us ({n} writes)")
    os.write(w, b"x")
    t.join()
    os.close(r)
    os.close(w)


def rounding(n: int = 500) -> None:
    """The writer thread's rounding of a 50-tick block to twin run's resolution."""
    loop = _loop(1.0)
    loop.run(50)
    rows = np.array(loop.rows[:50, :IDEAL_LAYOUT.width])
    res = teleop_resolution(IDEAL_LAYOUT)
    best = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(n):
            res.apply(rows)
        best.append((time.perf_counter() - t0) / n)
    print(f"rounding a 50-tick block to the log's resolution (writer thread): "
          f"{min(best) * 1e6:.1f} us (best of 5 x {n})")


def logged_run(seconds: int = 10) -> None:
    """A logged run as twin run logs it (the rows at its resolution)."""
    loop = _loop(seconds + 2.0)
    loop.run(1000)
    with tempfile.TemporaryDirectory() as tmp:
        log = RunLogger(os.path.join(tmp, "a.mcap"), {"benchmark": "loop_calls"},
                        layout=IDEAL_LAYOUT, resolution=teleop_resolution(IDEAL_LAYOUT),
                        static_frames=static_frames(loop), tf_frames=TF_FRAMES)
        real, python = log.write_block, []
        log.write_block = lambda rows, events=(): (python.append(len(rows)),
                                                   real(rows, events))
        t0 = time.perf_counter()
        for _ in range(seconds):
            loop.run(1000, log)
        wall = time.perf_counter() - t0
        log.flush()
        st = log.writer_stats()
        log.close()
    print(f"logged run ({seconds} s of free motion): {wall / (seconds * 1000) * 1e6:.2f} us a "
          f"tick; {len(python)} of {st['blocks']} blocks handed over by Python; the writer "
          f"thread {st['cpu_s'] / st['blocks'] * 1e6:.0f} us of CPU a block")


def main() -> None:
    ticks_per_call()
    wake_up()
    rounding()
    logged_run()


if __name__ == "__main__":
    main()
