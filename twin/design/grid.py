"""Discrete parameter spaces P (§2.4.1): every combination of per-parameter sample values."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from twin._types import ArrayLike, FloatArray


def axis_values(lo: float, hi: float, step: float) -> FloatArray:
    """Samples ``lo, lo + step, ..., hi`` (inclusive), computed as ``lo + k step`` with an
    integer ``k`` (no accumulated drift) and rounded to 1e-12 so that e.g. 0.075 is the
    double nearest 0.075 (Table 3.1's "resolution")."""
    if not (np.isfinite(lo) and np.isfinite(hi) and np.isfinite(step)):
        raise ValueError("resolution: bounds and step must be finite")
    if step <= 0:
        raise ValueError(f"resolution: must be positive, got {step!r}")
    if hi < lo:
        raise ValueError(f"bounds: max {hi!r} is below min {lo!r}")
    n = int(np.floor((hi - lo) / step + 1e-9)) + 1
    return np.round(lo + step * np.arange(n), 12)


class ParameterGrid:
    """The Cartesian product of per-parameter sample vectors, indexed in C order.

    Args:
        names: parameter names, e.g. ``("l1", ..., "l5")``.
        axes: one 1-D array of sample values per name (SI units).
    """

    def __init__(self, names: Sequence[str], axes: Sequence[ArrayLike]) -> None:
        if len(names) != len(axes) or not names:
            raise ValueError("axes: need one sample vector per parameter name")
        self.names = tuple(names)
        self.axes = tuple(np.asarray(a, dtype=np.float64).ravel() for a in axes)
        for name, a in zip(self.names, self.axes, strict=True):
            if a.size == 0 or not np.all(np.isfinite(a)):
                raise ValueError(f"{name}: needs at least one finite sample value")
        self.shape = tuple(a.size for a in self.axes)
        self.size = int(np.prod(self.shape))

    def __repr__(self) -> str:
        return f"ParameterGrid({dict(zip(self.names, self.shape, strict=True))}, size={self.size})"

    def values(self, index: ArrayLike) -> FloatArray:
        """Parameter vectors (..., k) of flat design indices (...)."""
        sub = np.unravel_index(np.asarray(index), self.shape)
        return np.stack([a[s] for a, s in zip(self.axes, sub, strict=True)], axis=-1)

    def columns(self) -> tuple[FloatArray, ...]:
        """Every design's parameters, one flat (size,) array per parameter."""
        mesh = np.meshgrid(*self.axes, indexing="ij")
        return tuple(m.ravel() for m in mesh)

    def index_of(self, values: ArrayLike, atol: float = 1e-12) -> int:
        """Flat index of the design whose parameters equal ``values`` (within ``atol``)."""
        v = np.asarray(values, dtype=np.float64)
        sub = []
        for name, a, x in zip(self.names, self.axes, v, strict=True):
            k = int(np.argmin(np.abs(a - x)))
            if abs(a[k] - x) > atol:
                raise ValueError(f"{name}: {x!r} is not a sample of the grid")
            sub.append(k)
        return int(np.ravel_multi_index(sub, self.shape))

    def centre(self) -> int:
        """Flat index of the middle sample of every axis."""
        return int(np.ravel_multi_index([(n - 1) // 2 for n in self.shape], self.shape))

    def as_dict(self, index: int) -> dict[str, float]:
        return {n: float(x) for n, x in zip(self.names, self.values(index), strict=True)}
