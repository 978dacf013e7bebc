"""Benchmark of the run logs' size (a benchmark, not a test: it prints).

Runs each thesis scenario the way ``twin run`` does (its default duration and Foxglove
rate, 100 Hz) into a temporary directory, once as ``twin run`` writes it (the rows at
``twin.log.resolution.teleop_resolution``) and once with ``--exact-log`` (every float64 bit
for bit), and prints, per simulated second:

- the whole file, beside the goal (issue: fast twin, log <= 0.3 MB per simulated second);
- its ``/ticks`` blocks (every value of every tick) as the writer stores them (each block's
  payload compressed alone with zstd 3, a little more than its share of a chunk), and
  everything else (the Foxglove copies, ``/tf``, message and chunk indexes);
- the same two figures of the exact log, and the largest difference between the two logs'
  rows (the wall-clock timing column left out: it differs between any two runs);
- with ``--columns N``: the N fields whose ``/ticks`` bytes a tick (stored byte planes,
  before zstd) are the most, in each log.

    python benchmarks/log_size.py [--scenario NAME ...] [--duration S] [--foxglove-rate HZ]
                                  [--columns N]
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import numpy as np
import zstandard
from mcap.reader import make_reader

from twin import scenarios
from twin.log import read_run
from twin.log.codec import _COLUMN, _HEADER
from twin.teleop.run import run_scenario

GOAL = 0.3  # MB per simulated second (issue: fast twin)
SCENARIOS = ("idle", "free-motion", "force-feedback", "contact")


def ticks_bytes(path: Path) -> int:
    z3 = zstandard.ZstdCompressor(level=3)
    with open(path, "rb") as f:
        return sum(len(z3.compress(m.data))
                   for _, _, m in make_reader(f).iter_messages(topics=["/ticks"]))


def field_bytes(path: Path) -> dict[str, float]:
    """``{topic:field: stored bytes a tick}`` of ``/ticks`` before zstd: a byte plane of a
    column present in a block's table costs one byte a row (docs/logging.md, tick block)."""
    run = read_run(path)
    per_col, rows = np.zeros(run.layout.width), 0
    with open(path, "rb") as f:
        for _, _, m in make_reader(f).iter_messages(topics=["/ticks"]):
            _, _, w, n, _, _ = _HEADER.unpack_from(m.data)
            table = np.frombuffer(m.data, dtype=_COLUMN, count=w, offset=_HEADER.size)
            planes = np.unpackbits(table["planes"][:, None], axis=1).sum(axis=1)
            per_col += planes * n
            rows += n
    return {f"{t}:{f}": float(per_col[c:c + w].sum()) / rows
            for (t, f), (c, w) in run.layout.offsets.items()}


def measure(name: str, duration: float | None, out: Path, rate: float) -> dict:
    params = scenarios.parameters(name, duration=duration)
    mb = 1e6 * float(params["duration"])
    r: dict = {"duration": float(params["duration"])}
    for key, exact in (("", False), ("exact_", True)):
        summary = run_scenario(name, params, out / key, progress=False, foxglove_rate=rate,
                               exact_log=exact)
        path = Path(summary["log"])
        r[key + "file"] = os.path.getsize(path) / mb
        r[key + "ticks"] = ticks_bytes(path) / mb
        r[key + "path"] = path
        r[key + "fields"] = field_bytes(path)
    a, b = read_run(r["path"]), read_run(r["exact_path"])
    timing = a.layout.column("/loop/timing", "controller_s")
    d = np.abs(np.delete(a.rows(), timing, 1) - np.delete(b.rows(), timing, 1))
    r["max_diff"] = float(np.nanmax(d))
    return r


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", action="append", choices=SCENARIOS,
                    help="scenario to run (repeatable; default: all four)")
    ap.add_argument("--duration", type=float, help="simulated seconds (default: the file's)")
    ap.add_argument("--foxglove-rate", type=float, default=100.0,
                    help="rows per simulated second copied to the Foxglove topics (default 100)")
    ap.add_argument("--columns", type=int, default=0, metavar="N",
                    help="print the N fields that cost /ticks the most bytes a tick")
    args = ap.parse_args(argv)
    print(f"{'MB per simulated s':<22} {'file':>6} {'goal':>5} {'':>6} {'/ticks':>6} "
          f"{'other':>6}   {'exact file':>10} {'/ticks':>6}   {'max |difference|':>16}")
    with tempfile.TemporaryDirectory() as d:
        for name in args.scenario or SCENARIOS:
            r = measure(name, args.duration, Path(d) / name, args.foxglove_rate)
            met = "met" if r["file"] <= GOAL else "MISSED"
            print(f"{name + ' (' + format(r['duration'], 'g') + ' s)':<22} {r['file']:6.3f} "
                  f"{GOAL:5.2f} {met:>6} {r['ticks']:6.3f} {r['file'] - r['ticks']:6.3f}   "
                  f"{r['exact_file']:10.3f} {r['exact_ticks']:6.3f}   {r['max_diff']:16.2e}")
            for key, what in (("", "at the resolution"), ("exact_", "exact")):
                if args.columns > 0:
                    f = r[key + "fields"]
                    top = sorted(f.items(), key=lambda kv: -kv[1])[:args.columns]
                    print(f"  /ticks bytes a tick before zstd, {what}: {sum(f.values()):.0f}; "
                          + ", ".join(f"{k} {v:.1f}" for k, v in top))


if __name__ == "__main__":
    main()
