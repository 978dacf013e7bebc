"""The channel between the sides: when each packet arrives, if it does, in one direction.

A side sends a packet every ``period`` ticks (packet ``k`` at tick ``k * every``).  Each
packet is delayed by ``delay + X``, ``X`` the jitter: exponential with mean ``jitter``
(non-negative, a heavy-ish tail as measured on wide-area links; an estimate of the shape,
its one parameter set by the run), and is delivered at the first control tick at or after
its arrival time.  It is lost with the loss model's probability:

* ``burst == 0``: independent losses (Bernoulli, rate ``loss``);
* ``burst >= 1``: Gilbert-Elliott with a good state that loses nothing and a bad state that
  loses every packet (Gilbert's form): the bad state lasts ``burst`` packets on average
  (leaves with probability ``1 / burst``) and is entered at the rate that makes the mean
  loss ``loss`` (stationary probability of the bad state).

Out of order: a packet that arrives after a newer one is dropped (the receiver keeps the
newest by sequence number, as a UDP receiver with sequence numbers does); between arrivals
the receiver holds the last packet (zero-order hold).  Everything is drawn from the run's
seed before the run starts: :func:`schedule` gives, for every tick, the sequence number of
the packet the receiver holds, so the compiled tick only reads an array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Arrival times within this of a tick count as that tick (float rounding of delay / dt).
_EPS = 1e-9


@dataclass(frozen=True)
class Link:
    """One direction of the channel (times in s).

    Attributes:
        delay: constant one-way delay (s).
        jitter: mean of the exponential extra delay of each packet (s).
        loss: mean fraction of packets lost, in [0, 1).
        burst: 0 for independent losses, else the mean length (packets) of a loss burst.
        period: time between packets sent (s), a whole number of control ticks.
    """

    delay: float = 0.0
    jitter: float = 0.0
    loss: float = 0.0
    burst: float = 0.0
    period: float = 0.001

    def validate(self, dt: float, name: str = "link") -> None:
        for key, lo in (("delay", 0.0), ("jitter", 0.0), ("loss", 0.0), ("burst", 0.0)):
            v = getattr(self, key)
            if not (math.isfinite(v) and v >= lo):
                raise ValueError(f"{name}.{key}: must be a finite value >= {lo}, got {v!r}")
        if self.loss >= 1.0:
            raise ValueError(f"{name}.loss: must be below 1 (every packet lost), got "
                             f"{self.loss!r}")
        if 0.0 < self.burst < 1.0:
            raise ValueError(f"{name}.burst: a mean burst is 0 (independent) or >= 1 packet, "
                             f"got {self.burst!r}")
        if self.burst >= 1.0 and self.loss > 0.0 and self.loss / (1.0 - self.loss) > self.burst:
            raise ValueError(f"{name}.burst: a mean loss of {self.loss:g} needs bursts of at "
                             f"least {self.loss / (1.0 - self.loss):.3g} packets, got "
                             f"{self.burst:g}")
        every = self.period / dt
        if not (math.isfinite(every) and every >= 1.0 - _EPS and abs(every - round(every)) < 1e-6):
            raise ValueError(f"{name}.period: must be a whole number of {1e3 * dt:g} ms ticks, "
                             f"got {1e3 * self.period:g} ms")

    def every(self, dt: float) -> int:
        return max(1, round(self.period / dt))

    def ideal(self, dt: float) -> bool:
        """A packet every tick, each arriving on the tick it is sent."""
        return (self.delay == 0.0 and self.jitter == 0.0 and self.loss == 0.0
                and self.every(dt) == 1)


@dataclass(frozen=True)
class Schedule:
    """What the receiver holds on each tick of a run.

    Attributes:
        held: (n,) int64: the sequence number of the packet held on tick ``i`` (-1: none
            yet); packet ``k`` is the one sent on tick ``k * every``.
        every: ticks between packets sent.
        ring: packets a sender's ring buffer must keep so that the held one is still there
            (``max_i(sent by tick i - held[i]) + 1``).
        lost: packets lost; ``dropped``: packets that arrived out of order, dropped.
    """

    held: np.ndarray
    every: int
    ring: int
    lost: int
    dropped: int


def loss_pattern(n: int, loss: float, burst: float, rng: np.random.Generator) -> np.ndarray:
    """(n,) bool: which of ``n`` packets are lost (see the module's loss models)."""
    if loss <= 0.0 or n == 0:
        return np.zeros(n, bool)
    if burst == 0.0:
        return rng.random(n) < loss
    p_leave = 1.0 / burst  # bad -> good
    p_enter = p_leave * loss / (1.0 - loss)  # good -> bad: stationary P(bad) = loss
    if p_enter > 1.0:
        raise ValueError(f"burst: a mean loss of {loss} needs bursts longer than "
                         f"{loss / (1.0 - loss):.3g} packets, got {burst}")
    u = rng.random(n)
    out = np.empty(n, bool)
    bad = rng.random() < loss  # the chain starts in its stationary distribution
    for k in range(n):  # a two-state chain: sequential by nature, n <= 600 000
        out[k] = bad
        bad = u[k] >= p_leave if bad else u[k] < p_enter
    return out


def schedule(link: Link, n_ticks: int, dt: float, rng: np.random.Generator) -> Schedule:
    """The receiving side's held packet on each of ``n_ticks`` ticks of ``dt``."""
    every = link.every(dt)
    n_packets = (n_ticks + every - 1) // every
    seq = np.arange(n_packets)
    extra = rng.exponential(link.jitter, n_packets) if link.jitter > 0 else np.zeros(n_packets)
    lost = loss_pattern(n_packets, link.loss, link.burst, rng)
    arrive = seq * every + np.ceil((link.delay + extra) / dt - _EPS).astype(np.int64)
    ok = ~lost & (arrive < n_ticks)
    newest = np.full(n_ticks, -1, np.int64)
    np.maximum.at(newest, arrive[ok], seq[ok])  # the newest packet arriving on each tick
    held = np.maximum.accumulate(newest)
    # a packet arriving after a newer one was held is dropped
    first = np.full(n_packets, -1, np.int64)
    first[ok] = held[arrive[ok]]
    dropped = int(np.count_nonzero(ok & (first > seq)))
    sent = np.arange(n_ticks) // every  # the newest packet sent by tick i
    lag = np.where(held >= 0, sent - held, sent + 1)
    ring = int(lag.max(initial=0)) + 2
    return Schedule(held, every, ring, int(np.count_nonzero(lost)), dropped)
