"""The resolution of a log's rows: how finely each column of ``/ticks`` is kept.

A tick row holds float64 values whose low mantissa bits are the integrator's and the
floating-point arithmetic's noise, and stored exactly they are most of a log's bytes
(docs/logging.md, Size).  ``twin run`` therefore rounds the rows, in the writer thread,
before they are coded, each column by one of three rules:

* ``exact``: kept bit for bit.  The time, the encoder counts, the drive voltages (whole
  D/A codes times the LSB: what the device sends), the packet ages and arrival flags.
* ``float32``: 24 significant bits (``twin.log.fox.round_view``, 7 decimal digits:
  to nearest, ties away from zero, -0.0 kept), for columns whose scale is their size:
  the loop-closure violation (1e-8 m at rest), the controller's wall time.
* ``quantum``: the nearest whole multiple of ``QUANTUM`` = 2**-24 of the SI unit
  (0.06 um, 0.06 urad, 0.06 uN, 0.06 uA, ...), for every other value of the
  teleoperation layout.  An ESTIMATE of what is far below anything the system resolves:
  the finest step of its instruments is the slave's joint encoder step, 2 pi/400,000 rad
  (itself an estimate, ``twin.teleop.loop.SLAVE_COUNTS_PER_REV``), 263 quanta; the F/T
  sensor's torque count (2**-13 N m) is 2,048 quanta, its force count (2**-9 N) 32,768
  (its readings, whole counts, are unchanged); the drives' D/A step in current, 0.226 mA
  at the shoulders (docs/hardware.md), 3,800; the master encoders' step, 2 pi/4000 rad,
  26,000.

``quantum`` rounds to nearest, ties to even, and stores a zero of either sign as +0.0 (the
codec's FIXED predictor, docs/logging.md, codes such a column as small integers).  NaN,
infinities and magnitudes of 2**28 and above (already whole multiples of the quantum) are
kept as they are, so a fault's NaN or a diverged value is never turned into a number.

``RunLogger(resolution=None)`` keeps every value exactly, and ``twin run --exact-log`` asks
for that.  The rule of each column is stored in the ``/ticks`` channel's metadata
(``resolution``) and read back as ``Run.resolution``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping

import numpy as np

from .fox import round_view
from .ticks import TELEOP_LAYOUT, TickLayout

__all__ = ["QUANTUM", "RULES", "Resolution", "teleop_resolution"]

#: The absolute resolution (SI units) of the ``quantum`` rule: see the module docstring.
QUANTUM = 2.0 ** -24
#: The rules, in the order of their codes in :attr:`Resolution.kinds`.
RULES = ("exact", "float32", "quantum")
_EXACT, _FLOAT32, _QUANTUM = range(3)

#: Fields of the teleoperation layout kept exactly beyond its integer fields (the counts).
TELEOP_EXACT = frozenset({("/master/motors", "voltage"), ("/network", "age"),
                          ("/network", "arrived")})
#: Fields of the teleoperation layout kept to 24 significant bits.
TELEOP_FLOAT32 = frozenset({("/closure", "violation_max"), ("/loop/timing", "controller_s")})


def _is_quantum(q: object) -> bool:
    """A power of two from 2**-60 to 1 (float, or the int 1): the rounding's scaling is then
    exact."""
    if isinstance(q, int) and not isinstance(q, bool):
        return q == 1
    return (isinstance(q, float) and math.isfinite(q) and 2.0 ** -60 <= q <= 1.0
            and math.frexp(q)[0] == 0.5)


class Resolution:
    """The rule of every column of a layout's rows.

    Args:
        layout: the tick layout.
        rules: ``{(topic, field): "exact" | "float32" | "quantum"}``; fields not named are
            exact.  The time column (0) is always exact.
        quantum: the ``quantum`` rule's step (SI units), a power of two from 2**-60 to 1.

    Raises:
        KeyError: a field not in the layout (the message lists the known ones).
        ValueError: a rule not in :data:`RULES`, or a bad quantum.
    """

    def __init__(self, layout: TickLayout, rules: Mapping[tuple[str, str], str],
                 quantum: float = QUANTUM) -> None:
        kinds = np.full(layout.width, _EXACT, dtype=np.int8)
        for (topic, name), rule in rules.items():
            if (topic, name) not in layout.offsets:
                layout.column(topic, name)  # the KeyError that lists the known fields
            if rule not in RULES:
                raise ValueError(f"resolution of {topic}:{name}: {rule!r} is not one of "
                                 f"{RULES}")
            c0, w = layout.offsets[(topic, name)]
            kinds[c0:c0 + w] = RULES.index(rule)
        if not _is_quantum(quantum):
            raise ValueError(f"quantum: expected a power of two from 2**-60 to 1, got "
                             f"{quantum!r}")
        self._set(layout, kinds, quantum)

    def _set(self, layout: TickLayout, kinds: np.ndarray, quantum: float) -> None:
        self.layout = layout
        self.quantum = float(quantum)
        self.kinds = kinds  # per column, an index into RULES
        self.kinds.setflags(write=False)
        self._quantum = np.flatnonzero(kinds == _QUANTUM)
        self._float32 = np.flatnonzero(kinds == _FLOAT32)

    @property
    def lossless(self) -> bool:
        """True if every column is kept exactly."""
        return not (self._quantum.size or self._float32.size)

    def rule(self, topic: str, name: str) -> str:
        """The rule of a field (all its columns share it)."""
        return RULES[int(self.kinds[self.layout.column(topic, name)])]

    def apply(self, rows: np.ndarray) -> np.ndarray:
        """``rows`` ((n, width) float64) at this resolution: a new array, ``rows`` as it was.

        Idempotent: rows already at this resolution come back bit for bit.

        Raises:
            ValueError: ``rows`` not of shape (n, layout width).
        """
        out = np.array(rows, dtype=np.float64, copy=True)
        if out.ndim != 2 or out.shape[1] != self.layout.width:
            raise ValueError(f"rows: expected (n, {self.layout.width}) values, got shape "
                             f"{out.shape}")
        if self._quantum.size:
            x = out[:, self._quantum]
            # below 2**52 quanta the scaling and the rint are exact steps and the result a
            # whole multiple of the quantum; NaN fails the test
            small = np.abs(x) < self.quantum * 2.0 ** 52
            k = np.rint(np.where(small, x, 0.0) * (1.0 / self.quantum))
            out[:, self._quantum] = np.where(small, k * self.quantum + 0.0, x)  # -0.0: +0.0
        if self._float32.size:
            out[:, self._float32] = round_view(out[:, self._float32])
        return out

    def to_json(self) -> str:
        """``{"quantum": q, "columns": [[first, width, rule], ...]}``: the runs of columns
        that are not exact, in column order (what the ``/ticks`` metadata stores)."""
        runs, c = [], 0
        while c < len(self.kinds):
            k, start = int(self.kinds[c]), c
            while c < len(self.kinds) and self.kinds[c] == k:
                c += 1
            if k != _EXACT:
                runs.append([start, c - start, RULES[k]])
        return json.dumps({"quantum": self.quantum, "columns": runs}, separators=(",", ":"))

    @classmethod
    def from_json(cls, layout: TickLayout, text: str) -> Resolution:
        """The resolution :meth:`to_json` described (any valid quantum, not only this
        twin's); ValueError if it is malformed or does not fit ``layout``."""
        try:
            d = json.loads(text)
            quantum, runs = d["quantum"], d["columns"]
            if not _is_quantum(quantum):
                raise ValueError(f"quantum {quantum!r} is not a power of two from 2**-60 to 1")
            if not isinstance(runs, list):
                raise ValueError(f"columns {runs!r} is not a list")
            kinds, end = np.full(layout.width, _EXACT, dtype=np.int8), 1
            edges = {c for c0, w in layout.offsets.values() for c in (c0, c0 + w)}
            for run in runs:
                ok = isinstance(run, list) and len(run) == 3 and run[2] in RULES[1:] and all(
                    isinstance(v, int) and not isinstance(v, bool) for v in run[:2])
                if not ok or run[0] < end or run[1] < 1 or run[0] + run[1] > layout.width \
                        or run[0] not in edges or run[0] + run[1] not in edges:
                    raise ValueError(f"column run {run!r} (runs of [first, width, rule], "
                                     f"ascending, of whole fields of columns "
                                     f"1..{layout.width - 1})")
                kinds[run[0]:run[0] + run[1]] = RULES.index(run[2])
                end = run[0] + run[1]
        except (KeyError, TypeError, ValueError, RecursionError) as e:
            raise ValueError(f"malformed resolution: {e}") from None
        res = cls.__new__(cls)
        res._set(layout, kinds, float(quantum))
        return res

    def describe(self) -> list[tuple[str, str, str]]:
        """``(topic, field, rule)`` of every field of the layout."""
        return [(tl.topic, name, self.rule(tl.topic, name))
                for tl in self.layout.topics for name, _ in tl.fields]


def teleop_resolution(layout: TickLayout = TELEOP_LAYOUT,
                      exact: Iterable[tuple[str, str]] = ()) -> Resolution:
    """The resolution ``twin run`` writes a loop's rows at (module docstring).

    Args:
        layout: the teleoperation layout or a part of it (``twin.teleop.run.IDEAL_LAYOUT``);
            fields outside :data:`~twin.log.ticks.TELEOP_LAYOUT` are kept exactly.
        exact: more fields of ``layout`` to keep exactly.

    Raises:
        KeyError: a field of ``exact`` not in ``layout`` (the message lists the known ones).
        ValueError: an item of ``exact`` that is not a (topic, field) pair of strings.
    """
    keep = set(TELEOP_EXACT)
    for item in exact:
        if not (isinstance(item, tuple | list) and len(item) == 2
                and all(isinstance(v, str) for v in item)):
            raise ValueError(f"exact: expected (topic, field) pairs of strings, got {item!r}")
        layout.column(*item)  # names it, or the KeyError that lists the known fields
        keep.add(tuple(item))
    rules = {}
    for tl in layout.topics:
        for name, _ in tl.fields:
            key = (tl.topic, name)
            if key not in TELEOP_LAYOUT.offsets or key in keep or name in tl.integer:
                continue
            rules[key] = "float32" if key in TELEOP_FLOAT32 else "quantum"
    return Resolution(layout, rules)
