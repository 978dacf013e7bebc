"""Tick rows from the golden logs (``tests/golden/*.npz``): realistic data for the codec's size
measurements (``twin.log.bench``) and for tests that need a log without running the loop.

A golden file holds ``{"TOPIC|FIELD": array}`` at 1 kHz for every topic of a scenario, as the
loop logged them before log format 2 (``tests/golden/record.py``).  :func:`rows_from_arrays`
lays them out in a :class:`~twin.log.ticks.TickLayout`.  Topics the goldens lack (the row has
``/master/stylus`` and ``/loop/timing``; ``/tf`` was logged at 50 Hz only) are filled by the
``fill`` callback, else NaN.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from .ticks import TELEOP_LAYOUT, TickLayout

__all__ = ["GOLDEN_DIR", "golden_names", "load_golden", "rows_from_arrays"]

GOLDEN_DIR = Path(__file__).resolve().parents[2] / "tests" / "golden"


def golden_names() -> list[str]:
    """The golden cases present (``idle``, ``free-motion-none``, ...)."""
    return sorted(p.stem for p in GOLDEN_DIR.glob("*.npz") if "|" in _first_key(p))


def _first_key(path: Path) -> str:
    with np.load(path) as z:
        return next(iter(z.files), "")


def load_golden(name: str) -> dict[str, np.ndarray]:
    """The arrays of ``tests/golden/NAME.npz``."""
    with np.load(GOLDEN_DIR / f"{name}.npz") as z:
        return {k: z[k] for k in z.files}


def rows_from_arrays(arrays: Mapping[str, np.ndarray], layout: TickLayout = TELEOP_LAYOUT,
                     fill: Callable[[str, str, np.ndarray], np.ndarray] | None = None
                     ) -> np.ndarray:
    """``(N, layout.width)`` float64 rows from ``{"TOPIC|FIELD": (N, width) array}``.

    Args:
        arrays: golden arrays; the time column comes from the first topic's ``TOPIC|t``
            (every topic of a golden has the same N times).
        layout: the row layout.
        fill: ``fill(topic, field, t) -> (N, width)`` for a field missing from ``arrays``
            (None: NaN).
    """
    t_key = next(f"{tl.topic}|t" for tl in layout.topics if f"{tl.topic}|t" in arrays)
    t = np.asarray(arrays[t_key], dtype=np.float64)
    rows = np.full((len(t), layout.width), np.nan)
    rows[:, 0] = t
    for tl in layout.topics:
        for name, width in tl.fields:
            c = layout.column(tl.topic, name)
            key = f"{tl.topic}|{name}"
            if key in arrays:
                v = np.asarray(arrays[key], dtype=np.float64)
            elif fill is not None:
                v = np.asarray(fill(tl.topic, name, t), dtype=np.float64)
            else:
                continue
            rows[:, c:c + width] = v.reshape(len(t), width)
    return rows
