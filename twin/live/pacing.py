"""Pacing a run to the wall clock, block by block, and how late its ticks were.

The first block is the **start-up**: its call loads the loop's compiled kernel (about
0.1 s here), so it runs unpaced and its wall time is reported apart (``startup_ms``).  From
then on tick ``j`` (simulated time ``t_j``) is **due** at ``w0 + (t_j - t_0) / rate`` on the
wall clock (``time.perf_counter``), ``w0`` the wall time the start-up block ended and
``t_0`` the next tick's time: rate 1.0 is real time, 2.0 twice as fast, 0.5 half.  Before each block
the pacer sleeps until the block's first tick is due; the block's ticks then run at once
(one compiled call), so most are computed ahead of their due times.  A tick's completion
time is taken as its share of the block's measured compute interval (the kernel runs the
ticks one after the other; the interval is split evenly among them, an approximation: the
loop cannot read the clock inside the block), and its **lateness** is
``max(0, done_j - due_j)``: 0 for a tick computed ahead of time.  A tick is **late** when
its lateness exceeds one tick period of wall time, ``dt / rate`` (it was not ready when the
next tick fell due).  The pacer never skips ticks to catch up: a loop slower than the rate
falls further behind and every tick after that is late.
"""

from __future__ import annotations

import math
import time

import numpy as np

__all__ = ["Pacer", "check_rate"]


def check_rate(rate: float) -> float:
    """``rate`` as a float; ValueError naming ``--rate`` unless finite and > 0."""
    try:
        r = float(rate)
    except (TypeError, ValueError):
        raise ValueError(f"--rate: expected a number > 0, got {rate!r}") from None
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"--rate: must be finite and > 0 (1.0 = real time), got {rate!r}")
    return r


class Pacer:
    """Sleeps before each block until it is due; records each tick's lateness.

    Args:
        rate: simulated seconds per wall second (> 0).
        dt: the control period (s of simulated time).
        clock, sleep: the wall clock and sleep (tests may pass others).
    """

    def __init__(self, rate: float, dt: float, clock=time.perf_counter, sleep=time.sleep):
        self.rate = check_rate(rate)
        self.dt = float(dt)
        self._clock, self._sleep = clock, sleep
        self._w0: float | None = None
        self._t0 = 0.0
        self._late: list[np.ndarray] = []
        self._start = 0.0
        self._startup: float | None = None
        self._startup_ticks = 0

    @property
    def period(self) -> float:
        """One tick of wall time (s): the lateness above which a tick is late."""
        return self.dt / self.rate

    def due(self, t: np.ndarray | float):
        """The wall time(s) at which simulated time ``t`` is due."""
        return self._w0 + (np.asarray(t, float) - self._t0) / self.rate

    def wait(self, t_first: float) -> None:
        """Before a block whose first tick is at ``t_first`` (s): sleep until it is due
        (the start-up block runs at once)."""
        if self._w0 is not None:
            ahead = float(self.due(t_first)) - self._clock()
            if ahead > 0:
                self._sleep(ahead)
        self._start = self._clock()

    def done(self, t: np.ndarray) -> None:
        """After the block: ``t`` its ticks' times (s); records their lateness (after the
        start-up block: starts the clock)."""
        end = self._clock()
        n = len(t)
        if not n:
            return
        if self._w0 is None:
            self._w0, self._t0 = end, float(t[-1]) + self.dt
            self._startup = end - self._start
            self._startup_ticks = n
            return
        finished = self._start + (end - self._start) * (np.arange(1, n + 1) / n)
        self._late.append(np.maximum(0.0, finished - self.due(t)))

    def summary(self) -> dict:
        """``{"rate", "lateness_ms": {"p50", "p99", "max"}, "late_ticks", "late_threshold_ms",
        "ticks" (paced), "startup_ticks", "startup_ms"}`` (lateness None without a paced
        tick)."""
        late = np.concatenate(self._late) if self._late else np.zeros(0)
        ms = late * 1e3
        stats = ({"p50": float(np.percentile(ms, 50)), "p99": float(np.percentile(ms, 99)),
                  "max": float(ms.max())} if ms.size else {"p50": None, "p99": None,
                                                          "max": None})
        return {"rate": self.rate, "lateness_ms": stats,
                "late_ticks": int(np.count_nonzero(late > self.period)),
                "late_threshold_ms": self.period * 1e3, "ticks": int(late.size),
                "startup_ticks": self._startup_ticks,
                "startup_ms": None if self._startup is None else self._startup * 1e3}
