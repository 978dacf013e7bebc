"""Benchmark of the run logs' size (a benchmark, not a test: it prints).

Runs each thesis scenario the way ``twin run`` does (its default duration and Foxglove
rate, 100 Hz) into a temporary directory and prints, per simulated second:

- the whole file, beside the goal (issue: fast twin, log <= 0.3 MB per simulated second);
- the ``/ticks`` blocks (every value of every tick, lossless) as the writer stores them
  (each block's payload compressed alone with zstd 3, a little more than its share of a
  chunk), and everything else (the Foxglove copies, ``/tf``, message and chunk indexes);
- what a general-purpose coder finds beyond this codec's predictors: the ``/ticks``
  payloads of the whole run compressed at once with zstd 19 and with xz -9e, which see
  every block together (no 100 ms chunks) and search far harder than a writer thread can;
- what precision costs: ``/ticks`` of the same rows rounded to float32 precision
  (``twin.log.fox.round_view``, the Foxglove copies' rounding; the time column kept) and
  coded by the same codec, a lossy log this project does not write.

    python benchmarks/log_size.py [--scenario NAME ...] [--duration S] [--foxglove-rate HZ]
"""

from __future__ import annotations

import argparse
import lzma
import os
import tempfile
from pathlib import Path

import numpy as np
import zstandard
from mcap.reader import make_reader

from twin import scenarios
from twin.log import read_run
from twin.log.codec import BlockEncoder
from twin.log.fox import round_view
from twin.teleop.run import run_scenario

GOAL = 0.3  # MB per simulated second (issue: fast twin)
SCENARIOS = ("idle", "free-motion", "force-feedback", "contact")


def ticks_payloads(path: Path) -> list[bytes]:
    with open(path, "rb") as f:
        return [m.data for _, _, m in make_reader(f).iter_messages(topics=["/ticks"])]


def float32_ticks(path: Path, block: int = 50) -> int:
    """Bytes of ``/ticks`` (zstd 3 per block) for the log's rows at float32 precision."""
    run = read_run(path)
    rows = run.rows()
    rows = np.column_stack([rows[:, :1], round_view(rows[:, 1:])])
    enc, z3 = BlockEncoder(run.layout), zstandard.ZstdCompressor(level=3)
    return sum(len(z3.compress(enc.encode(np.ascontiguousarray(rows[s:s + block])).tobytes()))
               for s in range(0, len(rows), block))


def measure(name: str, duration: float | None, out: Path, rate: float) -> dict:
    params = scenarios.parameters(name, duration=duration)
    summary = run_scenario(name, params, out, progress=False, foxglove_rate=rate)
    path = Path(summary["log"])
    t = float(params["duration"])
    payloads = ticks_payloads(path)
    z3 = zstandard.ZstdCompressor(level=3)
    ticks = sum(len(z3.compress(p)) for p in payloads)
    whole = b"".join(payloads)
    mb = 1e6 * t
    return {"scenario": name, "duration": t, "file": os.path.getsize(path) / mb,
            "ticks": ticks / mb,
            "zstd19": len(zstandard.ZstdCompressor(level=19).compress(whole)) / mb,
            "xz": len(lzma.compress(whole, preset=9 | lzma.PRESET_EXTREME)) / mb,
            "float32": float32_ticks(path) / mb}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", choices=SCENARIOS,
                    help="scenario to run (repeatable; default: all four)")
    ap.add_argument("--duration", type=float, help="simulated seconds (default: the file's)")
    ap.add_argument("--foxglove-rate", type=float, default=100.0,
                    help="rows per simulated second copied to the Foxglove topics (default 100)")
    args = ap.parse_args(argv)
    print(f"{'MB per simulated s':<22} {'file':>6} {'goal':>5} {'':>6} {'/ticks':>6} "
          f"{'other':>6}   {'/ticks by zstd 19':>17} {'xz -9e':>7}   {'float32 /ticks':>14}")
    with tempfile.TemporaryDirectory() as d:
        for name in args.scenario or SCENARIOS:
            r = measure(name, args.duration, Path(d) / name, args.foxglove_rate)
            met = "met" if r["file"] <= GOAL else "MISSED"
            print(f"{name + ' (' + format(r['duration'], 'g') + ' s)':<22} {r['file']:6.3f} "
                  f"{GOAL:5.2f} {met:>6} {r['ticks']:6.3f} {r['file'] - r['ticks']:6.3f}   "
                  f"{r['zstd19']:17.3f} {r['xz']:7.3f}   {r['float32']:14.3f}")


if __name__ == "__main__":
    main()
