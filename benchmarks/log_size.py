"""Benchmark of the run logs' size (a benchmark, not a test: it prints).

Runs each thesis scenario the way ``twin run`` does (its default duration and Foxglove
rate, 100 Hz) into a temporary directory and prints, per simulated second:

- the whole file, beside the goal (issue: fast twin, log <= 0.3 MB per simulated second);
- the ``/ticks`` blocks (every value of every tick, lossless) as the writer stores them
  (each block's payload compressed alone with zstd 3, a little more than its share of a
  chunk), and everything else (the Foxglove copies, ``/tf``, message and chunk indexes);
- the floor of the rows: the ``/ticks`` payloads of the whole run compressed at once with
  zstd 19 and with xz -9e, which see every block together (no 100 ms chunks) and search
  far harder than a writer thread can, so a lossless log of these rows cannot be much
  smaller than this with a general-purpose coder.

    python benchmarks/log_size.py [--scenario NAME ...] [--duration S]
"""

from __future__ import annotations

import argparse
import lzma
import os
import tempfile
from pathlib import Path

import zstandard
from mcap.reader import make_reader

from twin import scenarios
from twin.teleop.run import run_scenario

GOAL = 0.3  # MB per simulated second (issue: fast twin)
SCENARIOS = ("idle", "free-motion", "force-feedback", "contact")


def ticks_payloads(path: Path) -> list[bytes]:
    with open(path, "rb") as f:
        return [m.data for _, _, m in make_reader(f).iter_messages(topics=["/ticks"])]


def measure(name: str, duration: float | None, out: Path) -> dict:
    params = scenarios.parameters(name, duration=duration)
    summary = run_scenario(name, params, out, progress=False)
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
            "xz": len(lzma.compress(whole, preset=9 | lzma.PRESET_EXTREME)) / mb}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", choices=SCENARIOS,
                    help="scenario to run (repeatable; default: all four)")
    ap.add_argument("--duration", type=float, help="simulated seconds (default: the file's)")
    args = ap.parse_args(argv)
    print(f"{'MB per simulated s':<22} {'file':>6} {'goal':>5} {'':>6} {'/ticks':>6} "
          f"{'other':>6}   {'floor of /ticks: zstd 19':>24} {'xz -9e':>7}")
    with tempfile.TemporaryDirectory() as d:
        for name in args.scenario or SCENARIOS:
            r = measure(name, args.duration, Path(d) / name)
            met = "met" if r["file"] <= GOAL else "MISSED"
            print(f"{name + ' (' + format(r['duration'], 'g') + ' s)':<22} {r['file']:6.3f} "
                  f"{GOAL:5.2f} {met:>6} {r['ticks']:6.3f} {r['file'] - r['ticks']:6.3f}   "
                  f"{r['zstd19']:24.3f} {r['xz']:7.3f}")


if __name__ == "__main__":
    main()
