"""Benchmark of ``twin sweep`` (a benchmark, not a test: it prints).

In one process, on one local Ray instance of 2 CPUs started once:
- a fixed sweep of 8 short runs (free-motion, 4 position scales x 2 seeds, ``--duration``
  simulated seconds each, the report's tracking RMS collected) on 1 worker and on 2, each
  ``--rounds`` times, alternating, the fastest round of each kept (a shared VM's speed
  drifts): the speed-up of 2 workers over 1 on the runs (from the first run submitted to
  the last one back, workers already loaded) and on the whole sweep (workers' start-up
  and the table included);
- the overhead per run: the sweep's time per run on 1 worker against the same run in
  this process (``run_scenario`` of the same length, what ``twin run`` does after its
  start-up) and against a plain ``twin run`` of the same length as a command (interpreter,
  imports and the kernels' cache load included).

Goal (issue 13): speed-up >= 1.7x on 2 cores.

    python benchmarks/sweep.py [--duration S (5)] [--rounds N (3)]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from twin import scenarios
from twin.sweep.runner import _connect, execute, run_sweep, warm_kernels
from twin.sweep.spec import parse_spec

N_RUNS = 8
GOAL = 1.7


def _spec(duration: float):
    return parse_spec({"scenario": "free-motion", "seeds": [0, 1],
                       "metrics": ["tracking.position_rms_total_m"],
                       "set": {"duration": duration},
                       "grid": {"position_scale": [0.5, 0.75, 1.0, 1.25]}}, "bench.toml")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated s per run (5.0)")
    ap.add_argument("--rounds", type=int, default=3, help="rounds of 1 and 2 workers (3)")
    a = ap.parse_args()
    spec = _spec(a.duration)
    assert spec.n_runs == N_RUNS
    defaults = scenarios.parameters("free-motion")
    if warm_kernels("free-motion", defaults, notice=lambda m: print(m, file=sys.stderr)):
        print("(compiled the kernels first)")
    t0 = time.perf_counter()
    ray, n, _ = _connect(None, 2)
    ray_start = time.perf_counter() - t0
    tmp = Path(tempfile.mkdtemp(prefix="twin-bench-sweep-"))
    best: dict[int, object] = {}
    try:
        for r in range(a.rounds):
            for w in (1, 2):
                oc = run_sweep(spec, tmp / f"r{r}w{w}", workers=w)
                assert oc.failed == 0 and len(oc.rows) == N_RUNS
                if w not in best or oc.run_s < best[w].run_s:
                    best[w] = oc
                print(f"  round {r + 1}, {w} worker(s): runs {oc.run_s:.2f} s, whole sweep "
                      f"{oc.wall_s:.2f} s (workers' start {max(oc.worker_start_s):.2f} s)")
    finally:
        ray.shutdown()
    # the same run in this process (after one untimed, to load everything)
    params = {**defaults, "duration": a.duration, "seed": 0}
    execute("free-motion", params, True, False)
    inproc, cpu = [], []
    for _ in range(3):
        c = time.process_time()
        inproc.append(execute("free-motion", params, True, False)["wall_s"])
        cpu.append(time.process_time() - c)
    plain = []
    twin = Path(sys.executable).with_name("twin")
    for _ in range(2):
        out = tmp / "plain"
        t = time.perf_counter()
        subprocess.run([str(twin), "run", "free-motion", "--duration", str(a.duration),
                        "--quiet", "--out", str(out)], check=True, capture_output=True)
        plain.append(time.perf_counter() - t)
    shutil.rmtree(tmp, ignore_errors=True)

    one, two = best[1], best[2]
    load = os.getloadavg()
    speed_runs = one.run_s / two.run_s
    speed_all = one.wall_s / two.wall_s
    per_run = one.run_s / N_RUNS
    run_only = statistics.median(inproc)
    print(f"\nsweep of {N_RUNS} runs x {a.duration:g} s simulated (free-motion, report's "
          f"tracking RMS), fastest of {a.rounds} round(s); Ray start-up {ray_start:.1f} s "
          "(once, not in the figures)")
    print(f"  speed-up of 2 workers over 1, runs:        {speed_runs:.2f}x  (goal >= {GOAL}x: "
          f"{'met' if speed_runs >= GOAL else 'NOT met'}); {one.run_s:.2f} s vs "
          f"{two.run_s:.2f} s")
    print(f"  speed-up of 2 workers over 1, whole sweep: {speed_all:.2f}x  ({one.wall_s:.2f} s "
          f"vs {two.wall_s:.2f} s: the workers' start-up and the table included)")
    print(f"  per run on 1 worker: {per_run * 1e3:.0f} ms; the same run in one process "
          f"(run + report metrics): {run_only * 1e3:.0f} ms; overhead per run "
          f"{(per_run - run_only) * 1e3:+.0f} ms ({(per_run / run_only - 1) * 100:+.0f} %)")
    print(f"  CPU per wall second of one run in one process (all its threads): "
          f"{statistics.median(cpu) / run_only:.2f}; load average at the end "
          f"{load[0]:.2f} (1 min), {load[1]:.2f} (5 min) on {os.cpu_count()} cores: other "
          f"work on the machine takes from the 2 workers' share")
    print(f"  a plain `twin run` of {a.duration:g} s as a command: "
          f"{statistics.median(plain):.2f} s (interpreter, imports, kernels' cache load; no "
          f"report); a sweep run costs {per_run / statistics.median(plain) * 100:.0f} % of it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
