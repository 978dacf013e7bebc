"""Cost of logging the 1 kHz tick rows: ``python -m twin.log.bench`` (prints, asserts nothing).

Rows are built from the golden logs (``tests/golden/*.npz``: 2 s of every topic of every
scenario at 1 kHz, as the loop logged them); the two row topics the goldens lack are made as
realistic: ``/master/stylus`` is the analytic forward kinematics of the logged master angles
(``twin.kinematics``, what the simulated stylus is up to 1e-9 m), ``/loop/timing`` real
``time.perf_counter`` differences.  Blocks of 50 rows (the loop's ``BLOCK_TICKS``), the
default Foxglove-facing topics at 100 Hz.  Every figure is the minimum over repeats (a noisy,
shared CPU only ever adds time), next to its goal:

- the loop thread: time spent in ``write_block`` per tick;
- the writer thread: its CPU time per tick, and the part of it spent outside the compiled
  kernels, zstd and the system calls (the Python steps that hold the GIL);
- a loop model: ticks of a compiled kernel (~50 us, numba, with and without ``nogil``)
  handing 50-row blocks over, per-tick wall time with and without logging;
- bytes on disk per simulated second, per scenario, and their parts.

``sum(range(1000))`` is printed as a yardstick of the machine's Python speed.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import timeit

import numpy as np

from . import RunLogger
from .golden import golden_names, load_golden, rows_from_arrays
from .ticks import TELEOP_LAYOUT

GOAL_LOOP_US = 8.0  # 20 % of a 40 us tick
GOAL_MB_PER_S = 0.3  # free motion
BLOCK = 50
STATIC = [("world", "master_base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
          ("world", "slave_base", (0.9, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0))]
TF = [("master_base", "stylus", "/master/stylus"), ("slave_base", "tool", "/slave/pose")]


def bench_rows(name: str) -> np.ndarray:
    """Golden rows with a realistic stylus pose and controller timing."""
    from twin.kinematics import HapticMaster
    from twin.kinematics.rotations import matrix_to_quat, quat_wxyz_to_xyzw

    arrays = load_golden(name)
    q = arrays["/master/joint_state|position"]
    T = HapticMaster().forward(q)
    stylus = np.concatenate([T[:, :3, 3], quat_wxyz_to_xyzw(matrix_to_quat(T[:, :3, :3]))], 1)
    timing = np.empty(len(q))
    x = np.ones(20)
    for i in range(len(q)):  # real timer readings around a small piece of work
        a = time.perf_counter()
        x = x * 1.0000001
        timing[i] = time.perf_counter() - a

    def fill(topic, field, t):
        if topic == "/master/stylus":
            return stylus[:, :3] if field == "pose.position" else stylus[:, 3:]
        if topic == "/loop/timing":
            return timing[:, None]
        # a topic the goldens predate (/network): NaN, as rows_from_arrays leaves it
        return np.full((len(t), TELEOP_LAYOUT.offsets[(topic, field)][1]), np.nan)

    return rows_from_arrays(arrays, fill=fill)


def write_log(path: str, rows: np.ndarray, **kw) -> tuple[float, dict]:
    """Write ``rows`` in blocks; (seconds in write_block, writer stats)."""
    inside = 0.0
    with RunLogger(path, {"scenario": "bench"}, static_frames=STATIC, tf_frames=TF,
                   **kw) as log:
        for s in range(0, len(rows), BLOCK):
            a = time.perf_counter()
            log.write_block(rows[s:s + BLOCK])
            inside += time.perf_counter() - a
        log.flush()
        stats = log.writer_stats()
    return inside, stats


def writer_split(rows: np.ndarray, repeats: int) -> tuple[float, float]:
    """The writer's work per tick, done synchronously: (all of it, the part outside the
    compiled kernels, zstd, CRCs and the write), in us, minimum over repeats."""
    import zlib

    import zstandard

    from . import _kernels, codec, mcapfile
    from .fox import FoxgloveTopics
    from .writer import _ChunkBuilder

    topics = [tl.topic for tl in TELEOP_LAYOUT.topics
              if tl.kind in ("pose", "joint_state", "wrench")]
    best_all = best_py = float("inf")
    timed = {}

    def timer(name, fn):
        def wrapped(*a, **k):
            t = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                timed[name] = timed.get(name, 0.0) + time.perf_counter() - t
        return wrapped

    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            fox = FoxgloveTopics(TELEOP_LAYOUT, topics, STATIC, TF)
            w = mcapfile.McapWriter(os.path.join(d, "a.mcap"), profile="", library="bench")
            tid = w.add_channel("/ticks", "x", 0, {})
            ids = [w.add_channel(t, "protobuf", 0, {}) for t, _ in fox.channels()]
            enc = codec.BlockEncoder(TELEOP_LAYOUT, 4)
            chunk = _ChunkBuilder(fox, tid, ids, 100.0)
            timed.clear()
            kernels = {k: timer("nogil", getattr(_kernels, k)) for k in
                       ("block_records", "message_indexes", "costs", "integral_costs",
                        "choose_products")}
            chunk._k = type("K", (), {k: staticmethod(v) for k, v in kernels.items()})
            enc._k = chunk._k
            w._zstd = type("Z", (), {"compress": staticmethod(
                timer("nogil", zstandard.ZstdCompressor(level=3).compress))})
            real_crc, real_writev = zlib.crc32, os.writev
            mcapfile.zlib.crc32 = timer("nogil", real_crc)
            mcapfile.os.writev = timer("nogil", real_writev)
            try:
                t = time.perf_counter()
                for s in range(0, len(rows), BLOCK):
                    part = rows[s:s + BLOCK]
                    chunk.write(w, enc.state, part, *enc.plan(part), ())
                total = time.perf_counter() - t
            finally:
                mcapfile.zlib.crc32, mcapfile.os.writev = real_crc, real_writev
            w.finish()
        best_all = min(best_all, total / len(rows) * 1e6)
        best_py = min(best_py, (total - timed.get("nogil", 0.0)) / len(rows) * 1e6)
    return best_all, best_py


def loop_model(rows: np.ndarray, nogil: bool, tick_us: float, repeats: int):
    """Per-tick wall time (us) of a compiled 'loop' (busy work of ``tick_us`` per tick in a
    numba kernel run per block of 50) without and with logging: minimum over repeats."""
    import numba

    @numba.njit(nogil=nogil)
    def kernel(n, spins, out):
        acc = 0.0
        for i in range(n):
            for k in range(spins):
                acc += 1e-12 * k
            out[i, 1] = acc
        return acc

    out = np.empty((BLOCK, TELEOP_LAYOUT.width))
    kernel(1, 10, out)
    t = time.perf_counter()
    kernel(BLOCK, 100_000, out)
    spins = max(1, int(100_000 * tick_us * 1e-6 * BLOCK / (time.perf_counter() - t)))

    def run(log):
        t0 = time.perf_counter()
        for s in range(0, len(rows), BLOCK):
            kernel(BLOCK, spins, out)
            if log is not None:
                log.write_block(rows[s:s + BLOCK])
        return (time.perf_counter() - t0) / len(rows) * 1e6

    base = with_log = float("inf")
    for _ in range(repeats):
        base = min(base, run(None))
        with tempfile.TemporaryDirectory() as d:
            with RunLogger(os.path.join(d, "a.mcap"), {}, static_frames=STATIC,
                           tf_frames=TF) as log:
                with_log = min(with_log, run(log))
    return base, with_log


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5, help="repeats per measurement")
    ap.add_argument("--no-model", action="store_true", help="skip the loop model")
    args = ap.parse_args(argv)
    yard = min(timeit.repeat(lambda: sum(range(1000)), number=200, repeat=5)) / 200 * 1e6
    print(f"machine: sum(range(1000)) = {yard:.1f} us; {os.cpu_count()} CPUs")
    names = [n for n in golden_names() if n in ("idle", "free-motion-none",
                                                "free-motion-sigmoid", "force-feedback",
                                                "contact")]
    rows = {n: bench_rows(n) for n in names}
    free = rows["free-motion-none"]
    with tempfile.TemporaryDirectory() as d:  # compile / load the kernels once
        write_log(os.path.join(d, "warm.mcap"), free[:200])

        print(f"\nloop thread, write_block per tick ({BLOCK}-row blocks, free-motion rows; "
              f"goal <= {GOAL_LOOP_US:g} us including contention):")
        best, cpu = float("inf"), float("inf")
        for _ in range(args.repeats):
            inside, st = write_log(os.path.join(d, "a.mcap"), free)
            best = min(best, inside / len(free) * 1e6)
            cpu = min(cpu, st["cpu_s"] / len(free) * 1e6)
        print(f"  write_block: {best:.2f} us/tick (validation, copy, hand-over; it also "
              f"waits while the previous block is not on disk)")
        print(f"  writer thread CPU, running beside it: {cpu:.1f} us/tick")
        total, python = writer_split(free, args.repeats)
        print(f"  writer work alone: {total:.1f} us/tick, of which {python:.1f} us outside "
              f"the compiled kernels, zstd, CRCs and the write (holding the GIL)")

        if not args.no_model:
            print(f"\nloop model: a numba kernel of ~50 us/tick per {BLOCK}-tick block, "
                  f"handing each block to write_block:")
            for nogil in (True, False):
                base, logged = loop_model(free, nogil, 50.0, args.repeats)
                what = "nogil=True " if nogil else "GIL held   "
                print(f"  kernel {what}: {base:6.1f} us/tick alone, {logged:6.1f} with logging "
                      f"(+{logged - base:.1f}; goal +{GOAL_LOOP_US:g})")

        print(f"\nfile size, MB per simulated second (2 s goldens, {BLOCK}-row blocks; goal "
              f"<= {GOAL_MB_PER_S} for free motion):")
        print(f"  {'scenario':22s} {'default':>8s} {'/ticks only':>12s} {'50 Hz':>8s} "
              f"{'100-row blocks':>15s}")
        for name, r in rows.items():
            sizes = []
            for kw, block in (({}, BLOCK), ({"foxglove_rate": 0}, BLOCK),
                              ({"foxglove_rate": 50.0}, BLOCK), ({}, 100)):
                path = os.path.join(d, f"{name}.mcap")
                with RunLogger(path, {"scenario": name}, static_frames=STATIC, tf_frames=TF,
                               **kw) as log:
                    for s in range(0, len(r), block):
                        log.write_block(r[s:s + block])
                sizes.append(os.path.getsize(path) / (len(r) / 1000) / 1e6)
            print(f"  {name:22s} {sizes[0]:8.3f} {sizes[1]:12.3f} {sizes[2]:8.3f} "
                  f"{sizes[3]:15.3f}")


if __name__ == "__main__":
    main()
