"""Safety layer between the controllers and the actuators, as real devices have one.

Force Dimension's SDK and the dVRK both stop forces when the control loop misses its
deadline or produces garbage; here a ``Watchdog`` zeroes the master torques and holds the
slave at its last good command when a tick is missed (no command produced) or any command
or reading is non-finite, and it logs why.  Nothing non-finite reaches an actuator.

Kernel: ``watchdog_check(state, rearm_ticks, produced, finite) -> (ok, event, good)`` with
``state`` = [tripped, trips, good ticks since the trip] (float64); ``event`` is 0 (none),
1 (tripped now) or 2 (re-armed now).  :class:`Watchdog` and the compiled loop both call it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from twin._jit import njit


@njit
def watchdog_check(state, rearm_ticks, produced, finite):
    ok = produced and finite
    if not ok:
        event = 0
        if state[0] == 0.0:
            event = 1
            state[1] += 1.0
        state[0] = 1.0
        state[2] = 0.0
        return False, event, 0.0
    if state[0] != 0.0:
        state[2] += 1.0
        if state[2] >= rearm_ticks:
            state[0] = 0.0
            return True, 2, state[2]
        return False, 0, state[2]
    return True, 0, 0.0


class Watchdog:
    """Trips on a missed tick or a non-finite value; re-arms after ``rearm_ticks`` good ticks.

    Attributes:
        tripped: True while the outputs are forced safe.
        trips: how many times it tripped.
        events: (level, text) messages produced since the last ``pop_events``.
        kernel_state: [tripped, trips, good] shared with the compiled loop.
    """

    def __init__(self, rearm_ticks: int = 100) -> None:
        self.rearm_ticks = int(rearm_ticks)
        self.kernel_state = np.zeros(3)
        self.events: list[tuple[str, str]] = []

    @property
    def tripped(self) -> bool:
        return bool(self.kernel_state[0])

    @property
    def trips(self) -> int:
        return int(self.kernel_state[1])

    def check(self, produced: bool, *arrays: ArrayLike | None) -> bool:
        """True if this tick's outputs may be used.  ``produced`` is False for a missed
        tick; ``arrays`` are the readings and commands of the tick."""
        finite = all(bool(np.all(np.isfinite(a))) for a in arrays if a is not None)
        ok, event, good = watchdog_check(self.kernel_state, float(self.rearm_ticks),
                                         bool(produced), finite)
        if event == 1:
            self.events.append(trip_event(not produced))
        elif event == 2:
            self.events.append(rearm_event(int(good)))
        return bool(ok)

    def pop_events(self) -> list[tuple[str, str]]:
        ev, self.events = self.events, []
        return ev


def trip_event(missed: bool, reason: str | None = None) -> tuple[str, str]:
    """(level, text) of a trip: a missed tick, a non-finite value, or ``reason``."""
    if reason is None:
        reason = "missed tick" if missed else "non-finite value"
    return "error", f"watchdog: {reason}; master torques zeroed, slave held"


def rearm_event(good: int) -> tuple[str, str]:
    return "info", f"watchdog: re-armed after {good} good ticks"
