"""Benchmark of twin.env (a benchmark, not a test: it prints, it asserts nothing).

In one process, so that the ratios are robust to the machine's load (the runs are
interleaved, each figure the median of ``--repeats``):

- ``TeleopEnv.step`` (free motion, slave side) with a trivial Python action: steps per
  second.  Goal (issue 15): >= 5,000 steps/s (5x real time at 1 ms a step).
- a free-motion run (``TeleopLoop.run``, no log) with a numba-compiled slave controller
  against the same run with the built-in controllers: ticks per second and their ratio.
  Goal: within 20 % (ratio >= 0.8).  A numba controller runs inside the compiled block of
  ticks, called by address (docs/teleop.md, "Your controller").

The action and the compiled controller both return one constant vector: the built-in
slave's torques on the first tick (its gravity feed-forward at the ready pose), so that
the arm stays up and the watchdog does not trip (a tripped slave is not asked, which
would measure a shorter path); the trips are printed.  Without feedback the arm drifts:
its F/T sensor saturates after about 1.6 s, so a measurement is 1.5 s (1500 ticks).

    python benchmarks/env.py [--ticks N] [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numba  # noqa: E402
import numpy as np  # noqa: E402

from twin import scenarios  # noqa: E402
from twin.env import TeleopEnv  # noqa: E402
from twin.log.ticks import TELEOP_LAYOUT  # noqa: E402
from twin.teleop.loop import BLOCK_TICKS, TeleopLoop  # noqa: E402

EFFORT_S = TELEOP_LAYOUT.column("/slave/joint_state", "effort")
GOAL_STEPS = 5000.0  # steps/s (issue 15)
GOAL_RATIO = 0.8  # compiled controller's tick rate / the built-in's (issue 15: within 20 %)


def _loop(controllers=None) -> TeleopLoop:
    p = scenarios.parameters("free-motion")
    cfg, script, push = scenarios.get("free-motion").build(p)
    return TeleopLoop(cfg, script, push, controllers=controllers)


def hold_torques() -> np.ndarray:
    """The built-in slave's torques on the first tick (N m)."""
    return _loop().run(1)[0, EFFORT_S:EFFORT_S + 6].copy()


def env_rate(action: np.ndarray, ticks: int) -> tuple[float, int]:
    env = TeleopEnv(ticks=ticks + 1)
    env.reset()
    t0 = time.perf_counter()
    for _ in range(ticks):
        env.step(action)
    return ticks / (time.perf_counter() - t0), env.loop.watchdog.trips


def loop_rate(controllers, ticks: int) -> tuple[float, int]:
    loop = _loop(controllers)
    t0 = time.perf_counter()
    for _ in range(ticks // BLOCK_TICKS):
        loop.run(BLOCK_TICKS)
    return ticks // BLOCK_TICKS * BLOCK_TICKS / (time.perf_counter() - t0), \
        loop.watchdog.trips


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=1500,
                    help="ticks per measurement (1 ms each; over 1600 the watchdog trips)")
    ap.add_argument("--repeats", type=int, default=5)
    a = ap.parse_args()
    tau = hold_torques()

    @numba.njit(cache=False)
    def compiled(t, T_cmd, q, ft):
        return tau.copy()  # N m: the global array is frozen into the compiled function

    compiled(0.0, np.eye(4), np.zeros(6), np.zeros(6))  # compile before timing
    env_rate(tau, 100)  # warm the kernels' dispatch
    res = {"env": [], "builtin": [], "numba": []}
    trips = {"env": 0, "builtin": 0, "numba": 0}
    for _ in range(a.repeats):
        for key, fn in (("env", lambda: env_rate(tau, a.ticks)),
                        ("builtin", lambda: loop_rate(None, a.ticks)),
                        ("numba", lambda: loop_rate({"slave": compiled}, a.ticks))):
            rate, n = fn()
            res[key].append(rate)
            trips[key] += n
    med = {k: float(np.median(v)) for k, v in res.items()}
    ratio = med["numba"] / med["builtin"]
    print(f"twin.env benchmark: free-motion, {a.ticks} ticks x {a.repeats} (medians)")
    print(f"  TeleopEnv.step, constant Python action : {med['env']:8.0f} steps/s "
          f"({med['env'] / 1000:.1f}x real time)   goal >= {GOAL_STEPS:.0f}   "
          f"{'met' if med['env'] >= GOAL_STEPS else 'NOT met'}")
    print(f"  loop, built-in controllers             : {med['builtin']:8.0f} ticks/s   "
          f"(TeleopEnv.step: {med['env'] / med['builtin']:.2f} of it)")
    print(f"  loop, numba-compiled slave controller  : {med['numba']:8.0f} ticks/s")
    print(f"  compiled / built-in                    : {ratio:8.2f}          goal >= "
          f"{GOAL_RATIO:.2f}   {'met' if ratio >= GOAL_RATIO else 'NOT met'} (inside the "
          "compiled block)")
    print(f"  watchdog trips (env, built-in, numba)  : {trips['env']}, {trips['builtin']}, "
          f"{trips['numba']}")


if __name__ == "__main__":
    main()
